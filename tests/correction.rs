//! Orthogonal projection and parameter correction: exact recovery on known surfaces,
//! monotone error, the boundary constraints, and the request/response fields.

use pargcn::fit::{Correction, FitSpec, Freedom, correct, fit, project};
use pargcn::pipeline::{
    BoundaryMode, CorrectionRequest, FitRequest, MethodName, Request, parameterize,
};
use pargcn::synth::{CloudSpec, Rng, bezier_cloud};

#[test]
fn points_pushed_along_the_normal_project_back() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior: 200,
            noise: 0.0,
        },
        21,
    );
    let mut rng = Rng::new(2);
    let mut checked = 0;
    for &uv in s
        .params
        .iter()
        .filter(|q| (0.1..0.9).contains(&q[0]) && (0.1..0.9).contains(&q[1]))
    {
        let j = s.surface.jet(uv);
        let n = [
            j.su[1] * j.sv[2] - j.su[2] * j.sv[1],
            j.su[2] * j.sv[0] - j.su[0] * j.sv[2],
            j.su[0] * j.sv[1] - j.su[1] * j.sv[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let push = 0.01 * (2.0 * rng.uniform() - 1.0);
        let p: [f64; 3] = std::array::from_fn(|k| j.s[k] + push * n[k] / len);
        // Start a little away from the answer.
        let start = [uv[0] + 0.03, uv[1] - 0.02];
        let q = project(&s.surface, p, start, Freedom::Free);
        assert!(
            (q.uv[0] - uv[0]).abs() < 1e-8 && (q.uv[1] - uv[1]).abs() < 1e-8,
            "{uv:?} -> {:?}",
            q.uv
        );
        assert!((q.distance2.sqrt() - push.abs()).abs() < 1e-10);
        checked += 1;
    }
    assert!(checked > 50);
}

#[test]
fn projection_respects_its_freedom_and_never_worsens() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 50,
            noise: 0.0,
        },
        4,
    );
    let p = s.surface.eval([0.4, 0.0]);
    let slid = project(&s.surface, p, [0.1, 0.0], Freedom::Slide { axis: 1 });
    assert_eq!(slid.uv[1], 0.0);
    assert!((slid.uv[0] - 0.4).abs() < 1e-8);
    let fixed = project(&s.surface, p, [0.1, 0.0], Freedom::Fixed);
    assert_eq!(fixed.uv, [0.1, 0.0]);
    // A point far off the surface: the result is no farther than the start.
    let far = [5.0, -3.0, 2.0];
    let start = [0.5, 0.5];
    let d0 = (0..3)
        .map(|k| (s.surface.eval(start)[k] - far[k]).powi(2))
        .sum::<f64>();
    let q = project(&s.surface, far, start, Freedom::Free);
    assert!(q.distance2 <= d0);
    assert!((0.0..=1.0).contains(&q.uv[0]) && (0.0..=1.0).contains(&q.uv[1]));
}

#[test]
fn correction_from_perturbed_true_parameters_reaches_rounding_level() {
    for d in [2, 3] {
        let s = bezier_cloud(
            &CloudSpec {
                degree: d,
                interior: 200,
                noise: 0.0,
            },
            30 + d as u64,
        );
        let mut rng = Rng::new(9);
        let n = 200;
        let mut params = s.params.clone();
        for q in params[..n].iter_mut() {
            q[0] = (q[0] + 0.02 * (2.0 * rng.uniform() - 1.0)).clamp(0.0, 1.0);
            q[1] = (q[1] + 0.02 * (2.0 * rng.uniform() - 1.0)).clamp(0.0, 1.0);
        }
        let freedom: Vec<Freedom> = (0..s.points.len())
            .map(|k| if k < n { Freedom::Free } else { Freedom::Fixed })
            .collect();
        let spec = FitSpec::Bezier { degree: [d, d] };
        let start = fit(&s.points, &params, &spec).unwrap();
        let before = start.errors(&s.points, &params).0;
        let c = correct(
            &s.points,
            &params,
            &freedom,
            &spec,
            start,
            &Correction {
                iterations: 50,
                tolerance: 0.0,
            },
            &pargcn::cancel::Cancel::default(),
        )
        .unwrap();
        assert!(before > 1e-8, "the perturbation must matter: {before:e}");
        assert!(
            c.closest_mse < 1e-24,
            "d = {d}: {:e} after {} iterations",
            c.closest_mse,
            c.history.len()
        );
    }
}

fn case(name: &str) -> Request {
    let path = format!("{}/../shared/cases/real/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn correction_never_increases_the_closest_point_error() {
    let noisy = bezier_cloud(
        &CloudSpec {
            degree: 4,
            interior: 300,
            noise: 1e-2,
        },
        3,
    );
    let synthetic = Request {
        boundary: pargcn::pipeline::Boundary::fixed(noisy.boundary.clone(), noisy.boundary_uv()),
        points: noisy.points,
        method: MethodName::Recd,
        model: None,
        radius: None,
        postprocess: Some(false),
        fit: None,
        correction: None,
        true_uv: None,
        report: Default::default(),
    };
    for base in [case("shiphull-264.json"), synthetic] {
        for fit in [
            FitRequest::Bezier {
                degree: [3, 3],
                outliers: None,
            },
            FitRequest::Bspline {
                degree: [3, 3],
                levels: Some(2),
                smoothing: None,
                tolerance: None,
                max_poles: None,
                outliers: None,
            },
        ] {
            for boundary in [BoundaryMode::Fixed, BoundaryMode::Slide] {
                let request = Request {
                    method: if base.method == MethodName::Recd {
                        MethodName::Recd
                    } else {
                        MethodName::Lpsp
                    },
                    fit: Some(fit),
                    correction: Some(CorrectionRequest {
                        iterations: Some(15),
                        tolerance: Some(0.0),
                        boundary: Some(boundary),
                    }),
                    ..base.clone()
                };
                let response = parameterize(&request).unwrap();
                let start = parameterize(&Request {
                    correction: None,
                    ..request.clone()
                })
                .unwrap();
                let history = response.correction.unwrap().closest_mse;
                let mut previous = start.closest_mse.unwrap();
                assert!(!history.is_empty());
                for e in history {
                    assert!(
                        e <= previous,
                        "{fit:?} {boundary:?}: {e:e} after {previous:e}"
                    );
                    previous = e;
                }
                assert_eq!(previous, response.closest_mse.unwrap());
                // Boundary parameters stay on the caller's edge (fixed: exactly the caller's).
                for (k, &i) in request.boundary.indices.iter().enumerate() {
                    let (given, got) = (request.boundary.uv[k], response.params[i]);
                    match boundary {
                        BoundaryMode::Fixed => assert_eq!(given, got),
                        BoundaryMode::Slide => assert!(
                            (0..2)
                                .any(|a| (given[a] == 0.0 || given[a] == 1.0) && got[a] == given[a])
                                || given == got
                        ),
                    }
                }
            }
        }
    }
}

/// A case file with LPSP, a bicubic B-spline of 2^levels spans a side (levels 4: 19 × 19
/// poles) and `iterations` corrections (tolerance 0: all of them unless one fails to improve).
fn bspline_request(name: &str, levels: u32, iterations: usize) -> Request {
    Request {
        method: MethodName::Lpsp,
        fit: Some(FitRequest::Bspline {
            degree: [3, 3],
            levels: Some(levels),
            smoothing: None,
            tolerance: None,
            max_poles: None,
            outliers: None,
        }),
        correction: Some(CorrectionRequest {
            iterations: Some(iterations),
            tolerance: Some(0.0),
            ..Default::default()
        }),
        ..case(name)
    }
}

#[test]
fn a_19_by_19_spline_fits_the_264_point_hull_and_beats_the_bicubic_patch() {
    let request = bspline_request("shiphull-264.json", 4, 20);
    let response = parameterize(&request).unwrap();
    assert_eq!(response.surface.as_ref().unwrap().size, [19, 19]);
    let patch = parameterize(&Request {
        fit: Some(FitRequest::Bezier {
            degree: [3, 3],
            outliers: None,
        }),
        ..request.clone()
    })
    .unwrap();
    assert!(response.closest_mse.unwrap() < 0.01 * patch.closest_mse.unwrap());
    // Without smoothing the same fit is underdetermined: a clear error, not a crash.
    let unsmoothed = Request {
        fit: Some(FitRequest::Bspline {
            degree: [3, 3],
            levels: Some(4),
            smoothing: Some(0.0),
            tolerance: None,
            max_poles: None,
            outliers: None,
        }),
        ..request
    };
    assert_eq!(
        parameterize(&unsmoothed).unwrap_err().kind(),
        "underdetermined-fit"
    );
}

/// The Gauss–Newton step at every pole count (sparse normal equations): on car-1132 with 19 × 19
/// bicubic poles, plain refits end at 2.6e-9 after 20 corrections; the step must beat 2.5e-9
/// (it reaches about 4.3e-10), and never lose to the plain refit iteration by iteration.
#[test]
fn gauss_newton_correction_works_at_19_by_19_poles() {
    let five = parameterize(&bspline_request("car-1132.json", 4, 5)).unwrap();
    let twenty = parameterize(&bspline_request("car-1132.json", 4, 20)).unwrap();
    assert_eq!(twenty.surface.as_ref().unwrap().size, [19, 19]);
    let history = &twenty.correction.as_ref().unwrap().closest_mse;
    assert!(history.windows(2).all(|w| w[1] <= w[0]), "{history:?}");
    assert!(
        twenty.closest_mse.unwrap() < 2.5e-9,
        "19 × 19 after 20 corrections: {:e}",
        twenty.closest_mse.unwrap()
    );
    assert!(
        five.closest_mse.unwrap() < 1e-9,
        "after 5: {:e}",
        five.closest_mse.unwrap()
    );
}

#[test]
fn bad_correction_options_are_named() {
    let base = Request {
        method: MethodName::Lpsp,
        ..case("shiphull-264.json")
    };
    for (c, field) in [
        (
            CorrectionRequest {
                iterations: Some(100_000),
                ..Default::default()
            },
            "correction.iterations",
        ),
        (
            CorrectionRequest {
                tolerance: Some(-1.0),
                ..Default::default()
            },
            "correction.tolerance",
        ),
    ] {
        let e = parameterize(&Request {
            correction: Some(c),
            ..base.clone()
        })
        .unwrap_err();
        assert_eq!(e.field(), field);
    }
    let e = parameterize(&Request {
        correction: Some(CorrectionRequest::default()),
        fit: None,
        ..base
    })
    .unwrap_err();
    assert_eq!(e.field(), "correction");
}

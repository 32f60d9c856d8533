//! Least-squares fits: exact at true parameters, B-splines reproduce polynomials, the
//! smoothing regularizes, control points return to the caller's frame.

use pargcn::Error;
use pargcn::fit::{FitSpec, fit};
use pargcn::synth::{CloudSpec, bezier_cloud};

#[test]
fn bezier_fit_at_true_parameters_is_exact() {
    for d in 2..=5 {
        for seed in 0..3 {
            let s = bezier_cloud(
                &CloudSpec {
                    degree: d,
                    interior: 200,
                    noise: 0.0,
                },
                seed,
            );
            let surface = fit(&s.points, &s.params, &FitSpec::Bezier { degree: [d, d] }).unwrap();
            let (mse, max) = surface.errors(&s.points, &s.params);
            assert!(mse < 1e-20, "d = {d}, seed {seed}: MSE {mse:e}");
            assert!(max < 1e-9);
            // The fitted control points are the sampled surface's.
            for (a, b) in surface.control.iter().zip(&s.surface.control) {
                assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-8), "{a:?} vs {b:?}");
            }
        }
    }
}

#[test]
fn bezier_fit_of_lower_degree_leaves_a_residual() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 4,
            interior: 200,
            noise: 0.0,
        },
        3,
    );
    let surface = fit(&s.points, &s.params, &FitSpec::Bezier { degree: [2, 2] }).unwrap();
    assert!(surface.errors(&s.points, &s.params).0 > 1e-8);
}

#[test]
fn unsmoothed_bspline_reproduces_a_bezier_surface_of_lower_degree() {
    for (d, p, levels) in [(2, 2, 1), (2, 3, 2), (3, 3, 2)] {
        let s = bezier_cloud(
            &CloudSpec {
                degree: d,
                interior: 2_000,
                noise: 0.0,
            },
            8,
        );
        let spec = FitSpec::BSpline {
            degree: [p, p],
            levels,
            smoothing: 0.0,
        };
        let surface = fit(&s.points, &s.params, &spec).unwrap();
        assert!(
            surface.errors(&s.points, &s.params).0 < 1e-20,
            "d = {d}, p = {p}, L = {levels}"
        );
        for i in 0..=10 {
            for j in 0..=10 {
                let uv = [i as f64 / 10.0, j as f64 / 10.0];
                let (a, b) = (surface.eval(uv), s.surface.eval(uv));
                assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-9));
            }
        }
    }
}

#[test]
fn smoothing_trades_fit_for_fairness_and_regularizes_empty_cells() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 5,
            interior: 200,
            noise: 1e-2,
        },
        4,
    );
    let mse_at = |smoothing: f64| {
        let spec = FitSpec::BSpline {
            degree: [3, 3],
            levels: 2,
            smoothing,
        };
        fit(&s.points, &s.params, &spec)
            .unwrap()
            .errors(&s.points, &s.params)
            .0
    };
    let (a, b, c) = (mse_at(0.0), mse_at(1e-4), mse_at(1e-1));
    assert!(a <= b && b < c, "{a:e} {b:e} {c:e}");
    // 19 × 19 = 361 control points for 264 points: refused without smoothing, solvable with.
    let spec = FitSpec::BSpline {
        degree: [3, 3],
        levels: 4,
        smoothing: 0.0,
    };
    assert!(matches!(
        fit(&s.points, &s.params, &spec),
        Err(Error::UnderdeterminedFit {
            unknowns: 361,
            points: 264
        })
    ));
    let spec = FitSpec::BSpline {
        degree: [3, 3],
        levels: 4,
        smoothing: 1e-6,
    };
    let surface = fit(&s.points, &s.params, &spec).unwrap();
    assert!(surface.errors(&s.points, &s.params).0 < 1e-4);
}

#[test]
fn invalid_fit_options_are_named() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 50,
            noise: 0.0,
        },
        1,
    );
    for (spec, field) in [
        (FitSpec::Bezier { degree: [0, 3] }, "fit.degree"),
        (FitSpec::Bezier { degree: [3, 11] }, "fit.degree"),
        (
            FitSpec::BSpline {
                degree: [3, 3],
                levels: 9,
                smoothing: 0.0,
            },
            "fit.levels",
        ),
        (
            FitSpec::BSpline {
                degree: [3, 3],
                levels: 2,
                smoothing: -1.0,
            },
            "fit.smoothing",
        ),
        (
            FitSpec::BSpline {
                degree: [3, 3],
                levels: 2,
                smoothing: f64::NAN,
            },
            "fit.smoothing",
        ),
    ] {
        let err = fit(&s.points, &s.params, &spec).unwrap_err();
        assert_eq!(err.field(), field, "{spec:?}");
    }
    // All parameters on one line: singular, not garbage.
    let line: Vec<[f64; 2]> = (0..s.points.len())
        .map(|k| [k as f64 / s.points.len() as f64, 0.5])
        .collect();
    assert!(matches!(
        fit(&s.points, &line, &FitSpec::Bezier { degree: [2, 2] }),
        Err(Error::SingularFit { .. })
    ));
}

#[test]
fn signed_distance_is_positive_along_su_cross_sv() {
    // The plane z = x + y fitted through points on it, parameters (u, v) = (x, y): its normal
    // Su × Sv = (1, 0, 1) × (0, 1, 1) = (−1, −1, 1).
    let mut points = Vec::new();
    let mut params = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let (u, v) = (i as f64 / 5.0, j as f64 / 5.0);
            points.push([u, v, u + v]);
            params.push([u, v]);
        }
    }
    let plane = fit(&points, &params, &FitSpec::Bezier { degree: [1, 1] }).unwrap();
    let n = [-1.0, -1.0, 1.0].map(|x: f64| x / 3f64.sqrt());
    for (uv, h) in [([0.3, 0.6], 0.25), ([0.5, 0.5], -0.125), ([0.9, 0.1], 0.0)] {
        let on = [uv[0], uv[1], uv[0] + uv[1]];
        let p = [on[0] + h * n[0], on[1] + h * n[1], on[2] + h * n[2]];
        let d = plane.signed_distance(p, uv);
        assert!((d - h).abs() < 1e-12, "at {uv:?}: {d} for {h}");
    }
}

//! The one `parameterize` function: every bad input of DESIGN §5 gives its own error, the real
//! clouds reproduce the reference values of shared/cases/README.md, control points come
//! back in the caller's frame.

use pargcn::pipeline::{Boundary, FitRequest, MethodName, Request, parameterize};
use pargcn::synth::{CloudSpec, bezier_cloud};
use std::path::PathBuf;

fn synthetic_request(seed: u64) -> Request {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 200,
            noise: 0.0,
        },
        seed,
    );
    Request {
        boundary: Boundary::fixed(s.boundary.clone(), s.boundary_uv()),
        points: s.points,
        method: MethodName::Lpsp,
        model: None,
        radius: None,
        postprocess: None,
        fit: Some(FitRequest::Bezier {
            degree: [2, 2],
            outliers: None,
        }),
        correction: None,
        true_uv: Some(s.params),
        report: Default::default(),
    }
}

fn kind_of(request: &Request) -> (String, String) {
    let e = parameterize(request).unwrap_err();
    (e.kind().to_string(), e.field())
}

#[test]
fn each_bad_input_has_its_own_error() {
    let good = synthetic_request(1);
    let mut cases: Vec<(Request, &str, &str)> = Vec::new();

    let mut r = good.clone();
    r.points.clear();
    r.boundary = Boundary::fixed(vec![], vec![]);
    cases.push((r, "empty-cloud", "points"));

    let mut r = good.clone();
    r.points[17][1] = f64::NAN;
    cases.push((r, "non-finite-coordinate", "points[17][1]"));

    let mut r = good.clone();
    r.points[30] = r.points[12];
    cases.push((r, "duplicate-points", "points[30]"));

    let mut r = good.clone();
    r.boundary.indices.truncate(2);
    r.boundary.uv.truncate(2);
    cases.push((r, "too-few-boundary-points", "boundary.indices"));

    let mut r = good.clone();
    r.boundary.uv.pop();
    cases.push((r, "boundary-length-mismatch", "boundary.uv"));

    let mut r = good.clone();
    r.boundary.indices[5] = 264;
    cases.push((r, "boundary-index-out-of-range", "boundary.indices[5]"));

    let mut r = good.clone();
    r.boundary.indices[9] = r.boundary.indices[3];
    cases.push((r, "boundary-index-repeated", "boundary.indices[9]"));

    let mut r = good.clone();
    r.boundary.uv[4] = [1.5, 0.0];
    cases.push((r, "uv-out-of-range", "boundary.uv[4]"));

    let mut r = good.clone();
    r.boundary.uv[6] = [f64::NAN, 0.0];
    cases.push((r, "uv-out-of-range", "boundary.uv[6]"));

    let mut r = good.clone();
    r.radius = Some(0.01);
    cases.push((r, "cut-off-points", "points[0]"));

    let mut r = good.clone();
    r.radius = Some(-1.0);
    cases.push((r, "invalid-option", "radius"));

    let mut r = good.clone();
    r.fit = Some(FitRequest::Bspline {
        degree: [3, 3],
        levels: Some(4),
        smoothing: Some(0.0),
        tolerance: None,
        max_poles: None,
        outliers: None,
    });
    cases.push((r, "underdetermined-fit", "fit"));

    let mut r = good.clone();
    r.fit = Some(FitRequest::Bezier {
        degree: [0, 2],
        outliers: None,
    });
    cases.push((r, "invalid-option", "fit.degree"));

    let mut r = good.clone();
    r.true_uv.as_mut().unwrap().pop();
    cases.push((r, "invalid-option", "true_uv"));

    let mut r = good.clone();
    r.method = MethodName::Pargcn;
    cases.push((r, "method-unavailable", "method"));

    for (request, kind, field) in cases {
        assert_eq!(kind_of(&request), (kind.to_string(), field.to_string()));
        // The message says what and where, in words.
        let message = parameterize(&request).unwrap_err().to_string();
        assert!(message.len() > 20, "{message}");
    }
    assert!(parameterize(&good).is_ok());
}

#[test]
fn malformed_json_is_refused_by_the_parser_not_the_pipeline() {
    for text in [
        r#"{"points": [[0, 0]], "boundary": {"indices": [], "uv": []}}"#,
        r#"{"points": [[0, 0, 0]], "boundary": {"indices": [-1], "uv": [[0, 0]]}}"#,
        r#"{"points": [], "boundary": {"indices": [], "uv": []}, "method": "magic"}"#,
        r#"{"points": [], "boundary": {"indices": [], "uv": []}, "fit": {"kind": "nurbs"}}"#,
        r#"{"points": [], "boundary": {"indices": [], "uv": []}, "fit": {"kind": "bezier", "degre": [3, 3]}}"#,
    ] {
        assert!(serde_json::from_str::<Request>(text).is_err(), "{text}");
    }
    // `fit: null` means no fit; an absent fit means the default bicubic patch.
    let base = r#""points": [[0,0,0],[1,0,0],[0,1,0],[0.3,0.3,0.1]], "boundary": {"indices": [0,1,2], "uv": [[0,0],[1,0],[0,1]]}, "method": "uniform", "radius": 2.0, "postprocess": false"#;
    let none: Request = serde_json::from_str(&format!("{{{base}, \"fit\": null}}")).unwrap();
    assert_eq!(none.fit, None);
    let default: Request = serde_json::from_str(&format!("{{{base}}}")).unwrap();
    assert_eq!(
        default.fit,
        Some(FitRequest::Bezier {
            degree: [3, 3],
            outliers: None
        })
    );
    let response = parameterize(&none).unwrap();
    assert!(response.surface.is_none() && response.mse.is_none());
    assert!((response.params[3][0] - 1.0 / 3.0).abs() < 1e-12);
}

#[test]
fn control_points_are_in_the_callers_frame() {
    let mut request = synthetic_request(2);
    let (scale, offset) = (250.0, [10.0, -4.0, 3.0]);
    for p in request.points.iter_mut() {
        for k in 0..3 {
            p[k] = p[k] * scale + offset[k];
        }
    }
    request.postprocess = Some(false);
    let response = parameterize(&request).unwrap();
    let surface = response.surface.unwrap();
    assert_eq!(surface.control_points.len(), 9);
    assert_eq!(surface.knots_u, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    // The corner control points interpolate the corner points, in caller coordinates.
    let corner = request.boundary.indices[request
        .boundary
        .uv
        .iter()
        .position(|q| *q == [0.0, 0.0])
        .unwrap()];
    let c = surface.control_points[0];
    let p = request.points[corner];
    let tol = scale * response.max_error.unwrap() * 2.0;
    assert!((0..3).all(|k| (c[k] - p[k]).abs() <= tol), "{c:?} vs {p:?}");
    // The MSE is scale-free (unit-cube frame).
    let plain = parameterize(&Request {
        postprocess: Some(false),
        ..synthetic_request(2)
    })
    .unwrap();
    assert!(
        (plain.mse.unwrap() - response.mse.unwrap()).abs()
            < 1e-12 * plain.mse.unwrap().max(1e-12) + 1e-18
    );
}

fn cases_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/cases/real");
    assert!(
        dir.is_dir(),
        "the test clouds are expected in {} (shared/ beside the checkout)",
        dir.display()
    );
    dir
}

fn load(name: &str) -> Request {
    let text = std::fs::read_to_string(cases_dir().join(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Bézier MSE per coordinate at degree (d, d) for `method` (shared/cases/README.md).
fn case_mse(
    request: &Request,
    method: MethodName,
    postprocess: bool,
    d: usize,
    radius: f64,
) -> f64 {
    let r = Request {
        method,
        postprocess: Some(postprocess),
        radius: Some(radius),
        fit: Some(FitRequest::Bezier {
            degree: [d, d],
            outliers: None,
        }),
        ..request.clone()
    };
    parameterize(&r).unwrap().mse.unwrap()
}

#[test]
fn real_clouds_reproduce_the_reference_values() {
    let ship = load("shiphull-264.json");
    let car = load("car-1132.json");
    let table = [
        (
            &ship,
            0.2,
            MethodName::Recd,
            false,
            [7.893e-4, 3.063e-4, 1.416e-4, 6.622e-5],
            0.01,
        ),
        (
            &ship,
            0.2,
            MethodName::Recd,
            true,
            [1.276e-4, 6.563e-5, 3.721e-5, 2.085e-5],
            0.01,
        ),
        (
            &ship,
            0.2,
            MethodName::Lpsp,
            false,
            [7.364e-5, 1.660e-5, 5.691e-6, 1.877e-6],
            0.03,
        ),
        (
            &ship,
            0.2,
            MethodName::Lpsp,
            true,
            [5.266e-5, 1.185e-5, 4.002e-6, 1.407e-6],
            0.03,
        ),
        (
            &car,
            0.0966,
            MethodName::Recd,
            false,
            [1.077e-3, 6.053e-4, 3.103e-4, 2.179e-4],
            0.01,
        ),
        (
            &car,
            0.0966,
            MethodName::Lpsp,
            false,
            [3.370e-4, 6.853e-5, 2.105e-5, 1.011e-5],
            0.08,
        ),
        (
            &car,
            0.0966,
            MethodName::Lpsp,
            true,
            [2.913e-4, 5.709e-5, 1.554e-5, 7.719e-6],
            0.08,
        ),
    ];
    for (request, radius, method, post, expected, tolerance) in table {
        for (d, want) in (2..=5).zip(expected) {
            let got = case_mse(request, method, post, d, radius);
            assert!(
                (got / want - 1.0).abs() < tolerance,
                "{method:?} post={post} d={d}: {got:.4e} vs {want:.4e}"
            );
        }
    }
}

#[test]
fn every_case_file_parameterizes_with_lpsp() {
    let mut count = 0;
    for entry in std::fs::read_dir(cases_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let text = std::fs::read_to_string(&path).unwrap();
            let mut request: Request = serde_json::from_str(&text).unwrap();
            request.method = MethodName::Lpsp;
            let response = parameterize(&request).unwrap();
            assert_eq!(response.params.len(), request.points.len());
            assert!(
                response
                    .params
                    .iter()
                    .all(|q| (0.0..=1.0).contains(&q[0]) && (0.0..=1.0).contains(&q[1]))
            );
            assert!(response.mse.unwrap().is_finite());
            // The parameters are close to the sampler's own (true_uv).
            assert!(
                response.param_error.unwrap().rms < 0.1,
                "{}",
                path.display()
            );
            count += 1;
        }
    }
    assert!(count >= 2);
}

#[test]
fn a_radius_that_links_everything_is_refused_not_an_out_of_memory() {
    // 7,200 points with a radius larger than the cloud: 7,136 × 7,199 > 50M edges.
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 7_136,
            noise: 0.0,
        },
        3,
    );
    let request = Request {
        boundary: Boundary::fixed(s.boundary.clone(), s.boundary_uv()),
        points: s.points,
        method: MethodName::Uniform,
        model: None,
        radius: Some(10.0),
        postprocess: None,
        fit: None,
        correction: None,
        true_uv: None,
        report: Default::default(),
    };
    let Err(e) = parameterize(&request) else {
        panic!("a radius of 10 was accepted")
    };
    assert_eq!((e.kind(), e.field().as_str()), ("invalid-option", "radius"));
    assert!(e.to_string().contains("smaller radius"), "{e}");
}

/// The shape seam: a one-patch answer is one untrimmed face over every point whose surface,
/// parameters and error figures are the response's top-level ones, on the wire (`faces[0]`)
/// as in the shape the writers take; `fit: null` is a shape without faces. A second face
/// doubles what the writers write.
#[test]
fn a_one_patch_answer_is_one_face_equal_to_the_top_level_surface() {
    use pargcn::formats::{AnswerFormat, write_answer};
    use pargcn::pipeline::{Context, answer};
    let fits = [
        Some(FitRequest::Bezier {
            degree: [2, 2],
            outliers: None,
        }),
        Some(FitRequest::Bezier {
            degree: [3, 3],
            outliers: Some(0.05),
        }),
        None,
    ];
    for fit in fits {
        let mut request = synthetic_request(3);
        request.fit = fit;
        let a = answer(&request, &Context::default()).unwrap();
        let r = &a.response;
        if fit.is_none() {
            assert!(a.shape.faces.is_empty() && r.faces.is_empty());
            continue;
        }
        assert_eq!(a.shape.faces.len(), 1);
        assert_eq!(r.faces.len(), 1);
        let (face, wire) = (&a.shape.faces[0], &r.faces[0]);
        let top = r.surface.as_ref().unwrap();
        assert_eq!(&wire.surface, top);
        assert_eq!(face.surface, top.to_surface());
        assert!(face.trims.is_empty());
        assert_eq!(wire.points, None, "a face over every point lists none");
        assert_eq!(face.points, (0..r.params.len()).collect::<Vec<_>>());
        assert_eq!(face.params, r.params);
        assert_eq!(
            [
                wire.mse,
                wire.max_error,
                wire.closest_mse,
                wire.closest_max_error
            ],
            [r.mse, r.max_error, r.closest_mse, r.closest_max_error]
        );
        assert!(wire.mse.is_some() && wire.closest_mse.is_some());

        let mut two = a.shape.clone();
        let mut second = two.faces[0].clone();
        second.surface = second.surface.map_control(|p| [p[0] + 5.0, p[1], p[2]]);
        two.faces.push(second);
        let write = |shape, format| {
            write_answer(format, shape, &r.params, &request.points, Some(4)).unwrap()
        };
        let step = String::from_utf8(write(&two, AnswerFormat::Step)).unwrap();
        assert_eq!(step.matches("=ADVANCED_FACE(").count(), 2);
        assert_eq!(step.matches("=OPEN_SHELL(").count(), 1);
        let iges = String::from_utf8(write(&two, AnswerFormat::Iges)).unwrap();
        let directory = iges.lines().filter(|l| l.as_bytes().get(72) == Some(&b'D'));
        assert_eq!(directory.count(), 4, "two entries of two lines");
        let obj = String::from_utf8(write(&two, AnswerFormat::Obj)).unwrap();
        let one = String::from_utf8(write(&a.shape, AnswerFormat::Obj)).unwrap();
        let count = |s: &str, p: &str| s.lines().filter(|l| l.starts_with(p)).count();
        assert_eq!(count(&obj, "v "), 2 * count(&one, "v "));
        assert_eq!(count(&obj, "f "), 2 * count(&one, "f "));
        let last = obj.lines().last().unwrap();
        assert!(last.contains(&format!("{}/", count(&obj, "v "))), "{last}");
        let stl = write(&two, AnswerFormat::Stl);
        assert_eq!(stl.len(), 84 + 50 * 2 * 2 * 16);
    }
}

/// One table of defaults: a request built in Rust with `Request::new` is the request that JSON
/// with only `points` parses to, and each builder method sets the key it names.
#[test]
fn request_new_has_the_json_defaults() {
    use pargcn::pipeline::CorrectionRequest;
    let points: Vec<[f64; 3]> = (0..5).map(|k| [k as f64, (k * k) as f64, 1.0]).collect();
    let json = serde_json::json!({ "points": points }).to_string();
    let parsed = Request::from_json(json.as_bytes()).unwrap();
    assert_eq!(Request::new(points.clone()), parsed);
    assert_eq!(Request::default().points.len(), 0);
    assert_eq!(parsed.radius(), pargcn::pipeline::default_radius(5));
    let built = Request::new(points.clone())
        .with_method(MethodName::Uniform)
        .with_radius(0.3)
        .with_postprocess(false)
        .with_fit(None)
        .with_correction(CorrectionRequest {
            iterations: Some(2),
            ..Default::default()
        })
        .with_model("pargcn-d2@1");
    let json = serde_json::json!({
        "points": points, "method": "uniform", "radius": 0.3, "postprocess": false,
        "fit": null, "correction": {"iterations": 2}, "model": "pargcn-d2@1"
    })
    .to_string();
    assert_eq!(built, Request::from_json(json.as_bytes()).unwrap());
}

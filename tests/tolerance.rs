//! Fitting to a tolerance (`fit.tolerance`): on both case files at 1e-3 and 2e-4 of the cloud's
//! extent, every point lies within T of the answered surface by a projection written here (not
//! pargcn's), the answer says so, and the adaptive knots use fewer poles than the coarsest
//! uniform level that meets T. The request's checks, and the HTTP and proto answers.

mod common;

use common::{Server, case_points, extent, root};
use pargcn::fit::Surface;
use pargcn::pipeline::{Request, Response, parameterize};
use pargcn::service::proto::v1;
use prost::Message;
use serde_json::{Value, json};

/// The case file as a request with `fit` and 20 corrections each time.
fn case_request(name: &str, fit: Value) -> Request {
    let path = root().join(format!("assets/examples/{name}.json"));
    let mut case: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let object = case.as_object_mut().unwrap();
    object.remove("true_uv");
    object.insert("method".into(), json!("lpsp"));
    object.insert("fit".into(), fit);
    object.insert(
        "correction".into(),
        json!({"iterations": 20, "tolerance": 0.0}),
    );
    Request::from_json(case.to_string().as_bytes()).unwrap()
}

/// The distance from `p` to some point of `s`, found without pargcn's projection: compass
/// searches that halve their step down to 1e-12, from the nearest samples of a 128 × 128
/// parameter grid and from `hint`. It is
/// the distance to a point of the surface, so never below the true closest-point distance:
/// when it is within T, the point is.
fn distance_to_surface(s: &Surface, p: [f64; 3], hint: [f64; 2]) -> f64 {
    let d = |uv: [f64; 2]| {
        let q = s.eval([uv[0].clamp(0.0, 1.0), uv[1].clamp(0.0, 1.0)]);
        ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt()
    };
    let n = 128;
    let mut grid: Vec<([f64; 2], f64)> = (0..=n)
        .flat_map(|j| (0..=n).map(move |i| [i as f64 / n as f64, j as f64 / n as f64]))
        .map(|uv| (uv, d(uv)))
        .collect();
    grid.sort_unstable_by(|a, b| a.1.total_cmp(&b.1));
    // The surface may come back near a point in several places, and a grid cell is wider
    // than the tolerance: search from the 16 nearest grid samples and from the parameter the
    // answer gave the point (where the fit put it, not where pargcn projected it).
    let mut found = f64::INFINITY;
    let hint = (hint, d(hint));
    for &start in grid[..16].iter().chain([&hint]) {
        let mut best = start;
        let mut step = 1.0 / n as f64;
        while step > 1e-12 {
            let mut moved = false;
            for (du, dv) in [
                (1.0, 0.0),
                (-1.0, 0.0),
                (0.0, 1.0),
                (0.0, -1.0),
                (1.0, 1.0),
                (-1.0, -1.0),
                (1.0, -1.0),
                (-1.0, 1.0),
            ] {
                let uv = [
                    (best.0[0] + du * step).clamp(0.0, 1.0),
                    (best.0[1] + dv * step).clamp(0.0, 1.0),
                ];
                let e = d(uv);
                if e < best.1 {
                    best = (uv, e);
                    moved = true;
                }
            }
            if !moved {
                step /= 2.0;
            }
        }
        found = found.min(best.1);
    }
    found
}

/// The largest distance of `points` to the answer's surface by [`distance_to_surface`].
fn independent_max_distance(answer: &Response, points: &[[f64; 3]]) -> f64 {
    let surface = answer.surface.as_ref().unwrap().to_surface();
    points
        .iter()
        .zip(&answer.params)
        .map(|(&p, &uv)| distance_to_surface(&surface, p, uv))
        .fold(0.0, f64::max)
}

#[test]
fn tolerance_fits_meet_t_with_fewer_poles_than_uniform_refinement() {
    // The poles of the coarsest uniform level (2^L + 3 per direction, bicubic) whose fit with 20
    // corrections meets T, measured by `pargcn eval --tolerance` (the note's table): car-1132
    // needs L4 (361) at 1e-3 and L5 (1225) at 2e-4; shiphull-264 needs L3 (121) at both.
    // The target is half of these; shiphull at 2e-4 is the one the tensor-product
    // refinement misses (110 poles), and is held to beating the uniform level instead.
    for (case, relative, uniform, bound) in [
        ("car-1132", 1e-3, 361, 361 / 2),
        ("car-1132", 2e-4, 1225, 1225 / 2),
        ("shiphull-264", 1e-3, 121, 121 / 2),
        ("shiphull-264", 2e-4, 121, 120),
    ] {
        let points = case_points(case);
        let t = relative * extent(&points);
        let request = case_request(case, json!({"kind": "bspline", "tolerance": t}));
        let answer = parameterize(&request).unwrap();
        let fit = answer.fit.as_ref().unwrap();
        let distance = answer.distance.unwrap();
        let poles = fit.poles.unwrap();
        println!(
            "{case} T = {relative:e} of extent = {t:.4e}: met {:?}, {poles} poles ({:?}), {} refinements, max {:.4e}",
            fit.tolerance_met,
            answer.surface.as_ref().unwrap().size,
            fit.refinements.unwrap(),
            distance.max
        );
        assert_eq!(fit.tolerance_met, Some(true), "{case} {relative}");
        assert_eq!(fit.tolerance, Some(t));
        assert_eq!(distance.within_tolerance, Some(1.0));
        assert!(distance.max <= t);
        let independent = independent_max_distance(&answer, &points);
        assert!(
            independent <= t * (1.0 + 1e-9),
            "{case} {relative}: a point lies {independent:e} from the surface, beyond T = {t:e}"
        );
        assert!(
            poles < uniform && poles <= bound,
            "{case} {relative}: {poles} poles"
        );
        // The answer's knots are the non-uniform ones the surface was fitted with.
        let surface = answer.surface.as_ref().unwrap();
        assert_eq!(surface.size[0] * surface.size[1], poles);
        assert_eq!(surface.knots_u.len(), surface.size[0] + 4);
        let gaps: Vec<f64> = surface.knots_u[3..surface.size[0] + 1]
            .windows(2)
            .map(|w| w[1] - w[0])
            .collect();
        assert!(gaps.iter().all(|&g| g > 0.0));
    }
}

#[test]
fn an_unreachable_tolerance_stops_at_max_poles_and_says_so() {
    let points = case_points("car-1132");
    let t = 1e-5 * extent(&points);
    let request = case_request(
        "car-1132",
        json!({"kind": "bspline", "tolerance": t, "max_poles": 60}),
    );
    let answer = parameterize(&request).unwrap();
    let fit = answer.fit.as_ref().unwrap();
    assert_eq!(fit.tolerance_met, Some(false));
    assert!(fit.poles.unwrap() <= 60 && fit.refinements.unwrap() >= 1);
    let distance = answer.distance.unwrap();
    assert!(distance.max > t);
    let within = distance.within_tolerance.unwrap();
    assert!((0.0..1.0).contains(&within), "{within}");
}

#[test]
fn tolerance_requests_are_checked_with_the_field_named() {
    let bad = [
        (
            json!({"kind": "bspline", "tolerance": 0.0}),
            "fit.tolerance",
        ),
        (
            json!({"kind": "bspline", "tolerance": -1.0}),
            "fit.tolerance",
        ),
        (
            json!({"kind": "bspline", "tolerance": 0.1, "levels": 3}),
            "fit.levels",
        ),
        (
            json!({"kind": "bspline", "max_poles": 100}),
            "fit.max_poles",
        ),
        (
            json!({"kind": "bspline", "tolerance": 0.1, "max_poles": 15}),
            "fit.max_poles",
        ),
        (
            json!({"kind": "bspline", "tolerance": 0.1, "max_poles": 100000}),
            "fit.max_poles",
        ),
    ];
    for (fit, field) in bad {
        let error = parameterize(&case_request("shiphull-264", fit.clone())).unwrap_err();
        let message = error.to_string();
        assert!(message.contains(field), "{fit}: {message}");
    }
    // On a Bézier fit the key does not exist.
    let text =
        json!({"points": [[0, 0, 0]], "fit": {"kind": "bezier", "tolerance": 1}}).to_string();
    assert!(Request::from_json(text.as_bytes()).is_err());
}

#[test]
fn the_server_answers_a_tolerance_fit_in_json_and_protobuf() {
    let server = Server::start(&[]);
    let points = case_points("shiphull-264");
    let t = 1e-3 * extent(&points);
    let request = case_request("shiphull-264", json!({"kind": "bspline", "tolerance": t}));
    let body = serde_json::to_string(&request).unwrap();
    let reply = server.post_json(&body);
    assert_eq!(reply.status, 200, "{}", reply.text());
    let answer: Response = serde_json::from_slice(&reply.body).unwrap();
    let fit = answer.fit.as_ref().unwrap();
    assert_eq!(fit.tolerance_met, Some(true));
    assert!(independent_max_distance(&answer, &points) <= t * (1.0 + 1e-9));
    let value = reply.json();
    assert_eq!(value["fit"]["tolerance"], json!(t));
    assert_eq!(value["fit"]["max_poles"], json!(2500));
    assert_eq!(value["distance"]["within_tolerance"], json!(1.0));
    assert!(value["fit"].get("levels").is_none());

    // The same fit asked for in protobuf.
    let mut message = pargcn::service::proto::request_to_proto(&request);
    message.fit = Some(v1::Fit {
        kind: "bspline".into(),
        tolerance: Some(t),
        ..Default::default()
    });
    message.correction = Some(v1::Correction {
        iterations: Some(20),
        tolerance: Some(0.0),
        boundary: None,
    });
    let reply = server.post_protobuf(&message.encode_to_vec());
    assert_eq!(reply.status, 200, "{}", reply.text());
    let answer = v1::ParameterizeResponse::decode(reply.body.as_slice()).unwrap();
    let fit = answer.fit.unwrap();
    assert_eq!(fit.tolerance, Some(t));
    assert_eq!(fit.tolerance_met, Some(true));
    assert_eq!(fit.poles, value["fit"]["poles"].as_u64());
    assert_eq!(answer.distance.unwrap().within_tolerance, Some(1.0));
}

#[test]
fn the_refinements_reported_are_those_of_the_surface_answered() {
    // A smoothing that dominates the fit: refining does not bring the surface closer, so an
    // earlier fit is answered; its refinements were once the rounds run after it (8 with 16
    // poles).
    let points = case_points("shiphull-264");
    let t = 1e-4 * extent(&points);
    let request = case_request(
        "shiphull-264",
        json!({"kind": "bspline", "tolerance": t, "smoothing": 1e6}),
    );
    let answer = parameterize(&request).unwrap();
    let fit = answer.fit.as_ref().unwrap();
    let (poles, refinements) = (fit.poles.unwrap(), fit.refinements.unwrap());
    // One interval per direction is 4 × 4 poles; each refinement adds at least one row or
    // column of them.
    assert!(
        (poles == 16) == (refinements == 0),
        "{poles} poles after {refinements} refinements"
    );
    assert!(
        poles >= 16 + 4 * refinements,
        "{poles} poles, {refinements} refinements"
    );
}

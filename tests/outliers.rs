//! Robust fits (`fit.outliers`): a case file with 1 % of its points pushed off the surface fits,
//! with the outliers ignored, within 1.2× of the clean cloud's closest-point MSE; the pushed
//! points are the ones reported, and every error figure leaves them out.

mod common;

use common::{case_points, extent, root};
use pargcn::pipeline::{Request, Response, parameterize};
use serde_json::{Value, json};

fn case_value(name: &str) -> Value {
    let path = root().join(format!("assets/examples/{name}.json"));
    let mut case: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    let object = case.as_object_mut().unwrap();
    object.remove("true_uv");
    object.insert("method".into(), json!("lpsp"));
    object.insert(
        "correction".into(),
        json!({"iterations": 20, "tolerance": 0.0}),
    );
    case
}

fn run(case: &Value, fit: Value) -> Response {
    let mut case = case.clone();
    case["fit"] = fit;
    parameterize(&Request::from_json(case.to_string().as_bytes()).unwrap()).unwrap()
}

#[test]
fn a_robust_fit_ignores_points_pushed_off_the_surface() {
    let clean = case_value("car-1132");
    let points = case_points("car-1132");
    let fit = json!({"kind": "bspline", "levels": 4});
    let reference = run(&clean, fit.clone());
    let clean_mse = reference.closest_mse.unwrap();
    // 1 % of the points (every 91st interior one: 11 of 1132) pushed along the surface normal
    // by 2 % of the extent, 250 times the clean fit's RMS distance.
    let surface = reference.surface.as_ref().unwrap().to_surface();
    let push = 0.02 * extent(&points);
    let pushed: Vec<usize> = (0..1000).step_by(91).collect();
    assert_eq!(pushed.len(), 11);
    let mut dirty = clean.clone();
    for &k in &pushed {
        let n = surface.jet(reference.params[k]).normal();
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let p = points[k];
        dirty["points"][k] = json!([
            p[0] + push * n[0] / l,
            p[1] + push * n[1] / l,
            p[2] + push * n[2] / l
        ]);
    }
    let plain = run(&dirty, fit.clone());
    let robust = run(
        &dirty,
        json!({"kind": "bspline", "levels": 4, "outliers": 0.02}),
    );
    let (plain_mse, robust_mse) = (plain.closest_mse.unwrap(), robust.closest_mse.unwrap());
    println!(
        "car-1132 19x19: clean {clean_mse:.4e}, 1 % pushed {plain_mse:.4e}, robust {robust_mse:.4e} ({:.3}x clean)",
        robust_mse / clean_mse
    );
    assert!(plain_mse > 10.0 * clean_mse, "the pushed points matter");
    assert!(
        robust_mse <= 1.2 * clean_mse,
        "{robust_mse:e} vs {clean_mse:e}"
    );
    let outliers = robust.outliers.as_ref().unwrap();
    assert_eq!(outliers.share, 0.02);
    assert!(outliers.indices.len() <= (0.02 * 1132.0) as usize);
    for k in &pushed {
        assert!(outliers.indices.contains(k), "pushed point {k} not found");
    }
    assert_eq!(robust.fit.as_ref().unwrap().outliers, Some(0.02));
    // The figures leave the outliers out: every reported distance is the kept points'.
    let distance = robust.distance.unwrap();
    assert!(distance.max < 0.5 * push, "{}", distance.max);
    assert_eq!(robust.params.len(), points.len());
    // A clean cloud keeps (nearly) all of its points.
    let whole = run(
        &clean,
        json!({"kind": "bspline", "levels": 4, "outliers": 0.02}),
    );
    let dropped = whole.outliers.unwrap().indices.len();
    println!(
        "outliers found {:?}; on the clean cloud {dropped} ignored, closest MSE {:.4e}",
        outliers.indices,
        whole.closest_mse.unwrap()
    );
    assert!(dropped <= 11, "{dropped} clean points dropped");
}

#[test]
fn outliers_and_a_tolerance_combine_and_bad_shares_are_refused() {
    let case = case_value("shiphull-264");
    let points = case_points("shiphull-264");
    let t = 1e-3 * extent(&points);
    let answer = run(
        &case,
        json!({"kind": "bspline", "tolerance": t, "outliers": 0.01}),
    );
    let fit = answer.fit.as_ref().unwrap();
    assert_eq!(fit.tolerance_met, Some(true));
    assert!(answer.distance.unwrap().max <= t);
    assert!(answer.outliers.unwrap().indices.len() <= 2);
    for q in [-0.1, 0.5, 2.0] {
        let mut bad = case.clone();
        bad["fit"] = json!({"kind": "bezier", "outliers": q});
        let error = parameterize(&Request::from_json(bad.to_string().as_bytes()).unwrap())
            .unwrap_err()
            .to_string();
        assert!(error.contains("fit.outliers"), "{error}");
    }
}

#[test]
fn the_server_reports_outliers_in_json_and_protobuf() {
    use pargcn::service::proto::v1;
    use prost::Message;
    let server = common::Server::start(&[]);
    let mut case = case_value("shiphull-264");
    // One interior point pushed 5 % of the extent off along the surface normal.
    let points = case_points("shiphull-264");
    let k = (0..points.len())
        .find(|k| {
            !case["boundary"]["indices"]
                .as_array()
                .unwrap()
                .contains(&json!(k))
        })
        .unwrap();
    let reference = run(&case, json!({"kind": "bezier"}));
    let n = reference
        .surface
        .as_ref()
        .unwrap()
        .to_surface()
        .jet(reference.params[k])
        .normal();
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    let push = 0.05 * extent(&points);
    case["points"][k] = json!([
        points[k][0] + push * n[0] / l,
        points[k][1] + push * n[1] / l,
        points[k][2] + push * n[2] / l
    ]);
    case["fit"] = json!({"kind": "bezier", "outliers": 0.01});
    let reply = server.post_json(&case.to_string());
    assert_eq!(reply.status, 200, "{}", reply.text());
    let value = reply.json();
    assert_eq!(
        value["outliers"]["indices"],
        json!([k]),
        "{}",
        value["outliers"]
    );
    assert_eq!(value["fit"]["outliers"], json!(0.01));

    let request = Request::from_json(case.to_string().as_bytes()).unwrap();
    let mut message = pargcn::service::proto::request_to_proto(&request);
    message.fit = Some(v1::Fit {
        kind: "bezier".into(),
        outliers: Some(0.01),
        ..Default::default()
    });
    let reply = server.post_protobuf(&message.encode_to_vec());
    assert_eq!(reply.status, 200, "{}", reply.text());
    let answer = v1::ParameterizeResponse::decode(reply.body.as_slice()).unwrap();
    let outliers = answer.outliers.unwrap();
    assert_eq!((outliers.share, outliers.indices), (0.01, vec![k as u64]));
}

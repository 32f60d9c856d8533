//! Hostile and unusual input over real TCP, each once answered wrongly (issue 11's findings
//! 1, 2, 7 and 9–13): every one gets its own 4xx with a detail that says what and where, or
//! the right answer, and the server stays up for the next request.

mod common;

use common::{Reply, Server, request, shiphull, shiphull_with};
use pargcn::service::proto::v1;
use prost::Message;
use serde_json::{Value, json};

fn problem(reply: &Reply) -> (u16, String, String) {
    assert_eq!(
        reply.header("content-type"),
        Some("application/problem+json"),
        "{}",
        reply.text()
    );
    let v = reply.json();
    (
        reply.status,
        v["type"]
            .as_str()
            .unwrap()
            .trim_start_matches("urn:pargcn:problem:")
            .to_string(),
        v["detail"].as_str().unwrap().to_string(),
    )
}

fn shiphull_value() -> Value {
    serde_json::from_str(&shiphull_with("lpsp")).unwrap()
}

#[test]
fn misspelled_keys_are_refused_with_the_key_meant() {
    let server = Server::start(&[]);
    for (path, meant) in [
        ("corection", "correction"),
        ("radious", "radius"),
        ("postproces", "postprocess"),
        ("correction.iteratons", "correction.iterations"),
        ("boundary.indeces", "boundary.indices"),
    ] {
        let mut v = shiphull_value();
        match path.split_once('.') {
            Some((parent, key)) => {
                if v.get(parent).is_none() {
                    v[parent] = json!({});
                }
                v[parent][key] = json!(3);
            }
            None => v[path] = json!(true),
        }
        let (status, kind, detail) = problem(&server.post_json(&v.to_string()));
        assert_eq!(
            (status, kind.as_str()),
            (400, "unknown-key"),
            "{path}: {detail}"
        );
        assert!(
            detail.contains(&format!("did you mean `{meant}`")),
            "{path}: {detail}"
        );
    }
    // A list where an object belongs is not taken as the defaults.
    let mut v = shiphull_value();
    v["correction"] = json!([]);
    let (status, kind, detail) = problem(&server.post_json(&v.to_string()));
    assert_eq!((status, kind.as_str()), (400, "malformed-body"), "{detail}");
    // The case files' metadata keys are not unknown.
    assert_eq!(server.post_json(&shiphull()).status, 200);
}

#[test]
fn echoed_values_are_cut() {
    let server = Server::start(&[]);
    let mut v: Value = serde_json::from_str(&shiphull_with("pargcn")).unwrap();
    v["model"] = json!("m".repeat(5_000_000));
    let reply = server.post_json(&v.to_string());
    let (status, kind, detail) = problem(&reply);
    assert_eq!((status, kind.as_str()), (422, "unknown-model"));
    assert!(detail.len() < 1200, "{} bytes", detail.len());
    assert!(reply.body.len() < 4096, "{} bytes", reply.body.len());
}

#[test]
fn gzip_request_bodies_are_decoded_and_mislabelled_ones_refused() {
    use std::io::Write;
    let server = Server::start(&["--max-body-bytes", "200000"]);
    let body = shiphull_with("lpsp");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(body.as_bytes()).unwrap();
    let gz = gz.finish().unwrap();
    let post = |headers: &[(&str, &str)], body: &[u8]| {
        request(&server.addr, "POST", "/v1/parameterize", headers, body)
    };
    let json = ("Content-Type", "application/json");
    let reply = post(&[json, ("Content-Encoding", "gzip")], &gz);
    assert_eq!(reply.status, 200, "{}", reply.text());
    let (status, kind, _) = problem(&post(
        &[json, ("Content-Encoding", "gzip")],
        body.as_bytes(),
    ));
    assert_eq!((status, kind.as_str()), (400, "malformed-body"));
    let (status, _, _) = problem(&post(&[json, ("Content-Encoding", "br")], body.as_bytes()));
    assert_eq!(status, 415);
    // The limit holds for what the body inflates to: zeros compress a thousandfold.
    let mut bomb = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    bomb.write_all(&vec![b' '; 1_000_000]).unwrap();
    let bomb = bomb.finish().unwrap();
    assert!(bomb.len() < 200_000);
    let (status, kind, _) = problem(&post(&[json, ("Content-Encoding", "gzip")], &bomb));
    assert_eq!((status, kind.as_str()), (413, "body-too-large"));
}

#[test]
fn answers_are_numbers_or_a_422() {
    let server = Server::start(&[]);
    // Coordinates at the ends of f64: the extent overflows.
    let mut v = shiphull_value();
    v["points"][0] = json!([1.7e308, 0.0, 0.0]);
    v["points"][1] = json!([-1.7e308, 0.0, 0.0]);
    let (status, kind, detail) = problem(&server.post_json(&v.to_string()));
    assert_eq!(
        (status, kind.as_str()),
        (422, "extent-overflow"),
        "{detail}"
    );
    // true_uv far outside the domain: the parameter error overflows.
    let mut v: Value = serde_json::from_str(&shiphull()).unwrap();
    v["method"] = json!("lpsp");
    v.as_object_mut().unwrap().remove("correction");
    v["true_uv"][5] = json!([1e308, -1e308]);
    let (status, kind, detail) = problem(&server.post_json(&v.to_string()));
    assert_eq!(
        (status, kind.as_str()),
        (422, "non-finite-output"),
        "{detail}"
    );
    assert!(detail.contains("param_error"), "{detail}");
    // NaN through protobuf (JSON cannot carry it).
    let request: pargcn::pipeline::Request = serde_json::from_value(v).unwrap();
    let mut true_uv: Vec<f64> = request.true_uv.unwrap().iter().flatten().copied().collect();
    true_uv[10] = f64::NAN;
    let message = proto_of(&shiphull_with("lpsp"), |m| m.true_uv = true_uv.clone());
    let (status, kind, detail) = problem(&post_proto(&server, &message));
    assert_eq!((status, kind.as_str()), (422, "invalid-option"), "{detail}");
}

fn proto_of(json: &str, edit: impl FnOnce(&mut v1::ParameterizeRequest)) -> Vec<u8> {
    let r: pargcn::pipeline::Request = serde_json::from_str(json).unwrap();
    let mut m = pargcn::service::proto::request_to_proto(&r);
    edit(&mut m);
    m.encode_to_vec()
}

fn post_proto(server: &Server, body: &[u8]) -> Reply {
    request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", "application/protobuf")],
        body,
    )
}

#[test]
fn protobuf_integers_are_not_truncated() {
    let server = Server::start(&[]);
    let json = shiphull_with("lpsp");
    // 2^40 + 3 would be index 3 after a cast to 32 bits.
    let message = proto_of(&json, |m| {
        m.boundary.as_mut().unwrap().indices[0] = (1 << 40) + 3
    });
    let (status, kind, detail) = problem(&post_proto(&server, &message));
    assert_eq!(
        (status, kind.as_str()),
        (422, "boundary-index-out-of-range"),
        "{detail}"
    );
    assert!(detail.contains("1099511627779"), "{detail}");
    let message = proto_of(&json, |m| {
        m.fit = Some(v1::Fit {
            kind: "bspline".into(),
            levels: Some(1 << 33),
            ..Default::default()
        })
    });
    let (status, _, detail) = problem(&post_proto(&server, &message));
    assert_eq!(status, 400, "{detail}");
    assert!(detail.contains("fit.levels"), "{detail}");
}

#[test]
fn a_boundary_that_crosses_itself_is_refused() {
    let server = Server::start(&[]);
    let mut v = shiphull_value();
    // Two boundary parameters swapped: the polygon of the uv in the given order crosses.
    let uv = v["boundary"]["uv"].as_array_mut().unwrap();
    uv.swap(3, 40);
    let (status, kind, detail) = problem(&server.post_json(&v.to_string()));
    assert_eq!(
        (status, kind.as_str()),
        (422, "boundary-not-simple"),
        "{detail}"
    );
}

#[test]
fn degenerate_geometry_gets_an_answer() {
    let server = Server::start(&[]);
    // A boundary parameter a denormal away from the edge.
    let mut v = shiphull_value();
    v["boundary"]["uv"][0][0] = json!(1e-100);
    for method in ["lpsp", "pargcn", "uniform", "recd"] {
        v["method"] = json!(method);
        let reply = server.post_json(&v.to_string());
        assert_eq!(reply.status, 200, "{method}: {}", reply.text());
    }
    // A planar 12 × 12 grid (once a panic in lpsp and wrong parameters from pargcn).
    let n = 12;
    let mut points = Vec::new();
    for j in 0..n {
        for i in 0..n {
            points.push([i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64, 0.0]);
        }
    }
    let mut boundary: Vec<usize> = (0..n).collect();
    boundary.extend((1..n).map(|j| j * n + n - 1));
    boundary.extend((0..n - 1).rev().map(|i| (n - 1) * n + i));
    boundary.extend((1..n - 1).rev().map(|j| j * n));
    let uv: Vec<[f64; 2]> = boundary
        .iter()
        .map(|&b| [points[b][0], points[b][1]])
        .collect();
    for method in ["lpsp", "pargcn"] {
        let body = json!({"points": points, "boundary": {"indices": boundary, "uv": uv},
            "method": method, "radius": 0.25, "fit": null});
        let reply = server.post_json(&body.to_string());
        assert_eq!(reply.status, 200, "{method}: {}", reply.text());
        let params = reply.json()["params"].clone();
        for (k, p) in points.iter().enumerate() {
            for a in 0..2 {
                let got = params[k][a].as_f64().unwrap();
                assert!(
                    (got - p[a]).abs() < 1e-12,
                    "{method}: point {k}: {got} vs {}",
                    p[a]
                );
            }
        }
    }
}

#[test]
fn model_json_must_agree_with_its_directory() {
    let dir = std::env::temp_dir().join(format!("pargcn-mismatch-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let to = dir.join("pargcn-d2/2");
    std::fs::create_dir_all(&to).unwrap();
    let shipped = common::root().join("models/pargcn-d2/1");
    // Copied as is: its model.json still says version 1.
    for f in ["model.json", "model.mpk"] {
        std::fs::copy(shipped.join(f), to.join(f)).unwrap();
    }
    let server = Server::start(&["--models", dir.to_str().unwrap()]);
    let models = server.get("/v1/models").json();
    assert_eq!(models["default"], "pargcn-d2@1");
    assert_eq!(models["models"][0]["source"], "embedded", "{models}");
    let broken = models["broken"].as_array().unwrap();
    assert_eq!(broken.len(), 1, "{models}");
    assert!(
        broken[0]["error"]
            .as_str()
            .unwrap()
            .contains("lies in pargcn-d2/2"),
        "{models}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_request_beyond_the_memory_limit_is_refused_before_it_runs() {
    // pargcn on the ship hull is estimated at ~66 MiB, lpsp at ~49 MiB.
    let server = Server::start(&["--max-memory", "60M"]);
    let reply = server.post_json(&shiphull_with("pargcn"));
    let (status, kind, detail) = problem(&reply);
    assert_eq!((status, kind.as_str()), (413, "memory-limit"), "{detail}");
    assert!(
        detail.contains("60 MiB") && detail.contains("method lpsp needs about"),
        "{detail}"
    );
    // What it suggests fits.
    assert_eq!(server.post_json(&shiphull_with("lpsp")).status, 200);
    let metrics = server.get("/metrics").text();
    assert!(metrics.contains("status=\"413\""), "{metrics}");
}

#[test]
fn a_chunked_body_over_the_limit_is_413() {
    use std::io::{Read, Write};
    let server = Server::start(&["--max-body-bytes", "100000"]);
    let mut s = std::net::TcpStream::connect(&server.addr).unwrap();
    write!(
        s,
        "POST /v1/parameterize HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let chunk = vec![b' '; 10_000];
    for _ in 0..20 {
        if write!(s, "{:x}\r\n", chunk.len()).is_err() || s.write_all(&chunk).is_err() {
            break;
        }
        let _ = s.write_all(b"\r\n");
    }
    let _ = s.write_all(b"0\r\n\r\n");
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("body-too-large"), "{answer}");
}

//! The HTTP service over real TCP: every endpoint, every bad input of DESIGN §5 with its status
//! and problem type, protobuf and gzip, concurrency, overload, time limits, reloads while
//! requests run, a corrupt checkpoint, and SIGTERM with requests in flight.

mod common;

use common::{Server, request, shiphull_with, try_request};
use prost::Message;
use std::io::Read;
use std::time::{Duration, Instant};

fn problem_type(reply: &common::Reply) -> String {
    assert_eq!(
        reply.header("content-type"),
        Some("application/problem+json"),
        "{}",
        reply.text()
    );
    reply.json()["type"].as_str().unwrap().to_string()
}

#[test]
fn every_endpoint_answers() {
    let server = Server::start(&[]);
    let health = server.get("/healthz");
    assert_eq!(health.status, 200);
    assert_eq!(health.json()["status"], "ok");
    let ready = server.get("/readyz");
    assert_eq!(ready.status, 200);
    assert!(ready.json()["models"].as_u64().unwrap() >= 1);

    let models = server.get("/v1/models").json();
    assert_eq!(models["default"], "pargcn-d2@1");
    assert_eq!(models["models"][0]["source"], "embedded");
    assert_eq!(models["models"][0]["parameter_count"], 80_641);
    let detail = server.get("/v1/models/pargcn-d2");
    assert_eq!(detail.status, 200);
    assert_eq!(detail.json()["versions"][0]["cheb_k"], 5);
    let missing = server.get("/v1/models/nope");
    assert_eq!(missing.status, 404);
    assert_eq!(problem_type(&missing), "urn:pargcn:problem:unknown-model");

    let spec = server.get("/openapi.yaml");
    assert_eq!(spec.status, 200);
    assert!(spec.text().starts_with("openapi: 3.1"));
    assert_eq!(server.get("/nowhere").status, 404);
    assert_eq!(server.get("/v1/parameterize").status, 405);

    // A real answer, equal to the library's.
    let body = shiphull_with("lpsp");
    let reply = server.post_json(&body);
    assert_eq!(reply.status, 200, "{}", reply.text());
    assert_eq!(reply.header("content-type"), Some("application/json"));
    let answer = reply.json();
    let params = answer["params"].as_array().unwrap();
    assert_eq!(params.len(), 264);
    for uv in params {
        for x in uv.as_array().unwrap() {
            let x = x.as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x));
        }
    }
    let library = pargcn::pipeline::parameterize(&serde_json::from_str(&body).unwrap()).unwrap();
    assert_eq!(answer["mse"].as_f64().unwrap(), library.mse.unwrap());
    assert_eq!(
        answer["surface"]["control_points"]
            .as_array()
            .unwrap()
            .len(),
        16
    );

    // The default method is the embedded network.
    let reply = server.post_json(&shiphull_with("pargcn"));
    assert_eq!(reply.status, 200, "{}", reply.text());
    let answer = reply.json();
    assert_eq!(answer["model"]["name"], "pargcn-d2");
    assert!(answer["mse"].as_f64().unwrap().is_finite());

    // The caller's request id comes back; metrics counted the requests.
    let r = request(
        &server.addr,
        "GET",
        "/healthz",
        &[("x-request-id", "abc-123")],
        b"",
    );
    assert_eq!(r.header("x-request-id"), Some("abc-123"));
    assert!(server.get("/healthz").header("x-request-id").is_some());
    let metrics = server.get("/metrics").text();
    assert!(
        metrics.contains("pargcn_http_requests_total{route=\"/v1/parameterize\",status=\"200\"} 2")
    );
    assert!(metrics.contains("pargcn_stage_duration_seconds_count{stage=\"weights\"} 2"));
    assert!(metrics.contains("pargcn_models_loaded 1"));
}

#[test]
fn protobuf_and_gzip() {
    use pargcn::service::proto::v1;
    let server = Server::start(&[]);
    let json = shiphull_with("lpsp");
    let request_json: pargcn::pipeline::Request = serde_json::from_str(&json).unwrap();
    let message = v1::ParameterizeRequest {
        points: request_json.points.iter().flatten().copied().collect(),
        boundary: Some(v1::Boundary {
            indices: request_json
                .boundary
                .indices
                .iter()
                .map(|&i| i as u64)
                .collect(),
            uv: request_json.boundary.uv.iter().flatten().copied().collect(),
            corners: vec![],
        }),
        method: "lpsp".into(),
        ..Default::default()
    };
    let reply = server.post_protobuf(&message.encode_to_vec());
    assert_eq!(reply.status, 200);
    assert_eq!(reply.header("content-type"), Some("application/protobuf"));
    let answer = v1::ParameterizeResponse::decode(reply.body.as_slice()).unwrap();
    let by_json = server.post_json(&json).json();
    assert_eq!(answer.mse, by_json["mse"].as_f64());
    assert_eq!(answer.params.len(), 2 * 264);
    assert_eq!(answer.params[0], by_json["params"][0][0].as_f64().unwrap());
    assert_eq!(answer.surface.unwrap().control_points.len(), 48);

    // gzip when asked.
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[
            ("Content-Type", "application/json"),
            ("Accept-Encoding", "gzip"),
        ],
        json.as_bytes(),
    );
    assert_eq!(reply.status, 200);
    assert_eq!(reply.header("content-encoding"), Some("gzip"));
    let mut text = String::new();
    flate2::read::GzDecoder::new(reply.body.as_slice())
        .read_to_string(&mut text)
        .unwrap();
    let decoded: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(decoded["mse"], by_json["mse"]);
}

#[test]
fn bad_inputs_get_their_status_and_type() {
    let server = Server::start(&["--max-points", "1000", "--max-body-bytes", "200000"]);
    let square = |extra: &str| {
        let radius = if extra.contains("radius") {
            ""
        } else {
            r#", "radius": 1.0"#
        };
        format!(
            r#"{{"points": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0.5,0.5,0.1]], "boundary": {{"indices": [0,1,2,3], "uv": [[0,0],[1,0],[1,1],[0,1]]}}, "method": "lpsp", "fit": {{"kind": "bezier", "degree": [1, 1]}}{radius}{extra}}}"#
        )
    };
    assert_eq!(server.post_json(&square("")).status, 200);
    let cases: Vec<(String, u16, &str, Option<&str>)> = vec![
        ("{\"points\": ".into(), 400, "malformed-body", None),
        (r#"{"points": [[0,0]], "boundary": {"indices": [], "uv": []}}"#.into(), 400, "malformed-body", None),
        (
            r#"{"points": [], "boundary": {"indices": [], "uv": []}, "method": "lpsp"}"#.into(),
            422,
            "empty-cloud",
            Some("points"),
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[1,0,0]], "boundary": {"indices": [0,1,2,3], "uv": [[0,0],[1,0],[1,1],[0,1]]}, "method": "lpsp"}"#.into(),
            422,
            "duplicate-points",
            Some("points[4]"),
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[1,1,0]], "boundary": {"indices": [0,1], "uv": [[0,0],[1,0]]}, "method": "lpsp"}"#.into(),
            422,
            "too-few-boundary-points",
            Some("boundary.indices"),
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[1,1,0]], "boundary": {"indices": [0,1,7], "uv": [[0,0],[1,0],[1,1]]}, "method": "lpsp"}"#.into(),
            422,
            "boundary-index-out-of-range",
            Some("boundary.indices[2]"),
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[1,1,0]], "boundary": {"indices": [0,1,1], "uv": [[0,0],[1,0],[1,1]]}, "method": "lpsp"}"#.into(),
            422,
            "boundary-index-repeated",
            Some("boundary.indices[2]"),
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[1,1,0]], "boundary": {"indices": [0,1,2], "uv": [[0,0],[1,0],[1,1.5]]}, "method": "lpsp"}"#.into(),
            422,
            "uv-out-of-range",
            Some("boundary.uv[2]"),
        ),
        (square(r#", "radius": 0.01"#), 422, "cut-off-points", Some("points[4]")),
        (
            square("").replace(r#""degree": [1, 1]"#, r#""degree": [3, 3]"#),
            422,
            "underdetermined-fit",
            Some("fit"),
        ),
        (square(r#", "model": "nope@9""#).replace("\"lpsp\"", "\"pargcn\""), 422, "unknown-model", Some("model")),
        (square(r#", "radius": -1"#), 422, "invalid-option", Some("radius")),
    ];
    for (body, status, kind, field) in &cases {
        let reply = server.post_json(body);
        assert_eq!(reply.status, *status, "{body}: {}", reply.text());
        assert_eq!(
            problem_type(&reply),
            format!("urn:pargcn:problem:{kind}"),
            "{body}"
        );
        let p = reply.json();
        assert!(!p["detail"].as_str().unwrap().is_empty());
        if let Some(f) = field {
            assert_eq!(p["field"], *f, "{body}");
        }
    }
    // A NaN coordinate can only arrive by protobuf.
    let nan = pargcn::service::proto::v1::ParameterizeRequest {
        points: vec![0., 0., 0., 1., 0., 0., 1., f64::NAN, 0.],
        boundary: Some(pargcn::service::proto::v1::Boundary {
            indices: vec![0, 1, 2],
            uv: vec![0., 0., 1., 0., 1., 1.],
            corners: vec![],
        }),
        method: "lpsp".into(),
        ..Default::default()
    };
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", "application/protobuf")],
        &nan.encode_to_vec(),
    );
    assert_eq!(reply.status, 422);
    assert_eq!(
        problem_type(&reply),
        "urn:pargcn:problem:non-finite-coordinate"
    );
    assert_eq!(reply.json()["field"], "points[2][1]");

    // Limits.
    let many = format!(
        r#"{{"points": [{}], "boundary": {{"indices": [0,1,2], "uv": [[0,0],[1,0],[1,1]]}}}}"#,
        vec!["[0,0,0]"; 1001].join(",")
    );
    let reply = server.post_json(&many);
    assert_eq!(reply.status, 413);
    assert_eq!(problem_type(&reply), "urn:pargcn:problem:too-many-points");
    let huge = format!(
        "{{\"points\": [{}]}}",
        vec!["[0.123456789,0,0]"; 20_000].join(",")
    );
    let reply = server.post_json(&huge);
    assert_eq!(reply.status, 413);
    assert_eq!(problem_type(&reply), "urn:pargcn:problem:body-too-large");
    // Media types.
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", "text/csv")],
        b"1,2,3",
    );
    assert_eq!(reply.status, 415);
    assert_eq!(
        problem_type(&reply),
        "urn:pargcn:problem:unsupported-media-type"
    );
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[
            ("Content-Type", "application/json"),
            ("Accept", "text/html"),
        ],
        square("").as_bytes(),
    );
    assert_eq!(reply.status, 406);
    // After all of that the server still serves.
    assert_eq!(server.post_json(&square("")).status, 200);
    assert_eq!(server.get("/healthz").status, 200);
}

#[test]
fn sixty_four_concurrent_requests_are_all_answered() {
    let server = Server::start(&["--queue", "64"]);
    let body = shiphull_with("lpsp");
    let addr = server.addr.clone();
    let statuses: Vec<u16> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..64)
            .map(|_| {
                let (addr, body) = (&addr, &body);
                s.spawn(move || {
                    request(
                        addr,
                        "POST",
                        "/v1/parameterize",
                        &[("Content-Type", "application/json")],
                        body.as_bytes(),
                    )
                    .status
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(statuses.iter().all(|&s| s == 200), "{statuses:?}");
}

/// A request that keeps one worker busy for a while: a large synthetic cloud with a
/// 19 × 19 B-spline fit and parameter correction.
fn slow_request() -> String {
    let s = pargcn::synth::bezier_cloud(
        &pargcn::synth::CloudSpec {
            degree: 3,
            interior: 20_000,
            noise: 0.0,
        },
        5,
    );
    serde_json::json!({
        "points": s.points,
        "boundary": {"indices": s.boundary, "uv": s.boundary_uv()},
        "method": "lpsp",
        "radius": 0.2 * (200.0f64 / 20_000.0).sqrt(),
        "fit": {"kind": "bspline", "degree": [3, 3], "levels": 4},
        "correction": {"iterations": 3},
    })
    .to_string()
}

#[test]
fn overload_is_refused_at_once_and_slow_requests_time_out() {
    let server = Server::start(&["--workers", "1", "--queue", "0"]);
    let slow = slow_request();
    std::thread::scope(|s| {
        let busy = s.spawn(|| server.post_json(&slow));
        // Wait until the slow request holds the only worker.
        let start = Instant::now();
        while !server
            .get("/metrics")
            .text()
            .contains("pargcn_in_flight_requests 1")
        {
            assert!(start.elapsed() < Duration::from_secs(30));
            std::thread::sleep(Duration::from_millis(5));
        }
        // Another heavy request (pargcn) finds no worker and no queue place.
        // Refused, not queued: a 503 with Retry-After (a queued one would wait and be a 200).
        let refused = server.post_json(&shiphull_with("pargcn"));
        assert_eq!(refused.status, 503);
        assert_eq!(refused.header("retry-after"), Some("1"));
        assert_eq!(problem_type(&refused), "urn:pargcn:problem:overloaded");
        // A light one has its own lane, and is served.
        assert_eq!(server.post_json(&shiphull_with("lpsp")).status, 200);
        assert_eq!(busy.join().unwrap().status, 200);
    });
    drop(server);
    let server = Server::start(&["--timeout", "0.05"]);
    let reply = server.post_json(&slow);
    assert_eq!(reply.status, 504);
    assert_eq!(problem_type(&reply), "urn:pargcn:problem:timeout");
    // The server goes on serving; under a 50 ms limit a small request may itself time out
    // while the cancelled one still holds the machine's cores, so it gets a few tries.
    let small = shiphull_with("lpsp");
    let served = (0..20).any(|_| {
        std::thread::sleep(Duration::from_millis(100));
        server.post_json(&small).status == 200
    });
    assert!(served);
}

/// `pargcn_model_reloads_total{result="ok"}` of the server's /metrics.
fn successful_reloads(server: &Server) -> f64 {
    server
        .get("/metrics")
        .text()
        .lines()
        .find_map(|l| l.strip_prefix("pargcn_model_reloads_total{result=\"ok\"} "))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0)
}

/// SIGHUP reloads the models: with timed reloads off (`--reload-interval 0`), a version that
/// appears is served only after the signal.
#[test]
fn sighup_reloads_the_models() {
    let dir = std::env::temp_dir().join(format!("pargcn-sighup-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let server = Server::start(&[
        "--models",
        dir.to_str().unwrap(),
        "--reload-interval",
        "3600",
    ]);
    let served = |server: &Server| {
        server.get("/v1/models").json()["models"]
            .as_array()
            .unwrap()
            .len()
    };
    assert_eq!(served(&server), 1, "the embedded model alone");
    let before = successful_reloads(&server);
    copy_model(
        &common::root().join("models/pargcn-d2/1"),
        &dir.join("pargcn-d2/2"),
        "2",
    );
    assert_eq!(served(&server), 1, "no reload without the signal");
    server.signal("HUP");
    let start = Instant::now();
    while served(&server) != 2 {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "SIGHUP did not reload"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(successful_reloads(&server) > before);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

fn copy_model(from: &std::path::Path, to: &std::path::Path, version: &str) {
    std::fs::create_dir_all(to).unwrap();
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(from.join("model.json")).unwrap()).unwrap();
    info["version"] = version.into();
    std::fs::copy(from.join("model.mpk"), to.join("model.mpk")).unwrap();
    std::fs::write(to.join("model.json"), info.to_string()).unwrap();
}

#[test]
fn reloads_lose_no_request_and_a_corrupt_checkpoint_keeps_the_old_model() {
    let dir = std::env::temp_dir().join(format!("pargcn-reload-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let shipped = common::root().join("models/pargcn-d2/1");
    copy_model(&shipped, &dir.join("pargcn-d2/2"), "2");
    let server = Server::start(&[
        "--models",
        dir.to_str().unwrap(),
        "--reload-interval",
        "0.1",
    ]);
    let versions = |server: &Server| -> Vec<String> {
        server.get("/v1/models").json()["models"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["version"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(versions(&server), ["1", "2"]);
    let body = shiphull_with("pargcn");
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..3)
            .map(|_| {
                s.spawn(|| {
                    let mut statuses = Vec::new();
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        statuses.push(server.post_json(&body).status);
                    }
                    statuses
                })
            })
            .collect();
        // A new version appears while requests run...
        copy_model(&shipped, &dir.join("pargcn-d2/3"), "3");
        let start = Instant::now();
        while versions(&server) != ["1", "2", "3"] {
            assert!(start.elapsed() < Duration::from_secs(20), "never reloaded");
            std::thread::sleep(Duration::from_millis(20));
        }
        // (SIGHUP's reload has a test of its own, `sighup_reloads_the_models`.)
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for w in workers {
            let statuses = w.join().unwrap();
            assert!(!statuses.is_empty());
            assert!(statuses.iter().all(|&s| s == 200), "{statuses:?}");
        }
    });
    let reply = server.post_json(&body);
    assert_eq!(
        reply.json()["model"]["version"],
        "1",
        "a new version is served when named, not as the default"
    );
    // Promotion: the directory's DEFAULT file names it, and the reload makes it the default.
    std::fs::write(dir.join("DEFAULT"), "pargcn-d2@3\n").unwrap();
    let start = Instant::now();
    while server.get("/v1/models").json()["default"] != "pargcn-d2@3" {
        assert!(start.elapsed() < Duration::from_secs(20), "never promoted");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(server.post_json(&body).json()["model"]["version"], "3");
    // A DEFAULT naming no loaded model is reported, and the default stays.
    std::fs::write(dir.join("DEFAULT"), "pargcn-d2@9\n").unwrap();
    let start = Instant::now();
    loop {
        let list = server.get("/v1/models").json();
        if !list["broken"].as_array().unwrap().is_empty() {
            assert_eq!(list["default"], "pargcn-d2@3", "{list}");
            assert!(
                list["broken"][0]["path"]
                    .as_str()
                    .unwrap()
                    .ends_with("DEFAULT"),
                "{list}"
            );
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "a bad DEFAULT never noticed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::fs::write(dir.join("DEFAULT"), "pargcn-d2@3\n").unwrap();
    let start = Instant::now();
    while !server.get("/v1/models").json()["broken"]
        .as_array()
        .unwrap()
        .is_empty()
    {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the good DEFAULT never reloaded"
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    // Corrupt version 3: it is reported, and the old (verified) version 3 keeps serving.
    std::fs::write(dir.join("pargcn-d2/3/model.mpk"), b"not a model").unwrap();
    let start = Instant::now();
    loop {
        let list = server.get("/v1/models").json();
        if !list["broken"].as_array().unwrap().is_empty() {
            assert!(
                list["broken"][0]["error"]
                    .as_str()
                    .unwrap()
                    .contains("sha256")
            );
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "corruption never noticed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(versions(&server), ["1", "2", "3"]);
    let pinned = body.replace(
        "\"method\":\"pargcn\"",
        "\"method\":\"pargcn\",\"model\":\"pargcn-d2@3\"",
    );
    let reply = server.post_json(&pinned);
    assert_eq!(reply.status, 200, "{}", reply.text());
    assert_eq!(reply.json()["model"]["version"], "3");
    assert!(
        server
            .get("/metrics")
            .text()
            .contains("pargcn_models_broken 1")
    );
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_finishes_requests_in_flight() {
    let mut server = Server::start(&["--workers", "2", "--queue", "8"]);
    let slow = slow_request();
    let addr = server.addr.clone();
    let replies: Vec<_> = std::thread::scope(|s| {
        let inflight: Vec<_> = (0..3)
            .map(|_| {
                let (addr, slow) = (&addr, &slow);
                s.spawn(move || {
                    try_request(
                        addr,
                        "POST",
                        "/v1/parameterize",
                        &[("Content-Type", "application/json")],
                        slow.as_bytes(),
                    )
                })
            })
            .collect();
        let start = Instant::now();
        while !server
            .get("/metrics")
            .text()
            .contains("pargcn_in_flight_requests 3")
        {
            assert!(start.elapsed() < Duration::from_secs(30));
            std::thread::sleep(Duration::from_millis(5));
        }
        server.signal("TERM");
        inflight.into_iter().map(|h| h.join().unwrap()).collect()
    });
    // Two ran and finished; the third waited for a worker and is refused, not dropped.
    let mut statuses: Vec<u16> = replies
        .iter()
        .map(|r| r.as_ref().expect("a request in flight was dropped").status)
        .collect();
    statuses.sort();
    assert_eq!(statuses, [200, 200, 503]);
    let status = server.child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    // Nothing listens any more.
    assert!(std::net::TcpStream::connect(&addr).is_err());
}

#[test]
fn healthcheck_subcommand() {
    let server = Server::start(&[]);
    let ok = std::process::Command::new(env!("CARGO_BIN_EXE_pargcn"))
        .args(["healthcheck", "--addr", &server.addr])
        .status()
        .unwrap();
    assert!(ok.success());
    drop(server);
    let down = std::process::Command::new(env!("CARGO_BIN_EXE_pargcn"))
        .args(["healthcheck", "--addr", "127.0.0.1:1"])
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!down.success());
}

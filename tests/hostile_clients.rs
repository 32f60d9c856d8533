//! Issue 37's careless and hostile clients, over real TCP: a light request does not wait behind
//! heavy fits, a client that reads nothing of its answer is dropped and the answer's memory
//! freed, and one client cannot hold more than its share of connections. Each test checks an
//! order of events or a count, not a time.

mod common;

use common::{Server, multipart, request, shiphull_with};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

fn metric(server: &Server, name: &str) -> f64 {
    server
        .get("/metrics")
        .text()
        .lines()
        .find(|l| l.split([' ', '{']).next() == Some(name))
        .and_then(|l| l.rsplit(' ').next()?.parse().ok())
        .unwrap_or(0.0)
}

fn wait_for(what: &str, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "waited for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_light_request_answers_while_heavy_fits_hold_every_worker_and_the_queue() {
    let server = Server::start(&["--workers", "2", "--queue", "8"]);
    // A 100k-point height field as an XYZ scan (its boundary is detected).
    let scan = pargcn::bench::soak::grid_scan(317);
    // pargcn and 40 corrections of a bicubic B-spline on 100k points: tens of seconds each,
    // so that no heavy fit can finish while the test waits for all six to be in flight.
    let options =
        br#"{"method": "pargcn", "fit": {"kind": "bspline", "degree": [3, 3], "levels": 3},
        "correction": {"iterations": 40}}"#;
    let (content_type, body) = multipart(&[
        ("cloud", Some("scan.xyz"), "text/plain", &scan),
        ("options", None, "application/json", options),
    ]);
    let finished = AtomicUsize::new(0);
    let addr = server.addr.clone();
    std::thread::scope(|s| {
        for _ in 0..6 {
            s.spawn(|| {
                // Ended by the server's exit below, once the light request has answered.
                let _ = common::try_request(
                    &addr,
                    "POST",
                    "/v1/parameterize",
                    &[("Content-Type", &content_type)],
                    &body,
                );
                finished.fetch_add(1, Ordering::SeqCst);
            });
        }
        // Two running and four waiting for a worker.
        wait_for("six heavy fits in flight", || {
            metric(&server, "pargcn_in_flight_requests") >= 6.0
        });
        let reply = server.post_json(&shiphull_with("lpsp"));
        assert_eq!(reply.status, 200, "{}", reply.text());
        // Each heavy fit takes seconds; before the light lane the light request waited for one
        // of them to finish.
        assert_eq!(
            finished.load(Ordering::SeqCst),
            0,
            "a heavy fit finished before the light request answered"
        );
        server.signal("KILL");
    });
}

#[test]
fn a_client_that_reads_nothing_is_dropped_and_its_answer_freed() {
    let server = Server::start(&["--write-timeout", "1"]);
    // An OBJ answer of the ship hull on a 700 × 700 grid: about 60 MB, far past what the
    // sockets' buffers take.
    let mut stream = TcpStream::connect(&server.addr).unwrap();
    let body = shiphull_with("lpsp");
    write!(
        stream,
        "POST /v1/parameterize?resolution=700 HTTP/1.1\r\nHost: x\r\nAccept: model/obj\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    wait_for("the answer to be held", || {
        metric(&server, "pargcn_unsent_answer_bytes") > 1e7
    });
    assert_eq!(metric(&server, "pargcn_unsent_answers"), 1.0);
    wait_for("the client to be dropped", || {
        metric(&server, "pargcn_write_timeouts_total") >= 1.0
    });
    wait_for("the answer's memory to be freed", || {
        metric(&server, "pargcn_unsent_answer_bytes") == 0.0
    });
    assert_eq!(metric(&server, "pargcn_unsent_answers"), 0.0);
    // Reading now gets what the kernel had buffered, then the end of a cut connection: never
    // the whole answer.
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut got = Vec::new();
    let _ = stream.read_to_end(&mut got);
    assert!(got.len() < 50_000_000, "{} bytes", got.len());
    assert_eq!(server.get("/healthz").status, 200);
}

#[test]
fn a_client_holds_at_most_its_share_of_connections() {
    let server = Server::start(&["--max-connections-per-client", "3"]);
    let idle: Vec<TcpStream> = (0..3)
        .map(|_| TcpStream::connect(&server.addr).unwrap())
        .collect();
    // The server counts a connection once it accepts it: the fourth is refused from then on.
    wait_for("a fourth connection to be refused", || {
        server.get("/healthz").status == 503
    });
    let reply = server.get("/healthz");
    assert_eq!(reply.status, 503, "{}", reply.text());
    let problem = reply.json();
    assert_eq!(problem["type"], "urn:pargcn:problem:too-many-connections");
    assert!(
        problem["detail"]
            .as_str()
            .unwrap()
            .contains("3 connections"),
        "{problem}"
    );
    drop(idle);
    wait_for("the closed connections to be let go", || {
        server.get("/healthz").status == 200
    });
    assert!(metric(&server, "pargcn_refused_connections_total") >= 1.0);
    // A form with two clouds is refused, not answered with the second.
    let xyz = b"0 0 0\n1 0 0\n0 1 0\n";
    let (content_type, body) = multipart(&[
        ("cloud", Some("a.xyz"), "text/plain", xyz),
        ("cloud", Some("b.xyz"), "text/plain", xyz),
    ]);
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", &content_type)],
        &body,
    );
    assert_eq!(reply.status, 400);
}

#[test]
fn with_api_keys_only_callers_with_a_key_are_served_and_the_probes_stay_open() {
    let dir = std::env::temp_dir().join(format!("pargcn-keys-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let keys = dir.join("keys");
    std::fs::write(&keys, "# operators\nalpha-key-1\n\nbeta-key-2\n").unwrap();
    let server = Server::start(&[
        "--api-keys",
        keys.to_str().unwrap(),
        "--reload-interval",
        "0.2",
        "--metrics-addr",
        "127.0.0.1:0",
    ]);
    let body = shiphull_with("lpsp");
    let post = |auth: Option<&str>| {
        let mut headers = vec![("Content-Type", "application/json")];
        if let Some(a) = auth {
            headers.push(("Authorization", a));
        }
        request(
            &server.addr,
            "POST",
            "/v1/parameterize",
            &headers,
            body.as_bytes(),
        )
    };
    for auth in [
        None,
        Some("Bearer wrong"),
        Some("Basic alpha-key-1"),
        Some("Bearer alpha-key"),
    ] {
        let reply = post(auth);
        assert_eq!(reply.status, 401, "{auth:?}: {}", reply.text());
        assert_eq!(
            reply.header("content-type"),
            Some("application/problem+json")
        );
        assert_eq!(
            reply.header("www-authenticate"),
            Some("Bearer realm=\"pargcn\"")
        );
        assert_eq!(reply.json()["type"], "urn:pargcn:problem:unauthorized");
    }
    assert_eq!(post(Some("Bearer alpha-key-1")).status, 200);
    assert_eq!(post(Some("bearer beta-key-2")).status, 200);
    assert_eq!(server.get("/v1/models").status, 401);
    let models = request(
        &server.addr,
        "GET",
        "/v1/models",
        &[("Authorization", "Bearer beta-key-2")],
        b"",
    );
    assert_eq!(models.status, 200);
    // The probes and the viewer stay open; /metrics moved to its own address.
    assert_eq!(server.get("/healthz").status, 200);
    assert_eq!(server.get("/readyz").status, 200);
    assert_eq!(server.get("/v1/examples").status, 200);
    assert_eq!(server.get("/metrics").status, 404);
    // A key taken out of the file stops working once the file is reread.
    std::fs::write(&keys, "beta-key-2\n").unwrap();
    wait_for("the key file to be reread", || {
        post(Some("Bearer alpha-key-1")).status == 401
    });
    assert_eq!(post(Some("Bearer beta-key-2")).status, 200);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn max_work_refuses_a_request_up_front_saying_what_would_fit() {
    let server = Server::start(&["--max-work", "0.05"]);
    // The ship hull in lpsp: well under; with pargcn and 200 corrections of a B-spline: over.
    assert_eq!(server.post_json(&shiphull_with("lpsp")).status, 200);
    let mut heavy: serde_json::Value = serde_json::from_str(&shiphull_with("pargcn")).unwrap();
    heavy["fit"] = serde_json::json!({"kind": "bspline", "degree": [3, 3], "levels": 4});
    heavy["correction"] = serde_json::json!({"iterations": 200});
    let reply = server.post_json(&heavy.to_string());
    assert_eq!(reply.status, 413, "{}", reply.text());
    let problem = reply.json();
    assert_eq!(problem["type"], "urn:pargcn:problem:work-limit");
    let detail = problem["detail"].as_str().unwrap();
    assert!(
        detail.contains("--max-work") && detail.contains("no correction"),
        "{detail}"
    );
    // Off by default: the same request runs.
    let open = Server::start(&[]);
    assert_eq!(open.post_json(&heavy.to_string()).status, 200);
}

#[test]
fn accept_q_values_choose_the_answer() {
    let server = Server::start(&[]);
    let body = shiphull_with("lpsp");
    let answer = |accept: &str| {
        let reply = request(
            &server.addr,
            "POST",
            "/v1/parameterize",
            &[("Content-Type", "application/json"), ("Accept", accept)],
            body.as_bytes(),
        );
        (
            reply.status,
            reply.header("content-type").unwrap_or("").to_string(),
        )
    };
    assert_eq!(
        answer("model/step;q=0.1, model/iges;q=0.9"),
        (200, "model/iges".into())
    );
    assert_eq!(answer("model/*"), (200, "model/step".into()));
    assert_eq!(answer("text/html, text/*;q=0.5"), (200, "text/csv".into()));
    assert_eq!(
        answer("application/json;q=0, model/stl"),
        (200, "model/stl".into())
    );
    assert_eq!(
        answer("model/obj, application/json"),
        (200, "model/obj".into())
    );
    assert_eq!(answer("text/html").0, 406);
}

#[test]
fn messages_say_what_is_wrong() {
    let server = Server::start(&[]);
    // A version in the model's path names that version.
    let reply = server.get("/v1/models/pargcn-d2@1");
    assert_eq!(reply.status, 200, "{}", reply.text());
    assert_eq!(reply.json()["versions"].as_array().unwrap().len(), 1);
    let reply = server.get("/v1/models/pargcn-d2@9");
    assert_eq!(reply.status, 404);
    assert!(
        reply.text().contains("version '9' of model 'pargcn-d2'"),
        "{}",
        reply.text()
    );
    // A path that is not UTF-8 once decoded: problem+json like every other error.
    let reply = server.get("/v1/examples/%ff%fe");
    assert_eq!(reply.status, 400, "{}", reply.text());
    assert_eq!(
        reply.header("content-type"),
        Some("application/problem+json")
    );
    // A three-point cloud whose boundary is to be found: four are needed for the corners.
    let reply = server.post_json(r#"{"points": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}"#);
    let detail = reply.json()["detail"].as_str().unwrap().to_string();
    assert!(!detail.contains("at least 3"), "{detail}");
    // What hyper answers itself (a URI or headers past its limits) is problem+json too.
    let long_uri = format!("/v1/examples/{}", "a".repeat(100_000));
    let reply = common::try_request(&server.addr, "GET", &long_uri, &[], b"").unwrap();
    assert_eq!(reply.status, 414);
    assert_eq!(reply.json()["type"], "urn:pargcn:problem:uri-too-long");
    let big = "b".repeat(1 << 20);
    let reply = common::try_request(&server.addr, "GET", "/healthz", &[("x-big", &big)], b"");
    if let Ok(reply) = reply {
        assert_eq!(reply.status, 431);
        assert_eq!(reply.json()["type"], "urn:pargcn:problem:headers-too-large");
    }
    // An IGES answer without a fit.
    let mut v: serde_json::Value = serde_json::from_str(&shiphull_with("lpsp")).unwrap();
    v["fit"] = serde_json::Value::Null;
    let reply = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[
            ("Content-Type", "application/json"),
            ("Accept", "model/iges"),
        ],
        v.to_string().as_bytes(),
    );
    assert!(reply.text().contains("an IGES answer"), "{}", reply.text());
}

//! A request's whole life over real TCP: a client that goes away, work that outlives its time
//! limit, shutdown with work queued and running. Each was once a lost request or a stuck
//! worker (issue 11's findings 3–5).

mod common;

use common::{Server, shiphull, shiphull_with, try_request};
use std::io::Write;
use std::time::{Duration, Instant};

/// The shiphull cloud with a fit and correction that run for over a minute (1000 corrections
/// of a degree-10 B-spline, no tolerance).
fn long_request() -> String {
    let mut v: serde_json::Value = serde_json::from_str(&shiphull()).unwrap();
    v["method"] = "lpsp".into();
    v["fit"] = serde_json::json!({"kind": "bspline", "degree": [10, 10], "levels": 5});
    v["correction"] = serde_json::json!({"iterations": 1000, "tolerance": 0, "boundary": "slide"});
    v.to_string()
}

fn metric(server: &Server, line_start: &str) -> Option<f64> {
    server
        .get("/metrics")
        .text()
        .lines()
        .find(|l| l.starts_with(line_start))
        .and_then(|l| l.rsplit(' ').next()?.parse().ok())
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(start.elapsed() < limit, "waited {limit:?} for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends `body` on a connection that is closed without reading the answer, once the server
/// counts it in flight (so that it is running when the client goes).
fn send_and_hang_up(server: &Server, body: &str) {
    let addr = &server.addr;
    let mut stream = std::net::TcpStream::connect(addr).unwrap();
    write!(
        stream,
        "POST /v1/parameterize HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    stream.flush().unwrap();
    wait_for("the request to run", Duration::from_secs(10), || {
        metric(server, "pargcn_in_flight_requests") == Some(1.0)
    });
    drop(stream);
}

#[test]
fn a_client_that_goes_away_is_counted_and_frees_its_worker() {
    // One worker, a queue of one, and a 5 s limit: the abandoned job alone takes about 27 s
    // here, so a heavy request queued behind it would time out, were it not stopped.
    let server = Server::start(&["--workers", "1", "--queue", "1", "--timeout", "5"]);
    send_and_hang_up(&server, &long_request());
    wait_for(
        "the gauge to come back to 0",
        Duration::from_secs(10),
        || metric(&server, "pargcn_in_flight_requests") == Some(0.0),
    );
    wait_for("the request to be counted", Duration::from_secs(10), || {
        server
            .get("/metrics")
            .text()
            .lines()
            .any(|l| l.starts_with("pargcn_http_requests_total{") && l.contains("status=\"499\""))
    });
    // The only worker is free again: a heavy request (the network's; light ones have a lane
    // of their own) is served within its limit.
    let reply = server.post_json(&shiphull_with("pargcn"));
    assert_eq!(reply.status, 200, "{}", reply.text());
}

#[test]
fn work_is_bounded_by_the_timeout() {
    let server = Server::start(&["--workers", "1", "--timeout", "2"]);
    let long = long_request();
    std::thread::scope(|s| {
        let first = s.spawn(|| server.post_json(&long));
        wait_for("the first to run", Duration::from_secs(10), || {
            metric(&server, "pargcn_in_flight_requests") == Some(1.0)
        });
        let second = s.spawn(|| server.post_json(&long));
        for reply in [first.join().unwrap(), second.join().unwrap()] {
            assert_eq!(reply.status, 504, "{}", reply.text());
        }
    });
    // Both long jobs were cancelled, not left running (each needs far longer than the 2 s
    // limit): the next heavy request gets the one worker within its own 2 s, a 200, not a 504.
    let reply = server.post_json(&shiphull_with("pargcn"));
    assert_eq!(reply.status, 200, "{}", reply.text());
}

/// A light request (`Request::is_light`: lpsp on about 2,000 points, the default bicubic fit), which
/// the server runs inline where no timer can fire, still answers 504 past the time limit: its
/// token carries the deadline.
#[test]
fn an_inline_request_keeps_the_time_limit() {
    let s = pargcn::synth::bezier_cloud(
        &pargcn::synth::CloudSpec {
            degree: 3,
            interior: 1_800,
            noise: 0.0,
        },
        3,
    );
    let light = serde_json::json!({
        "points": s.points,
        "boundary": {"indices": s.boundary, "uv": s.boundary_uv()},
        "method": "lpsp",
    })
    .to_string();
    let request: pargcn::pipeline::Request = serde_json::from_str(&light).unwrap();
    assert!(request.is_light(), "{} points", request.points.len());
    // Tens of milliseconds of work against a 1 ms limit.
    let server = Server::start(&["--workers", "1", "--timeout", "0.001"]);
    let reply = server.post_json(&light);
    assert_eq!(reply.status, 504, "{}", reply.text());
    assert_eq!(
        reply.json()["type"],
        "urn:pargcn:problem:timeout",
        "{}",
        reply.text()
    );
    assert_eq!(
        metric(&server, "pargcn_timed_out_requests_total"),
        Some(1.0)
    );
    drop(server);
    let server = Server::start(&["--workers", "1"]);
    assert_eq!(server.post_json(&light).status, 200);
}

#[test]
fn sigterm_answers_queued_and_running_work() {
    let mut server = Server::start(&["--workers", "2", "--queue", "16", "--drain-seconds", "2"]);
    // The queued ones are heavy too (pargcn): light requests have a lane of their own and
    // would run at once beside the long jobs instead of queueing.
    let (long, short) = (long_request(), shiphull_with("pargcn"));
    let addr = server.addr.clone();
    let replies: Vec<_> = std::thread::scope(|s| {
        let post = |body: &str| {
            let (addr, body) = (addr.clone(), body.to_string());
            s.spawn(move || {
                try_request(
                    &addr,
                    "POST",
                    "/v1/parameterize",
                    &[("Content-Type", "application/json")],
                    body.as_bytes(),
                )
            })
        };
        let mut handles: Vec<_> = (0..2).map(|_| post(&long)).collect();
        wait_for("two long jobs", Duration::from_secs(10), || {
            metric(&server, "pargcn_in_flight_requests") == Some(2.0)
        });
        handles.extend((0..12).map(|_| post(&short)));
        wait_for("twelve queued", Duration::from_secs(10), || {
            metric(&server, "pargcn_in_flight_requests") == Some(14.0)
        });
        server.signal("TERM");
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut kinds: Vec<(u16, String)> = replies
        .iter()
        .map(|r| {
            let r = r
                .as_ref()
                .expect("a connection was closed without an answer");
            (
                r.status,
                r.json()["type"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect();
    kinds.dedup();
    // Queued work is refused at once, running work is aborted at the drain bound: every
    // one of the 14 is told to retry elsewhere.
    assert_eq!(
        kinds,
        [(503, "urn:pargcn:problem:shutting-down".to_string())]
    );
    assert!(server.child.wait().unwrap().success());
}

#[test]
fn slow_headers_and_slow_bodies_are_cut_off() {
    use std::io::Read;
    let server = Server::start(&["--header-timeout", "1", "--body-timeout", "1"]);
    // Headers a byte at a time, never finished: the connection is closed.
    let mut slow = std::net::TcpStream::connect(&server.addr).unwrap();
    slow.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    for b in b"GET /healthz HTTP/1.1\r\nHost: x\r\n".iter() {
        if slow.write_all(&[*b]).is_err() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // The server closes the connection (the read ends), before the client's own 10 s read
    // timeout would (an error).
    let mut rest = Vec::new();
    let closed = slow.read_to_end(&mut rest);
    assert!(closed.is_ok(), "the server kept the connection: {closed:?}");
    // A body that stalls: 408 with a problem, within the body timeout.
    let mut stalled = std::net::TcpStream::connect(&server.addr).unwrap();
    stalled
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    write!(
        stalled,
        "POST /v1/parameterize HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{{\"points\""
    )
    .unwrap();
    // Answered and closed by the server, before the client's 10 s read timeout.
    let mut answer = String::new();
    let closed = stalled.read_to_string(&mut answer);
    assert!(closed.is_ok(), "the server kept the connection: {closed:?}");
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("body-timeout"), "{answer}");
    // And the server serves the next one.
    assert_eq!(server.get("/healthz").status, 200);
}

/// A scanned patch of `side`² points with no boundary given (the server detects it): a jittered
/// grid on a gently curved surface.
fn scan_request(side: usize) -> String {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut jitter = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let h = 1.0 / side as f64;
    let mut points = Vec::with_capacity(side * side);
    for i in 0..side {
        for j in 0..side {
            let x = (i as f64 + 0.5 + 0.6 * jitter()) * h;
            let y = (j as f64 + 0.5 + 0.6 * jitter()) * h;
            points.push([x, y, 0.2 * (x * y + 0.5 * x * x)]);
        }
    }
    serde_json::json!({"points": points, "method": "lpsp"}).to_string()
}

#[test]
fn memory_goes_back_after_a_large_request_and_metrics_show_it() {
    let server = Server::start(&[]);
    assert_eq!(server.post_json(&shiphull_with("lpsp")).status, 200);
    let resident = |s: &Server| metric(s, "pargcn_process_resident_bytes ").unwrap();
    let idle = resident(&server);
    // 102,400 points: about 150 MB more while it runs (the multigrid solve keeps a
    // 62,500-point request under 100 MB).
    let answer = server.post_json(&scan_request(320));
    assert_eq!(answer.status, 200, "{}", answer.text());
    let peak = std::fs::read_to_string(format!("/proc/{}/status", server.child.id()))
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?.to_string();
            line.split_whitespace().nth(1)?.parse::<f64>().ok()
        })
        .map(|kib| kib * 1024.0);
    if let Some(peak) = peak {
        assert!(
            peak > idle + 96e6,
            "the request peaked at {peak} B only (idle {idle} B)"
        );
    }
    // The allocator's background thread returns the freed pages within its decay time
    // (about 2 s), with no request to help.
    wait_for(
        "the resident set to shrink back",
        Duration::from_secs(15),
        || resident(&server) < idle + 48e6,
    );
    let text = server.get("/metrics").text();
    for kind in ["allocated", "active", "resident", "retained"] {
        assert!(
            text.contains(&format!("pargcn_allocator_bytes{{kind=\"{kind}\"}}")),
            "{text}"
        );
    }
}

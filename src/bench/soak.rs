//! `pargcn bench --soak SECONDS`: the server at saturation for a long while, with valid and
//! invalid requests mixed, to show that it stays up, answers every request with the status
//! it should, and holds its memory flat.
//!
//! The server is a child process (`pargcn serve` on a free loopback port, the embedded model,
//! `--max-memory` [`MAX_MEMORY`] and a 2 s `--write-timeout`, other flags at their defaults), so
//! that its resident set is its own. The clients, each a thread:
//!
//! - 2·cores + 2 cycling through [`kinds`] over one keep-alive agent (ureq);
//! - two heavy ones, each sending a 20k-point scan for pargcn and a bicubic B-spline fit, so
//!   that heavy work holds the workers the whole time;
//! - one light one, sending the ship hull for lpsp: its latencies are kept apart and compared
//!   with the same request's unloaded p99, measured alone before the soak;
//! - one hostile one (issue 37's findings): the 227-byte LAS header that once took 4 GiB, a
//!   form with two `cloud` parts, and a slow reader that asks for a 60 MB OBJ answer and reads
//!   none of it, each with the status it must get (the slow reader: a connection the server
//!   drops).
//!
//! Reported: requests/s, p50 and p99 latency, counts by status, every answer whose status was
//! not the expected one (a 5xx among them is a bug), the light p99 loaded and unloaded, and the
//! server's RSS sampled each second beside `--max-memory`.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One kind of request in the mix, and the status it must get.
struct Kind {
    name: &'static str,
    content_type: &'static str,
    encoding: Option<&'static str>,
    body: Vec<u8>,
    expected: u16,
}

/// The mix: answers of every method and fit, protobuf and gzip bodies, and each family of
/// refusal (malformed, unknown key, crossing boundary, cut-off points, bad option, unknown
/// model, wrong media type).
fn kinds(cases: &Path) -> Result<Vec<Kind>, String> {
    let read = |name: &str| -> Result<serde_json::Value, String> {
        let path = cases.join(name);
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| e.to_string())
    };
    let mut ship = read("shiphull-264.json")?;
    ship.as_object_mut().map(|o| o.remove("correction"));
    let mut car = read("car-1132.json")?;
    car.as_object_mut().map(|o| o.remove("correction"));
    let with = |base: &serde_json::Value, edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = base.clone();
        edit(&mut v);
        v.to_string().into_bytes()
    };
    let json = "application/json";
    let kind = |name, body, expected| Kind {
        name,
        content_type: json,
        encoding: None,
        body,
        expected,
    };
    let lpsp_ship = with(&ship, &|v| v["method"] = "lpsp".into());
    let gz = {
        use std::io::Write;
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(&lpsp_ship).map_err(|e| e.to_string())?;
        e.finish().map_err(|e| e.to_string())?
    };
    let protobuf = {
        use prost::Message;
        let r: crate::pipeline::Request =
            serde_json::from_slice(&lpsp_ship).map_err(|e| e.to_string())?;
        crate::service::proto::request_to_proto(&r).encode_to_vec()
    };
    Ok(vec![
        kind("shiphull lpsp", lpsp_ship.clone(), 200),
        kind("shiphull pargcn", with(&ship, &|_| {}), 200),
        kind(
            "car lpsp",
            with(&car, &|v| v["method"] = "lpsp".into()),
            200,
        ),
        kind(
            "shiphull bspline + 5 corrections",
            with(&ship, &|v| {
                v["method"] = "lpsp".into();
                v["fit"] = serde_json::json!({"kind": "bspline", "levels": 3});
                v["correction"] = serde_json::json!({"iterations": 5, "boundary": "slide"});
            }),
            200,
        ),
        Kind {
            name: "shiphull gzip",
            content_type: json,
            encoding: Some("gzip"),
            body: gz,
            expected: 200,
        },
        Kind {
            name: "shiphull protobuf",
            content_type: "application/protobuf",
            encoding: None,
            body: protobuf,
            expected: 200,
        },
        kind(
            "truncated JSON",
            lpsp_ship[..lpsp_ship.len() / 2].to_vec(),
            400,
        ),
        kind(
            "misspelled key",
            with(&ship, &|v| v["corection"] = serde_json::json!({})),
            400,
        ),
        kind(
            "crossing boundary",
            with(&ship, &|v| {
                v["method"] = "lpsp".into();
                if let Some(a) = v["boundary"]["uv"].as_array_mut() {
                    a.swap(3, 40)
                }
            }),
            422,
        ),
        kind(
            "cut-off points",
            with(&ship, &|v| v["radius"] = 1e-4.into()),
            422,
        ),
        kind(
            "bad degree",
            with(&ship, &|v| {
                v["fit"] = serde_json::json!({"kind": "bezier", "degree": [0, 3]})
            }),
            422,
        ),
        kind(
            "unknown model",
            with(&ship, &|v| v["model"] = "nope".into()),
            422,
        ),
        Kind {
            name: "wrong media type",
            content_type: "text/csv",
            encoding: None,
            body: b"1,2,3".to_vec(),
            expected: 415,
        },
    ])
}

/// The soak server's `--max-memory`.
pub const MAX_MEMORY: &str = "2G";

/// A jittered grid of `side`² points on a smooth height field, as an XYZ scan (its boundary
/// is detected): what the soak's heavy clients and the light-lane test send.
pub fn grid_scan(side: usize) -> Vec<u8> {
    let mut out = String::new();
    for i in 0..side {
        for j in 0..side {
            let x = (i as f64 + 0.3 * ((i * 7 + j * 13) % 11) as f64 / 11.0) / side as f64;
            let y = (j as f64 + 0.3 * ((i * 5 + j * 3) % 7) as f64 / 7.0) / side as f64;
            let z = 0.2 * (3.0 * x).sin() * (2.0 * y).cos();
            out.push_str(&format!("{x:.6} {y:.6} {z:.6}\n"));
        }
    }
    out.into_bytes()
}

/// A multipart/form-data body of (name, file name, data) parts, and its content type.
fn form(parts: &[(&str, Option<&str>, &[u8])]) -> (String, Vec<u8>) {
    let boundary = "pargcn-soak-boundary";
    let body = crate::fuzz::multipart_body(boundary, parts);
    (format!("multipart/form-data; boundary={boundary}"), body)
}

/// The 227-byte LAS 1.2 header of issue 37: `count` records of 65,535 bytes promised, none
/// there.
pub fn las_header_only(count: u32) -> Result<Vec<u8>, String> {
    let header = las::Builder::from((1, 2))
        .into_header()
        .map_err(|e| e.to_string())?;
    let mut bytes = Vec::new();
    header
        .into_raw()
        .and_then(|raw| raw.write_to(&mut bytes))
        .map_err(|e| e.to_string())?;
    bytes[105..107].copy_from_slice(&u16::MAX.to_le_bytes());
    bytes[107..111].copy_from_slice(&count.to_le_bytes());
    Ok(bytes)
}

/// A request that reads nothing of its answer: sent, then the connection held open until the
/// server drops it (the write timeout) or `limit` passes. Whether the server dropped it.
fn slow_reader(addr: &str, body: &[u8], limit: Duration) -> bool {
    let Ok(mut stream) = std::net::TcpStream::connect(addr) else {
        return false;
    };
    let head = format!(
        "POST /v1/parameterize?resolution=700 HTTP/1.1\r\nHost: soak\r\nAccept: model/obj\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    if stream
        .write_all(head.as_bytes())
        .and_then(|_| stream.write_all(body))
        .is_err()
    {
        return false;
    }
    // Wait without reading, then drain: a dropped connection ends in a reset or an end of
    // stream well short of the answer.
    std::thread::sleep(limit);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let mut got = 0usize;
    let mut buf = vec![0u8; 1 << 16];
    loop {
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => got += n,
        }
        if got > 50_000_000 {
            return false;
        }
    }
    true
}

/// The p-quantile of sorted latencies.
fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// What the soak measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    pub seconds: f64,
    pub clients: usize,
    pub requests: usize,
    pub per_second: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// (status, count).
    pub statuses: Vec<(u16, usize)>,
    /// (kind, expected, got, count) for every answer that was not the expected status.
    pub unexpected: Vec<(String, u16, u16, usize)>,
    pub server_errors: usize,
    /// What the client saw of the first requests that got no answer (status 0), so a lost
    /// request can be told from a refused connection.
    pub transport_errors: Vec<String>,
    /// The server's resident set, MiB, once a second.
    pub rss_mib: Vec<f64>,
    /// The server's `--max-memory`, MiB.
    pub max_memory_mib: f64,
    /// The light request (the ship hull, lpsp) alone before the soak, and during it.
    pub light_unloaded_p99_ms: f64,
    pub light_p99_ms: f64,
    pub light_requests: usize,
    /// Heavy requests (20k-point pargcn fits) answered 200 during the soak.
    pub heavy_answered: usize,
    /// Hostile requests sent (LAS header, repeated parts, slow readers), and the slow readers
    /// the server dropped.
    pub hostile_requests: usize,
    pub slow_readers_dropped: usize,
}

fn rss_mib(pid: u32) -> Option<f64> {
    crate::service::metrics::proc_status_kib(&pid.to_string(), "VmRSS")
        .map(|kib| kib as f64 / 1024.0)
}

/// Runs the soak for `seconds` against a fresh server; `cases` holds the case files.
pub fn run(seconds: f64, cases: &Path) -> Result<SoakReport, String> {
    let kinds = kinds(cases)?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut child = Command::new(exe)
        .args(["serve", "--addr", "127.0.0.1:0", "--reload-interval", "0"])
        .args(["--max-memory", MAX_MEMORY, "--write-timeout", "2"])
        .env("PARGCN_LOG", "error")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    let mut line = String::new();
    BufReader::new(child.stdout.take().ok_or("no stdout")?)
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    let base = line
        .trim()
        .strip_prefix("pargcn listening on ")
        .ok_or_else(|| format!("unexpected first line: {line}"))?
        .to_string();
    let host = base.trim_start_matches("http://").to_string();
    let pid = child.id();
    let agent = || -> ureq::Agent {
        ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(120)))
            .build()
            .into()
    };
    let url = format!("{base}/v1/parameterize");
    let light_body = kinds[0].body.clone();
    let light = |agent: &ureq::Agent| -> (u16, f64) {
        let t = Instant::now();
        let status = match agent
            .post(&url)
            .header("Content-Type", "application/json")
            .send(&light_body[..])
        {
            Ok(mut answer) => {
                let _ = answer.body_mut().read_to_vec();
                answer.status().as_u16()
            }
            Err(_) => 0,
        };
        (status, t.elapsed().as_secs_f64() * 1e3)
    };
    // The light request alone, for the baseline.
    let mut unloaded = Vec::new();
    {
        let a = agent();
        for _ in 0..60 {
            unloaded.push(light(&a).1);
        }
    }
    unloaded.sort_by(f64::total_cmp);
    let scan = grid_scan(142);
    let heavy_options =
        br#"{"method": "pargcn", "fit": {"kind": "bspline", "degree": [3, 3], "levels": 3}}"#;
    let (heavy_type, heavy_body) = form(&[
        ("cloud", Some("scan.xyz"), &scan),
        ("options", None, heavy_options),
    ]);
    let las = las_header_only(65_536)?;
    let (las_type, las_body) = form(&[("cloud", Some("scan.las"), &las)]);
    let xyz = b"0 0 0\n1 0 0\n0 1 0\n1 1 0.1\n0.5 0.5 0.2\n";
    let (twice_type, twice_body) =
        form(&[("cloud", Some("a.xyz"), xyz), ("cloud", Some("b.xyz"), xyz)]);
    let clients = 2 * std::thread::available_parallelism().map_or(2, |n| n.get()) + 2;
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let latencies = Mutex::new(Vec::<f64>::new());
    let light_latencies = Mutex::new(Vec::<f64>::new());
    let statuses = Mutex::new(std::collections::BTreeMap::<u16, usize>::new());
    let unexpected = Mutex::new(std::collections::BTreeMap::<(String, u16, u16), usize>::new());
    let transport = Mutex::new(Vec::<String>::new());
    let (heavy_answered, hostile_requests, slow_dropped) = (
        std::sync::atomic::AtomicUsize::new(0),
        std::sync::atomic::AtomicUsize::new(0),
        std::sync::atomic::AtomicUsize::new(0),
    );
    let count = |n: &std::sync::atomic::AtomicUsize| {
        n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    };
    // One answer of the soak: counted by status, and kept when it was not the one expected.
    let record = |name: &str, expected: u16, status: u16, ms: f64| {
        latencies.lock().unwrap().push(ms);
        *statuses.lock().unwrap().entry(status).or_default() += 1;
        if status != expected {
            *unexpected
                .lock()
                .unwrap()
                .entry((name.to_string(), expected, status))
                .or_default() += 1;
        }
    };
    let post = |agent: &ureq::Agent,
                name: &str,
                content_type: &str,
                encoding: Option<&str>,
                body: &[u8]| {
        let mut request = agent.post(&url).header("Content-Type", content_type);
        if let Some(e) = encoding {
            request = request.header("Content-Encoding", e);
        }
        let t = Instant::now();
        let status = match request.send(body) {
            Ok(mut answer) => {
                let _ = answer.body_mut().read_to_vec();
                answer.status().as_u16()
            }
            Err(e) => {
                let mut seen = transport.lock().unwrap();
                if seen.len() < 10 {
                    seen.push(format!("{name}: {e}"));
                }
                0
            }
        };
        (status, t.elapsed().as_secs_f64() * 1e3)
    };
    let mut rss = Vec::new();
    let started = Instant::now();
    std::thread::scope(|s| {
        for c in 0..clients {
            let (kinds, post, record) = (&kinds, &post, &record);
            s.spawn(move || {
                let agent = agent();
                let mut i = c;
                while Instant::now() < deadline {
                    let kind = &kinds[i % kinds.len()];
                    i += 1;
                    let (status, ms) = post(
                        &agent,
                        kind.name,
                        kind.content_type,
                        kind.encoding,
                        &kind.body,
                    );
                    record(kind.name, kind.expected, status, ms);
                }
            });
        }
        for _ in 0..2 {
            let (post, record, heavy_answered) = (&post, &record, &heavy_answered);
            let (heavy_type, heavy_body) = (&heavy_type, &heavy_body);
            s.spawn(move || {
                let agent = agent();
                while Instant::now() < deadline {
                    let (status, ms) = post(&agent, "heavy", heavy_type, None, heavy_body);
                    record("20k-point pargcn scan", 200, status, ms);
                    if status == 200 {
                        count(heavy_answered);
                    }
                }
            });
        }
        {
            let (light, record, light_latencies) = (&light, &record, &light_latencies);
            s.spawn(move || {
                let agent = agent();
                while Instant::now() < deadline {
                    let (status, ms) = light(&agent);
                    record("light shiphull lpsp", 200, status, ms);
                    light_latencies.lock().unwrap().push(ms);
                    std::thread::sleep(Duration::from_millis(20));
                }
            });
        }
        {
            let (post, record, hostile_requests, slow_dropped) =
                (&post, &record, &hostile_requests, &slow_dropped);
            let (las_type, las_body, twice_type, twice_body) =
                (&las_type, &las_body, &twice_type, &twice_body);
            let (host, light_body) = (&host, &light_body);
            s.spawn(move || {
                let agent = agent();
                let mut round = 0usize;
                while Instant::now() < deadline {
                    let (status, ms) = post(&agent, "LAS header", las_type, None, las_body);
                    record("227-byte LAS header", 422, status, ms);
                    let (status, ms) = post(&agent, "two clouds", twice_type, None, twice_body);
                    record("form with two cloud parts", 400, status, ms);
                    hostile_requests.fetch_add(2, std::sync::atomic::Ordering::Relaxed);
                    if round.is_multiple_of(4) {
                        count(hostile_requests);
                        if slow_reader(host, light_body, Duration::from_secs(3)) {
                            count(slow_dropped);
                        }
                    }
                    round += 1;
                }
            });
        }
        while Instant::now() < deadline {
            rss.push(rss_mib(pid).unwrap_or(f64::NAN));
            std::thread::sleep(Duration::from_secs(1));
        }
    });
    let elapsed = started.elapsed().as_secs_f64();
    let _ = child.kill();
    let _ = child.wait();
    let mut latencies = latencies.into_inner().unwrap();
    latencies.sort_by(f64::total_cmp);
    let mut light_latencies = light_latencies.into_inner().unwrap();
    light_latencies.sort_by(f64::total_cmp);
    let statuses: Vec<(u16, usize)> = statuses.into_inner().unwrap().into_iter().collect();
    let max_memory = crate::pipeline::memory::parse_size(MAX_MEMORY)? as f64 / (1024.0 * 1024.0);
    Ok(SoakReport {
        seconds: elapsed,
        clients: clients + 4,
        requests: latencies.len(),
        per_second: latencies.len() as f64 / elapsed,
        p50_ms: quantile(&latencies, 0.5),
        p99_ms: quantile(&latencies, 0.99),
        server_errors: statuses
            .iter()
            .filter(|(s, _)| *s >= 500 || *s == 0)
            .map(|x| x.1)
            .sum(),
        statuses,
        unexpected: unexpected
            .into_inner()
            .unwrap()
            .into_iter()
            .map(|((k, e, g), n)| (k, e, g, n))
            .collect(),
        transport_errors: transport.into_inner().unwrap(),
        rss_mib: rss,
        max_memory_mib: max_memory,
        light_unloaded_p99_ms: quantile(&unloaded, 0.99),
        light_p99_ms: quantile(&light_latencies, 0.99),
        light_requests: light_latencies.len(),
        heavy_answered: heavy_answered.into_inner(),
        hostile_requests: hostile_requests.into_inner(),
        slow_readers_dropped: slow_dropped.into_inner(),
    })
}

/// Prints the soak's report.
pub fn print(r: &SoakReport) {
    println!(
        "soak: {:.0} s, {} clients, {} requests, {:.1} requests/s, p50 {:.2} ms, p99 {:.2} ms",
        r.seconds, r.clients, r.requests, r.per_second, r.p50_ms, r.p99_ms
    );
    let statuses: Vec<String> = r
        .statuses
        .iter()
        .map(|(s, n)| format!("{s}: {n}"))
        .collect();
    println!("statuses (0: no answer): {}", statuses.join(", "));
    println!(
        "light (shiphull lpsp): p99 {:.2} ms under load ({} requests) against {:.2} ms alone: {:.1}x; heavy (20k-point pargcn) answered: {}",
        r.light_p99_ms,
        r.light_requests,
        r.light_unloaded_p99_ms,
        r.light_p99_ms / r.light_unloaded_p99_ms,
        r.heavy_answered
    );
    println!(
        "hostile requests: {} (LAS header, two cloud parts, slow readers); slow readers dropped by the server: {}",
        r.hostile_requests, r.slow_readers_dropped
    );
    println!("5xx or no answer: {}", r.server_errors);
    for e in &r.transport_errors {
        println!("no answer: {e}");
    }
    for (kind, expected, got, n) in &r.unexpected {
        println!("unexpected: {kind}: expected {expected}, got {got} ({n} times)");
    }
    let rss = &r.rss_mib;
    if !rss.is_empty() {
        let half = &rss[rss.len() / 2..];
        let max = rss.iter().copied().fold(f64::NAN, f64::max);
        println!(
            "server RSS MiB: first {:.1}, max {max:.1} (--max-memory {:.0}), last {:.1}; second half min {:.1} max {:.1}",
            rss[0],
            r.max_memory_mib,
            rss[rss.len() - 1],
            half.iter().copied().fold(f64::NAN, f64::min),
            half.iter().copied().fold(f64::NAN, f64::max),
        );
        let every = (rss.len() / 10).max(1);
        let samples: Vec<String> = rss
            .iter()
            .enumerate()
            .filter(|(k, _)| k % every == 0)
            .map(|(k, v)| format!("{k}s {v:.0}"))
            .collect();
        println!("RSS over time: {}", samples.join(", "));
    }
}

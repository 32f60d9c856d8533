//! `pargcn bench --soak SECONDS`: the server at saturation for a long while, with valid and
//! invalid requests mixed, to show that it stays up, answers every request with the status
//! it should, and holds its memory flat.
//!
//! The server is a child process (`pargcn serve` on a free loopback port, the embedded model,
//! default flags), so that its resident set is its own; clients are 2·cores + 2 threads, each
//! cycling through [`kinds`] over one keep-alive agent (ureq). Reported: requests/s, p50 and
//! p99 latency, counts by status, every answer whose status was not the expected one (a 5xx
//! among them is a bug), and the server's RSS sampled each second.

use std::io::{BufRead, BufReader};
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
    let pid = child.id();
    let clients = 2 * std::thread::available_parallelism().map_or(2, |n| n.get()) + 2;
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let latencies = Mutex::new(Vec::<f64>::new());
    let statuses = Mutex::new(std::collections::BTreeMap::<u16, usize>::new());
    let unexpected = Mutex::new(std::collections::BTreeMap::<(String, u16, u16), usize>::new());
    let transport = Mutex::new(Vec::<String>::new());
    let mut rss = Vec::new();
    let started = Instant::now();
    std::thread::scope(|s| {
        for c in 0..clients {
            let (kinds, base) = (&kinds, &base);
            let (latencies, statuses, unexpected) = (&latencies, &statuses, &unexpected);
            let transport = &transport;
            s.spawn(move || {
                let agent: ureq::Agent = ureq::Agent::config_builder()
                    .http_status_as_error(false)
                    .timeout_global(Some(Duration::from_secs(120)))
                    .build()
                    .into();
                let url = format!("{base}/v1/parameterize");
                let mut i = c;
                while Instant::now() < deadline {
                    let kind = &kinds[i % kinds.len()];
                    i += 1;
                    let mut request = agent.post(&url).header("Content-Type", kind.content_type);
                    if let Some(e) = kind.encoding {
                        request = request.header("Content-Encoding", e);
                    }
                    let t = Instant::now();
                    let status = match request.send(&kind.body[..]) {
                        Ok(mut answer) => {
                            let _ = answer.body_mut().read_to_vec();
                            answer.status().as_u16()
                        }
                        Err(e) => {
                            let mut seen = transport.lock().unwrap();
                            if seen.len() < 10 {
                                seen.push(format!("{}: {e}", kind.name));
                            }
                            0
                        }
                    };
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    latencies.lock().unwrap().push(ms);
                    *statuses.lock().unwrap().entry(status).or_default() += 1;
                    if status != kind.expected {
                        *unexpected
                            .lock()
                            .unwrap()
                            .entry((kind.name.to_string(), kind.expected, status))
                            .or_default() += 1;
                    }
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
    let q = |p: f64| latencies[((latencies.len().max(1) - 1) as f64 * p).round() as usize];
    let statuses: Vec<(u16, usize)> = statuses.into_inner().unwrap().into_iter().collect();
    Ok(SoakReport {
        seconds: elapsed,
        clients,
        requests: latencies.len(),
        per_second: latencies.len() as f64 / elapsed,
        p50_ms: q(0.5),
        p99_ms: q(0.99),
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
            "server RSS MiB: first {:.1}, max {max:.1}, last {:.1}; second half min {:.1} max {:.1}",
            rss[0],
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

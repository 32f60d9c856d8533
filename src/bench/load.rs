//! `pargcn bench --load`: the HTTP service under load at m = 264 (the ship-hull test cloud),
//! beside the bare library call, so that the server's own cost (HTTP, JSON, queueing, the
//! blocking pool) is visible.
//!
//! The server runs in this process on a free loopback port with the embedded model; clients
//! are threads holding one keep-alive connection each (ureq). For each method: the library's median
//! time of `parameterize_with` called directly, the server's latency with one client (p50,
//! p99; overhead = p50 / library − 1, the two measured in alternation), the pipeline time the server reports for itself, a bare
//! HTTP round trip for scale, and the throughput with as many clients as workers and with
//! twice as many (saturation).
//!
//! lpsp runs twice: in JSON, the answer gzipped (what ureq, like most HTTP clients, asks
//! for), and in protobuf both ways without compression, as a binary client would: the
//! server's own cost is then little more than the round trip.
//!
//! The throughput has its ceiling beside it: as many threads as clients calling the library
//! at once, with no server between. On this project's 2-vCPU machines two single-threaded
//! processes slow each other down (the ship hull's lpsp call, median of 1,000: 1.99 ms
//! alone, 2.96 with a second process beside it; `pargcn` 21.4 → 22–30 ms), which makes
//! twice the single-call rate an ideal that no server reaches there. The server's cost under
//! load is its throughput against that ceiling.

use crate::model::Models;
use crate::pipeline::{Request, parameterize_with};
use crate::service::{ServeArgs, accept_loop, app, state};
use std::time::{Duration, Instant};

/// One method's measurements.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LoadRow {
    pub method: String,
    /// Median ms of the library call.
    pub library_ms: f64,
    /// Median of the pipeline time the server itself reports (`timings_ms.total`).
    pub server_pipeline_ms: f64,
    /// Median ms of a bare HTTP round trip (GET /healthz) on a keep-alive connection.
    pub round_trip_ms: f64,
    /// Server latency with one client, ms.
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// p50 / library − 1.
    pub overhead: f64,
    /// Requests per second with `clients` clients.
    pub throughput: f64,
    /// Requests per second with 2·`clients` clients: at saturation, a request waiting for
    /// every worker, so that none sits idle while its client reads the answer and sends the
    /// next.
    pub saturated_throughput: f64,
    /// Requests per second of `clients` threads calling the library at once: the ceiling of
    /// `throughput` on this machine.
    pub library_throughput: f64,
    pub clients: usize,
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// A client holding one keep-alive connection (ureq's agent pools it), as a CAD plugin would.
struct Client {
    agent: ureq::Agent,
    base: String,
}

impl Client {
    fn new(addr: &str) -> Client {
        Client {
            agent: ureq::Agent::config_builder()
                .http_status_as_error(false)
                .build()
                .into(),
            base: format!("http://{addr}"),
        }
    }

    /// One POST of a request in `wire`'s encoding: (status, body).
    fn post(&self, body: &[u8], wire: Wire) -> Result<(u16, Vec<u8>), String> {
        let request = self.agent.post(format!("{}/v1/parameterize", self.base));
        let request = match wire {
            Wire::Json => request.header("Content-Type", "application/json"),
            // As a binary client would: no gzip, which packed doubles hardly shrink under.
            Wire::Protobuf => request
                .header("Content-Type", "application/protobuf")
                .header("Accept", "application/protobuf")
                .header("Accept-Encoding", "identity"),
        };
        let mut answer = request.send(body).map_err(|e| e.to_string())?;
        let status = answer.status().as_u16();
        let body = answer
            .body_mut()
            .with_config()
            .limit(1 << 30)
            .read_to_vec()
            .map_err(|e| e.to_string())?;
        Ok((status, body))
    }

    /// One GET of `path`: the status.
    fn get(&self, path: &str) -> Result<u16, String> {
        let mut answer = self
            .agent
            .get(format!("{}{path}", self.base))
            .call()
            .map_err(|e| e.to_string())?;
        let _ = answer.body_mut().read_to_vec();
        Ok(answer.status().as_u16())
    }
}

/// How a row's requests and answers travel.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Wire {
    /// JSON both ways, the answer gzipped (ureq asks for it, as most HTTP clients do).
    Json,
    /// Protobuf both ways, uncompressed.
    Protobuf,
}

/// The pipeline time that a server's answer reports (`timings_ms.total`).
fn reported_total(answer: &[u8], wire: Wire) -> Result<f64, String> {
    Ok(match wire {
        Wire::Json => {
            let answer: serde_json::Value =
                serde_json::from_slice(answer).map_err(|e| e.to_string())?;
            answer["timings_ms"]["total"].as_f64().unwrap_or(f64::NAN)
        }
        Wire::Protobuf => {
            use prost::Message;
            let answer = crate::service::proto::v1::ParameterizeResponse::decode(answer)
                .map_err(|e| e.to_string())?;
            answer.timings_ms.map_or(f64::NAN, |t| t.total)
        }
    })
}

/// Runs the load benchmark with `requests` requests per measurement.
pub fn run(case: &std::path::Path, requests: usize) -> Result<Vec<LoadRow>, String> {
    let text = std::fs::read_to_string(case).map_err(|e| format!("{}: {e}", case.display()))?;
    let mut base: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    if let Some(o) = base.as_object_mut() {
        o.remove("correction");
        o.remove("true_uv");
    }
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    let args = ServeArgs {
        addr: "127.0.0.1:0".into(),
        models: None,
        workers: Some(workers),
        queue: 64,
        reload_interval: 0.0,
        drain_seconds: 1.0,
        ..ServeArgs::defaults()
    };
    let shared = state(&args)?;
    shared
        .ready
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .map_err(|e| e.to_string())?;
    let addr = listener
        .local_addr()
        .map_err(|e| e.to_string())?
        .to_string();
    let router = app(shared.clone());
    runtime.spawn(async move {
        // The server's own connection loop; `closing` never turns true here.
        let (closing, _) = tokio::sync::watch::channel(false);
        accept_loop(listener, router, shared, closing).await;
    });
    // The HTTP round trip alone, for scale: GET /healthz on a keep-alive connection.
    let round_trip_ms;
    {
        let client = Client::new(&addr);
        let mut times = Vec::new();
        for _ in 0..200 {
            let t = Instant::now();
            client.get("/healthz")?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        round_trip_ms = quantile(times, 0.5);
    }
    let (models, _) = Models::with_embedded(None, &crate::model::inference_device());

    let mut rows = Vec::new();
    let rows_to_run = [
        ("lpsp", Wire::Json),
        ("lpsp", Wire::Protobuf),
        ("pargcn", Wire::Json),
    ];
    for (method, wire) in rows_to_run {
        base["method"] = method.into();
        let json = base.to_string().into_bytes();
        let request: Request = serde_json::from_slice(&json).map_err(|e| e.to_string())?;
        let body = match wire {
            Wire::Json => json,
            Wire::Protobuf => {
                use prost::Message;
                crate::service::proto::request_to_proto(&request).encode_to_vec()
            }
        };
        let label = match wire {
            Wire::Json => method.to_string(),
            Wire::Protobuf => format!("{method} (protobuf)"),
        };
        for _ in 0..5 {
            parameterize_with(&request, &models).map_err(|e| e.to_string())?;
        }
        let clients = workers;
        let library_throughput = rate(clients, requests, |_| {
            parameterize_with(&request, &models).is_ok()
        });
        let client = Client::new(&addr);
        for _ in 0..5 {
            client.post(&body, wire)?;
        }
        // The library call and the request alternate, so that the overhead compares the two
        // in the same seconds: this machine's speed drifts by half within a minute.
        let mut library = Vec::with_capacity(requests);
        let mut latencies = Vec::with_capacity(requests);
        let mut pipeline = Vec::with_capacity(requests);
        for _ in 0..requests {
            let t = Instant::now();
            let _ = parameterize_with(&request, &models);
            library.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let (status, answer) = client.post(&body, wire)?;
            latencies.push(t.elapsed().as_secs_f64() * 1e3);
            if status != 200 {
                return Err(format!("{label}: the server answered {status}"));
            }
            pipeline.push(reported_total(&answer, wire)?);
        }
        let served = |clients: usize| {
            let pool: Vec<Client> = (0..clients).map(|_| Client::new(&addr)).collect();
            rate(clients, requests, |c| {
                pool[c].post(&body, wire).is_ok_and(|(s, _)| s == 200)
            })
        };
        let throughput = served(clients);
        let saturated_throughput = served(2 * clients);
        let library_ms = quantile(library, 0.5);
        let p50 = quantile(latencies.clone(), 0.5);
        rows.push(LoadRow {
            method: label,
            library_ms,
            server_pipeline_ms: quantile(pipeline, 0.5),
            round_trip_ms,
            p50_ms: p50,
            p99_ms: quantile(latencies, 0.99),
            overhead: p50 / library_ms - 1.0,
            throughput,
            saturated_throughput,
            library_throughput,
            clients,
        });
    }
    runtime.shutdown_timeout(Duration::from_secs(1));
    Ok(rows)
}

/// Requests per second of `threads` threads making `requests` calls between them, thread
/// `c` calling `call(c)` (true: answered).
fn rate(threads: usize, requests: usize, call: impl Fn(usize) -> bool + Sync) -> f64 {
    let t = Instant::now();
    let done: usize = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|c| {
                let call = &call;
                s.spawn(move || (0..requests.div_ceil(threads)).filter(|_| call(c)).count())
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or(0)).sum()
    });
    done as f64 / t.elapsed().as_secs_f64()
}

/// Prints the load table.
pub fn print(rows: &[LoadRow], case: &std::path::Path) {
    println!(
        "HTTP service at m = 264 ({}; bicubic Bézier, post-processing), keep-alive clients on loopback",
        case.display()
    );
    println!(
        "{:>15} {:>12} {:>14} {:>10} {:>10} {:>10} {:>12} {:>12} {:>14} {:>8} {:>13}",
        "method",
        "library ms",
        "server pipe ms",
        "p50 ms",
        "p99 ms",
        "overhead",
        "requests/s",
        "saturated",
        "library req/s",
        "clients",
        "HTTP rtt ms"
    );
    for r in rows {
        println!(
            "{:>15} {:>12.2} {:>14.2} {:>10.2} {:>10.2} {:>9.1}% {:>12.1} {:>12.1} {:>14.1} {:>8} {:>13.3}",
            r.method,
            r.library_ms,
            r.server_pipeline_ms,
            r.p50_ms,
            r.p99_ms,
            100.0 * r.overhead,
            r.throughput,
            r.saturated_throughput,
            r.library_throughput,
            r.clients,
            r.round_trip_ms
        );
    }
}

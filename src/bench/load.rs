//! `pargcn bench --load`: the HTTP service under load at m = 264 (the ship-hull test cloud),
//! beside the bare library call, so that the server's own cost (HTTP, JSON, queueing, the
//! blocking pool) is visible.
//!
//! The server runs in this process on a free loopback port with the embedded model; clients
//! are threads holding one keep-alive connection each. For each method: the library's median
//! time of `parameterize_with` called directly, the server's latency with one client (p50,
//! p99; overhead = p50 / library − 1), the pipeline time the server reports for itself, a bare
//! HTTP round trip for scale, and the throughput with as many clients as workers.

use crate::model::Models;
use crate::pipeline::{Request, parameterize_with};
use crate::service::{ServeArgs, accept_loop, app, state};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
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
    pub clients: usize,
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// One keep-alive POST; returns the status and the body.
fn post(stream: &mut BufReader<TcpStream>, body: &[u8]) -> std::io::Result<(u16, Vec<u8>)> {
    let head = format!(
        "POST /v1/parameterize HTTP/1.1\r\nHost: bench\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    let s = stream.get_mut();
    s.write_all(head.as_bytes())?;
    s.write_all(body)?;
    read_answer(stream)
}

/// Reads one HTTP/1.1 answer with a Content-Length body: (status, body).
fn read_answer(stream: &mut BufReader<TcpStream>) -> std::io::Result<(u16, Vec<u8>)> {
    let mut line = String::new();
    stream.read_line(&mut line)?;
    let status = line
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut length = 0usize;
    loop {
        line.clear();
        stream.read_line(&mut line)?;
        if line == "\r\n" || line.is_empty() {
            break;
        }
        if let Some((k, v)) = line.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                length = v.trim().parse().unwrap_or(0);
            }
        }
    }
    let mut body = vec![0; length];
    stream.read_exact(&mut body)?;
    Ok((status, body))
}

fn connect(addr: &str) -> Result<BufReader<TcpStream>, String> {
    let s = TcpStream::connect(addr).map_err(|e| e.to_string())?;
    let _ = s.set_nodelay(true);
    Ok(BufReader::new(s))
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
    let shared = state(&args);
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
    let router = app(shared);
    let header_timeout = Duration::from_secs_f64(args.header_timeout);
    runtime.spawn(async move {
        // The server's own connection loop; `closing` never turns true here.
        let (closing, _) = tokio::sync::watch::channel(false);
        accept_loop(listener, router, header_timeout, closing).await;
    });
    // The HTTP round trip alone, for scale: GET /healthz on a keep-alive connection.
    let round_trip_ms;
    {
        let mut stream = connect(&addr)?;
        let mut times = Vec::new();
        for _ in 0..200 {
            let t = Instant::now();
            stream
                .get_mut()
                .write_all(b"GET /healthz HTTP/1.1\r\nHost: bench\r\n\r\n")
                .map_err(|e| e.to_string())?;
            read_answer(&mut stream).map_err(|e| e.to_string())?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
        round_trip_ms = quantile(times, 0.5);
    }
    let (models, _) = Models::with_embedded(None, &crate::model::inference_device());

    let mut rows = Vec::new();
    for method in ["lpsp", "pargcn"] {
        base["method"] = method.into();
        let body = base.to_string().into_bytes();
        let request: Request = serde_json::from_slice(&body).map_err(|e| e.to_string())?;
        for _ in 0..5 {
            parameterize_with(&request, &models).map_err(|e| e.to_string())?;
        }
        let library: Vec<f64> = (0..requests)
            .map(|_| {
                let t = Instant::now();
                let _ = parameterize_with(&request, &models);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        let mut stream = connect(&addr)?;
        for _ in 0..5 {
            post(&mut stream, &body).map_err(|e| e.to_string())?;
        }
        let mut latencies = Vec::with_capacity(requests);
        let mut pipeline = Vec::with_capacity(requests);
        for _ in 0..requests {
            let t = Instant::now();
            let (status, answer) = post(&mut stream, &body).map_err(|e| e.to_string())?;
            latencies.push(t.elapsed().as_secs_f64() * 1e3);
            if status != 200 {
                return Err(format!("{method}: the server answered {status}"));
            }
            let answer: serde_json::Value =
                serde_json::from_slice(&answer).map_err(|e| e.to_string())?;
            pipeline.push(answer["timings_ms"]["total"].as_f64().unwrap_or(f64::NAN));
        }
        let clients = workers;
        let t = Instant::now();
        let done: usize = std::thread::scope(|s| {
            let handles: Vec<_> = (0..clients)
                .map(|_| {
                    let (addr, body) = (&addr, &body);
                    s.spawn(move || {
                        let Ok(mut stream) = connect(addr) else {
                            return 0;
                        };
                        (0..requests.div_ceil(clients))
                            .filter(|_| post(&mut stream, body).is_ok_and(|(s, _)| s == 200))
                            .count()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap_or(0)).sum()
        });
        let throughput = done as f64 / t.elapsed().as_secs_f64();
        let library_ms = quantile(library, 0.5);
        let p50 = quantile(latencies.clone(), 0.5);
        rows.push(LoadRow {
            method: method.into(),
            library_ms,
            server_pipeline_ms: quantile(pipeline, 0.5),
            round_trip_ms,
            p50_ms: p50,
            p99_ms: quantile(latencies, 0.99),
            overhead: p50 / library_ms - 1.0,
            throughput,
            clients,
        });
    }
    runtime.shutdown_timeout(Duration::from_secs(1));
    Ok(rows)
}

/// Prints the load table.
pub fn print(rows: &[LoadRow], case: &std::path::Path) {
    println!(
        "HTTP service at m = 264 ({}; bicubic Bézier, post-processing), keep-alive clients on loopback",
        case.display()
    );
    println!(
        "{:>8} {:>12} {:>14} {:>10} {:>10} {:>10} {:>12} {:>8} {:>13}",
        "method",
        "library ms",
        "server pipe ms",
        "p50 ms",
        "p99 ms",
        "overhead",
        "requests/s",
        "clients",
        "HTTP rtt ms"
    );
    for r in rows {
        println!(
            "{:>8} {:>12.2} {:>14.2} {:>10.2} {:>10.2} {:>9.1}% {:>12.1} {:>8} {:>13.3}",
            r.method,
            r.library_ms,
            r.server_pipeline_ms,
            r.p50_ms,
            r.p99_ms,
            100.0 * r.overhead,
            r.throughput,
            r.clients,
            r.round_trip_ms
        );
    }
}

//! `pargcn serve`: the HTTP service of DESIGN §5 (axum on tokio).
//!
//! - [`handlers`]: the endpoints; a parameterization is one call of the pipeline on the
//!   bounded [`state::WorkPool`] (at most `--workers` at once, `--queue` more waiting, 503
//!   with Retry-After beyond that, 504 after `--timeout`).
//! - [`state::Registry`]: the embedded default model plus every checkpoint under `--models`,
//!   reloaded on SIGHUP and when the directory changes (polled every `--reload-interval`);
//!   each new set is fully loaded and verified before it is swapped in, requests in flight
//!   keep the set they started with, and a broken checkpoint keeps its old version serving.
//! - [`problem`]: every error as application/problem+json.
//! - [`metrics`]: Prometheus text at `/metrics`.
//! - [`viewer`]: the web viewer at `/` and the example clouds of `/v1/examples`
//!   ([`examples`]).
//!
//! Shutdown (SIGTERM or Ctrl-C): readiness turns 503, the listener stops accepting, requests
//! in flight finish within `--drain-seconds`, then the process exits.
//!
//! The service knows the pipeline only through [`crate::pipeline`] and the models only through
//! [`crate::model::Models`]: nothing here computes a weight.

pub mod auth;
pub mod connection;
pub mod examples;
pub mod handlers;
pub mod metrics;
pub mod problem;
pub mod proto;
pub mod state;
pub mod viewer;

use axum::Router;
use axum::extract::{MatchedPath, Request, State};
use axum::http::HeaderValue;
use axum::middleware::Next;
use axum::response::Response;
use axum::routing::{get, post};
use state::{AppState, Limits, Registry, WorkPool};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tracing::Instrument;

#[derive(clap::Args, Debug, Clone)]
pub struct ServeArgs {
    /// Address to listen on (port 0: any free port; the bound address is printed).
    #[arg(long, env = "PARGCN_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Directory of models (`<name>/<version>/model.json` + `model.mpk`), served beside the
    /// embedded default and reloaded when it changes.
    #[arg(long, env = "PARGCN_MODELS")]
    pub models: Option<PathBuf>,
    /// The default model (`name@version`), for requests that name none. Without it, the
    /// `DEFAULT` file of --models names it, else the embedded model is the default: a new
    /// version in --models is served when named, and is the default only once promoted.
    #[arg(long, env = "PARGCN_DEFAULT_MODEL")]
    pub default_model: Option<String>,
    /// Parameterizations running at once (default: the number of cores).
    #[arg(long, env = "PARGCN_WORKERS")]
    pub workers: Option<usize>,
    /// Parameterizations waiting for a worker; more are refused with 503.
    #[arg(long, env = "PARGCN_QUEUE", default_value_t = 32)]
    pub queue: usize,
    /// Time limit of one parameterization, queueing included, seconds (then 504).
    #[arg(long, env = "PARGCN_TIMEOUT", default_value_t = 60.0)]
    pub timeout: f64,
    /// Largest request body, bytes (then 413).
    #[arg(long, env = "PARGCN_MAX_BODY_BYTES", default_value_t = 64 * 1024 * 1024)]
    pub max_body_bytes: usize,
    /// Most points in one cloud (then 413).
    #[arg(long, env = "PARGCN_MAX_POINTS", default_value_t = 1_000_000)]
    pub max_points: usize,
    /// How often to look for changed checkpoints, seconds (0: only on SIGHUP).
    #[arg(long, env = "PARGCN_RELOAD_INTERVAL", default_value_t = 2.0)]
    pub reload_interval: f64,
    /// How long shutdown waits for requests in flight, seconds.
    #[arg(long, env = "PARGCN_DRAIN_SECONDS", default_value_t = 30.0)]
    pub drain_seconds: f64,
    /// How long a client may take to send a request's headers, seconds (then the connection
    /// is closed); also how long an idle keep-alive connection stays open.
    #[arg(long, env = "PARGCN_HEADER_TIMEOUT", default_value_t = 10.0)]
    pub header_timeout: f64,
    /// The most memory one request may need (bytes, or with K/M/G/T), checked against its
    /// estimated peak before the work starts (then 413); the requests running at once share
    /// it (one that does not fit beside the others waits). Default: half the memory of the
    /// machine or container.
    #[arg(long, env = "PARGCN_MAX_MEMORY", value_parser = crate::pipeline::memory::parse_size)]
    pub max_memory: Option<u64>,
    /// How long a client may take to send a request's body, seconds (then 408).
    #[arg(long, env = "PARGCN_BODY_TIMEOUT", default_value_t = 60.0)]
    pub body_timeout: f64,
    /// The most work one request may need, seconds of one core as the server estimates it
    /// from its points, edges, fit and corrections (`pipeline::work`); above it the request is
    /// refused up front with 413 `work-limit`, saying what would fit. Off by default.
    #[arg(long, env = "PARGCN_MAX_WORK")]
    pub max_work: Option<f64>,
    /// Refuse LAZ point files (415) instead of decompressing them (in a child process, since
    /// `laz` can overflow its stack on a corrupt stream: docs/performance.md, "The reader fuzz
    /// campaign"), for a server that takes no LAZ at all.
    #[arg(long, env = "PARGCN_REFUSE_LAZ")]
    pub refuse_laz: bool,
    /// How long a write of an answer may wait for the client to read, seconds: a client that
    /// reads nothing for this long is dropped, and its answer's memory freed.
    #[arg(long, env = "PARGCN_WRITE_TIMEOUT", default_value_t = 30.0)]
    pub write_timeout: f64,
    /// A file of API keys, one a line: `/v1/parameterize` and `/v1/models` then answer 401
    /// without `Authorization: Bearer <key>` of one of them. Reloaded when the file changes and
    /// on SIGHUP. Off by default.
    #[arg(long, env = "PARGCN_API_KEYS")]
    pub api_keys: Option<PathBuf>,
    /// Serve `/metrics` on this address only (say, one on the cluster's internal network),
    /// not beside the API.
    #[arg(long, env = "PARGCN_METRICS_ADDR")]
    pub metrics_addr: Option<String>,
    /// Connections one client address may hold open at once; more are answered 503 and
    /// closed. With --api-keys, also the requests one key may have in flight (then 429).
    #[arg(long, env = "PARGCN_MAX_CONNECTIONS_PER_CLIENT", default_value_t = 64)]
    pub max_connections_per_client: usize,
}

impl ServeArgs {
    /// The server's defaults, as `pargcn serve` with no flags (and no PARGCN_* variables
    /// set) would have them.
    pub fn defaults() -> ServeArgs {
        #[derive(clap::Parser)]
        struct Serve {
            #[command(flatten)]
            args: ServeArgs,
        }
        <Serve as clap::Parser>::parse_from(["serve"]).args
    }
}

/// The router over `state` (also used by tests in-process).
pub fn app(state: Arc<AppState>) -> Router {
    // What --api-keys guards: the work and the model registry.
    let guarded = Router::new()
        .route("/v1/parameterize", post(handlers::parameterize))
        .route("/v1/models", get(handlers::models))
        .route("/v1/models/{name}", get(handlers::model))
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            require_key,
        ));
    let mut router = Router::new()
        .merge(guarded)
        .route("/healthz", get(handlers::healthz))
        .route("/readyz", get(handlers::readyz))
        .route("/openapi.yaml", get(handlers::openapi))
        .route("/", get(viewer::index))
        .route("/viewer/{*path}", get(viewer::asset))
        .route("/v1/examples", get(viewer::example_list))
        .route("/v1/examples/{name}", get(viewer::example));
    if !state.metrics_elsewhere {
        router = router.route("/metrics", get(handlers::metrics));
    }
    router
        .fallback(handlers::not_found)
        .method_not_allowed_fallback(handlers::method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(state.clone(), observe))
        // gzip at its fastest level: on answers of floats it compresses almost as far as the
        // default level (m = 264: 5.9 against 5.7 KB of 13 KB) in well under half the time,
        // and at the default level deflate took about a fifth of the server's CPU per lpsp
        // request at m = 264 (`pargcn bench --load`, perf).
        .layer(
            tower_http::compression::CompressionLayer::new()
                .gzip(true)
                .quality(tower_http::CompressionLevel::Fastest),
        )
        .with_state(state)
}

/// The router of `--metrics-addr`: `/metrics` alone.
pub fn metrics_app(state: Arc<AppState>) -> Router {
    Router::new()
        .route("/metrics", get(handlers::metrics))
        .fallback(handlers::not_found)
        .with_state(state)
}

/// With `--api-keys`, a request without one of the keys is a 401 (and one over its key's
/// share of requests in flight a 429) before anything else reads it.
async fn require_key(State(state): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    let Some(keys) = &state.api_keys else {
        return next.run(request).await;
    };
    match keys.admit(request.headers()) {
        Ok(slot) => {
            // The slot is held until the answer's body is dropped: its last frame taken, or
            // its connection gone; a slow download counts against its key.
            use http_body_util::BodyExt;
            next.run(request).await.map(|body| {
                axum::body::Body::new(body.map_frame(move |frame| {
                    let _ = &slot;
                    frame
                }))
            })
        }
        Err(problem) => {
            let mut response = axum::response::IntoResponse::into_response(problem);
            if response.status() == axum::http::StatusCode::UNAUTHORIZED {
                response.headers_mut().insert(
                    axum::http::header::WWW_AUTHENTICATE,
                    HeaderValue::from_static("Bearer realm=\"pargcn\""),
                );
            }
            response
        }
    }
}

static REQUEST_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Request id (the caller's `x-request-id`, else a new one), a tracing span around the
/// request, the id echoed in the response, and the request counted and timed by route.
async fn observe(State(state): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    let started = Instant::now();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map_or("unmatched".to_string(), |p| p.as_str().to_string());
    let id = request
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .filter(|v| !v.is_empty() && v.len() <= 200)
        .map(str::to_string)
        .unwrap_or_else(|| {
            format!(
                "{:x}-{:x}",
                std::process::id(),
                REQUEST_COUNTER.fetch_add(1, Ordering::Relaxed)
            )
        });
    let span = tracing::info_span!("request", id = %id, method = %request.method(), route = %route);
    let mut answered = Answered {
        state: &state,
        route,
        started,
        status: None,
        span: span.clone(),
    };
    let mut response = next.run(request).instrument(span).await;
    answered.status = Some(response.status().as_u16());
    if let Ok(v) = HeaderValue::from_str(&id) {
        response.headers_mut().insert("x-request-id", v);
    }
    response
}

/// Counts and times a request when it ends, answered or not: a request whose client went
/// away before the answer is counted with status 499 (nginx's "client closed request").
struct Answered<'a> {
    state: &'a AppState,
    route: String,
    started: Instant,
    status: Option<u16>,
    span: tracing::Span,
}

impl Drop for Answered<'_> {
    fn drop(&mut self) {
        let seconds = self.started.elapsed().as_secs_f64();
        let status = self.status.unwrap_or(CLIENT_CLOSED_REQUEST);
        self.state.metrics.request(&self.route, status, seconds);
        self.span.in_scope(|| match self.status {
            Some(_) => tracing::info!(status, ms = seconds * 1e3, "answered"),
            None => tracing::info!(ms = seconds * 1e3, "client went away; work cancelled"),
        });
    }
}

/// The status counted for a request whose client disconnected first.
pub const CLIENT_CLOSED_REQUEST: u16 = 499;

/// Half the memory of the machine or container (4 GiB where it cannot be read).
pub fn default_max_memory() -> u64 {
    crate::pipeline::memory::available().map_or(4 << 30, |m| m / 2)
}

/// Builds the shared state: loads the models and the API keys, sizes the pool. An
/// `--api-keys` file that cannot be read, or holds no key, is an error: a server meant to be
/// closed must not start open.
pub fn state(args: &ServeArgs) -> Result<Arc<AppState>, String> {
    let api_keys = match &args.api_keys {
        Some(path) => Some(auth::ApiKeys::load(path, args.max_connections_per_client)?),
        None => None,
    };
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let registry = Registry::new(args.models.clone(), args.default_model.clone());
    let state = Arc::new(AppState {
        registry,
        pool: WorkPool::new(
            workers,
            args.queue,
            Duration::from_secs_f64(args.timeout.max(0.001)),
        ),
        metrics: Default::default(),
        limits: Limits {
            max_body_bytes: args.max_body_bytes,
            max_points: args.max_points,
            body_timeout: Duration::from_secs_f64(args.body_timeout.max(0.001)),
            connections: connection::ConnectionLimits {
                header_timeout: Duration::from_secs_f64(args.header_timeout.max(0.001)),
                write_timeout: Duration::from_secs_f64(args.write_timeout.max(0.001)),
                per_client: args.max_connections_per_client.max(1),
            },
            max_work: args.max_work.filter(|w| *w > 0.0),
            refuse_laz: args.refuse_laz,
            memory: Arc::new(crate::pipeline::memory::Budget::new(
                args.max_memory.unwrap_or_else(default_max_memory),
            )),
        },
        api_keys,
        metrics_elsewhere: args.metrics_addr.is_some(),
        ready: Default::default(),
    });
    update_model_gauges(&state);
    Ok(state)
}

fn update_model_gauges(state: &AppState) {
    let m = &state.metrics;
    m.models_loaded
        .set(state.registry.models().entries.len() as i64);
    m.models_broken.set(state.registry.broken().len() as i64);
}

/// Reloads the registry off the executor and updates the gauges.
async fn reload(state: &Arc<AppState>, why: &str) {
    tracing::info!(why, "reloading models");
    let s = state.clone();
    let result = tokio::task::spawn_blocking(move || s.registry.reload()).await;
    state
        .metrics
        .reload(matches!(result, Ok((_, ref broken)) if broken.is_empty()));
    update_model_gauges(state);
}

/// Reload triggers: SIGHUP, and a change of the model directory.
fn spawn_reloaders(state: Arc<AppState>, interval: f64) {
    #[cfg(unix)]
    {
        let state = state.clone();
        tokio::spawn(async move {
            use tokio::signal::unix::{SignalKind, signal};
            let Ok(mut hup) = signal(SignalKind::hangup()) else {
                return;
            };
            while hup.recv().await.is_some() {
                reload(&state, "SIGHUP").await;
                if let Some(keys) = &state.api_keys {
                    keys.reload(true);
                }
            }
        });
    }
    if interval > 0.0 {
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs_f64(interval));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                let s = state.clone();
                let changed = tokio::task::spawn_blocking(move || s.registry.changed())
                    .await
                    .unwrap_or(false);
                if changed {
                    reload(&state, "model directory changed").await;
                }
                if let Some(keys) = &state.api_keys {
                    keys.reload(false);
                }
            }
        });
    }
}

/// Resolves on SIGTERM or Ctrl-C.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// Accepts connections until `closing` turns true, each served by hyper's HTTP/1 with a
/// header read timeout (axum::serve sets no timer, so a client sending its headers one byte a
/// minute held its connection forever) and a write timeout ([`connection::WriteTimeout`]), at
/// most `--max-connections-per-client` from one address at once. On `closing`, every
/// connection finishes the request it is on and closes.
pub async fn accept_loop(
    listener: tokio::net::TcpListener,
    router: Router,
    state: Arc<AppState>,
    closing: tokio::sync::watch::Sender<bool>,
) {
    let limits = state.limits.connections.clone();
    let clients = connection::Clients::default();
    let mut stop = closing.subscribe();
    loop {
        let (stream, peer) = tokio::select! {
            _ = async { let _ = stop.wait_for(|c| *c).await; } => return,
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors, say: keep serving the connections there are.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let Some(admitted) = clients.admit(peer.ip(), limits.per_client) else {
            state.metrics.refused_connections.inc();
            tracing::warn!(%peer, cap = limits.per_client, "connection refused: the client holds its cap");
            let answer = connection::refusal(limits.per_client);
            tokio::spawn(async move {
                use tokio::io::{AsyncReadExt, AsyncWriteExt};
                let mut stream = stream;
                // The answer, then the client's request read and dropped (a little of it, for
                // a second at most): closing with unread bytes would reset the connection
                // before the client reads why.
                let refuse = async {
                    stream.write_all(&answer).await?;
                    stream.shutdown().await?;
                    let mut sink = [0u8; 4096];
                    let mut left: usize = 64 * 1024;
                    while left > 0 {
                        let n = stream.read(&mut sink).await?;
                        if n == 0 {
                            break;
                        }
                        left = left.saturating_sub(n);
                    }
                    Ok::<_, std::io::Error>(())
                };
                let _ = tokio::time::timeout(Duration::from_secs(1), refuse).await;
            });
            continue;
        };
        let service = hyper_util::service::TowerToHyperService::new(router.clone());
        let mut stop = closing.subscribe();
        let stream = connection::WriteTimeout::new(stream, limits.write_timeout, &state.metrics);
        let header_timeout = limits.header_timeout;
        tokio::spawn(async move {
            let _admitted = admitted;
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(hyper_util::rt::TokioTimer::new())
                .header_read_timeout(header_timeout);
            let conn = builder.serve_connection(hyper_util::rt::TokioIo::new(stream), service);
            let mut conn = std::pin::pin!(conn);
            let result = tokio::select! {
                result = conn.as_mut() => result,
                _ = async { let _ = stop.wait_for(|c| *c).await; } => {
                    conn.as_mut().graceful_shutdown();
                    conn.await
                }
            };
            if let Err(e) = result {
                tracing::debug!(%peer, error = %e, "connection ended");
            }
            drop(stop);
        });
    }
}

/// After the drain bound, how long aborted requests have to send their 503.
const ABORT_GRACE: Duration = Duration::from_secs(2);

/// Runs the server until SIGTERM or Ctrl-C.
pub fn main(args: &ServeArgs) -> Result<(), String> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("starting the runtime: {e}"))?;
    runtime.block_on(serve(args))
}

async fn serve(args: &ServeArgs) -> Result<(), String> {
    let addr: SocketAddr = args
        .addr
        .parse()
        .map_err(|e| format!("--addr {}: {e}", args.addr))?;
    let state = state(args)?;
    let mut metrics_bound = None;
    if let Some(metrics_addr) = &args.metrics_addr {
        let metrics_addr: SocketAddr = metrics_addr
            .parse()
            .map_err(|e| format!("--metrics-addr {metrics_addr}: {e}"))?;
        let listener = tokio::net::TcpListener::bind(metrics_addr)
            .await
            .map_err(|e| format!("binding {metrics_addr}: {e}"))?;
        let bound = listener
            .local_addr()
            .map_err(|e| format!("reading the metrics address: {e}"))?;
        metrics_bound = Some(bound);
        let router = metrics_app(state.clone());
        tokio::spawn(async move {
            let _ = axum::serve(listener, router).await;
        });
    }
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| format!("binding {addr}: {e}"))?;
    let local = listener
        .local_addr()
        .map_err(|e| format!("reading the bound address: {e}"))?;
    spawn_reloaders(state.clone(), args.reload_interval);
    state.ready.store(true, Ordering::Relaxed);
    // The first line on stdout says where to connect (tests and scripts read it).
    println!("pargcn listening on http://{local}");
    if let Some(bound) = metrics_bound {
        // The log, not stdout: whoever reads the first line may close stdout after it.
        tracing::info!(%bound, "metrics listening");
    }
    tracing::info!(%local, models = ?state.registry.models().names(), "listening");

    let (closing, _) = tokio::sync::watch::channel(false);
    let router = app(state.clone());
    let accept = accept_loop(listener, router, state.clone(), closing.clone());
    let server = async {
        shutdown_signal().await;
        state.ready.store(false, Ordering::Relaxed);
        state.pool.close();
        closing.send_replace(true);
        tracing::info!(
            "shutting down: no new connections, queued work refused, finishing work in flight"
        );
    };
    let drain = Duration::from_secs_f64(args.drain_seconds.max(0.0));
    tokio::select! {
        _ = accept => {}
        _ = server => {}
    }
    // Every connection task holds a receiver: they are all gone when the last one closes.
    let connections_closed = closing.closed();
    let bound = async {
        tokio::time::sleep(drain).await;
        // Work still running is cancelled; its requests answer 503, and get a moment to go out.
        tracing::warn!(
            seconds = drain.as_secs_f64(),
            "drain bound reached; aborting work in flight"
        );
        state.pool.abort();
        tokio::time::sleep(ABORT_GRACE).await;
    };
    tokio::select! {
        _ = connections_closed => {}
        _ = bound => tracing::warn!("exiting with connections still open"),
    }
    tracing::info!("stopped");
    Ok(())
}

/// `pargcn healthcheck`: GET /healthz on `addr` over plain TCP (no curl in distroless
/// images); success when the answer is 200 within `timeout`.
pub fn healthcheck(addr: &str, timeout: Duration) -> Result<(), String> {
    let target: SocketAddr = addr.parse().map_err(|e| format!("--addr {addr}: {e}"))?;
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(timeout))
        .build()
        .into();
    let answer = agent
        .get(&format!("http://{target}/healthz"))
        .call()
        .map_err(|e| format!("GET http://{target}/healthz: {e}"))?;
    match answer.status().as_u16() {
        200 => Ok(()),
        status => Err(format!("GET /healthz answered {status}")),
    }
}

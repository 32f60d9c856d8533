//! What the handlers share: the model registry (swapped whole on reload, so a request keeps
//! the set it started with), the bounded work pool, the metrics and the readiness flag.

use super::metrics::Metrics;
use super::problem::Problem;
use crate::cancel::{Cancel, CancelOnDrop};
use crate::model::Models;
use axum::http::StatusCode;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, SystemTime};
use tokio::sync::Semaphore;

/// A checkpoint directory that failed to load at the last reload.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BrokenModel {
    pub path: String,
    pub error: String,
}

/// The models, reloaded from `dir` on demand.
pub struct Registry {
    dir: Option<PathBuf>,
    /// `--default-model`: the default, over the directory's DEFAULT file.
    default_model: Option<String>,
    current: RwLock<Arc<Models>>,
    broken: RwLock<Vec<BrokenModel>>,
    /// The directory's fingerprint at the last reload (to reload only on a change).
    fingerprint: Mutex<Vec<(PathBuf, u64, SystemTime)>>,
    /// Serializes reloads.
    reloading: Mutex<()>,
}

impl Registry {
    /// Loads the embedded default model and every checkpoint under `dir`; `default_model`
    /// (`name@version`) is the default, over `dir`'s DEFAULT file.
    pub fn new(dir: Option<PathBuf>, default_model: Option<String>) -> Registry {
        let registry = Registry {
            dir,
            default_model,
            current: RwLock::new(Arc::new(Models::default())),
            broken: RwLock::new(Vec::new()),
            fingerprint: Mutex::new(Vec::new()),
            reloading: Mutex::new(()),
        };
        registry.reload();
        registry
    }

    /// The models now serving.
    pub fn models(&self) -> Arc<Models> {
        self.current
            .read()
            .map(|m| m.clone())
            .unwrap_or_else(|e| e.into_inner().clone())
    }

    pub fn broken(&self) -> Vec<BrokenModel> {
        self.broken.read().map(|b| b.clone()).unwrap_or_default()
    }

    /// The model files under the directory with their sizes and modification times.
    fn scan(&self) -> Vec<(PathBuf, u64, SystemTime)> {
        let Some(dir) = &self.dir else {
            return Vec::new();
        };
        let mut out = Vec::new();
        let file = dir.join(crate::model::registry::DEFAULT_FILE);
        if let Ok(m) = std::fs::metadata(&file) {
            out.push((
                file,
                m.len(),
                m.modified().unwrap_or(SystemTime::UNIX_EPOCH),
            ));
        }
        for d in crate::model::registry::checkpoint_dirs(dir) {
            for f in ["model.json", "model.mpk"] {
                let p = d.join(f);
                let (len, time) = std::fs::metadata(&p)
                    .map(|m| (m.len(), m.modified().unwrap_or(SystemTime::UNIX_EPOCH)))
                    .unwrap_or((0, SystemTime::UNIX_EPOCH));
                out.push((p, len, time));
            }
        }
        out
    }

    /// Whether the directory changed since the last reload.
    pub fn changed(&self) -> bool {
        let now = self.scan();
        self.fingerprint.lock().map(|f| *f != now).unwrap_or(true)
    }

    /// Loads the next set (every checkpoint verified before the swap; a broken one keeps its
    /// previous version) and swaps it in. Returns (models loaded, directories broken).
    pub fn reload(&self) -> (usize, Vec<BrokenModel>) {
        let _guard = self.reloading.lock();
        let fingerprint = self.scan();
        let previous = self.models();
        let (mut models, mut broken) = Models::reload(
            self.dir.as_deref(),
            &previous,
            &crate::model::inference_device(),
        );
        if let Some(spec) = &self.default_model
            && let Err(e) = models.pin(spec, std::path::Path::new("--default-model"))
        {
            broken.push((PathBuf::from("--default-model"), e));
        }
        let broken: Vec<BrokenModel> = broken
            .into_iter()
            .map(|(path, e)| {
                tracing::error!(path = %path.display(), error = %e, "model not loaded");
                BrokenModel {
                    path: path.display().to_string(),
                    error: e.to_string(),
                }
            })
            .collect();
        let count = models.entries.len();
        tracing::info!(models = ?models.names(), broken = broken.len(), "model registry loaded");
        if let Ok(mut c) = self.current.write() {
            *c = Arc::new(models);
        }
        if let Ok(mut b) = self.broken.write() {
            *b = broken.clone();
        }
        if let Ok(mut f) = self.fingerprint.lock() {
            *f = fingerprint;
        }
        (count, broken)
    }
}

/// Why a job gave no value.
enum JobEnd {
    /// Shutdown began while it waited for a worker.
    Closing,
    /// It panicked, or its worker went away; the reason is logged.
    Failed(String),
}

/// At most `workers` parameterizations run at once, at most `queue` more wait; the rest are
/// refused at once. Light requests (`Request::is_light`: milliseconds of work on one thread)
/// have a lane of their own, with as many permits and as long a queue again: they never wait
/// behind heavy fits, which hold their workers for seconds to minutes.
///
/// Each job gets a [`Cancel`] token, set when its time limit passes (the worker is free again
/// at the pipeline's next check, not when the job would have ended), when the request future is
/// dropped (the client went away), and, through the pool's own token, when shutdown's drain
/// bound passes. [`WorkPool::close`] turns every waiting and later job into a 503.
pub struct WorkPool {
    heavy: Lane,
    light: Lane,
    /// Long-lived worker threads (rayon's, which spin briefly before sleeping) rather than
    /// tokio's spawn_blocking: `pargcn bench --kernels` times one or two m = 264 requests at once from tokio tasks at
    /// 1.00–1.12× spawn_blocking's speed (30–40 % was once measured under the load bench and
    /// not since). `None` falls back to spawn_blocking.
    threads: Option<rayon::ThreadPool>,
    pub timeout: Duration,
    /// The parent of every job's token: set to abort the jobs still running at shutdown.
    abort: Cancel,
    closing: tokio::sync::watch::Sender<bool>,
}

/// The permits of one kind of job: those running, and those running or waiting.
struct Lane {
    running: Arc<Semaphore>,
    admitted: Arc<Semaphore>,
}

impl Lane {
    fn new(workers: usize, queue: usize) -> Lane {
        Lane {
            running: Arc::new(Semaphore::new(workers.max(1))),
            admitted: Arc::new(Semaphore::new(workers.max(1) + queue)),
        }
    }
}

impl WorkPool {
    pub fn new(workers: usize, queue: usize, timeout: Duration) -> WorkPool {
        WorkPool {
            heavy: Lane::new(workers, queue),
            light: Lane::new(workers, queue),
            threads: rayon::ThreadPoolBuilder::new()
                .num_threads(workers.max(1))
                .thread_name(|i| format!("pargcn-worker-{i}"))
                .start_handler(|_| lower_priority())
                .build()
                .ok(),
            timeout,
            abort: Cancel::new(),
            closing: tokio::sync::watch::Sender::new(false),
        }
    }

    /// Shutdown begins: jobs waiting for a worker, and any new one, are answered 503.
    pub fn close(&self) {
        self.closing.send_replace(true);
    }

    /// Shutdown's drain bound passed: running jobs stop at their next check (and answer 503).
    pub fn abort(&self) {
        self.abort.cancel();
    }

    /// Runs `f` on a worker thread once a worker of its lane is free: 503 at once if the
    /// lane's queue is full or the pool is closing, 504 if the answer is not ready within the
    /// time limit (queueing included). A panic in `f` is a 500, and the server stays up.
    ///
    /// A `light` job (the caller's word, `Request::is_light`) runs in the light lane, inline
    /// on the task's own tokio worker inside `block_in_place`, which hands that worker's other
    /// tasks to another thread. It skips the two cross-thread handoffs (to the pool, and the
    /// answer back): 0.22–0.29 ms of the ship hull's lpsp request over real TCP, two server
    /// processes of either kind with one client alternating between them (docs/performance.md, "The
    /// server path and the small cloud"). At most `workers` light jobs run at once, beside at
    /// most `workers` heavy ones: a light job costs milliseconds, so the cores it shares with
    /// the heavy ones delay those by as much. No timer can fire while it runs, so its token
    /// carries the deadline ([`Cancel::until`]): past the time limit it stops at the
    /// pipeline's next check and answers 504. A client that goes away is noticed only once it
    /// ends.
    pub async fn run<T: Send + 'static>(
        &self,
        metrics: &Metrics,
        light: bool,
        f: impl FnOnce(Cancel) -> T + Send + 'static,
    ) -> Result<T, Problem> {
        let mut closing = self.closing.subscribe();
        if *closing.borrow() {
            return Err(Problem::shutting_down());
        }
        let lane = if light { &self.light } else { &self.heavy };
        let Ok(admission) = lane.admitted.clone().try_acquire_owned() else {
            metrics.rejected.inc();
            return Err(Problem::overloaded(1));
        };
        let token = Cancel::child_of(&self.abort);
        // block_in_place needs tokio's multi-threaded scheduler (tests may drive the router
        // from a current-thread one).
        let inline_here = light
            && tokio::runtime::Handle::current().runtime_flavor()
                == tokio::runtime::RuntimeFlavor::MultiThread;
        if inline_here {
            let started = std::time::Instant::now();
            let permit = match lane.running.clone().try_acquire_owned() {
                Ok(permit) => permit,
                Err(_) => {
                    let wait = async {
                        tokio::select! {
                            biased;
                            _ = closing.wait_for(|c| *c) => Err(Problem::shutting_down()),
                            permit = lane.running.clone().acquire_owned() => {
                                permit.map_err(|_| failed("the light lane closed"))
                            }
                        }
                    };
                    match tokio::time::timeout(self.timeout, wait).await {
                        Ok(permit) => permit?,
                        Err(_) => return Err(self.timed_out(metrics)),
                    }
                }
            };
            let job_token = token.until(started + self.timeout);
            let outcome = tokio::task::block_in_place(move || {
                let _held = (admission, permit);
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(job_token)))
            });
            return match outcome {
                Ok(value) if started.elapsed() < self.timeout => Ok(value),
                Ok(_) => Err(self.timed_out(metrics)),
                Err(_) => Err(failed("panicked")),
            };
        }
        // Dropped with this future: a client that goes away cancels its job.
        let mut on_drop = CancelOnDrop(Some(token.clone()));
        let running = lane.running.clone();
        let threads = self.threads.as_ref();
        let job_token = token.clone();
        let job = async move {
            let permit = tokio::select! {
                biased;
                _ = closing.wait_for(|c| *c) => return Err(JobEnd::Closing),
                permit = running.acquire_owned() => permit,
            };
            let work = move || {
                let _held = (admission, permit);
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(job_token)))
                    .map_err(|_| JobEnd::Failed("panicked".into()))
            };
            match threads {
                Some(pool) => {
                    let (tx, rx) = tokio::sync::oneshot::channel();
                    pool.spawn(move || {
                        let _ = tx.send(work());
                    });
                    rx.await
                        .unwrap_or_else(|_| Err(JobEnd::Failed("worker dropped the job".into())))
                }
                None => tokio::task::spawn_blocking(work)
                    .await
                    .unwrap_or_else(|e| Err(JobEnd::Failed(e.to_string()))),
            }
        };
        let outcome = tokio::time::timeout(self.timeout, job).await;
        on_drop.0 = None;
        match outcome {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(JobEnd::Closing)) => Err(Problem::shutting_down()),
            Ok(Err(JobEnd::Failed(join))) => Err(failed(&join)),
            Err(_) => {
                token.cancel();
                Err(self.timed_out(metrics))
            }
        }
    }

    /// The 504 of a job past the time limit, counted.
    fn timed_out(&self, metrics: &Metrics) -> Problem {
        metrics.timeouts.inc();
        Problem::new(
            StatusCode::GATEWAY_TIMEOUT,
            "timeout",
            "Time limit exceeded",
            format!(
                "no answer within {:.1} s; send a smaller cloud or raise the server's --timeout",
                self.timeout.as_secs_f64()
            ),
        )
    }
}

/// How much lower than the executor's threads the heavy lane's workers run (a nice value).
pub const HEAVY_NICE: i32 = 10;

/// Lowers the calling thread's priority by [`HEAVY_NICE`]: the heavy lane's workers (and the
/// rayon work their jobs spawn, which stays on their pool) then give the cores to the light
/// lane's requests, which run on the executor's threads, whenever both want them. Without it,
/// light requests shared the cores evenly with the heavy fits' threads (`pargcn bench --soak`:
/// the light p99 below). Where it cannot be set the worker keeps its priority.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    {
        let tid = rustix::thread::gettid();
        let now = rustix::process::getpriority_process(Some(tid)).unwrap_or(0);
        if let Err(e) = rustix::process::setpriority_process(Some(tid), now + HEAVY_NICE) {
            tracing::debug!(error = %e, "the heavy lane's worker keeps its priority");
        }
    }
}

/// The 500 of a job that panicked or lost its worker; the reason goes to the log only.
fn failed(reason: &str) -> Problem {
    tracing::error!(error = %reason, "parameterization failed");
    Problem::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "internal",
        "Internal error",
        "the parameterization failed unexpectedly; the server logged it",
    )
}

/// The limits a request must respect.
#[derive(Debug, Clone)]
pub struct Limits {
    pub max_body_bytes: usize,
    pub max_points: usize,
    /// The longest a request's body may take to arrive (then 408).
    pub body_timeout: Duration,
    /// `--refuse-laz`: LAZ point files are answered 415 instead of decompressed.
    pub refuse_laz: bool,
    /// `--max-work`: the most work one request may need, seconds of one core.
    pub max_work: Option<f64>,
    /// What one connection and one client may hold.
    pub connections: super::connection::ConnectionLimits,
    /// The memory the requests running at once share, and the most one may need (then 413).
    pub memory: Arc<crate::pipeline::memory::Budget>,
}

/// Everything the handlers share.
pub struct AppState {
    pub registry: Registry,
    pub pool: WorkPool,
    pub metrics: Metrics,
    pub limits: Limits,
    /// `--api-keys`: the keys `/v1/parameterize` and `/v1/models` require (`None`: open).
    pub api_keys: Option<super::auth::ApiKeys>,
    /// `--metrics-addr` is set: `/metrics` is served there, not beside the API.
    pub metrics_elsewhere: bool,
    /// False before start-up finishes and once shutdown begins.
    pub ready: AtomicBool,
}

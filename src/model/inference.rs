//! The network as a weight rule: from a cloud and its radius graph to λ on every edge, in
//! the graph's edge order, through the one `Pargcn::forward` that training uses too.

use super::checkpoint::Checkpoint;
use super::line_graph::{LineGraph, incidence};
use super::line_graph_ops::runs_natively;
use super::pargcn::{edge_feature_rows, edge_features};
use crate::geometry::{Cloud, RadiusGraph, Weights};
use burn::tensor::{Tensor, TensorData};

/// The network's weights for `cloud` on `graph` (inference: running BatchNorm statistics, no
/// autodiff), as f64 rows of the parameter system.
pub fn network_weights(checkpoint: &Checkpoint, cloud: &Cloud, graph: &RadiusGraph) -> Weights {
    network_weights_until(checkpoint, cloud, graph, &|| false)
        .expect("a forward that is never stopped finishes")
}

/// [`network_weights`], giving up (`None`) when `stop` says so between two layers.
pub fn network_weights_until(
    checkpoint: &Checkpoint,
    cloud: &Cloud,
    graph: &RadiusGraph,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<Weights> {
    let device = &checkpoint.device;
    if runs_natively(device) {
        return frozen_weights_until(checkpoint, cloud, graph, stop);
    }
    burn_weights_until(checkpoint, cloud, graph, stop)
}

/// [`network_weights_until`] through burn's forward (the training graph), on any backend.
pub fn burn_weights_until(
    checkpoint: &Checkpoint,
    cloud: &Cloud,
    graph: &RadiusGraph,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<Weights> {
    let device = &checkpoint.device;
    let line_graph = LineGraph::of(cloud, graph, device);
    let features = edge_features(&cloud.points, &line_graph.edges, device);
    let prior = checkpoint
        .info
        .prior
        .logits(cloud, graph, checkpoint.info.prior_floor)
        .map(|p| {
            let e = p.len();
            Tensor::<1>::from_data(TensorData::new(p, [e]), device)
        });
    let lambda = on_network_threads(line_graph.len(), || {
        checkpoint
            .model
            .forward_with_prior_until(&line_graph, features, prior, stop)
    });
    lambda.map(|l| Weights::on_graph(graph, to_f64(l)))
}

/// [`network_weights_until`] through the frozen CPU forward of [`super::frozen`].
pub fn frozen_weights_until(
    checkpoint: &Checkpoint,
    cloud: &Cloud,
    graph: &RadiusGraph,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<Weights> {
    let edges = LineGraph::edges_of(cloud, graph);
    let (incidence, _) = incidence(cloud.len(), &edges);
    let features = edge_feature_rows(&cloud.points, &edges);
    let frozen = checkpoint.frozen();
    let logits = on_network_threads(edges.len(), || frozen.logits(&incidence, features, stop));
    drop(incidence);
    let mut logits = logits?;
    let prior = checkpoint
        .info
        .prior
        .logits(cloud, graph, checkpoint.info.prior_floor);
    if let Some(prior) = prior {
        logits.iter_mut().zip(prior).for_each(|(l, p)| *l += p);
    }
    let lambda = segment_softmax(&logits, &edges, cloud.len());
    Some(Weights::on_graph(graph, lambda))
}

/// Softmax of `logits` over the edges sharing a tail (each interior point's outgoing edges),
/// the segment maximum subtracted: [`super::pargcn::segment_softmax`] on the host.
fn segment_softmax(logits: &[f32], edges: &[(u32, u32)], points: usize) -> Vec<f64> {
    let mut max = vec![f32::NEG_INFINITY; points];
    for (&l, &(i, _)) in logits.iter().zip(edges) {
        let m = &mut max[i as usize];
        *m = m.max(l);
    }
    let exp: Vec<f64> = logits
        .iter()
        .zip(edges)
        .map(|(&l, &(i, _))| f64::from(l - max[i as usize]).exp())
        .collect();
    let mut sum = vec![0f64; points];
    for (&x, &(i, _)) in exp.iter().zip(edges) {
        sum[i as usize] += x;
    }
    exp.iter()
        .zip(edges)
        .map(|(&x, &(i, _))| x / sum[i as usize])
        .collect()
}

/// The network's f32 weights as the f64 values the geometry and the loss work in.
pub fn to_f64(lambda: Tensor<1>) -> Vec<f64> {
    lambda
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap_or_default()
        .into_iter()
        .map(f64::from)
        .collect()
}

/// Up to this many edges a network job that runs beside another runs on one thread.
pub const SINGLE_THREAD_EDGES: usize = 200_000;

/// Parameterizations running now in this process ([`Job`]).
static RUNNING: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// One parameterization in progress, counted while it lives, so that
/// [`on_network_threads`] knows whether the network has the cores to itself. The pipeline
/// holds one for its whole run, not only the network's part: a job in its solve still keeps
/// a core busy.
pub struct Job(());

impl Job {
    pub fn start() -> Job {
        RUNNING.fetch_add(1, std::sync::atomic::Ordering::AcqRel);
        Job(())
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        RUNNING.fetch_sub(1, std::sync::atomic::Ordering::AcqRel);
    }
}

/// Runs `f` (network work on `edges` edges) on the threads that suit it. A large job, or one
/// with the process to itself (at most one [`Job`], its own), uses the whole current pool:
/// `pargcn bench --kernels` measured the frozen forward 1.2× faster on two threads than on one
/// at 8k edges, 1.7× at 82k. A small job beside another keeps to one thread: two
/// requests on two cores then each keep a core instead of splitting every small op across
/// both, and the server's throughput is that of one thread per worker. Against the older rule
/// (one thread for every job under the edge limit), `pargcn bench --server` on the ship hull,
/// five interleaved rounds, medians: library 31.3 → 21.6 ms, p50 33.6 → 25.7 ms, p99 45.7 →
/// 37.9 ms, 40 requests/s with two clients either way (41.6 before, 40.2 after, within noise).
///
/// A caller that is itself a rayon worker (the server's work pool, whose workers each run
/// one request) stays on its own pool: the pool's other threads are busy with the jobs beside
/// it and take a share of this one's splits only while they wait on their own. Sending the
/// work to a one-thread pool instead left the calling worker waiting in rayon's cross-pool
/// latch, which looks for work and yields before it sleeps, and on two cores that took CPU
/// from the job next to it. The ship hull's `pargcn` with two clients, three interleaved
/// rounds: 41.9–48.4 → 52.4–56.3 requests/s against a `pargcn serve` process, 44.4–48.5 →
/// 48.1–55.1 in `pargcn bench --server`, whose ceiling (two threads calling the library at
/// once) read 53.9–57.9.
///
/// Any other caller checks out a one-thread pool of its own from a free list, so that small
/// requests run side by side instead of queueing on one thread; the list grows to the
/// largest number of concurrent callers and no further.
pub fn on_network_threads<T: Send>(edges: usize, f: impl FnOnce() -> T + Send) -> T {
    static FREE: std::sync::Mutex<Vec<rayon::ThreadPool>> = std::sync::Mutex::new(Vec::new());
    if edges > SINGLE_THREAD_EDGES
        || RUNNING.load(std::sync::atomic::Ordering::Acquire) <= 1
        || rayon::current_thread_index().is_some()
    {
        return f();
    }
    let pool = FREE
        .lock()
        .ok()
        .and_then(|mut free| free.pop())
        .or_else(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok());
    match pool {
        Some(pool) => {
            let out = pool.install(f);
            if let Ok(mut free) = FREE.lock() {
                free.push(pool);
            }
            out
        }
        None => f(),
    }
}

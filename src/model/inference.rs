//! The network as a weight rule: from a cloud and its radius graph to λ on every edge, in
//! the graph's edge order, through the one `Pargcn::forward` that training uses too.

use super::checkpoint::Checkpoint;
use super::line_graph::LineGraph;
use super::pargcn::edge_features;
use crate::geometry::{Cloud, RadiusGraph, Weights};

/// The network's weights for `cloud` on `graph` (inference: running BatchNorm statistics, no
/// autodiff), as f64 rows of the parameter system.
pub fn network_weights(checkpoint: &Checkpoint, cloud: &Cloud, graph: &RadiusGraph) -> Weights {
    let device = &checkpoint.device;
    let line_graph = LineGraph::of(cloud, graph, device);
    let features = edge_features(&cloud.points, &line_graph.edges, device);
    let lambda = on_network_threads(line_graph.len(), || {
        checkpoint.model.forward(&line_graph, features)
    });
    let values: Vec<f64> = lambda
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap_or_default()
        .into_iter()
        .map(f64::from)
        .collect();
    Weights::on_graph(graph, values)
}

/// Up to this many edges the network runs on one thread.
pub const SINGLE_THREAD_EDGES: usize = 200_000;

/// Runs `f` (network work on `edges` edges) on a one-thread rayon pool for small graphs: burn's
/// flex backend splits every small op across threads, and the wake-ups cost more than they
/// save (measured at m = 264, ~8k edges: forward 59 → 48 ms, forward + backward 204 → 155 ms;
/// at 82k edges no difference). Larger graphs use the global pool.
pub fn on_network_threads<T: Send>(edges: usize, f: impl FnOnce() -> T + Send) -> T {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok());
    match pool {
        Some(pool) if edges <= SINGLE_THREAD_EDGES => pool.install(f),
        _ => f(),
    }
}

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

/// Up to this many edges the network runs on one thread.
pub const SINGLE_THREAD_EDGES: usize = 200_000;

/// Runs `f` (network work on `edges` edges) on a one-thread rayon pool for small graphs: burn's
/// flex backend splits every small op across threads, and the wake-ups cost more than they
/// save (measured at m = 264, ~8k edges: forward 59 → 48 ms, forward + backward 204 → 155 ms;
/// at 82k edges no difference). Larger graphs use the global pool.
///
/// Each concurrent caller (a server worker, say) checks out a pool of its own from a free
/// list, so that small requests run side by side instead of queueing on one thread; the list
/// grows to the largest number of concurrent callers and no further.
pub fn on_network_threads<T: Send>(edges: usize, f: impl FnOnce() -> T + Send) -> T {
    static FREE: std::sync::Mutex<Vec<rayon::ThreadPool>> = std::sync::Mutex::new(Vec::new());
    if edges > SINGLE_THREAD_EDGES {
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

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
    let lambda = checkpoint.model.forward(&line_graph, features);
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

//! The directed line graph of the radius graph, never built (DESIGN §2).
//!
//! One line-graph vertex per edge e = (i, j); an arc (i, j) → (j, k) for every edge (j, k).
//! With A that adjacency and W = A + Aᵀ (directions dropped; a backtracking pair keeps weight
//! 2), the scaled normalized Laplacian with λ_max = 2 is L̂ = −D^-½ W D^-½, D = diag(W·1).
//! W factors through the original graph:
//!
//! - (A X)[(i, j)] = Σ_{(j, k)} X[(j, k)] = S_out[j], S_out[v] = Σ of X over edges leaving v;
//! - (Aᵀ X)[(i, j)] = Σ_{(h, i)} X[(h, i)] = S_in[i], S_in[v] = Σ of X over edges entering v;
//!
//! so W X is two scatter-adds onto the m points and two gathers back, O(|E|·F), and the degree
//! of (i, j) is outdeg(j) + indeg(i). A vertex of degree 0 gets D^-½ = 0.
//!
//! L̂ = −G∘S through the point pairs of [`super::line_graph_ops`]: S sums D^-½X onto the
//! points by tail and by head, G gathers back. On flex both are native kernels; on other
//! backends they are composed here from burn's select-assign and select (the reference the
//! kernels are tested against).

use super::line_graph_ops::{Incidence, LineGraphMap, line_graph_map, runs_natively};
use crate::geometry::{Cloud, RadiusGraph};
use burn::tensor::{Device, IndexingUpdateOp, Int, Tensor, TensorData};
use std::sync::Arc;

/// The radius graph's edges as tensors, with the line graph's normalization.
#[derive(Debug, Clone)]
pub struct LineGraph {
    /// Number of points m (scatter targets).
    pub points: usize,
    /// Tail i of each edge, [E], as a row of the point matrices: points are numbered
    /// breadth-first (see [`breadth_first_labels`]), not by their global index.
    pub src: Tensor<1, Int>,
    /// Head j of each edge, [E], numbered like `src`.
    pub dst: Tensor<1, Int>,
    /// D^-½ of each line-graph vertex, [E, 1].
    pub deg_inv_sqrt: Tensor<2>,
    /// The edge list on the host with global point indices, for building tensors of the same
    /// order (the edge features).
    pub edges: Vec<(u32, u32)>,
    /// The incidence the native kernels walk.
    pub incidence: Arc<Incidence>,
    /// Whether the maps run as native kernels (flex) or composed from burn ops.
    pub native: bool,
}

impl LineGraph {
    /// The line graph of the directed edges `edges` = (i, j) over `points` points.
    pub fn new(points: usize, edges: Vec<(u32, u32)>, device: &Device) -> LineGraph {
        let (incidence, relabeled) = incidence(points, &edges);
        let e = edges.len();
        let src: Vec<i64> = relabeled.iter().map(|&(i, _)| i as i64).collect();
        let dst: Vec<i64> = relabeled.iter().map(|&(_, j)| j as i64).collect();
        let scale = incidence.scale().to_vec();
        LineGraph {
            points,
            src: Tensor::from_data(TensorData::new(src, [e]), device),
            dst: Tensor::from_data(TensorData::new(dst, [e]), device),
            deg_inv_sqrt: Tensor::from_data(TensorData::new(scale, [e, 1]), device),
            edges,
            incidence: Arc::new(incidence),
            native: runs_natively(device),
        }
    }

    /// The directed edges (interior point, neighbour) of a radius graph in the graph's edge
    /// order, global point indices: the line graph's vertices.
    pub fn edges_of(cloud: &Cloud, graph: &RadiusGraph) -> Vec<(u32, u32)> {
        cloud
            .interior
            .iter()
            .enumerate()
            .flat_map(|(k, &i)| graph.neighbours(k).iter().map(move |&j| (i, j)))
            .collect()
    }

    /// The line graph of a radius graph: edges (interior point, neighbour) in the graph's
    /// edge order, so that the network's output is indexed like [`RadiusGraph::targets`].
    pub fn of(cloud: &Cloud, graph: &RadiusGraph, device: &Device) -> LineGraph {
        LineGraph::new(cloud.len(), LineGraph::edges_of(cloud, graph), device)
    }

    /// The number of line-graph vertices |E|.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether the graph has no edges.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// Uses the native kernels (`true`, the default on flex) or the composed burn ops.
    pub fn with_native(mut self, native: bool) -> LineGraph {
        self.native = native && runs_natively(&self.src.device());
        self
    }

    /// S: [E, F] → [2m, F], the point pair [Σ_{tail=v} D^-½X; Σ_{head=v} D^-½X].
    pub fn scatter(&self, x: Tensor<2>) -> Tensor<2> {
        if self.native {
            return line_graph_map(x, &self.incidence, LineGraphMap::Scatter, false);
        }
        let [_, f] = x.dims();
        let scaled = x * self.deg_inv_sqrt.clone();
        let zeros = Tensor::<2>::zeros([self.points, f], &scaled.device());
        let by_tail =
            zeros
                .clone()
                .select_assign(0, self.src.clone(), scaled.clone(), IndexingUpdateOp::Add);
        let by_head = zeros.select_assign(0, self.dst.clone(), scaled, IndexingUpdateOp::Add);
        Tensor::cat(vec![by_tail, by_head], 0)
    }

    /// G: [2m, F] → [E, F], D^-½ (P[head] + Q[tail]) for the point pair C = [P; Q].
    pub fn gather(&self, c: Tensor<2>) -> Tensor<2> {
        if self.native {
            return line_graph_map(c, &self.incidence, LineGraphMap::Gather, false);
        }
        let [_, f] = c.dims();
        let m = self.points;
        let p = c.clone().slice([0..m, 0..f]);
        let q = c.slice([m..2 * m, 0..f]);
        (p.select(0, self.dst.clone()) + q.select(0, self.src.clone())) * self.deg_inv_sqrt.clone()
    }

    /// O = −S∘G: [2m, F] → [2m, F], the Laplacian carried over to point pairs
    /// (L̂ G C = G O C).
    pub fn point_laplacian(&self, c: Tensor<2>) -> Tensor<2> {
        if self.native {
            return line_graph_map(c, &self.incidence, LineGraphMap::PointLaplacian, false);
        }
        self.scatter(self.gather(c)).neg()
    }

    /// L̂ X = −G S X, X of shape [E, F].
    pub fn laplacian(&self, x: Tensor<2>) -> Tensor<2> {
        self.gather(self.scatter(x)).neg()
    }
}

/// The incidence of the line graph of `edges` over `points` points with its normalization
/// d_e = (outdeg(j) + indeg(i))^-½ (0 for a vertex of degree 0), the points numbered
/// breadth-first; also the relabeled edges.
pub fn incidence(points: usize, edges: &[(u32, u32)]) -> (Incidence, Vec<(u32, u32)>) {
    let mut outdeg = vec![0u32; points];
    let mut indeg = vec![0u32; points];
    for &(i, j) in edges {
        outdeg[i as usize] += 1;
        indeg[j as usize] += 1;
    }
    let scale: Vec<f32> = edges
        .iter()
        .map(|&(i, j)| {
            let d = outdeg[j as usize] + indeg[i as usize];
            if d == 0 { 0.0 } else { 1.0 / (d as f32).sqrt() }
        })
        .collect();
    let label = breadth_first_labels(points, edges);
    let relabeled: Vec<(u32, u32)> = edges
        .iter()
        .map(|&(i, j)| (label[i as usize], label[j as usize]))
        .collect();
    (Incidence::new(points, &relabeled, scale), relabeled)
}

/// A breadth-first numbering of the points over the (undirected) edges: neighbours get nearby
/// labels, so the kernels' reads of point rows mostly hit cache where input order is random
/// (synthetic clouds, many scans). The network is equivariant to the numbering; only the
/// rows of its internal point matrices move.
pub fn breadth_first_labels(points: usize, edges: &[(u32, u32)]) -> Vec<u32> {
    let mut start = vec![0usize; points + 1];
    for &(i, j) in edges {
        start[i as usize + 1] += 1;
        start[j as usize + 1] += 1;
    }
    for v in 0..points {
        start[v + 1] += start[v];
    }
    let mut next = start.clone();
    let mut adjacent = vec![0u32; 2 * edges.len()];
    for &(i, j) in edges {
        adjacent[next[i as usize]] = j;
        next[i as usize] += 1;
        adjacent[next[j as usize]] = i;
        next[j as usize] += 1;
    }
    let mut label = vec![u32::MAX; points];
    let mut queue = Vec::with_capacity(points);
    let mut head = 0;
    for root in 0..points {
        if label[root] != u32::MAX {
            continue;
        }
        label[root] = queue.len() as u32;
        queue.push(root as u32);
        while head < queue.len() {
            let v = queue[head] as usize;
            head += 1;
            for &w in &adjacent[start[v]..start[v + 1]] {
                if label[w as usize] == u32::MAX {
                    label[w as usize] = queue.len() as u32;
                    queue.push(w);
                }
            }
        }
    }
    label
}

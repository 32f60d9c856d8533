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

use crate::geometry::{Cloud, RadiusGraph};
use burn::tensor::{Device, IndexingUpdateOp, Int, Tensor, TensorData};

/// The radius graph's edges as tensors, with the line graph's normalization.
#[derive(Debug, Clone)]
pub struct LineGraph {
    /// Number of points m (scatter targets).
    pub points: usize,
    /// Tail i of each edge (global point index), [E].
    pub src: Tensor<1, Int>,
    /// Head j of each edge, [E].
    pub dst: Tensor<1, Int>,
    /// D^-½ of each line-graph vertex, [E, 1].
    pub deg_inv_sqrt: Tensor<2>,
    /// The edge list on the host, for building tensors of the same order.
    pub edges: Vec<(u32, u32)>,
}

impl LineGraph {
    /// The line graph of the directed edges `edges` = (i, j) over `points` points.
    pub fn new(points: usize, edges: Vec<(u32, u32)>, device: &Device) -> LineGraph {
        let mut outdeg = vec![0u32; points];
        let mut indeg = vec![0u32; points];
        for &(i, j) in &edges {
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
        let e = edges.len();
        let src: Vec<i64> = edges.iter().map(|&(i, _)| i as i64).collect();
        let dst: Vec<i64> = edges.iter().map(|&(_, j)| j as i64).collect();
        LineGraph {
            points,
            src: Tensor::from_data(TensorData::new(src, [e]), device),
            dst: Tensor::from_data(TensorData::new(dst, [e]), device),
            deg_inv_sqrt: Tensor::from_data(TensorData::new(scale, [e, 1]), device),
            edges,
        }
    }

    /// The line graph of a radius graph: edges (interior point, neighbour) in the graph's
    /// edge order, so that the network's output is indexed like [`RadiusGraph::targets`].
    pub fn of(cloud: &Cloud, graph: &RadiusGraph, device: &Device) -> LineGraph {
        let edges = cloud
            .interior
            .iter()
            .enumerate()
            .flat_map(|(k, &i)| graph.neighbours(k).iter().map(move |&j| (i, j)))
            .collect();
        LineGraph::new(cloud.len(), edges, device)
    }

    /// The number of line-graph vertices |E|.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether the graph has no edges.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    /// W X for X of shape [E, F]: two scatter-adds and two gathers.
    pub fn adjacency(&self, x: Tensor<2>) -> Tensor<2> {
        let [_, f] = x.dims();
        let device = x.device();
        let zeros = Tensor::<2>::zeros([self.points, f], &device);
        let s_out =
            zeros
                .clone()
                .select_assign(0, self.src.clone(), x.clone(), IndexingUpdateOp::Add);
        let s_in = zeros.select_assign(0, self.dst.clone(), x, IndexingUpdateOp::Add);
        s_out.select(0, self.dst.clone()) + s_in.select(0, self.src.clone())
    }

    /// L̂ X = −D^-½ W D^-½ X, X of shape [E, F].
    pub fn laplacian(&self, x: Tensor<2>) -> Tensor<2> {
        let scaled = x * self.deg_inv_sqrt.clone();
        (self.adjacency(scaled) * self.deg_inv_sqrt.clone()).neg()
    }
}

//! The PARGCN network (DESIGN §2): edge features e_ij = [p_i, p_i − p_j] on the line graph,
//! four Chebyshev convolutions 6 → 64 → 64 → 64 → 64 with ReLU and K = 2d + 1, the
//! concatenation of the input and the four outputs (262 columns), an MLP
//! 262 → 64 (BatchNorm, ReLU) → 1, and a softmax over each interior point's outgoing edges.
//! For d = 2 that is 80,641 learnable parameters, the paper's figure.
//!
//! On large clouds the first MLP layer is applied block by block to the input and to each
//! layer's output as soon as it exists, so the 262-wide concatenation is never held and each
//! activation can be dropped when the next layer has consumed it; small clouds concatenate
//! (one GEMM is faster than five, and the memory does not matter there).

use super::cheb_conv::{ChebConv, ChebConvConfig};
use super::line_graph::LineGraph;
use burn::config::Config;
use burn::module::Module;
use burn::nn::{BatchNorm, BatchNormConfig, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, IndexingUpdateOp, Tensor, TensorData};

/// The network's shape; saved beside every checkpoint.
#[derive(Config, Debug)]
pub struct PargcnConfig {
    /// The training degree d; the convolutions use K = 2d + 1 terms.
    #[config(default = 2)]
    pub degree: usize,
    /// Input features per edge.
    #[config(default = 6)]
    pub features: usize,
    /// Width of every convolution and of the hidden MLP layer.
    #[config(default = 64)]
    pub hidden: usize,
    /// Number of Chebyshev convolutions.
    #[config(default = 4)]
    pub layers: usize,
}

/// Below this many floats (E × 262) the first MLP layer multiplies one concatenation; above
/// it the blocks are multiplied as they come, so large clouds never hold the 262-wide matrix.
pub const STACK_LIMIT: usize = 16 << 20;

/// The PARGCN model.
#[derive(Module, Debug)]
pub struct Pargcn {
    pub convs: Vec<ChebConv>,
    /// 262 → 64, applied block by block.
    pub mlp_in: Linear,
    pub norm: BatchNorm,
    pub mlp_out: Linear,
}

impl PargcnConfig {
    /// Chebyshev terms K = 2d + 1.
    pub fn cheb_k(&self) -> usize {
        2 * self.degree + 1
    }

    /// Width of the concatenation: input plus every layer's output.
    pub fn concat_width(&self) -> usize {
        self.features + self.layers * self.hidden
    }

    pub fn init(&self, device: &Device) -> Pargcn {
        let k = self.cheb_k();
        let convs = (0..self.layers)
            .map(|l| {
                let d_in = if l == 0 { self.features } else { self.hidden };
                ChebConvConfig::new(d_in, self.hidden, k).init(device)
            })
            .collect();
        Pargcn {
            convs,
            mlp_in: LinearConfig::new(self.concat_width(), self.hidden).init(device),
            norm: BatchNormConfig::new(self.hidden).init(device),
            mlp_out: LinearConfig::new(self.hidden, 1).init(device),
        }
    }
}

impl Pargcn {
    /// The number of learned parameters, the paper's count: burn's `num_params` also counts
    /// the BatchNorm running mean and variance, which are statistics, not learned.
    pub fn parameter_count(&self) -> usize {
        let running = 2 * self.norm.gamma.shape().num_elements();
        self.num_params() - running
    }

    /// The weight logits, one per edge, before the softmax.
    ///
    /// # Shapes
    /// - `features`: [E, 6]
    /// - output: [E]
    pub fn logits(&self, graph: &LineGraph, features: Tensor<2>) -> Tensor<1> {
        self.logits_until(graph, features, &|| false)
            .expect("a forward that is never stopped finishes")
    }

    /// [`Pargcn::logits`], giving up (`None`) when `stop` says so between two convolutions of
    /// a large cloud (the server's cancellation; a small cloud's whole pass takes milliseconds).
    pub fn logits_until(
        &self,
        graph: &LineGraph,
        features: Tensor<2>,
        stop: &dyn Fn() -> bool,
    ) -> Option<Tensor<1>> {
        let [width, _] = self.mlp_in.weight.dims();
        if features.dims()[0] * width <= STACK_LIMIT {
            Some(self.logits_stacked(graph, features))
        } else {
            self.logits_blockwise_until(graph, features, stop)
        }
    }

    /// [`Pargcn::logits`] for small clouds: one [E, 262] concatenation and one GEMM.
    pub fn logits_stacked(&self, graph: &LineGraph, features: Tensor<2>) -> Tensor<1> {
        let mut blocks = vec![features.clone()];
        let mut h = features;
        for conv in &self.convs {
            h = relu(conv.forward(graph, h));
            blocks.push(h.clone());
        }
        let z = Tensor::cat(blocks, 1).matmul(self.mlp_in.weight.val());
        self.head(z)
    }

    /// [`Pargcn::logits`] for large clouds: each block multiplied by its rows of the first MLP
    /// weight as soon as it exists, so the 262-wide matrix is never held.
    pub fn logits_blockwise(&self, graph: &LineGraph, features: Tensor<2>) -> Tensor<1> {
        self.logits_blockwise_until(graph, features, &|| false)
            .expect("a forward that is never stopped finishes")
    }

    fn logits_blockwise_until(
        &self,
        graph: &LineGraph,
        features: Tensor<2>,
        stop: &dyn Fn() -> bool,
    ) -> Option<Tensor<1>> {
        let weight = self.mlp_in.weight.val();
        let [width, hidden] = weight.dims();
        let mut offset = features.dims()[1];
        let mut z = features
            .clone()
            .matmul(weight.clone().slice([0..offset, 0..hidden]));
        let mut h = features;
        for conv in &self.convs {
            if stop() {
                return None;
            }
            h = relu(conv.forward(graph, h));
            let f = h.dims()[1];
            z = z + h
                .clone()
                .matmul(weight.clone().slice([offset..offset + f, 0..hidden]));
            offset += f;
        }
        debug_assert_eq!(offset, width);
        Some(self.head(z))
    }

    /// Bias of the first MLP layer, BatchNorm, ReLU, the output layer: [E, 64] → [E].
    fn head(&self, z: Tensor<2>) -> Tensor<1> {
        let z = match &self.mlp_in.bias {
            Some(bias) => z + bias.val().unsqueeze_dim(0),
            None => z,
        };
        let z = relu(self.norm.forward(z));
        self.mlp_out.forward(z).squeeze_dim(1)
    }

    /// The parameterization weights λ_ij, one per edge, positive and summing to 1 over each
    /// interior point's outgoing edges.
    ///
    /// # Shapes
    /// - `features`: [E, 6]
    /// - output: [E]
    pub fn forward(&self, graph: &LineGraph, features: Tensor<2>) -> Tensor<1> {
        segment_softmax(self.logits(graph, features), graph)
    }

    /// [`Pargcn::forward`] with `prior` logits added before the softmax (one per edge;
    /// see [`Prior`]), or exactly `forward` without.
    pub fn forward_with_prior(
        &self,
        graph: &LineGraph,
        features: Tensor<2>,
        prior: Option<Tensor<1>>,
    ) -> Tensor<1> {
        self.forward_with_prior_until(graph, features, prior, &|| false)
            .expect("a forward that is never stopped finishes")
    }

    /// [`Pargcn::forward_with_prior`], giving up as [`Pargcn::logits_until`] does.
    pub fn forward_with_prior_until(
        &self,
        graph: &LineGraph,
        features: Tensor<2>,
        prior: Option<Tensor<1>>,
        stop: &dyn Fn() -> bool,
    ) -> Option<Tensor<1>> {
        let logits = self.logits_until(graph, features, stop)?;
        let logits = match prior {
            Some(p) => logits + p,
            None => logits,
        };
        Some(segment_softmax(logits, graph))
    }

    /// This model with a zero output layer: its logits are 0 everywhere, so with a prior it
    /// starts exactly at the prior's weights (the starting point of training with one).
    pub fn with_zero_output(mut self) -> Pargcn {
        let weight = self.mlp_out.weight.val();
        self.mlp_out.weight = burn::module::Param::from_tensor(weight.zeros_like());
        if let Some(bias) = self.mlp_out.bias.take() {
            self.mlp_out.bias = Some(burn::module::Param::from_tensor(bias.val().zeros_like()));
        }
        self
    }
}

/// Logits added to the network's before the softmax, fixed by the checkpoint.
///
/// - `None`: the paper's network; λ = softmax(network).
/// - `Lpsp`: a learned correction of the closed-form LPSP weights,
///   λ = softmax(network + ln(λ_lpsp + [`PRIOR_FLOOR`])), λ_lpsp = 0 off the LPSP ring. With a
///   zero output layer this is LPSP (to 1e-6 relative: the floor keeps every edge's logit
///   finite); training can only move it where the loss says so. The network, its features
///   and its parameter count are unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Prior {
    #[default]
    None,
    Lpsp,
}

/// The default weight floor ε of the LPSP prior's logarithm ln(λ_lpsp + ε): small enough that
/// the untrained model is LPSP to 1e-6 relative. A larger floor gives the edges off the LPSP
/// ring weight (and gradient) from the start.
pub const PRIOR_FLOOR: f64 = 1e-6;

impl Prior {
    /// The prior's logits on the edges of `graph` (edge order) with weight floor `floor`, or
    /// `None` for no prior.
    pub fn logits(
        self,
        cloud: &crate::geometry::Cloud,
        graph: &crate::geometry::RadiusGraph,
        floor: f64,
    ) -> Option<Vec<f32>> {
        match self {
            Prior::None => None,
            Prior::Lpsp => {
                let w = crate::geometry::Weights::compute(
                    crate::geometry::WeightMethod::Lpsp,
                    cloud,
                    graph,
                );
                Some(
                    w.onto_graph(graph)
                        .into_iter()
                        .map(|x| (x + floor).ln() as f32)
                        .collect(),
                )
            }
        }
    }
}

/// Softmax of `logits` over the edges sharing a tail i (each interior point's outgoing edges).
/// The segment maximum is subtracted for stability; it carries no gradient (softmax is
/// invariant to it).
pub fn segment_softmax(logits: Tensor<1>, graph: &LineGraph) -> Tensor<1> {
    let device = logits.device();
    let floor = Tensor::<1>::full([graph.points], -1e30f32, &device);
    let max = floor.select_assign(
        0,
        graph.src.clone(),
        logits.clone().detach(),
        IndexingUpdateOp::Max,
    );
    let shifted = logits - max.select(0, graph.src.clone());
    let e = shifted.exp();
    let sums = Tensor::<1>::zeros([graph.points], &device).select_assign(
        0,
        graph.src.clone(),
        e.clone(),
        IndexingUpdateOp::Add,
    );
    e / sums.select(0, graph.src.clone())
}

/// The edge features e_ij = [p_i, p_i − p_j] (unit-cube frame, f32) of `edges`.
///
/// # Shapes
/// - output: [E, 6]
pub fn edge_features(points: &[[f64; 3]], edges: &[(u32, u32)], device: &Device) -> Tensor<2> {
    let data = edge_feature_rows(points, edges);
    Tensor::from_data(TensorData::new(data, [edges.len(), 6]), device)
}

/// [`edge_features`] on the host: E rows of 6, row-major.
pub fn edge_feature_rows(points: &[[f64; 3]], edges: &[(u32, u32)]) -> Vec<f32> {
    let mut data = Vec::with_capacity(edges.len() * 6);
    for &(i, j) in edges {
        let (p, q) = (points[i as usize], points[j as usize]);
        data.extend([p[0], p[1], p[2], p[0] - q[0], p[1] - q[1], p[2] - q[2]].map(|x| x as f32));
    }
    data
}

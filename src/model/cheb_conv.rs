//! A Chebyshev graph convolution (Defferrard, Bresson & Vandergheynst 2016):
//! Y = Σ_{k<K} T_k(L̂) X Θ_k + b, with T_0 X = X, T_1 X = L̂X, T_k X = 2 L̂ T_{k−1}X − T_{k−2}X.
//!
//! The sum is accumulated term by term so that no K·F-wide concatenation is held (DESIGN §2,
//! memory at scale). Parameters: K·F_in·F_out + F_out.

use super::line_graph::LineGraph;
use burn::config::Config;
use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

/// A [`ChebConv`]'s shape.
#[derive(Config, Debug)]
pub struct ChebConvConfig {
    pub d_input: usize,
    pub d_output: usize,
    /// Number of Chebyshev terms K.
    pub k: usize,
}

/// One Chebyshev convolution layer.
#[derive(Module, Debug)]
pub struct ChebConv {
    /// Θ_k, one bias-free linear map per term.
    pub terms: Vec<Linear>,
    /// b.
    pub bias: Param<Tensor<1>>,
}

impl ChebConvConfig {
    pub fn init(&self, device: &Device) -> ChebConv {
        let terms = (0..self.k)
            .map(|_| {
                LinearConfig::new(self.d_input, self.d_output)
                    .with_bias(false)
                    .init(device)
            })
            .collect();
        ChebConv {
            terms,
            bias: Param::from_tensor(Tensor::zeros([self.d_output], device)),
        }
    }
}

/// Below this many floats (E·K·F_in) the K terms are stacked into one [E, K·F_in] matrix and
/// multiplied once: one large GEMM instead of K small ones. Above it they are accumulated term
/// by term, so that large clouds never hold the K·F-wide matrix (DESIGN §2).
pub const STACK_LIMIT: usize = 16 << 20;

impl ChebConv {
    /// The same sum with the terms stacked: [T_0X, …, T_{K−1}X] · [Θ_0; …; Θ_{K−1}] + b.
    pub fn forward_stacked(&self, graph: &LineGraph, x: Tensor<2>) -> Tensor<2> {
        let mut terms = Vec::with_capacity(self.terms.len());
        terms.push(x.clone());
        if self.terms.len() > 1 {
            let mut previous = x;
            let mut current = graph.laplacian(previous.clone());
            terms.push(current.clone());
            for _ in 2..self.terms.len() {
                let next = graph.laplacian(current.clone()).mul_scalar(2.0) - previous;
                terms.push(next.clone());
                previous = current;
                current = next;
            }
        }
        let weights = Tensor::cat(self.terms.iter().map(|t| t.weight.val()).collect(), 0);
        Tensor::cat(terms, 1).matmul(weights) + self.bias.val().unsqueeze_dim(0)
    }

    /// # Shapes
    /// - `x`: [E, F_in] (one row per line-graph vertex)
    /// - output: [E, F_out]
    pub fn forward(&self, graph: &LineGraph, x: Tensor<2>) -> Tensor<2> {
        let [e, f_in] = x.dims();
        let k = self.terms.len();
        if e * k * f_in <= STACK_LIMIT {
            self.forward_stacked(graph, x)
        } else {
            self.forward_accumulated(graph, x)
        }
    }

    /// The sum accumulated term by term (what [`ChebConv::forward`] does above [`STACK_LIMIT`]).
    pub fn forward_accumulated(&self, graph: &LineGraph, x: Tensor<2>) -> Tensor<2> {
        let k = self.terms.len();
        let mut out = self.terms[0].forward(x.clone());
        if k > 1 {
            let mut previous = x;
            let mut current = graph.laplacian(previous.clone());
            out = out + self.terms[1].forward(current.clone());
            for term in &self.terms[2..] {
                let next = graph.laplacian(current.clone()).mul_scalar(2.0) - previous;
                out = out + term.forward(next.clone());
                previous = current;
                current = next;
            }
        }
        out + self.bias.val().unsqueeze_dim(0)
    }
}

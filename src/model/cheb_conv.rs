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

impl ChebConv {
    /// # Shapes
    /// - `x`: [E, F_in] (one row per line-graph vertex)
    /// - output: [E, F_out]
    pub fn forward(&self, graph: &LineGraph, x: Tensor<2>) -> Tensor<2> {
        let mut out = self.terms[0].forward(x.clone());
        if self.terms.len() > 1 {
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

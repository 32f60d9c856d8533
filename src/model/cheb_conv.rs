//! A Chebyshev graph convolution (Defferrard, Bresson & Vandergheynst 2016):
//! Y = Σ_{k<K} T_k(L̂) X Θ_k + b, with T_0 X = X, T_1 X = L̂X, T_k X = 2 L̂ T_{k−1}X − T_{k−2}X.
//!
//! Evaluated through point pairs (see [`super::line_graph_ops`]): with L̂ = −G∘S and
//! O = −S∘G, every term is T_k(L̂)X = T_k(0)·X + G C_k, where C_1 = −S X and
//! C_k = 2 T_{k−1}(0) C_1 + 2 O C_{k−1} − C_{k−2} (C_0 = 0) live on the 2m point rows, not on
//! the E edges. Since G commutes with a right factor,
//!
//!   Y = X·(Σ_k T_k(0) Θ_k) + G(Σ_{k≥1} C_k Θ_k) + b:
//!
//! one [E, F_in]·[F_in, F_out] product, one scatter and one gather on the edges per layer; the
//! recursion and the other K − 1 products run on 2m ≪ E rows (E/m is the mean neighbourhood
//! size, 25–40 on these radius graphs). The function is the
//! textbook sum to rounding (a test compares it with the dense recursion); nothing K·F-wide is
//! ever held on the edges (DESIGN §2, memory at scale). Parameters: K·F_in·F_out + F_out.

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

/// T_k(0): 1, 0, −1, 0, 1, … (the part of T_k(L̂)X that is X itself).
pub(super) fn chebyshev_at_zero(k: usize) -> f32 {
    match k % 4 {
        0 => 1.0,
        2 => -1.0,
        _ => 0.0,
    }
}

impl ChebConv {
    /// # Shapes
    /// - `x`: [E, F_in] (one row per line-graph vertex)
    /// - output: [E, F_out]
    pub fn forward(&self, graph: &LineGraph, x: Tensor<2>) -> Tensor<2> {
        let k = self.terms.len();
        let mut direct = self.terms[0].weight.val();
        for (i, term) in self.terms.iter().enumerate().skip(2).step_by(2) {
            direct = direct + term.weight.val().mul_scalar(chebyshev_at_zero(i));
        }
        let mut out = x.clone().matmul(direct);
        if k > 1 {
            let first = graph.scatter(x).neg();
            let mut pairs = vec![first.clone()];
            let mut previous: Option<Tensor<2>> = None;
            let mut current = first.clone();
            for i in 2..k {
                let mut next = graph.point_laplacian(current.clone()).mul_scalar(2.0);
                let a = chebyshev_at_zero(i - 1);
                if a != 0.0 {
                    next = next + first.clone().mul_scalar(2.0 * a);
                }
                if let Some(p) = previous {
                    next = next - p;
                }
                pairs.push(next.clone());
                previous = Some(current);
                current = next;
            }
            let weights = Tensor::cat(self.terms[1..].iter().map(|t| t.weight.val()).collect(), 0);
            out = out + graph.gather(Tensor::cat(pairs, 1).matmul(weights));
        }
        out + self.bias.val().unsqueeze_dim(0)
    }
}

//! The network frozen for inference on the CPU: [`Pargcn::logits`] evaluated on host arrays,
//! with what inference allows and burn's op-by-op evaluation cannot do.
//!
//! - BatchNorm (running statistics) is folded into the first MLP layer: W' = W·diag(s),
//!   b' = (b − μ)·s + β, s = γ / √(σ² + ε).
//! - Each convolution's edge pass is one pass over blocks of [`BLOCK`] edges: X·Θ_direct, the
//!   gather of the point-pair term added in place, the bias and the ReLU, and the block's
//!   share of the first MLP layer, while the block is in cache. The 262-wide concatenation
//!   never exists, nor any [E, 64] temporary: the pass holds the layer's input, its output
//!   (written over the input from the second layer on) and the MLP accumulator.
//! - The products run on faer's matrix kernels (AVX-512 where the CPU has it; burn's flex
//!   multiplies with AVX2 on this machine), blocks in parallel on the calling rayon pool.
//!
//! The point-pair recursion of [`super::cheb_conv`] and the scatter, gather and point
//! Laplacian of [`super::line_graph_ops`] are the same functions the training graph runs; a
//! test holds this forward to burn's ([`Pargcn::forward_with_prior`]) to f32 rounding.
//! Training, and inference on other backends (the `wgpu` feature), use burn's forward.

use super::cheb_conv::chebyshev_at_zero;
use super::line_graph_ops::Incidence;
use super::pargcn::Pargcn;
use burn::tensor::Tensor;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Edges per block of the fused edge pass: a block's [BLOCK, 64] rows (256 KiB) stay in L2.
pub const BLOCK: usize = 1024;

thread_local! {
    /// A block's output before it is written over its input, kept per thread: rayon's
    /// `for_each_init` made one per split, up to 16 a layer on the ship hull, and jemalloc
    /// zeroes each of those 256 KiB callocs (memset was 4 % of that `pargcn` profile).
    /// The block's work calls no rayon, so no task re-enters it on the same thread.
    static BLOCK_OUTPUT: std::cell::RefCell<Vec<f32>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// One Chebyshev convolution, host-side.
#[derive(Debug, Clone)]
struct Conv {
    f_in: usize,
    f_out: usize,
    /// Θ_0 + Σ_{k even ≥ 2} T_k(0) Θ_k, [f_in, f_out].
    direct: Vec<f32>,
    /// [Θ_1; …; Θ_{K−1}], [(K − 1)·f_in, f_out] (empty for K = 1).
    stacked: Vec<f32>,
    k: usize,
    bias: Vec<f32>,
}

/// [`Pargcn`] with its tensors on the host and BatchNorm folded.
#[derive(Debug, Clone)]
pub struct Frozen {
    features: usize,
    hidden: usize,
    convs: Vec<Conv>,
    /// The first MLP layer with BatchNorm folded in, [262, hidden], and its bias.
    mlp_in: Vec<f32>,
    mlp_in_bias: Vec<f32>,
    /// The output layer, [hidden], and its bias.
    mlp_out: Vec<f32>,
    mlp_out_bias: f32,
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .expect("f32 data converts to f32")
}

impl Frozen {
    /// Freezes `model` (inference mode: BatchNorm's running statistics).
    pub fn new(model: &Pargcn) -> Frozen {
        let convs: Vec<Conv> = model
            .convs
            .iter()
            .map(|conv| {
                let [f_in, f_out] = conv.terms[0].weight.dims();
                let terms: Vec<Vec<f32>> =
                    conv.terms.iter().map(|t| host(t.weight.val())).collect();
                let mut direct = terms[0].clone();
                for (i, term) in terms.iter().enumerate().skip(2).step_by(2) {
                    let a = chebyshev_at_zero(i);
                    direct.iter_mut().zip(term).for_each(|(d, t)| *d += a * t);
                }
                Conv {
                    f_in,
                    f_out,
                    direct,
                    stacked: terms[1..].concat(),
                    k: terms.len(),
                    bias: host(conv.bias.val()),
                }
            })
            .collect();
        let [width, hidden] = model.mlp_in.weight.dims();
        let weight = host(model.mlp_in.weight.val());
        let bias = model
            .mlp_in
            .bias
            .as_ref()
            .map_or(vec![0.0; hidden], |b| host(b.val()));
        let norm = &model.norm;
        let (gamma, beta) = (host(norm.gamma.val()), host(norm.beta.val()));
        let (mean, var) = (
            host(norm.running_mean.value()),
            host(norm.running_var.value()),
        );
        let s: Vec<f32> = (0..hidden)
            .map(|j| (gamma[j] as f64 / (var[j] as f64 + norm.epsilon).sqrt()) as f32)
            .collect();
        let mlp_in = (0..width * hidden)
            .map(|i| weight[i] * s[i % hidden])
            .collect();
        let mlp_in_bias = (0..hidden)
            .map(|j| (bias[j] - mean[j]) * s[j] + beta[j])
            .collect();
        let mlp_out = host(model.mlp_out.weight.val());
        let mlp_out_bias = model
            .mlp_out
            .bias
            .as_ref()
            .map_or(0.0, |b| host(b.val())[0]);
        Frozen {
            features: convs.first().map_or(width, |c: &Conv| c.f_in),
            hidden,
            convs,
            mlp_in,
            mlp_in_bias,
            mlp_out,
            mlp_out_bias,
        }
    }

    /// The logits of [`Pargcn::logits`], one per edge of `incidence`, for the [E, 6] edge
    /// features `features` (row-major); `None` when `stop` says so between two layers.
    pub fn logits(
        &self,
        incidence: &Incidence,
        features: Vec<f32>,
        stop: &dyn Fn() -> bool,
    ) -> Option<Vec<f32>> {
        let e = incidence.edges();
        let hidden = self.hidden;
        debug_assert_eq!(features.len(), e * self.features);
        // z = [X, H_1, …, H_L]·W', accumulated a block of columns at a time.
        let mut z = vec![0f32; e * hidden];
        let first = &self.mlp_in[..self.features * hidden];
        z.par_chunks_mut(BLOCK * hidden)
            .zip(features.par_chunks(BLOCK * self.features))
            .for_each(|(z, x)| product(z, Accum::Replace, x, first, self.features, hidden));
        let mut offset = self.features;
        let mut h = features;
        for conv in &self.convs {
            if stop() {
                return None;
            }
            let pairs = conv.point_pairs(incidence, &h);
            let w = &self.mlp_in[offset * hidden..(offset + conv.f_out) * hidden];
            h = conv.edge_pass(incidence, h, pairs.as_deref(), &mut z, w, hidden);
            offset += conv.f_out;
        }
        drop(h);
        let mut logits = vec![0f32; e];
        logits
            .par_chunks_mut(BLOCK)
            .zip(z.par_chunks(BLOCK * hidden))
            .for_each(|(out, z)| {
                for (y, row) in out.iter_mut().zip(z.chunks(hidden)) {
                    *y = self.mlp_out_bias + relu_dot(row, &self.mlp_in_bias, &self.mlp_out);
                }
            });
        Some(logits)
    }
}

impl Conv {
    /// Σ_{k≥1} C_k Θ_k on the 2m point rows ([`super::cheb_conv`]'s recursion), or `None`
    /// for K = 1.
    fn point_pairs(&self, incidence: &Incidence, x: &[f32]) -> Option<Vec<f32>> {
        if self.k < 2 {
            return None;
        }
        let f = self.f_in;
        let mut first = incidence.scatter(x, f, false);
        first.iter_mut().for_each(|v| *v = -*v);
        let rows = 2 * incidence.points();
        let width = (self.k - 1) * f;
        let mut stacked = vec![0f32; rows * width];
        let place = |stacked: &mut [f32], term: usize, c: &[f32]| {
            for (r, row) in c.chunks(f).enumerate() {
                stacked[r * width + term * f..r * width + (term + 1) * f].copy_from_slice(row);
            }
        };
        place(&mut stacked, 0, &first);
        let mut previous: Option<Vec<f32>> = None;
        let mut current = first.clone();
        for i in 2..self.k {
            let mut next = incidence.point_laplacian(&current, f, false);
            let a = chebyshev_at_zero(i - 1);
            let p = previous.as_deref();
            for (r, n) in next.iter_mut().enumerate() {
                *n = 2.0 * *n + 2.0 * a * first[r] - p.map_or(0.0, |p| p[r]);
            }
            place(&mut stacked, i - 1, &next);
            previous = Some(std::mem::replace(&mut current, next));
        }
        let mut out = vec![0f32; rows * self.f_out];
        product(
            &mut out,
            Accum::Replace,
            &stacked,
            &self.stacked,
            width,
            self.f_out,
        );
        Some(out)
    }

    /// H' = ReLU(X·Θ_direct + G·pairs + b) block by block, each block's H'·W added to `z`;
    /// returns H' (in `x`'s buffer when the widths agree).
    fn edge_pass(
        &self,
        incidence: &Incidence,
        x: Vec<f32>,
        pairs: Option<&[f32]>,
        z: &mut [f32],
        w: &[f32],
        hidden: usize,
    ) -> Vec<f32> {
        let (f_in, f_out) = (self.f_in, self.f_out);
        let block = |first: usize, x: &[f32], out: &mut [f32], z: &mut [f32]| {
            product(out, Accum::Replace, x, &self.direct, f_in, f_out);
            if let Some(c) = pairs {
                incidence.gather_add(c, f_out, first, out);
            }
            for row in out.chunks_mut(f_out) {
                for (y, b) in row.iter_mut().zip(&self.bias) {
                    *y = (*y + b).max(0.0);
                }
            }
            product(z, Accum::Add, out, w, f_out, hidden);
        };
        if f_in == f_out {
            let mut x = x;
            x.par_chunks_mut(BLOCK * f_in)
                .zip(z.par_chunks_mut(BLOCK * hidden))
                .enumerate()
                .for_each(|(b, (x, z))| {
                    BLOCK_OUTPUT.with_borrow_mut(|scratch| {
                        scratch.resize(scratch.len().max(x.len()), 0.0);
                        let out = &mut scratch[..x.len()];
                        block(b * BLOCK, x, out, z);
                        x.copy_from_slice(out);
                    })
                });
            x
        } else {
            let mut out = vec![0f32; incidence.edges() * f_out];
            out.par_chunks_mut(BLOCK * f_out)
                .zip(x.par_chunks(BLOCK * f_in))
                .zip(z.par_chunks_mut(BLOCK * hidden))
                .enumerate()
                .for_each(|(b, ((out, x), z))| block(b * BLOCK, x, out, z));
            out
        }
    }
}

/// Σ_j max(z_j + b_j, 0)·w_j, the output layer of one edge, summed in [`LANES`] interleaved
/// partial sums so that it vectorizes: one running sum was a chain of dependent adds, 64 a
/// row, at the adder's latency. `pargcn bench --kernels` (`model/frozen.rs`) times the two:
/// on the ship hull's 15.6k edges, one thread, 0.42 against 1.61 ms (one run), of a
/// `pargcn` request of about 20.
pub(crate) fn relu_dot(z: &[f32], b: &[f32], w: &[f32]) -> f32 {
    let mut lanes = [0f32; LANES];
    let (z8, b8, w8) = (
        z.chunks_exact(LANES),
        b.chunks_exact(LANES),
        w.chunks_exact(LANES),
    );
    let mut tail = 0.0;
    for ((&zj, &bj), &wj) in z8
        .remainder()
        .iter()
        .zip(b8.remainder())
        .zip(w8.remainder())
    {
        tail += (zj + bj).max(0.0) * wj;
    }
    for ((z, b), w) in z8.zip(b8).zip(w8) {
        for l in 0..LANES {
            lanes[l] += (z[l] + b[l]).max(0.0) * w[l];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// The partial sums of [`relu_dot`]: one AVX2 register of f32.
const LANES: usize = 8;

/// out (rows × n) = or += a (rows × k) · b (k × n), all row-major, on this thread.
fn product(out: &mut [f32], accum: Accum, a: &[f32], b: &[f32], k: usize, n: usize) {
    let rows = a.len() / k.max(1);
    if rows == 0 || n == 0 {
        return;
    }
    let a = MatRef::from_row_major_slice(a, rows, k);
    let b = MatRef::from_row_major_slice(b, k, n);
    let out = MatMut::from_row_major_slice_mut(out, rows, n);
    matmul(out, accum, a, b, 1.0f32, Par::Seq);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::RadiusGraph;
    use crate::model::inference::{burn_weights_until, frozen_weights_until};
    use crate::model::{Checkpoint, PargcnConfig, registry};
    use crate::synth::{CloudSpec, bezier_cloud};
    use burn::module::RunningState;
    use burn::tensor::{Device, TensorData};

    /// The largest |λ_frozen − λ_burn| over the edges of a synthetic cloud.
    fn largest_difference(checkpoint: &Checkpoint, interior: usize, radius: f64) -> f64 {
        let cloud = bezier_cloud(
            &CloudSpec {
                degree: 2,
                interior,
                noise: 1e-3,
            },
            3,
        )
        .to_cloud()
        .unwrap();
        let graph = RadiusGraph::build(&cloud, radius).unwrap();
        let burn = burn_weights_until(checkpoint, &cloud, &graph, &|| false).unwrap();
        let frozen = frozen_weights_until(checkpoint, &cloud, &graph, &|| false).unwrap();
        assert_eq!(burn.values.len(), frozen.values.len());
        assert_eq!(burn.targets, frozen.targets);
        burn.values
            .iter()
            .zip(&frozen.values)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_frozen_forward_is_burns_on_the_embedded_model() {
        let checkpoint = registry::embedded(&Device::flex()).unwrap();
        // Beyond STACK_LIMIT's concatenation too: burn's blockwise path.
        for (interior, radius) in [(200, 0.2), (3_000, 0.06)] {
            let d = largest_difference(&checkpoint, interior, radius);
            assert!(d < 2e-6, "n = {interior}: λ differs by {d}");
        }
    }

    /// An untrained network of another degree (K = 7) with BatchNorm statistics far from
    /// (0, 1), so that the fold is exercised, and a stop that ends the forward.
    #[test]
    fn batchnorm_folds_and_a_stop_ends_the_forward() {
        let device = Device::flex();
        let config = PargcnConfig::new().with_degree(3);
        let mut model = config.init(&device).with_zero_output();
        // A non-zero output layer, so that the logits depend on everything before it.
        let hidden = config.hidden;
        let w: Vec<f32> = (0..hidden)
            .map(|j| ((j * 37) % 11) as f32 / 11.0 - 0.4)
            .collect();
        model.mlp_out.weight = burn::module::Param::from_tensor(Tensor::from_data(
            TensorData::new(w, [hidden, 1]),
            &device,
        ));
        let stat = |f: &dyn Fn(usize) -> f32| {
            let v: Vec<f32> = (0..hidden).map(f).collect();
            Tensor::<1>::from_data(TensorData::new(v, [hidden]), &device)
        };
        model.norm.running_mean = RunningState::new(stat(&|j| (j as f32 - 30.0) * 0.01));
        model.norm.running_var = RunningState::new(stat(&|j| 0.05 + (j % 7) as f32 * 0.3));
        model.norm.gamma = burn::module::Param::from_tensor(stat(&|j| 0.5 + (j % 5) as f32 * 0.2));
        model.norm.beta = burn::module::Param::from_tensor(stat(&|j| (j % 3) as f32 * 0.1 - 0.1));
        let mut checkpoint = registry::embedded(&device).unwrap();
        checkpoint.model = model;
        checkpoint.frozen = Default::default();
        let d = largest_difference(&checkpoint, 300, 0.2);
        assert!(d < 2e-6, "λ differs by {d}");

        let spec = CloudSpec {
            degree: 2,
            interior: 100,
            noise: 0.0,
        };
        let cloud = bezier_cloud(&spec, 1).to_cloud().unwrap();
        let graph = RadiusGraph::build(&cloud, 0.2).unwrap();
        assert!(frozen_weights_until(&checkpoint, &cloud, &graph, &|| true).is_none());
    }
}

//! The line graph's three linear maps as fused burn operations: native kernels on the CPU
//! `flex` backend, each with its backward, so that a Chebyshev convolution costs one pass over
//! the edges in and one out instead of eight (DESIGN §2, memory and speed at scale).
//!
//! With d_e = D^-½ of line-graph vertex e = (i, j) (see [`super::line_graph`]), every map
//! goes between edge signals X ∈ ℝ^{E×F} and *point pairs* C = [P; Q] ∈ ℝ^{2m×F}:
//!
//! - scatter S: C[v] = Σ_{tail(e)=v} d_e X_e, C[m+v] = Σ_{head(e)=v} d_e X_e;
//! - gather G: X_e = d_e (C[head(e)] + C[m+tail(e)]);
//! - point Laplacian O = −S∘G, applied without the E×F intermediate.
//!
//! so that L̂ = −G∘S. Each map also exists *swapped* (tail and head exchanged), and the
//! transposes are Sᵀ = G_swapped, Gᵀ = S_swapped, Oᵀ = O_swapped: that is every backward.
//! Other backends (the `wgpu` feature) compose the same maps from burn's select and
//! select-assign in [`super::line_graph::LineGraph`]; a test holds the two to each other.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::flex::FlexTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension, tensor::FloatTensor};
use burn::tensor::{Tensor, TensorData};
use pulp::{Arch, Simd, WithSimd};
use rayon::prelude::*;
use std::sync::Arc;

/// The radius graph's incidence on the host: the edges grouped by tail and by head, with the
/// line graph's normalization. Shared (an `Arc`) by every operation on one graph.
#[derive(Debug)]
pub struct Incidence {
    points: usize,
    tail: Vec<u32>,
    head: Vec<u32>,
    /// d_e = D^-½ of each line-graph vertex.
    scale: Vec<f32>,
    by_tail: Groups,
    by_head: Groups,
}

/// Edge ids grouped by a vertex (CSR), and Σ d_e² over each group.
#[derive(Debug)]
struct Groups {
    start: Vec<usize>,
    edges: Vec<u32>,
    scale_sq: Vec<f32>,
}

impl Groups {
    fn new(points: usize, key: &[u32], scale: &[f32]) -> Groups {
        let mut start = vec![0usize; points + 1];
        for &v in key {
            start[v as usize + 1] += 1;
        }
        for v in 0..points {
            start[v + 1] += start[v];
        }
        let mut next = start.clone();
        let mut edges = vec![0u32; key.len()];
        let mut scale_sq = vec![0f32; points];
        for (e, &v) in key.iter().enumerate() {
            edges[next[v as usize]] = e as u32;
            next[v as usize] += 1;
            scale_sq[v as usize] += scale[e] * scale[e];
        }
        Groups {
            start,
            edges,
            scale_sq,
        }
    }

    fn of(&self, v: usize) -> &[u32] {
        &self.edges[self.start[v]..self.start[v + 1]]
    }
}

/// The incidence seen with tail and head exchanged or not.
struct Oriented<'a> {
    tail: &'a [u32],
    head: &'a [u32],
    by_tail: &'a Groups,
    by_head: &'a Groups,
}

impl Incidence {
    /// The incidence of the directed edges `edges` = (i, j) over `points` points, with the
    /// line-graph normalization `scale` (one d_e per edge).
    pub fn new(points: usize, edges: &[(u32, u32)], scale: Vec<f32>) -> Incidence {
        let tail: Vec<u32> = edges.iter().map(|&(i, _)| i).collect();
        let head: Vec<u32> = edges.iter().map(|&(_, j)| j).collect();
        let by_tail = Groups::new(points, &tail, &scale);
        let by_head = Groups::new(points, &head, &scale);
        Incidence {
            points,
            tail,
            head,
            scale,
            by_tail,
            by_head,
        }
    }

    fn oriented(&self, swap: bool) -> Oriented<'_> {
        if swap {
            Oriented {
                tail: &self.head,
                head: &self.tail,
                by_tail: &self.by_head,
                by_head: &self.by_tail,
            }
        } else {
            Oriented {
                tail: &self.tail,
                head: &self.head,
                by_tail: &self.by_tail,
                by_head: &self.by_head,
            }
        }
    }

    /// S: [E, F] → [2m, F].
    pub fn scatter(&self, x: &[f32], f: usize, swap: bool) -> Vec<f32> {
        self.apply(LineGraphMap::Scatter, x, f, swap)
    }

    /// G: [2m, F] → [E, F].
    pub fn gather(&self, c: &[f32], f: usize, swap: bool) -> Vec<f32> {
        self.apply(LineGraphMap::Gather, c, f, swap)
    }

    /// Adds G C to rows `first..first + out.len() / f` of an [E, F] signal (`out` holds
    /// those rows): the inference forward's gather, fused with the term it adds to.
    pub fn gather_add(&self, c: &[f32], f: usize, first: usize, out: &mut [f32]) {
        if f == 0 {
            return;
        }
        Arch::new().dispatch(Block {
            map: LineGraphMap::Gather,
            incidence: self,
            o: &self.oriented(false),
            input: c,
            f,
            first,
            out,
        });
    }

    /// O = −S∘G: [2m, F] → [2m, F], never holding the [E, F] signal in between.
    pub fn point_laplacian(&self, c: &[f32], f: usize, swap: bool) -> Vec<f32> {
        self.apply(LineGraphMap::PointLaplacian, c, f, swap)
    }

    /// `map` (swapped or not) of a host matrix of width `f`.
    pub fn apply(&self, map: LineGraphMap, x: &[f32], f: usize, swap: bool) -> Vec<f32> {
        let mut out = vec![0f32; map.rows(self) * f];
        self.par_rows(map, swap, x, f, &mut out);
        out
    }

    /// `map` computed one lane at a time on this thread: the baseline that
    /// `pargcn bench --kernels` times the SIMD kernels against, and that they must equal bit
    /// for bit.
    pub fn apply_scalar(&self, map: LineGraphMap, x: &[f32], f: usize, swap: bool) -> Vec<f32> {
        let mut out = vec![0f32; map.rows(self) * f];
        if f > 0 {
            Block {
                map,
                incidence: self,
                o: &self.oriented(swap),
                input: x,
                f,
                first: 0,
                out: &mut out,
            }
            .with_simd(pulp::Scalar::new());
        }
        out
    }

    /// d_e of each edge.
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// The number of points m.
    pub fn points(&self) -> usize {
        self.points
    }

    /// The number of edges E.
    pub fn edges(&self) -> usize {
        self.tail.len()
    }

    /// Fills the rows (width `f`) of `out` with `map` of `input`, in parallel blocks of 256
    /// rows, so that an output of one block is one task and costs no wake-ups.
    fn par_rows(&self, map: LineGraphMap, swap: bool, input: &[f32], f: usize, out: &mut [f32]) {
        if f == 0 {
            return;
        }
        const BLOCK: usize = 256;
        let o = self.oriented(swap);
        let arch = Arch::new();
        out.par_chunks_mut(f * BLOCK)
            .enumerate()
            .for_each(|(b, block)| {
                arch.dispatch(Block {
                    map,
                    incidence: self,
                    o: &o,
                    input,
                    f,
                    first: b * BLOCK,
                    out: block,
                })
            });
    }
}

/// Rows `first..` of a map's output (`out`, width `f`), computed at the widest SIMD this CPU
/// has: pulp picks AVX2 or SSE at run time, where the portable build could only assume SSE2.
/// The rows are 64-wide axpys over gathered rows (`pargcn bench --kernels` times them against
/// the one-lane loop). Each lane does what the scalar loop did (a product, then a sum: no
/// fused multiply-add), so the results do not depend on the CPU.
struct Block<'a> {
    map: LineGraphMap,
    incidence: &'a Incidence,
    o: &'a Oriented<'a>,
    input: &'a [f32],
    f: usize,
    first: usize,
    out: &'a mut [f32],
}

impl WithSimd for Block<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        let Block {
            map,
            incidence,
            o,
            input,
            f,
            first,
            out,
        } = self;
        let (m, scale) = (incidence.points, &incidence.scale[..]);
        for (i, row) in out.chunks_mut(f).enumerate() {
            let r = first + i;
            match map {
                LineGraphMap::Scatter => {
                    let group = if r < m {
                        o.by_tail.of(r)
                    } else {
                        o.by_head.of(r - m)
                    };
                    let terms = group.iter().map(|&e| {
                        let e = e as usize;
                        (scale[e], &input[e * f..(e + 1) * f])
                    });
                    accumulate(simd, row, terms);
                }
                LineGraphMap::Gather => {
                    let d = scale[r];
                    let p = o.head[r] as usize * f;
                    let q = (m + o.tail[r] as usize) * f;
                    add_scaled_sum(simd, row, d, &input[p..p + f], &input[q..q + f]);
                }
                LineGraphMap::PointLaplacian => {
                    // Row v of P' sums C[head(e)] over the edges leaving v and C[m+v] once per
                    // edge; row v of Q' likewise with the roles of the halves exchanged.
                    let (groups, v, own, other_half, far) = if r < m {
                        (o.by_tail, r, m + r, 0, o.head)
                    } else {
                        (o.by_head, r - m, r - m, m, o.tail)
                    };
                    let terms = groups.of(v).iter().map(|&e| {
                        let e = e as usize;
                        let d = scale[e];
                        let k = (other_half + far[e] as usize) * f;
                        (-d * d, &input[k..k + f])
                    });
                    let own = (-groups.scale_sq[v], &input[own * f..(own + 1) * f]);
                    accumulate(simd, row, terms.chain(std::iter::once(own)));
                }
            }
        }
    }
}

/// y += Σ a·x over `terms`, in their order. A row of 4, 8 or 16 vectors (64 floats on AVX2)
/// stays in registers across the terms instead of being loaded and stored once per term:
/// the point Laplacian and the scatter were a fifth of the ship hull's `pargcn` profile, and
/// each term then costs one load of x instead of two loads and a store. On
/// `pargcn bench --kernels` (7.9k edges × 64, one thread) the point Laplacian went from 1.0–1.2×
/// the one-lane loop's speed to 2.4×, and the scatter from 1.0–1.3× to 1.9×. Each lane
/// still adds the products in the same order, so the result is bit for bit the term-by-term
/// axpy's.
#[inline(always)]
fn accumulate<'a, S: Simd>(simd: S, y: &mut [f32], terms: impl Iterator<Item = (f32, &'a [f32])>) {
    let lanes = std::mem::size_of::<S::f32s>() / std::mem::size_of::<f32>();
    match (y.len() % lanes, y.len() / lanes) {
        (0, 4) => accumulate_in::<S, 4>(simd, y, terms),
        (0, 8) => accumulate_in::<S, 8>(simd, y, terms),
        (0, 16) => accumulate_in::<S, 16>(simd, y, terms),
        _ => terms.for_each(|(a, x)| axpy(simd, y, a, x)),
    }
}

/// [`accumulate`] for a row of exactly `N` vectors.
#[inline(always)]
fn accumulate_in<'a, S: Simd, const N: usize>(
    simd: S,
    y: &mut [f32],
    terms: impl Iterator<Item = (f32, &'a [f32])>,
) {
    let (yv, _) = S::as_mut_simd_f32s(y);
    let yv = &mut yv[..N];
    let mut acc: [S::f32s; N] = std::array::from_fn(|i| yv[i]);
    for (a, x) in terms {
        let (xv, _) = S::as_simd_f32s(x);
        let xv = &xv[..N];
        let av = simd.splat_f32s(a);
        for (acc, &x) in acc.iter_mut().zip(xv) {
            *acc = simd.add_f32s(*acc, simd.mul_f32s(av, x));
        }
    }
    yv.copy_from_slice(&acc);
}

/// y += a·x.
#[inline(always)]
fn axpy<S: Simd>(simd: S, y: &mut [f32], a: f32, x: &[f32]) {
    let (yv, yt) = S::as_mut_simd_f32s(y);
    let (xv, xt) = S::as_simd_f32s(x);
    let av = simd.splat_f32s(a);
    for (y, &x) in yv.iter_mut().zip(xv) {
        *y = simd.add_f32s(*y, simd.mul_f32s(av, x));
    }
    for (y, x) in yt.iter_mut().zip(xt) {
        *y += a * x;
    }
}

/// y += d·(a + b).
#[inline(always)]
fn add_scaled_sum<S: Simd>(simd: S, y: &mut [f32], d: f32, a: &[f32], b: &[f32]) {
    let (yv, yt) = S::as_mut_simd_f32s(y);
    let ((av, at), (bv, bt)) = (S::as_simd_f32s(a), S::as_simd_f32s(b));
    let dv = simd.splat_f32s(d);
    for ((y, &a), &b) in yv.iter_mut().zip(av).zip(bv) {
        *y = simd.add_f32s(*y, simd.mul_f32s(dv, simd.add_f32s(a, b)));
    }
    for ((y, a), b) in yt.iter_mut().zip(at).zip(bt) {
        *y += d * (a + b);
    }
}

/// Which of the three maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineGraphMap {
    Scatter,
    Gather,
    PointLaplacian,
}

impl LineGraphMap {
    /// The map whose swapped form is this one's transpose.
    fn transpose(self) -> LineGraphMap {
        match self {
            LineGraphMap::Scatter => LineGraphMap::Gather,
            LineGraphMap::Gather => LineGraphMap::Scatter,
            LineGraphMap::PointLaplacian => LineGraphMap::PointLaplacian,
        }
    }

    /// Rows of the map's output.
    fn rows(self, incidence: &Incidence) -> usize {
        match self {
            LineGraphMap::Gather => incidence.edges(),
            LineGraphMap::Scatter | LineGraphMap::PointLaplacian => 2 * incidence.points(),
        }
    }

    /// Rows of the map's input: its transpose's output.
    pub fn input_rows(self, incidence: &Incidence) -> usize {
        self.transpose().rows(incidence)
    }
}

/// The operation as a burn backend extension: flex runs the kernels above, autodiff adds the
/// transposes as backward.
#[backend_extension(Flex, Autodiff)]
pub trait LineGraphOps: Backend {
    fn line_graph_map(
        x: FloatTensor<Self>,
        incidence: Arc<Incidence>,
        map: LineGraphMap,
        swap: bool,
    ) -> FloatTensor<Self>;
}

impl LineGraphOps for Flex {
    fn line_graph_map(
        x: FlexTensor,
        incidence: Arc<Incidence>,
        map: LineGraphMap,
        swap: bool,
    ) -> FlexTensor {
        let shape = x.layout().shape().clone();
        let f = if shape.num_dims() == 2 { shape[1] } else { 1 };
        let rows = map.rows(&incidence);
        let x = x.to_contiguous();
        let out = match x.as_slice::<f32>() {
            Some(xs) => incidence.apply(map, xs, f, swap),
            None => {
                let xs = x
                    .into_data()
                    .convert::<f32>()
                    .try_to_vec::<f32>()
                    .unwrap_or_default();
                incidence.apply(map, &xs, f, swap)
            }
        };
        FlexTensor::from_data(TensorData::new(out, [rows, f]))
    }
}

impl<B: Backend + LineGraphOps, C: CheckpointStrategy> LineGraphOps for Autodiff<B, C> {
    fn line_graph_map(
        x: FloatTensor<Self>,
        incidence: Arc<Incidence>,
        map: LineGraphMap,
        swap: bool,
    ) -> FloatTensor<Self> {
        #[derive(Debug)]
        struct Map;

        impl<B: Backend + LineGraphOps> Backward<B, 1> for Map {
            type State = (Arc<Incidence>, LineGraphMap, bool);

            fn backward(
                self,
                ops: Ops<Self::State, 1>,
                grads: &mut Gradients,
                _checkpointer: &mut Checkpointer,
            ) {
                let (incidence, map, swap) = ops.state;
                unary::<B, _>(ops.parents, ops.node, grads, |grad| {
                    B::line_graph_map(grad, incidence, map.transpose(), !swap)
                });
            }
        }

        let node = x.node();
        let state = (incidence.clone(), map, swap);
        let out = B::line_graph_map(x.into_primitive(), incidence, map, swap);
        match Map.prepare::<C>([node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish(state, out),
            OpsKind::UnTracked(prep) => prep.finish(out),
        }
    }
}

/// `map` applied to `x` ([E, F] or [2m, F]) on a flex device, autodiff or not.
pub fn line_graph_map(
    x: Tensor<2>,
    incidence: &Arc<Incidence>,
    map: LineGraphMap,
    swap: bool,
) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as LineGraphOps>::line_graph_map(
        x.into_dispatch(),
        incidence.clone(),
        map,
        swap,
    ))
}

/// Whether `device` runs the native kernels (flex, with or without autodiff).
pub fn runs_natively(device: &burn::tensor::Device) -> bool {
    matches!(
        device.clone().inner().as_dispatch(),
        burn::backend::DispatchDevice::Flex(_)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The SIMD kernels equal the one-lane loop bit for bit, at a width that fills whole
    /// vectors and at one that leaves a tail, both orientations, over several row blocks.
    #[test]
    fn the_simd_kernels_equal_the_scalar_loop_bit_for_bit() {
        let points = 300;
        let mut state = 12_345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 33) as u32
        };
        let edges: Vec<(u32, u32)> = (0..4_000)
            .filter_map(|_| {
                let (i, j) = (next() % points, next() % points);
                (i != j).then_some((i, j))
            })
            .collect();
        let (incidence, _) = super::super::line_graph::incidence(points as usize, &edges);
        for f in [64, 13] {
            for map in [
                LineGraphMap::Scatter,
                LineGraphMap::Gather,
                LineGraphMap::PointLaplacian,
            ] {
                let x: Vec<f32> = (0..map.input_rows(&incidence) * f)
                    .map(|_| next() as f32 / u32::MAX as f32 - 0.25)
                    .collect();
                for swap in [false, true] {
                    let simd = incidence.apply(map, &x, f, swap);
                    let scalar = incidence.apply_scalar(map, &x, f, swap);
                    assert_eq!(simd.len(), scalar.len());
                    let differ = simd
                        .iter()
                        .zip(&scalar)
                        .position(|(a, b)| a.to_bits() != b.to_bits());
                    assert_eq!(differ, None, "{map:?} swap {swap} width {f}");
                    assert!(simd.iter().any(|&v| v != 0.0), "{map:?} is all zeros");
                }
            }
        }
    }
}

//! The Gauss–Newton step of parameter correction ([`super::correction`]): the separable
//! problem min_{u, c} Σ ‖S(u_k; c) − p_k‖² by variable projection (Golub & Pereyra 1973) with
//! Kaufman's Jacobian and Levenberg–Marquardt damping, its sparse 3K × 3K system (3 × 3
//! blocks within (2p + 1) × (2q + 1) windows of control points) summed per knot span and
//! factored by faer's sparse Cholesky.

use super::least_squares::{FitSpec, for_each_basis};
use super::ppform::Evaluator;
use super::projection::Freedom;
use super::surface::{Evaluate, Surface};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};

/// The pattern of the Gauss–Newton matrix W (3K × 3K, both triangles, CSC): control points
/// i and j couple when some point lies in the support of both basis functions, which for a
/// tensor-product B-spline of degree (p, q) means |i_u − j_u| ≤ p and |i_v − j_v| ≤ q; each
/// coupling is a dense 3 × 3 block (the coordinates mix through the tangents). Knowing the
/// pattern up front lets the values be summed in place, with no triplets to sort.
struct BlockPattern {
    nu: usize,
    nv: usize,
    degree: [usize; 2],
    symbolic: SymbolicSparseColMat<usize>,
}

impl BlockPattern {
    fn new(nu: usize, nv: usize, p: usize, q: usize) -> BlockPattern {
        let window = |j: usize| BlockPattern::window_of(j, [nu, nv], [p, q]);
        let (mut col_ptr, mut rows) = (vec![0], Vec::new());
        for j in 0..nu * nv {
            let (u0, u1, v0, v1) = window(j);
            for _ in 0..3 {
                for iv in v0..=v1 {
                    for iu in u0..=u1 {
                        let i = iu + iv * nu;
                        rows.extend([3 * i, 3 * i + 1, 3 * i + 2]);
                    }
                }
                col_ptr.push(rows.len());
            }
        }
        let n = 3 * nu * nv;
        BlockPattern {
            nu,
            nv,
            degree: [p, q],
            symbolic: SymbolicSparseColMat::new_checked(n, n, col_ptr, None, rows),
        }
    }

    /// The number of stored entries.
    fn len(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    fn window_of(
        j: usize,
        [nu, nv]: [usize; 2],
        [p, q]: [usize; 2],
    ) -> (usize, usize, usize, usize) {
        let (ju, jv) = (j % nu, j / nu);
        (
            ju.saturating_sub(p),
            (ju + p).min(nu - 1),
            jv.saturating_sub(q),
            (jv + q).min(nv - 1),
        )
    }

    /// The control points coupled with j: u in u0..=u1, v in v0..=v1.
    fn window(&self, j: usize) -> (usize, usize, usize, usize) {
        BlockPattern::window_of(j, [self.nu, self.nv], self.degree)
    }

    /// For every pair (a, b) of `cols`, where the 3 × 3 block of control points i = cols[a],
    /// j = cols[b] lies: entry (3i + c, 3j + c2) is at `bases[a · cols.len() + b][c2] + c`.
    /// Two divisions per column instead of per entry: this is the assembly's inner loop.
    fn block_bases(&self, cols: &[(usize, f64)], bases: &mut Vec<[usize; 3]>) {
        let nc = cols.len();
        bases.clear();
        bases.resize(nc * nc, [0; 3]);
        let grid: Vec<(usize, usize)> = cols
            .iter()
            .map(|&(i, _)| (i % self.nu, i / self.nu))
            .collect();
        let ptr = self.symbolic.col_ptr();
        for (b, &(j, _)) in cols.iter().enumerate() {
            let (u0, u1, v0, _) = self.window(j);
            let width = u1 - u0 + 1;
            for (a, &(iu, iv)) in grid.iter().enumerate() {
                let offset = 3 * ((iv - v0) * width + (iu - u0));
                bases[a * nc + b] = std::array::from_fn(|c2| ptr[3 * j + c2] + offset);
            }
        }
    }

    /// Where entry (3i + c, 3j + c2) lies in the values.
    fn at(&self, i: usize, j: usize, c: usize, c2: usize) -> usize {
        let (u0, u1, v0, _) = self.window(j);
        let (iu, iv) = (i % self.nu, i / self.nu);
        self.symbolic.col_ptr()[3 * j + c2] + ((iv - v0) * (u1 - u0 + 1) + (iu - u0)) * 3 + c
    }
}

/// The most stored entries of the Gauss–Newton matrix W (9·K·(2p+1)(2q+1) for K poles of
/// degree (p, q)): 35 × 35 bicubic poles hold 0.54 M and factor in about a tenth of a second;
/// degree 10 on 41 × 41 poles would hold 6.7 M, and one factorization (which cannot be
/// cancelled midway) would take many seconds. Beyond it correction refits without the step.
pub const MAX_GAUSS_NEWTON_ENTRIES: usize = 2_000_000;

/// What every Gauss–Newton step of one correction shares: the matrix's pattern, its symbolic
/// Cholesky (ordering and elimination tree, computed once), and the fit's smoothing term λE,
/// which enters the matrix as it enters the fit, laid out on the pattern once.
pub(super) struct GaussNewton {
    pattern: BlockPattern,
    symbolic: SymbolicLlt<usize>,
    /// λE ⊗ I₃ on the pattern's values (lower triangle), or `None` without smoothing.
    smoothing: Option<Vec<f64>>,
}

impl GaussNewton {
    /// `None` when the matrix would be too large ([`MAX_GAUSS_NEWTON_ENTRIES`]) or its
    /// pattern cannot be analysed: then correction goes on without the step. `smoothing` is
    /// the fit's λE, if it has one.
    pub(super) fn new(spec: &FitSpec, smoothing: Option<&Mat<f64>>) -> Option<GaussNewton> {
        let (ku, kv) = spec.knots();
        let window = (2 * ku.degree + 1).min(ku.len()) * (2 * kv.degree + 1).min(kv.len());
        if 9 * ku.len() * kv.len() * window > MAX_GAUSS_NEWTON_ENTRIES {
            return None;
        }
        let pattern = BlockPattern::new(ku.len(), kv.len(), ku.degree, kv.degree);
        let symbolic = SymbolicLlt::try_new(pattern.symbolic.as_ref(), Side::Lower).ok()?;
        let smoothing = smoothing.map(|e| {
            let mut values = vec![0.0; pattern.len()];
            for j in 0..ku.len() * kv.len() {
                let (u0, u1, v0, v1) = pattern.window(j);
                for iv in v0..=v1 {
                    for iu in u0..=u1 {
                        let i = iu + iv * ku.len();
                        if i < j {
                            continue;
                        }
                        for c in 0..3 {
                            values[pattern.at(i, j, c, c)] += e[(i, j)];
                        }
                    }
                }
            }
            values
        });
        Some(GaussNewton {
            pattern,
            symbolic,
            smoothing,
        })
    }
}

/// What one point contributes to the Gauss–Newton step (beside its basis values): its
/// tangents T_k = [S_u, S_v] (zeroed where `freedom` holds a coordinate), D_k⁻¹ of the undamped
/// D_k = T_kᵀ T_k, and the gradient g_k = T_kᵀ r_k.
struct PointRow {
    t: [[f64; 3]; 2],
    dinv: [[f64; 2]; 2],
    g: [f64; 2],
}

impl PointRow {
    /// [1, O₀₀, O₁₀, O₂₀, O₁₁, O₂₁, O₂₂, 0]: the symmetric 3 × 3 block O = Tᵀ D⁻¹ T that this
    /// point adds, times A_ki A_kj, to the coupling's block (i, j), after a 1 for the normal
    /// matrix's A_ki A_kj; eight lanes so that [`Span::add`] runs at the full SIMD width.
    fn outer(&self) -> [f64; 8] {
        let (t, d) = (&self.t, &self.dinv);
        // u_a = Σ_b D⁻¹_ab t_b, so O_{c c2} = Σ_a t_a[c] u_a[c2].
        let u: [[f64; 3]; 2] =
            std::array::from_fn(|a| std::array::from_fn(|c| d[a][0] * t[0][c] + d[a][1] * t[1][c]));
        let o = |c: usize, c2: usize| t[0][c] * u[0][c2] + t[1][c] * u[1][c2];
        [
            1.0,
            o(0, 0),
            o(1, 0),
            o(2, 0),
            o(1, 1),
            o(2, 1),
            o(2, 2),
            0.0,
        ]
    }
}

/// The Gauss–Newton terms of the points of one knot span, summed over its column pairs
/// (a, b ≤ a) before they are laid on the pattern: row `pair` of `sums` is Σ_k A_ka A_kb
/// times [`PointRow::outer`]'s eight lanes.
///
/// That sum is the product Fᵀ L of the points' pair products F (points × pairs) and lanes L
/// (points × 8), so points are batched [`BATCH`] at a time and each full batch is one faer
/// matrix product, at the CPU's SIMD width (the portable build's own loops get SSE2 only);
/// short batches, as in the small spans of a B-spline, take the plain loop.
struct Span {
    /// The span's columns (empty before the first span).
    cols: Vec<(usize, f64)>,
    /// pairs × 8.
    sums: Mat<f64>,
    /// The batch: pair products, one column per point (pairs × BATCH), and lanes (BATCH × 8).
    products: Mat<f64>,
    lanes: Mat<f64>,
    batched: usize,
    bases: Vec<[usize; 3]>,
}

/// Points summed by one matrix product; below [`MIN_PRODUCT`] the loop sums them.
const BATCH: usize = 64;
const MIN_PRODUCT: usize = 16;

impl Default for Span {
    fn default() -> Span {
        Span {
            cols: Vec::new(),
            sums: Mat::zeros(0, 8),
            products: Mat::zeros(0, 0),
            lanes: Mat::zeros(0, 8),
            batched: 0,
            bases: Vec::new(),
        }
    }
}

impl Span {
    /// The span's first control point, `None` before the first span.
    fn first(&self) -> Option<usize> {
        self.cols.first().map(|&(i, _)| i)
    }

    fn start(&mut self, cols: &[(usize, f64)]) {
        let nc = cols.len();
        let pairs = nc * (nc + 1) / 2;
        self.cols.clear();
        self.cols.extend_from_slice(cols);
        self.sums = Mat::zeros(pairs, 8);
        if self.products.nrows() != pairs {
            self.products = Mat::zeros(pairs, BATCH);
            self.lanes = Mat::zeros(BATCH, 8);
        }
        self.batched = 0;
    }

    /// Adds a point with these basis values (the span's columns) and lanes.
    fn add(&mut self, cols: &[(usize, f64)], lanes: &[f64; 8]) {
        let k = self.batched;
        let column = self
            .products
            .col_mut(k)
            .try_as_col_major_mut()
            .unwrap()
            .as_slice_mut();
        let mut pair = 0;
        for (a, &(_, wa)) in cols.iter().enumerate() {
            for &(_, wb) in &cols[..=a] {
                column[pair] = wa * wb;
                pair += 1;
            }
        }
        for (c, &l) in lanes.iter().enumerate() {
            self.lanes[(k, c)] = l;
        }
        self.batched += 1;
        if self.batched == BATCH {
            self.flush();
        }
    }

    /// Adds the batch to the sums.
    fn flush(&mut self) {
        let n = self.batched;
        if n >= MIN_PRODUCT {
            faer::linalg::matmul::matmul(
                self.sums.as_mut(),
                faer::Accum::Add,
                self.products.subcols(0, n),
                self.lanes.subrows(0, n),
                1.0,
                faer::Par::Seq,
            );
        } else {
            for k in 0..n {
                let column = self.products.col(k).try_as_col_major().unwrap().as_slice();
                for (pair, &f) in column.iter().enumerate() {
                    for c in 0..8 {
                        self.sums[(pair, c)] += f * self.lanes[(k, c)];
                    }
                }
            }
        }
        self.batched = 0;
    }

    /// Adds the sums to the normal matrix and the coupling (lower triangles).
    fn lay(&mut self, pattern: &BlockPattern, normal: &mut [f64], coupling: &mut [f64]) {
        if self.cols.is_empty() {
            return;
        }
        self.flush();
        let nc = self.cols.len();
        pattern.block_bases(&self.cols, &mut self.bases);
        let bases = &self.bases;
        let mut pair = 0;
        for a in 0..nc {
            for b in 0..=a {
                let sum: [f64; 8] = std::array::from_fn(|c| self.sums[(pair, c)]);
                let at = bases[a * nc + b];
                let o = [
                    [sum[1], sum[2], sum[3]],
                    [sum[2], sum[4], sum[5]],
                    [sum[3], sum[5], sum[6]],
                ];
                for c2 in 0..3 {
                    normal[at[c2] + c2] += sum[0];
                    for c in 0..3 {
                        coupling[at[c2] + c] += o[c][c2];
                    }
                }
                pair += 1;
            }
        }
    }
}

/// The Gauss–Newton system for the parameters of min_{u,c} ½ Σ ‖A(u) c − p‖² (+ ½ λ cᵀEc with
/// the fit's smoothing matrix λE) at the least-squares surface c*(u), by variable projection
/// with Kaufman's Jacobian J = (I − A A⁺) ∂(A c)/∂u.
///
/// With D = blockdiag(T_kᵀ T_k) and Ĝ = Aᵀ ∂(A c)/∂u, the normal matrix is
/// H = D − Ĝᵀ (AᵀA + λE)⁻¹ Ĝ; Levenberg–Marquardt damps it to (1 + μ) D − Ĝᵀ (AᵀA + λE)⁻¹ Ĝ, and
/// Woodbury's identity reduces the 2n × 2n solve to a 3K × 3K one in
/// W(μ) = (AᵀA + λE) ⊗ I₃ − Ĝ D⁻¹ Ĝᵀ / (1 + μ). The two terms are summed once per iteration
/// ([`Linearization::new`]), so each damping tried costs a factorization, not an assembly (with the
/// projection change of the same commit, 20 corrections on car-1132 with 4 × 4 poles took a
/// third of their time before: docs/performance.md's table from `pargcn bench --correction`).
pub(super) struct Linearization {
    /// (AᵀA + λE) ⊗ I₃ on the pattern, index 3·i + c: its lower triangle (the upper stays 0).
    normal: Vec<f64>,
    /// Ĝ D⁻¹ Ĝᵀ (undamped D) on the pattern, lower triangle.
    coupling: Vec<f64>,
    /// Ĝ D⁻¹ g (undamped D).
    y: Mat<f64>,
    /// Each point's basis (column, value) pairs, `width` a point, in point order.
    cols: Vec<(usize, f64)>,
    width: usize,
    /// `None` for a point whose parameter does not move.
    rows: Vec<Option<PointRow>>,
}

impl Linearization {
    /// The system at `params` for `surface`, the least-squares fit there. Parameters that
    /// `freedom` holds do not move; a sliding one moves along its edge.
    pub(super) fn new(
        points: &[[f64; 3]],
        params: &[[f64; 2]],
        freedom: &[Freedom],
        surface: &Surface,
        gn: &GaussNewton,
    ) -> Linearization {
        let (ku, kv) = (&surface.u, &surface.v);
        let evaluator = Evaluator::new(surface);
        let n3 = 3 * ku.len() * kv.len();
        let pattern = &gn.pattern;
        let mut normal = gn
            .smoothing
            .clone()
            .unwrap_or_else(|| vec![0.0; pattern.len()]);
        let mut coupling = vec![0.0; pattern.len()];
        let mut y = Mat::<f64>::zeros(n3, 1);
        let width = (ku.degree + 1) * (kv.degree + 1);
        let mut all_cols = Vec::with_capacity(width * points.len());
        let rows: Vec<Option<PointRow>> = points
            .iter()
            .zip(params)
            .zip(freedom)
            .map(|((p, &uv), &freedom)| {
                for_each_basis(ku, kv, uv, |c, w| all_cols.push((c, w)));
                point_row(p, uv, freedom, &evaluator)
            })
            .collect();
        let cols_of = |k: usize| &all_cols[k * width..(k + 1) * width];
        // Points of one knot span share their columns, so their terms are summed densely
        // over the span's column pairs first and laid on the pattern once per span: the
        // scattered adds into the pattern, per point before, were the assembly's cost (the
        // 20 assemblies of car-1132's 4 × 4 correction, whose one span holds every point,
        // took 28 ms, 14.5 once summed per span, before the sums became matrix products).
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by_key(|&k| cols_of(k)[0].0);
        let mut span = Span::default();
        for &k in &order {
            let cols = cols_of(k);
            if span.first() != Some(cols[0].0) {
                span.lay(pattern, &mut normal, &mut coupling);
                span.start(cols);
            }
            let Some(row) = &rows[k] else {
                // A point that does not move adds to the normal matrix only.
                span.add(cols, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
                continue;
            };
            span.add(cols, &row.outer());
            let dg = [
                row.dinv[0][0] * row.g[0] + row.dinv[0][1] * row.g[1],
                row.dinv[1][0] * row.g[0] + row.dinv[1][1] * row.g[1],
            ];
            for &(i, wi) in cols {
                for c in 0..3 {
                    y[(3 * i + c, 0)] += wi * (row.t[0][c] * dg[0] + row.t[1][c] * dg[1]);
                }
            }
        }
        span.lay(pattern, &mut normal, &mut coupling);
        Linearization {
            normal,
            coupling,
            y,
            cols: all_cols,
            width,
            rows,
        }
    }

    /// The parameters after the step damped by μ, clamped to [0, 1]², or `None` if W(μ) is not
    /// positive definite.
    pub(super) fn step(
        &self,
        params: &[[f64; 2]],
        gn: &GaussNewton,
        mu: f64,
    ) -> Option<Vec<[f64; 2]>> {
        let s = 1.0 / (1.0 + mu);
        let w: Vec<f64> = self
            .normal
            .iter()
            .zip(&self.coupling)
            .map(|(n, c)| n - s * c)
            .collect();
        let w = SparseColMat::new(gn.pattern.symbolic.clone(), w);
        let llt = Llt::try_new_with_symbolic(gn.symbolic.clone(), w.as_ref(), Side::Lower).ok()?;
        let z = llt.solve(&self.y * s);
        // δ_k = −D⁻¹ (g_k + Ĝ_kᵀ z) with the damped D⁻¹ = s · D₀⁻¹.
        let mut out = params.to_vec();
        for ((row, uv), cols) in self
            .rows
            .iter()
            .zip(out.iter_mut())
            .zip(self.cols.chunks(self.width))
        {
            let Some(row) = row else { continue };
            let mut gz = [0.0; 2];
            for &(i, wi) in cols {
                for a in 0..2 {
                    for c in 0..3 {
                        gz[a] += wi * row.t[a][c] * z[(3 * i + c, 0)];
                    }
                }
            }
            let h = [row.g[0] + gz[0], row.g[1] + gz[1]];
            let delta = [
                -s * (row.dinv[0][0] * h[0] + row.dinv[0][1] * h[1]),
                -s * (row.dinv[1][0] * h[0] + row.dinv[1][1] * h[1]),
            ];
            uv[0] = (uv[0] + delta[0]).clamp(0.0, 1.0);
            uv[1] = (uv[1] + delta[1]).clamp(0.0, 1.0);
        }
        Some(out)
    }
}

/// Point `p`'s row at `uv`, or `None` when its parameter cannot move (held by `freedom`, or
/// the surface is degenerate there along the free directions).
fn point_row(
    p: &[f64; 3],
    uv: [f64; 2],
    freedom: Freedom,
    surface: &impl Evaluate,
) -> Option<PointRow> {
    let active: [bool; 2] = match freedom {
        Freedom::Free => [true, true],
        Freedom::Fixed => return None,
        Freedom::Slide { axis } => [axis != 0, axis != 1],
    };
    let j = surface.jet(uv);
    let r = [j.s[0] - p[0], j.s[1] - p[1], j.s[2] - p[2]];
    let mut t = [j.su, j.sv];
    for a in 0..2 {
        if !active[a] {
            t[a] = [0.0; 3];
        }
    }
    let dot = |x: [f64; 3], y: [f64; 3]| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
    let d = [
        [dot(t[0], t[0]), dot(t[0], t[1])],
        [dot(t[1], t[0]), dot(t[1], t[1])],
    ];
    let dinv = match active {
        [true, true] => {
            let det = d[0][0] * d[1][1] - d[0][1] * d[1][0];
            if !(det > 1e-300) {
                return None;
            }
            [
                [d[1][1] / det, -d[0][1] / det],
                [-d[1][0] / det, d[0][0] / det],
            ]
        }
        [true, false] if d[0][0] > 0.0 => [[1.0 / d[0][0], 0.0], [0.0, 0.0]],
        [false, true] if d[1][1] > 0.0 => [[0.0, 0.0], [0.0, 1.0 / d[1][1]]],
        _ => return None,
    };
    Some(PointRow {
        t,
        dinv,
        g: [dot(t[0], r), dot(t[1], r)],
    })
}

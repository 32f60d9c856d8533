//! Least-squares surface fits over all m points at given parameters (DESIGN §1.6).
//!
//! - Bézier of bidegree (d1, d2): min Σ_k ‖S(u_k) − p_k‖², solved by a dense Householder QR of
//!   the m × (d1+1)(d2+1) collocation matrix. QR, not normal equations: the Bernstein Gram
//!   matrix of degree 5 has a condition number near 1e10, and squaring it would lose the
//!   exactness at true parameters. faer's QR: a hand-written unblocked one tied with it at
//!   264 × 16 and took 1.2–1.5× its time at 36 columns or 20k rows, so it went.
//! - B-spline of bidegree (d1, d2) with clamped uniform knots, 2^L intervals per direction,
//!   minimizing Σ_k ‖S(u_k) − p_k‖² + λ·E(S) with the thin-plate energy E. The data term is a
//!   plain sum of squares (as G+Smo's `gsFitting`, where the real test clouds come from), so
//!   λ's effect grows as points get fewer. Solved through the normal equations
//!   (AᵀA + λE) c = Aᵀp by Cholesky: the B-spline basis is well conditioned, each point touches
//!   only (d1+1)(d2+1) functions, and this keeps 100k-point fits in O(m + K³) time and O(K²)
//!   memory.
//!
//! An unsmoothed fit with more control points than points is refused up front
//! ([`Error::UnderdeterminedFit`]); a rank-deficient one (parameters that leave some basis
//! function unconstrained) is [`Error::SingularFit`].

use super::basis::KnotVector;
use super::surface::{Surface, SurfaceKind};
use super::thin_plate::{smoothing_matrix, thin_plate_matrix};
use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::qr::no_pivoting as qr;
use faer::linalg::solvers::Solve;
use faer::{Mat, Par, Side};

/// The largest degree per direction accepted.
pub const MAX_DEGREE: usize = 10;
/// The largest number of uniform refinement levels accepted (2^6 = 64 intervals).
pub const MAX_LEVELS: u32 = 6;
/// The most control points a fit may have: the normal equations are dense, 2,500 unknowns
/// take 50 MB and about a second to factor.
pub const MAX_CONTROL_POINTS: usize = 2_500;
/// The default B-spline smoothing λ.
pub const DEFAULT_SMOOTHING: f64 = 1e-6;
/// The default number of B-spline refinement levels L.
pub const DEFAULT_LEVELS: u32 = 4;

/// What to fit.
#[derive(Debug, Clone, PartialEq)]
pub enum FitSpec {
    Bezier {
        degree: [usize; 2],
    },
    /// Clamped uniform knots, 2^levels intervals per direction.
    BSpline {
        degree: [usize; 2],
        levels: u32,
        smoothing: f64,
    },
    /// Given clamped knot vectors (non-uniform ones, from [`super::adaptive`]), with the
    /// thin-plate smoothing of [`FitSpec::BSpline`].
    Knots {
        u: KnotVector,
        v: KnotVector,
        smoothing: f64,
    },
}

impl FitSpec {
    /// Checks the degrees, levels and smoothing; errors name the request field.
    pub fn validate(&self) -> Result<()> {
        let degree = match *self {
            FitSpec::Bezier { degree } => degree,
            FitSpec::Knots {
                ref u,
                ref v,
                smoothing,
            } => {
                for (name, kv) in [("fit.knots_u", u), ("fit.knots_v", v)] {
                    kv.validate().map_err(|reason| Error::InvalidOption {
                        field: name,
                        reason,
                    })?;
                }
                if !(smoothing.is_finite() && smoothing >= 0.0) {
                    return Err(Error::InvalidOption {
                        field: "fit.smoothing",
                        reason: format!("must be a finite number >= 0, got {smoothing}"),
                    });
                }
                [u.degree, v.degree]
            }
            FitSpec::BSpline {
                degree,
                levels,
                smoothing,
            } => {
                if levels > MAX_LEVELS {
                    return Err(Error::InvalidOption {
                        field: "fit.levels",
                        reason: format!("must be at most {MAX_LEVELS}, got {levels}"),
                    });
                }
                if !(smoothing.is_finite() && smoothing >= 0.0) {
                    return Err(Error::InvalidOption {
                        field: "fit.smoothing",
                        reason: format!("must be a finite number >= 0, got {smoothing}"),
                    });
                }
                degree
            }
        };
        if degree.iter().any(|&d| d == 0 || d > MAX_DEGREE) {
            return Err(Error::InvalidOption {
                field: "fit.degree",
                reason: format!("each degree must be in 1..={MAX_DEGREE}, got {degree:?}"),
            });
        }
        let (ku, kv) = self.knots();
        let k = ku.len() * kv.len();
        if k > MAX_CONTROL_POINTS {
            return Err(Error::InvalidOption {
                field: "fit",
                reason: format!(
                    "{k} control points exceed the limit of {MAX_CONTROL_POINTS}; lower the levels or the degree"
                ),
            });
        }
        Ok(())
    }

    /// The kind of surface this fit produces.
    pub fn kind(&self) -> SurfaceKind {
        match self {
            FitSpec::Bezier { .. } => SurfaceKind::Bezier,
            FitSpec::BSpline { .. } | FitSpec::Knots { .. } => SurfaceKind::BSpline,
        }
    }

    /// The thin-plate smoothing λ (0 for Bézier fits).
    pub fn smoothing(&self) -> f64 {
        match *self {
            FitSpec::Bezier { .. } => 0.0,
            FitSpec::BSpline { smoothing, .. } | FitSpec::Knots { smoothing, .. } => smoothing,
        }
    }

    /// The degrees in u and v.
    pub fn degree(&self) -> [usize; 2] {
        match *self {
            FitSpec::Bezier { degree } | FitSpec::BSpline { degree, .. } => degree,
            FitSpec::Knots { ref u, ref v, .. } => [u.degree, v.degree],
        }
    }

    /// The knot vectors of the fitted surface.
    pub fn knots(&self) -> (KnotVector, KnotVector) {
        match *self {
            FitSpec::Knots { ref u, ref v, .. } => (u.clone(), v.clone()),
            FitSpec::Bezier { degree } => {
                (KnotVector::bezier(degree[0]), KnotVector::bezier(degree[1]))
            }
            FitSpec::BSpline { degree, levels, .. } => {
                let intervals = 1usize << levels;
                (
                    KnotVector::uniform(degree[0], intervals),
                    KnotVector::uniform(degree[1], intervals),
                )
            }
        }
    }
}

/// Fits `points` (unit-cube frame) at `params`; see the module docs.
pub fn fit(points: &[[f64; 3]], params: &[[f64; 2]], spec: &FitSpec) -> Result<Surface> {
    fit_smoothed(points, params, spec, None)
}

/// [`fit`] with the smoothing term λE of `spec` already computed (`smoothing_matrix(u, v, λ)`
/// of its knots), for callers that refit many times on the same knots: parameter correction
/// refits several times an iteration, and at 19 × 19 poles building E was a seventh of the
/// whole correction's profile.
pub fn fit_smoothed(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    spec: &FitSpec,
    smoothing_term: Option<&Mat<f64>>,
) -> Result<Surface> {
    spec.validate()?;
    let (ku, kv) = spec.knots();
    let unknowns = ku.len() * kv.len();
    let smoothing = spec.smoothing();
    if smoothing == 0.0 && unknowns > points.len() {
        return Err(Error::UnderdeterminedFit {
            unknowns,
            points: points.len(),
        });
    }
    let control = match spec {
        FitSpec::Bezier { .. } => fit_qr(points, params, &ku, &kv)?,
        FitSpec::BSpline { .. } | FitSpec::Knots { .. } => {
            fit_normal_equations(points, params, &ku, &kv, smoothing, smoothing_term)?
        }
    };
    let kind = spec.kind();
    Ok(Surface {
        kind,
        u: ku,
        v: kv,
        control,
    })
}

/// Calls `f(column, value)` for the non-zero tensor basis functions at `uv`.
pub(crate) fn for_each_basis(
    ku: &KnotVector,
    kv: &KnotVector,
    uv: [f64; 2],
    mut f: impl FnMut(usize, f64),
) {
    let (mut bu, mut bv) = ([0.0; 16], [0.0; 16]);
    let fu = ku.values(uv[0], &mut bu);
    let fv = kv.values(uv[1], &mut bv);
    let nu = ku.len();
    for (b, &wv) in bv[..=kv.degree].iter().enumerate() {
        for (a, &wu) in bu[..=ku.degree].iter().enumerate() {
            f((fu + a) + (fv + b) * nu, wu * wv);
        }
    }
}

/// The least-squares control points at `params`: faer's Householder QR of the collocation
/// matrix A (m × k), refused as [`Error::SingularFit`] when A is numerically rank-deficient
/// (|R_jj| ≤ 1e-13 · max |R_ii|).
fn fit_qr(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    ku: &KnotVector,
    kv: &KnotVector,
) -> Result<Vec<[f64; 3]>> {
    let (m, k) = (points.len(), ku.len() * kv.len());
    let mut a = Mat::<f64>::zeros(m, k);
    for (row, &uv) in params.iter().enumerate() {
        for_each_basis(ku, kv, uv, |col, w| a[(row, col)] = w);
    }
    if m < k {
        return Err(Error::SingularFit { unknowns: k });
    }
    // On one thread whatever faer's global setting: the server sets it to one thread and a
    // library caller may not, and the same request must give the same answer bit for bit.
    let par = Par::Seq;
    let block = qr::factor::recommended_block_size::<f64>(m, k);
    let mut coeff = Mat::<f64>::zeros(block, k);
    let scratch = qr::factor::qr_in_place_scratch::<f64>(m, k, block, par, Default::default()).or(
        qr::solve::solve_lstsq_in_place_scratch::<f64>(m, k, block, 3, par),
    );
    let mut buffer = MemBuffer::new(scratch);
    let stack = MemStack::new(&mut buffer);
    qr::factor::qr_in_place(a.as_mut(), coeff.as_mut(), par, stack, Default::default());
    // `a` now holds R on and above its diagonal and the Householder basis below it.
    let largest = (0..k).fold(0.0f64, |acc, j| acc.max(a[(j, j)].abs()));
    if (0..k).any(|j| !(a[(j, j)].abs() > 1e-13 * largest)) {
        return Err(Error::SingularFit { unknowns: k });
    }
    let mut x = Mat::from_fn(m, 3, |i, c| points[i][c]);
    qr::solve::solve_lstsq_in_place(
        a.as_ref(),
        coeff.as_ref(),
        a.as_ref(),
        x.as_mut(),
        par,
        stack,
    );
    Ok((0..k).map(|i| [x[(i, 0)], x[(i, 1)], x[(i, 2)]]).collect())
}

fn fit_normal_equations(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    ku: &KnotVector,
    kv: &KnotVector,
    smoothing: f64,
    smoothing_term: Option<&Mat<f64>>,
) -> Result<Vec<[f64; 3]>> {
    let k = ku.len() * kv.len();
    let mut normal = match smoothing_term {
        Some(term) if smoothing > 0.0 => term.clone(),
        _ if smoothing > 0.0 => smoothing_matrix(ku, kv, smoothing),
        _ => Mat::<f64>::zeros(k, k),
    };
    let mut rhs = Mat::<f64>::zeros(k, 3);
    let mut cols = Vec::with_capacity(64);
    for (p, &uv) in points.iter().zip(params) {
        cols.clear();
        for_each_basis(ku, kv, uv, |col, w| cols.push((col, w)));
        for &(i, wi) in &cols {
            for &(j, wj) in &cols {
                normal[(i, j)] += wi * wj;
            }
            for c in 0..3 {
                rhs[(i, c)] += wi * p[c];
            }
        }
    }
    let x = cholesky_solve(normal, &rhs, k)?;
    Ok((0..k).map(|i| [x[(i, 0)], x[(i, 1)], x[(i, 2)]]).collect())
}

/// Solves the symmetric positive definite `normal` · X = `rhs` by Cholesky, refusing it as
/// [`Error::SingularFit`] (with `unknowns` control points) when it is numerically singular:
/// Cholesky succeeds on nearly singular matrices too, and a tiny pivot means an unconstrained
/// control point whose value would be noise.
fn cholesky_solve(normal: Mat<f64>, rhs: &Mat<f64>, unknowns: usize) -> Result<Mat<f64>> {
    let n = normal.nrows();
    let scale = (0..n).map(|i| normal[(i, i)]).fold(0.0, f64::max);
    let llt = normal
        .llt(Side::Lower)
        .map_err(|_| Error::SingularFit { unknowns })?;
    let l = llt.L();
    let pivot_min = (0..n)
        .map(|i| l[(i, i)] * l[(i, i)])
        .fold(f64::INFINITY, f64::min);
    if !(pivot_min > 1e-14 * scale) {
        return Err(Error::SingularFit { unknowns });
    }
    Ok(llt.solve(rhs))
}

/// The largest number of control points for which [`fit_tangent_distance`] is used during
/// correction: its coupled 3K × 3K system is solved densely, 1.2e8 flops at K = 200.
pub const MAX_TANGENT_DISTANCE_UNKNOWNS: usize = 200;

/// A fit minimizing the tangent-distance error of Wang, Pottmann & Liu (2006):
/// Σ_k (S(u_k) − p_k)ᵀ Q_k (S(u_k) − p_k) + λ·E(S), with Q_k = n_k n_kᵀ + w (I − n_k n_kᵀ):
/// the distance along the normal n_k of the current surface at the foot point counts fully,
/// the tangential one with weight w. Near the optimum of the closest-point error this is a
/// Gauss–Newton step for the control points that lets foot points slide, which is why
/// correction converges in a handful of iterations instead of hundreds. The three coordinates
/// couple, so the system is 3K × 3K (K control points), solved by Cholesky.
pub fn fit_tangent_distance(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    normals: &[[f64; 3]],
    spec: &FitSpec,
    tangential_weight: f64,
) -> Result<Surface> {
    spec.validate()?;
    let (ku, kv) = spec.knots();
    let k = ku.len() * kv.len();
    let smoothing = spec.smoothing();
    let n3 = 3 * k;
    let mut normal = Mat::<f64>::zeros(n3, n3);
    if smoothing > 0.0 {
        let e = thin_plate_matrix(&ku, &kv);
        for i in 0..k {
            for j in 0..k {
                for c in 0..3 {
                    normal[(3 * i + c, 3 * j + c)] = smoothing * e[(i, j)];
                }
            }
        }
    }
    let mut rhs = Mat::<f64>::zeros(n3, 1);
    let mut cols = Vec::with_capacity(64);
    let w = tangential_weight;
    for ((p, &uv), n) in points.iter().zip(params).zip(normals) {
        let q: [[f64; 3]; 3] = std::array::from_fn(|a| {
            std::array::from_fn(|b| (1.0 - w) * n[a] * n[b] + if a == b { w } else { 0.0 })
        });
        let qp: [f64; 3] =
            std::array::from_fn(|a| q[a][0] * p[0] + q[a][1] * p[1] + q[a][2] * p[2]);
        cols.clear();
        for_each_basis(&ku, &kv, uv, |col, x| cols.push((col, x)));
        for &(i, wi) in &cols {
            for &(j, wj) in &cols {
                let f = wi * wj;
                for a in 0..3 {
                    for b in 0..3 {
                        normal[(3 * i + a, 3 * j + b)] += f * q[a][b];
                    }
                }
            }
            for a in 0..3 {
                rhs[(3 * i + a, 0)] += wi * qp[a];
            }
        }
    }
    let x = cholesky_solve(normal, &rhs, k)?;
    let control = (0..k)
        .map(|i| [x[(3 * i, 0)], x[(3 * i + 1, 0)], x[(3 * i + 2, 0)]])
        .collect();
    let kind = spec.kind();
    Ok(Surface {
        kind,
        u: ku,
        v: kv,
        control,
    })
}

//! The sparse solve of DESIGN §1.4 (paper eq. 2): (I − Λ_II) U_I = Λ_IB U_B, two right-hand
//! sides (u and v), for a row-stochastic Λ.
//!
//! The matrix M = I − Λ_II is non-symmetric, has unit diagonal and is weakly diagonally
//! dominant by rows; it is nonsingular when every interior point reaches the boundary
//! (checked before solving). Six solvers:
//!
//! - **M-matrix LU** ([`super::mmatrix_lu`]): no pivoting, AMD ordering, a cheap symbolic
//!   analysis.
//! - **Dense LU** (faer's, partial pivoting): M laid out in full, for small systems whose
//!   rows are dense ([`AUTO_DENSE`]).
//! - **faer's sparse LU** (COLAMD ordering, partial pivoting, supernodal when it pays).
//! - **BiCGSTAB** (van der Vorst 1992), matrix-free over the weight rows, the two
//!   right-hand sides on two threads, for comparison and as the last resort.
//! - **ILU(0)-BiCGSTAB** ([`super::ilu`]): BiCGSTAB right-preconditioned by the incomplete
//!   LU on M's own pattern (unknowns numbered breadth-first), started from a guess when there
//!   is one. No fill: its memory is M's.
//! - **AMG-BiCGSTAB** ([`super::amg`]): BiCGSTAB right-preconditioned by a smoothed-
//!   aggregation multigrid V-cycle, from a guess when there is one; memory about 1.3 M's.
//!
//! Both LUs keep their symbolic analysis in [`ParameterSystem`], so weights on the same graph
//! (uniform, recd, the network's, every training step's) refactor numerically only, and both
//! solve the transposed system that the training adjoint needs from the same factors.
//!
//! Measured on the first system of synthetic clouds (2 cores, faer on one thread, which was
//! faster than two; r = 0.2·√(200/n)), median ms of the whole solve:
//!
//! | n       | rows  | M-matrix LU | faer LU | BiCGSTAB (to 1e-13) |
//! |---------|-------|-------------|---------|---------------------|
//! | 200     | 6/row | 0.15        | 0.32    | 0.28                |
//! | 2,000   | 6/row | 2.8         | 8.4     | 23                  |
//! | 20,000  | 6/row | 76          | 92      | 370                 |
//! | 100,000 | 6/row | 960         | 705     | 7,900               |
//! | 20,000  | 37/row| 1,410       | 736     |                     |
//!
//! (6 nonzeros a row: LPSP and post-processing systems; 37: the radius graph of uniform,
//! recd and network weights.) BiCGSTAB's iterations grow with the graph's diameter and there
//! is no cheap diagonal preconditioner (the Jacobi one is the identity here). The M-matrix
//! LU's cheap analysis wins on small and sparse systems, faer's supernodal kernels on large
//! or denser ones. ILU(0) measured later, on a slower day of the same machine
//! (`pargcn bench --lpsp-only --sizes 2000 20000`; the factor columns are what Auto ran):
//!
//! | n      | system                         | factor | ILU(0)-BiCGSTAB |
//! |--------|--------------------------------|--------|-----------------|
//! | 2,000  | post-processing, warm start    | 5.1    | 17.7            |
//! | 20,000 | post-processing, warm start    | 143    | 326             |
//! | 2,000  | radius graph (37/row), cold    | 34     | 35              |
//! | 20,000 | radius graph (37/row), cold    | 572    | 614             |
//! | 100,000| network weights, in `pargcn`   | 13,354 (6.3 GB peak) | 9,250 (3.3 GB peak) |
//!
//! The warm start does not make up for ILU(0) on the sparse systems (the residual must
//! still fall by ten orders of magnitude). The multigrid, measured last
//! (`pargcn bench --lpsp-only --sizes 500 1000 5000 10000` and `... 2000 20000 50000 100000`,
//! 2026-12-18, the LU columns rerun beside it), is the first solver whose cost grows with n
//! rather than with the fill or the graph's diameter:
//!
//! | n       | system                       | M-matrix LU | faer LU | ILU(0)-BiCGSTAB | AMG-BiCGSTAB |
//! |---------|------------------------------|-------------|---------|-----------------|--------------|
//! | 1,000   | lpsp, 6/row                  | 1.26        | 3.0     | 2.5             | 3.3          |
//! | 10,000  | lpsp, 6/row                  | 26.6        | 38.1    | 63.8            | 31.5         |
//! | 20,000  | lpsp, 6/row                  | 76.3        | 113     | 186             | 62.7         |
//! | 50,000  | lpsp, 6/row                  | 317         | 353     | 754             | 170          |
//! | 100,000 | lpsp, 6/row                  | 917         | 745     | 2,063           | 356          |
//! | 100,000 | post-processing, warm start  |             | 731¹    | 1,826           | 326          |
//! | 500     | radius graph, 37/row         | 2.8         |         | 2.4             | 2.8          |
//! | 1,000   | radius graph, 37/row         | 8.1         |         | 6.6             | 6.7          |
//! | 20,000  | radius graph, 37/row         |             | 838²    | 236²            | 112          |
//! | 100,000 | radius graph, 37/row         |             |         | 3,075           | 707          |
//!
//! (¹ ² from the run before, the same afternoon, when Auto still factored.) [`Solver::Auto`] follows this table
//! ([`ParameterSystem::auto_choice`]): the dense LU up to [`AUTO_DENSE`] unknowns on rows
//! holding [`AUTO_DENSE_FILL`] of them, the M-matrix LU up to [`AUTO_MLU_SPARSE`] unknowns on
//! sparse rows and [`AUTO_MLU_SMALL`] on denser ones, the multigrid above; faer's LU is the
//! multigrid's fallback, ILU(0) and plain BiCGSTAB are kept for the comparison.

use super::amg::Layout;
use super::cloud::{Cloud, Role};
use super::dense_lu::DenseLu;
use super::krylov::{Preconditioner, bicgstab};
use super::mmatrix_lu::{MLu, SymbolicMLu};
use super::sparse::{from_order, to_order};
use super::weights::Weights;
use crate::error::{Error, Result};
use faer::Mat;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use std::sync::{Arc, OnceLock};

/// Relative residual ‖b − Mx‖₂ / ‖b‖₂ at which BiCGSTAB stops.
pub const BICGSTAB_TOLERANCE: f64 = 1e-13;

/// [`Solver::Auto`] uses the M-matrix LU up to this many unknowns whatever the density ...
pub const AUTO_MLU_SMALL: usize = 1_000;
/// ... and up to this many when rows are sparse (at most [`AUTO_MLU_SPARSE_ROW`] nonzeros);
/// the multigrid-preconditioned BiCGSTAB above.
pub const AUTO_MLU_SPARSE: usize = 12_000;
pub const AUTO_MLU_SPARSE_ROW: f64 = 12.0;

/// [`Solver::Auto`] lays M out in full and runs faer's dense LU up to this many unknowns
/// when the rows hold at least [`AUTO_DENSE_FILL`] of them: the network's weights fill the
/// radius graph's whole pattern (about 78 a row on the ship hull's 200 interior points, 36
/// on the synthetic clouds), and the M-matrix LU's sparse elimination of a matrix that
/// dense is slower than the dense kernels. `pargcn bench --kernels` (`geometry/solve.rs`),
/// the whole first solve on 36 a row, two runs: 0.34–0.38 against 0.78–0.85 ms at 200
/// unknowns, 6.7 against 7.2 at 400, 9.6–15.8 against 8.2–10.1 at 600 (and 46 against 19 at
/// 1,000); on lpsp's 6 a row at 200 the M-matrix LU wins, 0.18–0.27 against 0.29–0.51.
pub const AUTO_DENSE: usize = 400;
pub const AUTO_DENSE_FILL: f64 = 0.05;

/// Which linear solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    /// The fastest measured (module docs): [`Solver::Lu`] on small or sparse-and-medium
    /// systems, [`Solver::Amg`] otherwise; BiCGSTAB if both it and faer's LU fail.
    Auto,
    /// The pivot-free M-matrix LU of [`super::mmatrix_lu`] (AMD ordering).
    Lu,
    /// faer's dense LU (partial pivoting, one thread) of M laid out in full: what
    /// [`Solver::Auto`] runs on small systems with dense rows ([`AUTO_DENSE`]).
    Dense,
    /// faer's general sparse LU (COLAMD ordering, partial pivoting, supernodal when it pays).
    FaerLu,
    /// BiCGSTAB.
    Bicgstab,
    /// BiCGSTAB preconditioned by ILU(0) ([`super::ilu`]), started from the guess (the
    /// post-processing solve starts from the first solve's answer); a factorization when the
    /// incomplete one fails.
    Ilu,
    /// BiCGSTAB preconditioned by a smoothed-aggregation multigrid V-cycle ([`super::amg`]),
    /// started from the guess; a factorization when the hierarchy cannot be built or the
    /// iteration fails.
    Amg,
}

/// The pattern of M = I − Λ_II for one weight pattern (offsets/targets of a [`Weights`]),
/// with its compressed columns and symbolic LU computed once, on first use by a
/// factorization (the iterative solvers read the weights' rows: at 1M unknowns the columns
/// cost most of a second).
pub struct ParameterSystem {
    n: usize,
    /// Interior slot of each global index, `u32::MAX` for boundary points.
    slot: Vec<u32>,
    /// Boundary position of each global index, `u32::MAX` for interior points.
    boundary_position: Vec<u32>,
    /// Stored entries of M (the diagonal and every interior target).
    nonzeros: usize,
    columns: OnceLock<Columns>,
    symbolic_lu: OnceLock<std::result::Result<SymbolicLu<usize>, String>>,
    symbolic_mlu: OnceLock<std::result::Result<Arc<SymbolicMLu>, String>>,
    /// An elimination order to use instead of AMD (see [`SymbolicMLu::new`]).
    ordering: Option<Vec<usize>>,
    /// A multigrid layout to start from (see [`super::amg::Amg::new`]) ...
    layout_in: Option<Arc<Layout>>,
    /// ... and the one this system's multigrid solve made.
    layout_out: OnceLock<Arc<Layout>>,
    /// The relative residual at which its Krylov solves stop ([`BICGSTAB_TOLERANCE`] unless
    /// [`ParameterSystem::with_tolerance`] says otherwise).
    tolerance: f64,
}

/// What a solve lends the next one on the same points (post-processing after the first
/// solve): the M-matrix LU's elimination order, or the multigrid's numbering and finest
/// aggregates, whichever ran.
#[derive(Debug, Clone, Default)]
pub struct Reuse {
    pub ordering: Option<Vec<usize>>,
    pub layout: Option<Arc<Layout>>,
}

/// M's pattern in compressed columns, as the LUs take it.
struct Columns {
    symbolic: SymbolicSparseColMat<usize>,
    /// Position in the CSC values of each weight entry, `usize::MAX` for boundary targets.
    value_position: Vec<usize>,
    /// Position in the CSC values of each diagonal entry.
    diagonal_position: Vec<usize>,
}

impl Columns {
    fn new(n: usize, slot: &[u32], pattern: &Weights) -> Columns {
        // Column counts: one diagonal entry plus one per interior target.
        let mut col_ptr = vec![0usize; n + 1];
        for k in 0..n {
            col_ptr[k + 1] += 1;
            for &j in &pattern.targets[pattern.offsets[k]..pattern.offsets[k + 1]] {
                let s = slot[j as usize];
                if s != u32::MAX {
                    col_ptr[s as usize + 1] += 1;
                }
            }
        }
        for c in 0..n {
            col_ptr[c + 1] += col_ptr[c];
        }
        // Rows are visited in ascending order, so each column's row indices come out sorted.
        let mut fill = col_ptr.clone();
        let mut row_idx = vec![0usize; col_ptr[n]];
        let mut value_position = vec![usize::MAX; pattern.targets.len()];
        let mut diagonal_position = vec![0usize; n];
        for k in 0..n {
            let (lo, hi) = (pattern.offsets[k], pattern.offsets[k + 1]);
            // The diagonal (k, k) sits in column k; it must be placed in row order among
            // column k's entries, which are filled as rows advance, so place it now.
            diagonal_position[k] = fill[k];
            row_idx[fill[k]] = k;
            fill[k] += 1;
            for e in lo..hi {
                let s = slot[pattern.targets[e] as usize];
                if s != u32::MAX {
                    value_position[e] = fill[s as usize];
                    row_idx[fill[s as usize]] = k;
                    fill[s as usize] += 1;
                }
            }
        }
        Columns {
            symbolic: SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
            value_position,
            diagonal_position,
        }
    }
}

impl ParameterSystem {
    /// The system's pattern for weights with `pattern`'s offsets and targets.
    pub fn new(cloud: &Cloud, pattern: &Weights) -> ParameterSystem {
        let n = cloud.interior.len();
        let slot = cloud.interior_slots();
        let boundary_position: Vec<u32> = cloud
            .roles
            .iter()
            .map(|r| match r {
                Role::Boundary(b) => *b,
                Role::Interior(_) => u32::MAX,
            })
            .collect();
        let nonzeros = n + pattern
            .targets
            .iter()
            .filter(|&&j| slot[j as usize] != u32::MAX)
            .count();
        ParameterSystem {
            n,
            slot,
            boundary_position,
            nonzeros,
            columns: OnceLock::new(),
            symbolic_lu: OnceLock::new(),
            symbolic_mlu: OnceLock::new(),
            ordering: None,
            layout_in: None,
            layout_out: OnceLock::new(),
            tolerance: BICGSTAB_TOLERANCE,
        }
    }

    /// This system, its Krylov solves stopping at the relative residual `tolerance` (the
    /// factorizations solve to rounding whatever it is).
    pub fn with_tolerance(mut self, tolerance: f64) -> ParameterSystem {
        self.tolerance = tolerance;
        self
    }

    /// M's compressed columns for weights with this system's pattern, built once.
    fn columns(&self, pattern: &Weights) -> &Columns {
        self.columns
            .get_or_init(|| Columns::new(self.n, &self.slot, pattern))
    }

    /// This system, eliminating its unknowns in `ordering` (from [`ParameterSystem::ordering`]
    /// of a system on a similar graph of the same cloud) instead of computing a new one.
    pub fn with_ordering(mut self, ordering: Option<Vec<usize>>) -> ParameterSystem {
        self.ordering = ordering.filter(|o| o.len() == self.n);
        self
    }

    /// This system, starting its multigrid from `reuse`'s layout when there is one, and
    /// eliminating in its ordering when that is given too (see [`ParameterSystem::with_ordering`]).
    pub fn with_reuse(self, reuse: Reuse) -> ParameterSystem {
        let mut system = self.with_ordering(reuse.ordering);
        system.layout_in = reuse.layout;
        system
    }

    /// What this system's solve lends the next one on the same points.
    pub fn reuse(&self) -> Reuse {
        Reuse {
            ordering: self.ordering(),
            layout: self.layout_out.get().cloned(),
        }
    }

    /// The M-matrix LU's elimination order, once it has factored.
    pub fn ordering(&self) -> Option<Vec<usize>> {
        self.symbolic_mlu
            .get()
            .and_then(|s| s.as_ref().ok())
            .map(|s| s.ordering().to_vec())
    }

    /// Whether [`Solver::Auto`] picks the M-matrix LU for this pattern (module docs).
    pub fn prefers_mmatrix_lu(&self) -> bool {
        self.n <= AUTO_MLU_SMALL
            || (self.n <= AUTO_MLU_SPARSE && self.per_row() <= AUTO_MLU_SPARSE_ROW)
    }

    /// Nonzeros of M per row.
    fn per_row(&self) -> f64 {
        self.nonzeros as f64 / self.n.max(1) as f64
    }

    /// The solver [`Solver::Auto`] runs on this pattern (module docs): the dense LU on small
    /// systems with dense rows, the M-matrix LU on other small or sparse-and-medium systems,
    /// the multigrid-preconditioned BiCGSTAB otherwise.
    pub fn auto_choice(&self) -> Solver {
        if self.n <= AUTO_DENSE && self.per_row() >= AUTO_DENSE_FILL * self.n as f64 {
            Solver::Dense
        } else if self.prefers_mmatrix_lu() {
            Solver::Lu
        } else {
            Solver::Amg
        }
    }

    /// The number of unknowns n.
    pub fn unknowns(&self) -> usize {
        self.n
    }

    /// M = I − Λ_II for `weights` (which must have this system's pattern).
    pub fn matrix(&self, weights: &Weights) -> SparseColMat<usize, f64> {
        SparseColMat::new(self.columns(weights).symbolic.clone(), self.values(weights))
    }

    /// The CSC values of M, parallel to the pattern's row indices.
    fn values(&self, weights: &Weights) -> Vec<f64> {
        let columns = self.columns(weights);
        let mut values = vec![0.0; columns.symbolic.row_idx().len()];
        for &d in &columns.diagonal_position {
            values[d] = 1.0;
        }
        for (e, &pos) in columns.value_position.iter().enumerate() {
            if pos != usize::MAX {
                values[pos] = -weights.values[e];
            }
        }
        values
    }

    /// The right-hand side Λ_IB U_B, n × 2.
    pub fn rhs(&self, cloud: &Cloud, weights: &Weights) -> Mat<f64> {
        let mut b = Mat::<f64>::zeros(self.n, 2);
        for k in 0..self.n {
            let (targets, values) = weights.row(k);
            for (&j, &w) in targets.iter().zip(values) {
                let p = self.boundary_position[j as usize];
                if p != u32::MAX {
                    let uv = cloud.boundary_uv[p as usize];
                    b[(k, 0)] += w * uv[0];
                    b[(k, 1)] += w * uv[1];
                }
            }
        }
        b
    }

    /// The M-matrix LU's symbolic analysis of this pattern, computed once.
    fn symbolic_mlu(&self, pattern: &Weights) -> Result<Arc<SymbolicMLu>> {
        self.symbolic_mlu
            .get_or_init(|| {
                let symbolic = self.columns(pattern).symbolic.as_ref();
                SymbolicMLu::new(symbolic, self.ordering.as_deref())
                    .map(Arc::new)
                    .map_err(|e| e.to_string())
            })
            .clone()
            .map_err(|reason| Error::SolveFailed { reason })
    }

    /// faer's symbolic LU of this pattern, computed once.
    fn symbolic_faer(&self, pattern: &Weights) -> Result<SymbolicLu<usize>> {
        self.symbolic_lu
            .get_or_init(|| {
                SymbolicLu::try_new(self.columns(pattern).symbolic.as_ref())
                    .map_err(|e| format!("{e:?}"))
            })
            .clone()
            .map_err(|reason| Error::SolveFailed { reason })
    }

    /// Runs the symbolic analysis that `solver` will use on this pattern now, so that it can
    /// overlap the computation of the weights (it depends on the pattern only; on the radius
    /// graph's whole pattern at 20k unknowns, faer's analysis and solve take 1.8× the solve
    /// alone, `pargcn bench --kernels`). A failure is left for the solve to report.
    pub fn analyze(&self, pattern: &Weights, solver: Solver) {
        let _ = match solver {
            Solver::Lu => self.symbolic_mlu(pattern).map(drop),
            Solver::FaerLu => self.symbolic_faer(pattern).map(drop),
            Solver::Auto => match self.auto_choice() {
                Solver::Lu => self.symbolic_mlu(pattern).map(drop),
                Solver::FaerLu => self.symbolic_faer(pattern).map(drop),
                _ => Ok(()),
            },
            Solver::Bicgstab | Solver::Ilu | Solver::Amg | Solver::Dense => Ok(()),
        };
    }

    /// faer's dense LU of M for `weights`, M laid out in full.
    pub fn factor_dense(&self, weights: &Weights) -> Result<Factorization> {
        let mut m = Mat::<f64>::identity(self.n, self.n);
        for k in 0..self.n {
            let (targets, values) = weights.row(k);
            for (&j, &w) in targets.iter().zip(values) {
                let s = self.slot[j as usize];
                if s != u32::MAX {
                    m[(k, s as usize)] -= w;
                }
            }
        }
        DenseLu::new(m)
            .map(Factorization::Dense)
            .ok_or_else(|| Error::SolveFailed {
                reason: "the dense LU met a vanishing pivot (M is singular to rounding)".into(),
            })
    }

    /// The M-matrix LU of M for `weights`, reusing the symbolic analysis.
    pub fn factor(&self, weights: &Weights) -> Result<Factorization> {
        let symbolic = self.symbolic_mlu(weights)?;
        let matrix = self.columns(weights).symbolic.as_ref();
        let lu = MLu::factor(symbolic, matrix, &self.values(weights))?;
        Ok(Factorization::MMatrix(lu))
    }

    /// faer's LU of M for `weights`, reusing the symbolic analysis.
    pub fn factor_faer(&self, weights: &Weights) -> Result<Factorization> {
        let symbolic = self.symbolic_faer(weights)?;
        let matrix = self.matrix(weights);
        let lu = Lu::try_new_with_symbolic(symbolic, matrix.as_ref()).map_err(|e| {
            Error::SolveFailed {
                reason: format!("sparse LU failed: {e:?}"),
            }
        })?;
        Ok(Factorization::Faer(Box::new(lu)))
    }

    /// Solves for the interior parameters; returns U_I (n rows of [u, v]).
    ///
    /// `guess` (n rows) starts BiCGSTAB; the factorizations ignore it.
    pub fn solve(
        &self,
        cloud: &Cloud,
        weights: &Weights,
        solver: Solver,
        guess: Option<&[[f64; 2]]>,
    ) -> Result<Vec<[f64; 2]>> {
        let b = self.rhs(cloud, weights);
        let x = match solver {
            Solver::Lu => self.factor(weights)?.solve(&b),
            Solver::Dense => self.factor_dense(weights)?.solve(&b),
            Solver::FaerLu => self.factor_faer(weights)?.solve(&b),
            Solver::Bicgstab => self.bicgstab(weights, &b, guess)?,
            Solver::Ilu | Solver::Amg => {
                self.preconditioned_or_factor(solver, weights, &b, guess)?
            }
            Solver::Auto => {
                let f = match self.auto_choice() {
                    Solver::Amg => {
                        Ok(self.preconditioned_or_factor(Solver::Amg, weights, &b, guess)?)
                    }
                    Solver::Lu => self.factor(weights).map(|f| f.solve(&b)),
                    Solver::Dense => self.factor_dense(weights).map(|f| f.solve(&b)),
                    _ => self.factor_faer(weights).map(|f| f.solve(&b)),
                };
                match f {
                    Ok(x) => x,
                    Err(_) => self.bicgstab(weights, &b, guess)?,
                }
            }
        };
        let out: Vec<[f64; 2]> = (0..self.n).map(|k| [x[(k, 0)], x[(k, 1)]]).collect();
        if out.iter().any(|u| !(u[0].is_finite() && u[1].is_finite())) {
            return Err(Error::SolveFailed {
                reason: "non-finite parameters".into(),
            });
        }
        Ok(out)
    }

    /// y = M x for one column, over the weight rows.
    fn apply(&self, weights: &Weights, x: &[f64], y: &mut [f64]) {
        use rayon::prelude::*;
        let row = |(k, yk): (usize, &mut f64)| {
            let (targets, values) = weights.row(k);
            let mut acc = x[k];
            for (&j, &w) in targets.iter().zip(values) {
                let s = self.slot[j as usize];
                if s != u32::MAX {
                    acc -= w * x[s as usize];
                }
            }
            *yk = acc;
        };
        if self.n < super::PARALLEL_ROWS {
            y.iter_mut().enumerate().for_each(row);
        } else {
            y.par_iter_mut()
                .enumerate()
                .with_min_len(4096)
                .for_each(row);
        }
    }

    fn bicgstab(
        &self,
        weights: &Weights,
        b: &Mat<f64>,
        guess: Option<&[[f64; 2]]>,
    ) -> Result<Mat<f64>> {
        let n = self.n;
        self.by_columns_iterated(b, guess, |rhs, x0| {
            bicgstab(
                &|x, y| self.apply(weights, x, y),
                &|r, z| z.copy_from_slice(r),
                &rhs,
                x0,
                self.tolerance,
                20 * n.max(50),
            )
        })
    }

    /// BiCGSTAB right-preconditioned by ILU(0) ([`Solver::Ilu`]) or the multigrid
    /// ([`Solver::Amg`]) from `guess` (else from the right-hand side), the two columns side
    /// by side; faer's LU where the preconditioner cannot be built or the iteration fails.
    fn preconditioned_or_factor(
        &self,
        solver: Solver,
        weights: &Weights,
        b: &Mat<f64>,
        guess: Option<&[[f64; 2]]>,
    ) -> Result<Mat<f64>> {
        let x = if solver == Solver::Ilu {
            let ilu = super::ilu::Ilu0::new(weights, &self.slot, self.n);
            self.preconditioned(ilu.as_ref(), ILU_ITERATIONS, b, guess)
        } else {
            let amg = super::amg::Amg::new(weights, &self.slot, self.n, self.layout_in.as_deref());
            if let Some(amg) = &amg {
                let _ = self.layout_out.set(Arc::new(amg.layout()));
            }
            self.preconditioned(amg.as_ref(), AMG_ITERATIONS, b, guess)
        };
        match x {
            Some(x) => Ok(x),
            None => Ok(self.factor_faer(weights)?.solve(b)),
        }
    }

    fn preconditioned(
        &self,
        pre: Option<&(impl Preconditioner + Sync)>,
        max_iterations: usize,
        b: &Mat<f64>,
        guess: Option<&[[f64; 2]]>,
    ) -> Option<Mat<f64>> {
        let pre = pre?;
        self.by_columns_iterated(b, guess, |rhs, x0| {
            bicgstab(
                &|x: &[f64], y: &mut [f64]| pre.apply(x, y),
                &|r: &[f64], z: &mut [f64]| pre.precondition(r, z),
                &to_order(pre.order(), &rhs),
                to_order(pre.order(), &x0),
                self.tolerance,
                max_iterations,
            )
            .map(|x| from_order(pre.order(), &x))
        })
        .ok()
    }

    /// `solve(rhs, x0)` on the u and v columns of `b`, each started from its column of
    /// `guess` (else from the right-hand side), on two threads for large systems.
    fn by_columns_iterated(
        &self,
        b: &Mat<f64>,
        guess: Option<&[[f64; 2]]>,
        solve: impl Fn(Vec<f64>, Vec<f64>) -> Result<Vec<f64>> + Sync,
    ) -> Result<Mat<f64>> {
        let n = self.n;
        let column = |c: usize| -> Result<Vec<f64>> {
            let rhs: Vec<f64> = (0..n).map(|k| b[(k, c)]).collect();
            let x0: Vec<f64> = match guess {
                Some(g) => g.iter().map(|u| u[c]).collect(),
                None => rhs.clone(),
            };
            solve(rhs, x0)
        };
        let (u, v) = if n < super::PARALLEL_ROWS {
            (column(0), column(1))
        } else {
            rayon::join(|| column(0), || column(1))
        };
        let (u, v) = (u?, v?);
        Ok(Mat::from_fn(n, 2, |k, c| if c == 0 { u[k] } else { v[k] }))
    }
}

/// The most iterations of the ILU(0)-preconditioned BiCGSTAB before it gives up for a
/// factorization ...
pub const ILU_ITERATIONS: usize = 2_000;
/// ... and of the multigrid-preconditioned one, which needs 15–25 on the lpsp and
/// post-processing systems (100 to 1M unknowns) and about 120 on the radius graph's uniform
/// weights at 100k: a system that needs several times that is one the hierarchy does not
/// fit, and the LU is quicker than going on.
pub const AMG_ITERATIONS: usize = 500;

/// An LU factorization of M, for forward and transposed (adjoint) solves.
pub enum Factorization {
    MMatrix(MLu),
    // Boxed: faer's LU is several times the size of the M-matrix one.
    Faer(Box<Lu<usize, f64>>),
    Dense(DenseLu),
}

impl Factorization {
    /// X = M⁻¹ B.
    pub fn solve(&self, b: &Mat<f64>) -> Mat<f64> {
        match self {
            Factorization::Faer(lu) => lu.solve(b),
            Factorization::MMatrix(lu) => by_columns(b, |col, work| lu.solve_in_place(col, work)),
            Factorization::Dense(lu) => lu.solve(b, false),
        }
    }

    /// X = M⁻ᵀ B, the adjoint solve.
    pub fn solve_transpose(&self, b: &Mat<f64>) -> Mat<f64> {
        match self {
            Factorization::Faer(lu) => {
                let mut x = b.clone();
                lu.solve_transpose_in_place(x.as_mut());
                x
            }
            Factorization::MMatrix(lu) => {
                by_columns(b, |col, work| lu.solve_transpose_in_place(col, work))
            }
            Factorization::Dense(lu) => lu.solve(b, true),
        }
    }
}

fn by_columns(b: &Mat<f64>, f: impl Fn(&mut [f64], &mut Vec<f64>)) -> Mat<f64> {
    let (n, c) = (b.nrows(), b.ncols());
    let mut out = Mat::<f64>::zeros(n, c);
    let mut col = vec![0.0; n];
    let mut work = Vec::with_capacity(n);
    for j in 0..c {
        col.iter_mut().enumerate().for_each(|(i, x)| *x = b[(i, j)]);
        f(&mut col, &mut work);
        for (i, &x) in col.iter().enumerate() {
            out[(i, j)] = x;
        }
    }
    out
}

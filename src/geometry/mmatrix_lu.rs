//! Sparse LU without pivoting for the parameter system M = I − Λ_II, which is a nonsingular
//! M-matrix (unit diagonal, non-positive off-diagonal entries, weakly row-diagonally dominant,
//! every row reaching a strictly dominant one). Gaussian elimination of such a matrix needs no
//! pivoting: every Schur complement is again an M-matrix, so the pivots stay positive and the
//! growth is bounded. Without pivoting the factors' structure is known before any value is,
//! which makes the analysis cheap: this is what lets a 264-point cloud solve in tens of
//! microseconds instead of the hundreds that a general pivoting LU spends analysing.
//!
//! Steps (Davis, *Direct Methods for Sparse Linear Systems*, ch. 4 and 6):
//! 1. **Ordering**: approximate minimum degree (faer's AMD) on the pattern of M + Mᵀ. A
//!    geometric nested dissection (each set split at the median of its widest unit-cube
//!    coordinate, the lower half's points next to the upper half as separator, leaves of 32)
//!    took 1.5–1.6× AMD's time for the whole first lpsp solve at 2k and 12k unknowns
//!    (`pargcn bench --kernels`, 2026-12-20) and 1.6–1.8× at 50k and 100k (one run each):
//!    AMD stays.
//! 2. **Symbolic**: the elimination tree of the permuted symmetric pattern; row k of L and
//!    column k of U share the pattern ereach(k), the nodes of the row subtree of k, listed
//!    in topological order (no sort needed).
//! 3. **Numeric**, up-looking (bordering): for k = 0..n, row k of L from Uᵀ x = B[k, :k] and
//!    column k of U from L y = B[:k, k], two sparse triangular solves over the same pattern,
//!    then U[k, k] = B[k, k] − x·y.
//!
//! The symbolic part depends only on the pattern and is reused across weight values.

use crate::error::{Error, Result};
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

/// The ordering and the factors' pattern of one matrix pattern.
#[derive(Debug, Clone)]
pub struct SymbolicMLu {
    n: usize,
    /// `perm[k]`: the original index of the k-th eliminated unknown.
    perm: Vec<usize>,
    /// `perm_inv[i]`: the elimination position of original index i.
    perm_inv: Vec<usize>,
    /// Row k of L (and column k of U) has pattern `pattern[ptr[k]..ptr[k + 1]]`, in
    /// topological order of the elimination tree.
    ptr: Vec<usize>,
    pattern: Vec<u32>,
}

/// The numeric factors P M Pᵀ = L U (L unit lower by rows, U upper by columns).
#[derive(Debug, Clone)]
pub struct MLu {
    symbolic: std::sync::Arc<SymbolicMLu>,
    l: Vec<f64>,
    u: Vec<f64>,
    diag: Vec<f64>,
}

impl SymbolicMLu {
    /// Analyses the pattern of an n × n matrix given in CSC form (sorted rows per column).
    ///
    /// `ordering` (elimination order, `ordering[k]` = original index) replaces AMD: a system
    /// on nearly the same graph (post-processing after LPSP) reuses the first one's, which
    /// saves the most expensive step of the analysis at a small cost in fill.
    pub fn new(
        a: SymbolicSparseColMatRef<'_, usize>,
        ordering: Option<&[usize]>,
    ) -> Result<SymbolicMLu> {
        let n = a.nrows();
        let col_ptr = a.col_ptr();
        let row_idx = a.row_idx();
        let mut perm = vec![0usize; n];
        let mut perm_inv = vec![0usize; n];
        match ordering {
            Some(order) if order.len() == n => {
                perm.copy_from_slice(order);
                for (k, &p) in perm.iter().enumerate() {
                    perm_inv[p] = k;
                }
            }
            _ if n > 0 => {
                let mut mem = MemBuffer::new(amd::order_scratch::<usize>(n, row_idx.len()));
                amd::order(
                    &mut perm,
                    &mut perm_inv,
                    a,
                    amd::Control::default(),
                    MemStack::new(&mut mem),
                )
                .map_err(|e| Error::SolveFailed {
                    reason: format!("ordering failed: {e:?}"),
                })?;
            }
            _ => {}
        }
        // The permuted symmetric pattern, as lists of lower neighbours j < k per row k (CSR).
        let mut lower_ptr = vec![0usize; n + 1];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
                let (i, j) = (perm_inv[r], perm_inv[c]);
                if i != j {
                    lower_ptr[i.max(j) + 1] += 1;
                }
            }
        }
        for k in 0..n {
            lower_ptr[k + 1] += lower_ptr[k];
        }
        let mut fill = lower_ptr.clone();
        let mut lower_idx = vec![0u32; lower_ptr[n]];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
                let (i, j) = (perm_inv[r], perm_inv[c]);
                if i != j {
                    let (hi, lo) = if i > j { (i, j) } else { (j, i) };
                    lower_idx[fill[hi]] = lo as u32;
                    fill[hi] += 1;
                }
            }
        }
        let lower = |k: usize| &lower_idx[lower_ptr[k]..lower_ptr[k + 1]];
        // Elimination tree (Liu's algorithm with path compression).
        let mut parent = vec![usize::MAX; n];
        let mut ancestor = vec![usize::MAX; n];
        for k in 0..n {
            for &j in lower(k) {
                let mut i = j as usize;
                while i != usize::MAX && i < k {
                    let next = ancestor[i];
                    ancestor[i] = k;
                    if next == usize::MAX {
                        parent[i] = k;
                        break;
                    }
                    i = next;
                }
            }
        }
        // Row patterns: ereach(k), the union of the tree paths from each lower neighbour to k,
        // in topological order (every node after its descendants), which is all the numeric
        // phase needs: each path is stacked in front of the earlier ones, whose nodes are its
        // ancestors (Davis, cs_ereach).
        let mut mark = vec![usize::MAX; n];
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        let mut pattern: Vec<u32> = Vec::new();
        let mut stack = vec![0u32; n];
        let mut path: Vec<u32> = Vec::new();
        for k in 0..n {
            mark[k] = k;
            let mut top = n;
            for &j in lower(k) {
                let mut i = j as usize;
                path.clear();
                while mark[i] != k {
                    mark[i] = k;
                    path.push(i as u32);
                    i = parent[i];
                    if i == usize::MAX {
                        break;
                    }
                }
                top -= path.len();
                stack[top..top + path.len()].copy_from_slice(&path);
            }
            pattern.extend_from_slice(&stack[top..n]);
            ptr.push(pattern.len());
        }
        Ok(SymbolicMLu {
            n,
            perm,
            perm_inv,
            ptr,
            pattern,
        })
    }

    /// The elimination order (`ordering()[k]` = original index of the k-th unknown).
    pub fn ordering(&self) -> &[usize] {
        &self.perm
    }

    /// Entries of L (strictly lower), equal to those of U (strictly upper).
    pub fn factor_entries(&self) -> usize {
        self.pattern.len()
    }

    fn row(&self, k: usize) -> std::ops::Range<usize> {
        self.ptr[k]..self.ptr[k + 1]
    }
}

impl MLu {
    /// Factors the matrix with the analysed pattern whose values are given column by column
    /// (`col_ptr`/`row_idx` as analysed, `values` parallel to `row_idx`), and whose rows are
    /// given by `row_entries(r)` = (column, value) pairs of row r.
    pub fn factor(
        symbolic: std::sync::Arc<SymbolicMLu>,
        a: SymbolicSparseColMatRef<'_, usize>,
        values: &[f64],
    ) -> Result<MLu> {
        let s = &*symbolic;
        let n = s.n;
        let (col_ptr, row_idx) = (a.col_ptr(), a.row_idx());
        // Row access to the original matrix: its transpose in CSC form.
        let mut row_ptr = vec![0usize; n + 1];
        for &r in row_idx {
            row_ptr[r + 1] += 1;
        }
        for r in 0..n {
            row_ptr[r + 1] += row_ptr[r];
        }
        let mut fill = row_ptr.clone();
        let mut row_col = vec![0usize; row_idx.len()];
        let mut row_val = vec![0.0; row_idx.len()];
        for c in 0..n {
            for e in col_ptr[c]..col_ptr[c + 1] {
                let r = row_idx[e];
                row_col[fill[r]] = c;
                row_val[fill[r]] = values[e];
                fill[r] += 1;
            }
        }
        let mut l = vec![0.0; s.pattern.len()];
        let mut u = vec![0.0; s.pattern.len()];
        let mut diag = vec![0.0; n];
        let mut x = vec![0.0; n];
        let mut y = vec![0.0; n];
        for k in 0..n {
            let orig = s.perm[k];
            let mut d = 0.0;
            // Row k of B = P M Pᵀ left of the diagonal, and column k above it.
            for e in row_ptr[orig]..row_ptr[orig + 1] {
                let j = s.perm_inv[row_col[e]];
                if j < k {
                    x[j] = row_val[e];
                } else if j == k {
                    d = row_val[e];
                }
            }
            for e in col_ptr[orig]..col_ptr[orig + 1] {
                let i = s.perm_inv[row_idx[e]];
                if i < k {
                    y[i] = values[e];
                }
            }
            let range = s.row(k);
            for &j in &s.pattern[range.clone()] {
                let j = j as usize;
                let rj = s.row(j);
                let (mut sx, mut sy) = (x[j], y[j]);
                for (t, &i) in s.pattern[rj.clone()].iter().enumerate() {
                    let i = i as usize;
                    sx -= x[i] * u[rj.start + t];
                    sy -= l[rj.start + t] * y[i];
                }
                x[j] = sx / diag[j];
                y[j] = sy;
            }
            for (t, &j) in s.pattern[range.clone()].iter().enumerate() {
                let j = j as usize;
                d -= x[j] * y[j];
                l[range.start + t] = x[j];
                u[range.start + t] = y[j];
                x[j] = 0.0;
                y[j] = 0.0;
            }
            if !(d > 0.0 && d.is_finite()) {
                return Err(Error::SolveFailed {
                    reason: format!("pivot {k} is {d}: the matrix is not a nonsingular M-matrix"),
                });
            }
            diag[k] = d;
        }
        Ok(MLu {
            symbolic,
            l,
            u,
            diag,
        })
    }

    /// Solves M x = b in place (one right-hand side).
    pub fn solve_in_place(&self, b: &mut [f64], work: &mut Vec<f64>) {
        let s = &*self.symbolic;
        work.clear();
        work.extend(s.perm.iter().map(|&p| b[p]));
        let z = &mut work[..];
        for k in 0..s.n {
            let r = s.row(k);
            let mut acc = z[k];
            for (t, &j) in s.pattern[r.clone()].iter().enumerate() {
                acc -= self.l[r.start + t] * z[j as usize];
            }
            z[k] = acc;
        }
        for k in (0..s.n).rev() {
            let w = z[k] / self.diag[k];
            z[k] = w;
            let r = s.row(k);
            for (t, &i) in s.pattern[r.clone()].iter().enumerate() {
                z[i as usize] -= self.u[r.start + t] * w;
            }
        }
        for k in 0..s.n {
            b[s.perm[k]] = z[k];
        }
    }

    /// Solves Mᵀ x = b in place (the adjoint).
    pub fn solve_transpose_in_place(&self, b: &mut [f64], work: &mut Vec<f64>) {
        let s = &*self.symbolic;
        work.clear();
        work.extend(s.perm.iter().map(|&p| b[p]));
        let t = &mut work[..];
        for k in 0..s.n {
            let r = s.row(k);
            let mut acc = t[k];
            for (q, &i) in s.pattern[r.clone()].iter().enumerate() {
                acc -= self.u[r.start + q] * t[i as usize];
            }
            t[k] = acc / self.diag[k];
        }
        for k in (0..s.n).rev() {
            let w = t[k];
            let r = s.row(k);
            for (q, &j) in s.pattern[r.clone()].iter().enumerate() {
                t[j as usize] -= self.l[r.start + q] * w;
            }
        }
        for k in 0..s.n {
            b[s.perm[k]] = t[k];
        }
    }
}

//! ILU(0), the incomplete LU factorization on the pattern of M = I − Λ_II itself (Saad,
//! *Iterative Methods for Sparse Linear Systems*, §10.3): the preconditioner of the
//! warm-started Krylov solve ([`super::solve::Solver::Ilu`]).
//!
//! M is an M-matrix (unit diagonal, non-positive off-diagonal, weakly diagonally dominant by
//! rows), for which ILU(0) exists with positive pivots (Meijerink & van der Vorst 1977); a
//! pivot that still comes out non-positive (rounding on a nearly singular system) is
//! reported, and the caller factors instead.

use super::sparse::{Csr, breadth_first_order};
use super::weights::Weights;

/// The matrix M in compressed rows, and its ILU(0) factors on the same pattern.
pub struct Ilu0 {
    /// The interior slot of each row: unknowns are numbered breadth-first, since ILU(0)
    /// in input order (random on many scans and every synthetic cloud) preconditions poorly.
    order: Vec<u32>,
    matrix: Csr,
    /// L (unit lower, below the diagonal) and U (diagonal and above) packed on M's pattern.
    factors: Vec<f64>,
    diagonal: Vec<usize>,
}

impl Ilu0 {
    /// M's rows for `weights` (`slot`: each global index's interior slot, `u32::MAX` for
    /// boundary points), factored; `None` if a pivot is not positive.
    pub fn new(weights: &Weights, slot: &[u32], n: usize) -> Option<Ilu0> {
        let order = breadth_first_order(weights, slot, n);
        let m = Csr::from_weights(weights, slot, &order);
        let diagonal = m.diagonal_positions();
        let mut ilu = Ilu0 {
            order,
            factors: m.val.clone(),
            matrix: m,
            diagonal,
        };
        ilu.factor().then_some(ilu)
    }

    /// The IKJ variant of Gaussian elimination, dropping every fill-in.
    fn factor(&mut self) -> bool {
        let n = self.diagonal.len();
        let (row_ptr, col) = (&self.matrix.row_ptr, &self.matrix.col);
        let mut position = vec![usize::MAX; n];
        for i in 0..n {
            let (lo, hi) = (row_ptr[i], row_ptr[i + 1]);
            for p in lo..hi {
                position[col[p] as usize] = p;
            }
            for p in lo..self.diagonal[i] {
                let k = col[p] as usize;
                let l = self.factors[p] / self.factors[self.diagonal[k]];
                self.factors[p] = l;
                for q in self.diagonal[k] + 1..row_ptr[k + 1] {
                    let at = position[col[q] as usize];
                    if at != usize::MAX {
                        self.factors[at] -= l * self.factors[q];
                    }
                }
            }
            for p in lo..hi {
                position[col[p] as usize] = usize::MAX;
            }
            let pivot = self.factors[self.diagonal[i]];
            if !(pivot > 0.0 && pivot.is_finite()) {
                return false;
            }
        }
        true
    }

    /// The interior slot of each row.
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// y = M x (rows' numbering).
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        self.matrix.apply(x, y);
    }

    /// z = (LU)⁻¹ r: one forward and one backward substitution.
    pub fn precondition(&self, r: &[f64], z: &mut [f64]) {
        let n = self.diagonal.len();
        for i in 0..n {
            let mut acc = r[i];
            for p in self.matrix.row_ptr[i]..self.diagonal[i] {
                acc -= self.factors[p] * z[self.matrix.col[p] as usize];
            }
            z[i] = acc;
        }
        for i in (0..n).rev() {
            let d = self.diagonal[i];
            let mut acc = z[i];
            for p in d + 1..self.matrix.row_ptr[i + 1] {
                acc -= self.factors[p] * z[self.matrix.col[p] as usize];
            }
            z[i] = acc / self.factors[d];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::sparse::{from_order, to_order};
    use super::*;

    /// A chain of n interior points between two boundary points, weights ½ and ½ (with a
    /// lopsided row so that M is not symmetric): M is tridiagonal, its LU has no fill, so
    /// ILU(0) is the exact LU and preconditioning M x gives x back.
    #[test]
    fn ilu0_is_the_exact_lu_when_nothing_fills_in() {
        let n = 50;
        let (left, right) = (n as u32, n as u32 + 1);
        let rows = (0..n)
            .map(|k| {
                let before = if k == 0 { left } else { k as u32 - 1 };
                let after = if k + 1 == n { right } else { k as u32 + 1 };
                let w = if k % 3 == 0 { 0.3 } else { 0.5 };
                (vec![before, after], vec![w, 1.0 - w], false)
            })
            .collect();
        let weights = Weights::from_rows(rows);
        let slot: Vec<u32> = (0..n as u32).chain([u32::MAX, u32::MAX]).collect();
        let ilu = Ilu0::new(&weights, &slot, n).unwrap();
        let x: Vec<f64> = (0..n).map(|k| ((k * 7) % 5) as f64 - 2.0).collect();
        let mut mx = vec![0.0; n];
        ilu.apply(&to_order(ilu.order(), &x), &mut mx);
        let mx = from_order(ilu.order(), &mx);
        // M x by hand: x_k − w x_{k−1} − (1 − w) x_{k+1}.
        for k in 0..n {
            let w = if k % 3 == 0 { 0.3 } else { 0.5 };
            let before = if k == 0 { 0.0 } else { x[k - 1] };
            let after = if k + 1 == n { 0.0 } else { x[k + 1] };
            assert!((mx[k] - (x[k] - w * before - (1.0 - w) * after)).abs() < 1e-14);
        }
        let mut back = vec![0.0; n];
        ilu.precondition(&to_order(ilu.order(), &mx), &mut back);
        let back = from_order(ilu.order(), &back);
        let error = back
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(error < 1e-12, "error {error}");
    }
}

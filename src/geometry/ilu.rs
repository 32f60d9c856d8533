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
    row_ptr: Vec<usize>,
    col: Vec<u32>,
    /// M's values.
    matrix: Vec<f64>,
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
            row_ptr: m.row_ptr,
            col: m.col,
            matrix: m.val,
            diagonal,
        };
        ilu.factor().then_some(ilu)
    }

    /// The IKJ variant of Gaussian elimination, dropping every fill-in.
    fn factor(&mut self) -> bool {
        let n = self.diagonal.len();
        let mut position = vec![usize::MAX; n];
        for i in 0..n {
            let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
            for p in lo..hi {
                position[self.col[p] as usize] = p;
            }
            for p in lo..self.diagonal[i] {
                let k = self.col[p] as usize;
                let l = self.factors[p] / self.factors[self.diagonal[k]];
                self.factors[p] = l;
                for q in self.diagonal[k] + 1..self.row_ptr[k + 1] {
                    let at = position[self.col[q] as usize];
                    if at != usize::MAX {
                        self.factors[at] -= l * self.factors[q];
                    }
                }
            }
            for p in lo..hi {
                position[self.col[p] as usize] = usize::MAX;
            }
            let pivot = self.factors[self.diagonal[i]];
            if !(pivot > 0.0 && pivot.is_finite()) {
                return false;
            }
        }
        true
    }

    /// `x` (one value per interior slot) in this factorization's numbering.
    pub fn to_rows(&self, x: &[f64]) -> Vec<f64> {
        self.order.iter().map(|&k| x[k as usize]).collect()
    }

    /// [`Ilu0::to_rows`] undone.
    pub fn from_rows(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; x.len()];
        for (&k, &v) in self.order.iter().zip(x) {
            out[k as usize] = v;
        }
        out
    }

    /// y = M x (rows' numbering).
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
            *yi = self.col[lo..hi]
                .iter()
                .zip(&self.matrix[lo..hi])
                .map(|(&c, &v)| v * x[c as usize])
                .sum();
        }
    }

    /// z = (LU)⁻¹ r: one forward and one backward substitution.
    pub fn precondition(&self, r: &[f64], z: &mut [f64]) {
        let n = self.diagonal.len();
        for i in 0..n {
            let mut acc = r[i];
            for p in self.row_ptr[i]..self.diagonal[i] {
                acc -= self.factors[p] * z[self.col[p] as usize];
            }
            z[i] = acc;
        }
        for i in (0..n).rev() {
            let d = self.diagonal[i];
            let mut acc = z[i];
            for p in d + 1..self.row_ptr[i + 1] {
                acc -= self.factors[p] * z[self.col[p] as usize];
            }
            z[i] = acc / self.factors[d];
        }
    }
}

#[cfg(test)]
mod tests {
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
        ilu.apply(&ilu.to_rows(&x), &mut mx);
        let mx = ilu.from_rows(&mx);
        // M x by hand: x_k − w x_{k−1} − (1 − w) x_{k+1}.
        for k in 0..n {
            let w = if k % 3 == 0 { 0.3 } else { 0.5 };
            let before = if k == 0 { 0.0 } else { x[k - 1] };
            let after = if k + 1 == n { 0.0 } else { x[k + 1] };
            assert!((mx[k] - (x[k] - w * before - (1.0 - w) * after)).abs() < 1e-14);
        }
        let mut back = vec![0.0; n];
        ilu.precondition(&ilu.to_rows(&mx), &mut back);
        let back = ilu.from_rows(&back);
        let error = back
            .iter()
            .zip(&x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(error < 1e-12, "error {error}");
    }
}

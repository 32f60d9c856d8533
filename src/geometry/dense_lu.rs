//! The one dense LU of the geometry: faer's, with partial pivoting, shared by the multigrid's
//! coarsest level ([`super::amg`]) and by [`super::solve::Solver::Dense`] (small systems whose
//! rows are dense, as the network's weights on a small cloud).
//!
//! It factors and solves on this thread (`Par::Seq`) whatever faer's global setting, so that
//! the binary (faer on one thread) and a library caller (faer on rayon) give the same answer
//! bit for bit.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::factor::{lu_in_place, lu_in_place_scratch};
use faer::linalg::lu::partial_pivoting::solve::{
    solve_in_place, solve_in_place_scratch, solve_transpose_in_place,
};
use faer::{Mat, MatMut, Par};

/// P A = L U of a square matrix.
#[derive(Debug, Clone)]
pub struct DenseLu {
    /// L (unit lower, below the diagonal) and U (upper) in one matrix.
    lu: Mat<f64>,
    forward: Vec<usize>,
    inverse: Vec<usize>,
}

impl DenseLu {
    /// The LU of `a`, or `None` when a pivot falls to 1e-14 of a's largest entry or below
    /// (singular to rounding) or is not finite.
    pub fn new(mut a: Mat<f64>) -> Option<DenseLu> {
        let n = a.nrows();
        debug_assert_eq!(n, a.ncols());
        let mut scale = 0.0f64;
        for j in 0..n {
            for i in 0..n {
                scale = scale.max(a[(i, j)].abs());
            }
        }
        let (mut forward, mut inverse) = (vec![0usize; n], vec![0usize; n]);
        let mut memory = MemBuffer::new(lu_in_place_scratch::<usize, f64>(
            n,
            n,
            Par::Seq,
            Default::default(),
        ));
        lu_in_place(
            a.as_mut(),
            &mut forward,
            &mut inverse,
            Par::Seq,
            MemStack::new(&mut memory),
            Default::default(),
        );
        let singular = (0..n).any(|k| !(a[(k, k)].abs() > 1e-14 * scale));
        (!singular).then_some(DenseLu {
            lu: a,
            forward,
            inverse,
        })
    }

    /// X := A⁻¹ X, or A⁻ᵀ X when `transpose`.
    pub fn solve_in_place(&self, x: MatMut<'_, f64>, transpose: bool) {
        let n = self.lu.nrows();
        let perm = faer::perm::PermRef::new_checked(&self.forward, &self.inverse, n);
        let mut memory =
            MemBuffer::new(solve_in_place_scratch::<usize, f64>(n, x.ncols(), Par::Seq));
        let (lu, stack) = (self.lu.as_ref(), MemStack::new(&mut memory));
        if transpose {
            solve_transpose_in_place(lu, lu, perm, x, Par::Seq, stack);
        } else {
            solve_in_place(lu, lu, perm, x, Par::Seq, stack);
        }
    }

    /// A⁻¹ B, or A⁻ᵀ B when `transpose`, as a new matrix.
    pub fn solve(&self, b: &Mat<f64>, transpose: bool) -> Mat<f64> {
        let mut x = b.clone();
        self.solve_in_place(x.as_mut(), transpose);
        x
    }

    /// x := A⁻¹ x for one vector.
    pub fn solve_vector(&self, x: &mut [f64]) {
        let n = x.len();
        self.solve_in_place(MatMut::from_column_major_slice_mut(x, n, 1), false);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 × 3 system that needs a row exchange (a zero in the first pivot), forward and
    /// transposed, and a singular matrix refused.
    #[test]
    fn the_dense_lu_solves_exactly() {
        let a = Mat::from_fn(3, 3, |i, j| {
            [[0.0, 2.0, 1.0], [1.0, 3.0, -1.0], [4.0, 0.0, 1.0]][i][j]
        });
        let lu = DenseLu::new(a.clone()).unwrap();
        let exact = Mat::from_fn(3, 1, |i, _| [1.0, -2.0, 0.5][i]);
        for transpose in [false, true] {
            let mut x = if transpose {
                a.transpose() * &exact
            } else {
                &a * &exact
            };
            lu.solve_in_place(x.as_mut(), transpose);
            for i in 0..3 {
                assert!((x[(i, 0)] - exact[(i, 0)]).abs() < 1e-14, "{transpose}");
            }
        }
        let mut v = [2.5, 3.5, 4.5];
        lu.solve_vector(&mut v);
        assert!(
            v.iter()
                .zip([1.0, 1.0, 0.5])
                .all(|(x, e)| (x - e).abs() < 1e-14),
            "{v:?}"
        );
        let singular = Mat::from_fn(2, 2, |i, j| [[1.0, 2.0], [2.0, 4.0]][i][j]);
        assert!(DenseLu::new(singular).is_none());
    }
}

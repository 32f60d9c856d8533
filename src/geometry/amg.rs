//! Smoothed-aggregation algebraic multigrid (Vaněk, Mandel & Brezina 1996) for
//! M = I − Λ_II: the preconditioner of the Krylov solve on large systems
//! ([`super::solve::Solver::Amg`]).
//!
//! An LU's fill on these planar-graph systems grows like n log n and its work like n^1.5;
//! ILU(0)-BiCGSTAB's iterations grow with the graph's diameter. A multigrid cycle costs a few
//! products with M whatever n, and the number of cycles barely grows with n: at 100k unknowns
//! and beyond it is what makes the solve cheap in time and in memory (the measured table is
//! in [`super::solve`]).
//!
//! The hierarchy, built once a system:
//! - **Strength.** j is a strong neighbour of i when −a_ij ≥ θ·max_k(−a_ik) in row i or in
//!   row j ([`STRENGTH`] = θ); relative to the row, so that the radius graph's 37 small
//!   weights a row count as its 6 larger ones do.
//! - **Aggregates** (Vaněk's three passes): a point whose strong neighbours are all free
//!   forms an aggregate with them; a point left over joins the aggregate it is most strongly
//!   tied to; points with no strong neighbour stay out (the smoother solves their rows).
//! - **Prolongation** P = (I − ω D⁻¹A) P̂ with P̂ the aggregates' indicator (the constant,
//!   which M maps to zero away from the boundary, is reproduced on every aggregate) and
//!   ω = 4/3 over Gershgorin's bound on ρ(D⁻¹A); restriction Pᵀ; coarse system Pᵀ A P.
//! - Levels until at most [`COARSEST`] unknowns, solved by a dense LU.
//!
//! The cycle is a V(0, 2)-cycle started from zero: the coarse correction first, then one
//! forward and one backward Gauss–Seidel sweep; a fixed linear operator, as a right
//! preconditioner of BiCGSTAB must be. On the 100k-point lpsp system, V(0, 2) took 320 ms
//! for the whole solve, V(0, 1) 363, V(1, 1) 436, V(0, 3) 325; GMRES(30) in BiCGSTAB's place
//! needed as many cycles (34) and lost to it on the orthogonalization.
//!
//! **What limits it.** The two-grid rate on the lpsp systems is about 0.7 a cycle (0.26 on
//! the 5-point Laplacian of the tests, 0.46 on the radius graph's uniform weights), and
//! neither more sweeps, a W-cycle, a smoother ω, a Petrov–Galerkin restriction (Pᵀ smoothed
//! with Aᵀ, or weighted by a left near-null vector) nor scaling the coarse correction
//! changed it: the slow error is the smoothest mode, which suggests the row-normalized,
//! strongly non-symmetric M (a near-duplicate point puts 0.93 of its row on its twin) makes
//! the Galerkin coarse operator a non-conservative discretization. BiCGSTAB brings the
//! residual down ten orders in 18–20 iterations regardless; a better coarse operator is
//! the next thing to try (Notay's aggregation with a K-cycle is proven on non-symmetric
//! M-matrices). The unknowns are numbered breadth-first
//! ([`breadth_first_order`]), which keeps the sweeps' reads near each other in memory and
//! the aggregates compact.

use super::dense_lu::DenseLu;
use super::sparse::{Csr, PaddedRows, breadth_first_order, build_rows, push_summed};
use super::weights::Weights;

/// The strength threshold θ (module docs).
pub const STRENGTH: f64 = 0.25;
/// The coarsest level has at most this many unknowns.
pub const COARSEST: usize = 200;
/// A hierarchy whose coarsening stalls above this many unknowns is given up (the caller
/// factors instead): the dense LU of the last level would cost more than the solve.
pub const COARSEST_LIMIT: usize = 2_000;

/// One level above the coarsest: its matrix and the transfers to the next, in the padded
/// layout the cycle runs fastest on ([`PaddedRows`]).
struct Level {
    a: PaddedRows,
    inverse_diagonal: Vec<f64>,
    /// Prolongation from the next coarser level.
    p: PaddedRows,
    /// Restriction, Pᵀ.
    r: PaddedRows,
}

/// What one hierarchy lends the next system on the same points (post-processing's after
/// the first solve's): the numbering of the unknowns and the finest level's aggregates,
/// which a graph of the same points triangulated again aggregates about as well.
#[derive(Debug, Clone, Default)]
pub struct Layout {
    /// The interior slot of each fine row.
    order: Vec<u32>,
    /// Each fine row's aggregate ([`FREE`] for none), empty when M was the coarsest level.
    aggregate: Vec<u32>,
    count: usize,
}

/// The multigrid hierarchy of one M.
pub struct Amg {
    /// The numbering (breadth-first) and the finest aggregates.
    layout: Layout,
    levels: Vec<Level>,
    /// The coarsest matrix (M itself when M is already small enough).
    coarsest_matrix: Csr,
    coarsest: DenseLu,
}

impl Amg {
    /// The hierarchy of M for `weights` (`slot`: each global index's interior slot,
    /// `u32::MAX` for boundary points), with `layout`'s numbering and finest aggregates when
    /// given (from [`Amg::layout`] of a system on the same points); `None` when a diagonal
    /// vanishes, the coarsening stalls above [`COARSEST_LIMIT`] or the coarsest system is
    /// singular.
    pub fn new(weights: &Weights, slot: &[u32], n: usize, layout: Option<&Layout>) -> Option<Amg> {
        let reused = layout.filter(|l| l.order.len() == n);
        let order = reused.map_or_else(
            || breadth_first_order(weights, slot, n),
            |l| l.order.clone(),
        );
        let mut a = Csr::from_weights(weights, slot, &order);
        let mut levels = Vec::new();
        let mut finest = (Vec::new(), 0);
        while a.nrows() > COARSEST {
            let inverse_diagonal = inverse_diagonal(&a)?;
            let (aggregate, count) = match reused {
                Some(l) if levels.is_empty() && l.aggregate.len() == n => {
                    (l.aggregate.clone(), l.count)
                }
                _ => aggregates(&a),
            };
            if count == 0 || count * 10 > a.nrows() * 9 {
                break;
            }
            if levels.is_empty() {
                finest = (aggregate.clone(), count);
            }
            let p = smoothed_prolongation(&a, &inverse_diagonal, &aggregate, count);
            let r = p.transpose();
            let coarse = r.multiply(&a.multiply(&p));
            levels.push(Level {
                a: PaddedRows::new(&a),
                inverse_diagonal,
                p: PaddedRows::new(&p),
                r: PaddedRows::new(&r),
            });
            a = coarse;
        }
        if a.nrows() > COARSEST_LIMIT {
            return None;
        }
        let coarsest = DenseLu::new(dense(&a))?;
        Some(Amg {
            layout: Layout {
                order,
                aggregate: finest.0,
                count: finest.1,
            },
            levels,
            coarsest_matrix: a,
            coarsest,
        })
    }

    /// The number of levels, the coarsest included.
    pub fn depth(&self) -> usize {
        self.levels.len() + 1
    }

    /// The operator complexity: stored entries of all levels over those of M.
    pub fn complexity(&self) -> f64 {
        let all: usize =
            self.levels.iter().map(|l| l.a.nnz()).sum::<usize>() + self.coarsest_matrix.nnz();
        let fine = self
            .levels
            .first()
            .map_or(self.coarsest_matrix.nnz(), |l| l.a.nnz());
        all as f64 / fine as f64
    }

    /// The interior slot of each fine row.
    pub fn order(&self) -> &[u32] {
        &self.layout.order
    }

    /// The numbering and finest aggregates, for the next system on the same points.
    pub fn layout(&self) -> Layout {
        self.layout.clone()
    }

    /// y = M x (rows' numbering).
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        match self.levels.first() {
            Some(l) => l.a.apply(x, y),
            None => self.coarsest_matrix.apply(x, y),
        }
    }

    /// z ≈ M⁻¹ r: one V-cycle from zero.
    pub fn precondition(&self, r: &[f64], z: &mut [f64]) {
        self.cycle(0, r, z);
    }

    fn cycle(&self, level: usize, b: &[f64], x: &mut [f64]) {
        let Some(l) = self.levels.get(level) else {
            x.copy_from_slice(b);
            self.coarsest.solve_vector(x);
            return;
        };
        // No smoothing before the coarse correction: from x = 0 it would cost a sweep and a
        // residual for less than a second sweep after it buys (module docs).
        let mut coarse_b = vec![0.0; l.r.nrows()];
        l.r.apply(b, &mut coarse_b);
        let mut coarse_x = vec![0.0; coarse_b.len()];
        self.cycle(level + 1, &coarse_b, &mut coarse_x);
        l.p.apply(&coarse_x, x);
        gauss_seidel(&l.a, &l.inverse_diagonal, b, x, false);
        gauss_seidel(&l.a, &l.inverse_diagonal, b, x, true);
    }
}

/// One Gauss–Seidel sweep on A x = b, forward or backward.
pub(crate) fn gauss_seidel(
    a: &PaddedRows,
    inverse_diagonal: &[f64],
    b: &[f64],
    x: &mut [f64],
    backward: bool,
) {
    let mut relax = |i: usize| {
        let ax = a.row_dot(i, x);
        x[i] += (b[i] - ax) * inverse_diagonal[i];
    };
    if backward {
        (0..a.nrows()).rev().for_each(&mut relax);
    } else {
        (0..a.nrows()).for_each(&mut relax);
    }
}

/// 1 / a_ii for every row; `None` if a diagonal is zero or not finite.
fn inverse_diagonal(a: &Csr) -> Option<Vec<f64>> {
    a.diagonal_positions()
        .iter()
        .map(|&p| {
            let d = if p == usize::MAX { 0.0 } else { a.val[p] };
            (d != 0.0 && d.is_finite()).then(|| 1.0 / d)
        })
        .collect()
}

/// The strong neighbours of each row (module docs), symmetrized: a pattern whose values are
/// the strengths −a_ij (the larger of the two directions).
fn strength_graph(a: &Csr) -> Csr {
    let n = a.nrows();
    let strong = build_rows(
        n,
        n,
        || (),
        |_, i, col, val| {
            let (c, v) = a.row(i);
            let largest = c
                .iter()
                .zip(v)
                .filter(|&(&c, _)| c as usize != i)
                .map(|(_, &v)| -v)
                .fold(0.0, f64::max);
            if largest <= 0.0 {
                return;
            }
            for (&j, &v) in c.iter().zip(v) {
                if j as usize != i && -v >= STRENGTH * largest {
                    col.push(j);
                    val.push(-v);
                }
            }
        },
    );
    let transposed = strong.transpose();
    build_rows(
        n,
        n,
        || (),
        |_, i, col, val| {
            let (mut x, mut y) = (strong.row(i), transposed.row(i));
            while !x.0.is_empty() || !y.0.is_empty() {
                let take_x = !x.0.is_empty() && (y.0.is_empty() || x.0[0] <= y.0[0]);
                let take_y = !y.0.is_empty() && (x.0.is_empty() || y.0[0] <= x.0[0]);
                let (c, s) = match (take_x, take_y) {
                    (true, true) => (x.0[0], x.1[0].max(y.1[0])),
                    (true, false) => (x.0[0], x.1[0]),
                    _ => (y.0[0], y.1[0]),
                };
                col.push(c);
                val.push(s);
                if take_x {
                    x = (&x.0[1..], &x.1[1..]);
                }
                if take_y {
                    y = (&y.0[1..], &y.1[1..]);
                }
            }
        },
    )
}

const FREE: u32 = u32::MAX;

/// Vaněk's aggregation of A's strength graph: each row's aggregate ([`FREE`] for rows with
/// no strong neighbour) and the number of aggregates.
fn aggregates(a: &Csr) -> (Vec<u32>, usize) {
    let strong = strength_graph(a);
    let n = a.nrows();
    let mut aggregate = vec![FREE; n];
    let mut count = 0u32;
    // 1. Roots whose whole strong neighbourhood is free.
    for i in 0..n {
        let (neighbours, _) = strong.row(i);
        if aggregate[i] != FREE
            || neighbours.is_empty()
            || neighbours.iter().any(|&j| aggregate[j as usize] != FREE)
        {
            continue;
        }
        aggregate[i] = count;
        for &j in neighbours {
            aggregate[j as usize] = count;
        }
        count += 1;
    }
    // 2. The rest join the first pass's aggregate they are most strongly tied to.
    let first = aggregate.clone();
    for i in 0..n {
        if aggregate[i] != FREE {
            continue;
        }
        let (neighbours, strength) = strong.row(i);
        let best = neighbours
            .iter()
            .zip(strength)
            .filter(|&(&j, _)| first[j as usize] != FREE)
            .max_by(|x, y| x.1.total_cmp(y.1));
        if let Some((&j, _)) = best {
            aggregate[i] = first[j as usize];
        }
    }
    // 3. Whatever is still free but tied to something (the graph's symmetry makes this
    //    rare) forms aggregates with its free neighbours.
    for i in 0..n {
        let (neighbours, _) = strong.row(i);
        if aggregate[i] != FREE || neighbours.is_empty() {
            continue;
        }
        aggregate[i] = count;
        for &j in neighbours {
            if aggregate[j as usize] == FREE {
                aggregate[j as usize] = count;
            }
        }
        count += 1;
    }
    (aggregate, count as usize)
}

/// P = (I − ω D⁻¹A) P̂, P̂ the indicator of `aggregate` (module docs).
fn smoothed_prolongation(
    a: &Csr,
    inverse_diagonal: &[f64],
    aggregate: &[u32],
    count: usize,
) -> Csr {
    let n = a.nrows();
    // Gershgorin: ρ(D⁻¹A) ≤ max_i Σ_j |a_ij| / |a_ii|.
    let bound = (0..n)
        .map(|i| a.row(i).1.iter().map(|v| v.abs()).sum::<f64>() * inverse_diagonal[i].abs())
        .fold(0.0, f64::max);
    let omega = 4.0 / 3.0 / bound.max(1e-300);
    build_rows(n, count, Vec::<(u32, f64)>::new, |entries, i, col, val| {
        entries.clear();
        if aggregate[i] != FREE {
            entries.push((aggregate[i], 1.0));
        }
        let scale = omega * inverse_diagonal[i];
        let (c, v) = a.row(i);
        for (&j, &aij) in c.iter().zip(v) {
            let target = aggregate[j as usize];
            if target != FREE {
                entries.push((target, -scale * aij));
            }
        }
        entries.sort_unstable_by_key(|e| e.0);
        push_summed(entries, col, val);
    })
}

/// The coarsest level laid out in full, for [`DenseLu`].
fn dense(a: &Csr) -> faer::Mat<f64> {
    let mut m = faer::Mat::<f64>::zeros(a.nrows(), a.nrows());
    for i in 0..a.nrows() {
        let (c, v) = a.row(i);
        for (&c, &v) in c.iter().zip(v) {
            m[(i, c as usize)] += v;
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 5-point Laplacian of a k × k grid (Dirichlet boundary, rows scaled to a unit
    /// diagonal as M's are), as weights of 1/4 on each grid neighbour.
    fn grid(k: usize) -> (Weights, Vec<u32>, usize) {
        let n = k * k;
        let boundary = n as u32;
        let rows = (0..n)
            .map(|p| {
                let (i, j) = (p / k, p % k);
                let at = |i: isize, j: isize| {
                    if i < 0 || j < 0 || i >= k as isize || j >= k as isize {
                        boundary
                    } else {
                        (i as usize * k + j as usize) as u32
                    }
                };
                let (i, j) = (i as isize, j as isize);
                let targets = vec![at(i - 1, j), at(i + 1, j), at(i, j - 1), at(i, j + 1)];
                (targets, vec![0.25; 4], false)
            })
            .collect();
        let slot: Vec<u32> = (0..n as u32).chain([u32::MAX]).collect();
        (Weights::from_rows(rows), slot, n)
    }

    /// A V-cycle is a good solver on its own on the model problem: each cycle reduces the
    /// error by a factor bounded away from one independently of the grid, and the hierarchy
    /// coarsens to the dense level.
    #[test]
    fn the_v_cycle_converges_at_a_rate_independent_of_the_grid() {
        for k in [40, 120] {
            let (weights, slot, n) = grid(k);
            let amg = Amg::new(&weights, &slot, n, None).unwrap();
            assert!(amg.depth() >= 2, "depth {}", amg.depth());
            assert!(amg.complexity() < 2.5, "complexity {}", amg.complexity());
            let m = Csr::from_weights(&weights, &slot, amg.order());
            let exact: Vec<f64> = (0..n)
                .map(|p| ((p * 37) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let mut b = vec![0.0; n];
            m.apply(&exact, &mut b);
            let mut x = vec![0.0; n];
            let norm = |v: &[f64]| v.iter().map(|e| e * e).sum::<f64>().sqrt();
            let mut residual = b.clone();
            let start = norm(&residual);
            for _ in 0..10 {
                let mut z = vec![0.0; n];
                amg.precondition(&residual, &mut z);
                x.iter_mut().zip(&z).for_each(|(x, z)| *x += z);
                m.apply(&x, &mut residual);
                residual.iter_mut().zip(&b).for_each(|(r, b)| *r = b - *r);
            }
            let rate = (norm(&residual) / start).powf(0.1);
            assert!(rate < 0.5, "k = {k}: rate {rate}");
        }
    }
}

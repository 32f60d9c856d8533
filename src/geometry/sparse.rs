//! Compressed sparse rows of M = I − Λ_II and the few products on them that the iterative
//! solves need: the matrix–vector product, the transpose and the sparse product (Gustavson
//! 1978) that builds the multigrid's coarse systems, and the padded-row layout
//! ([`PaddedRows`]) in which the multigrid's cycle runs them. One implementation, shared by
//! ILU(0) ([`super::ilu`]) and the multigrid ([`super::amg`]).

use super::weights::Weights;
use rayon::prelude::*;

/// A square or rectangular matrix in compressed rows, column indices sorted within a row.
#[derive(Debug, Clone, Default)]
pub struct Csr {
    pub row_ptr: Vec<usize>,
    pub col: Vec<u32>,
    pub val: Vec<f64>,
    /// The number of columns.
    pub ncols: usize,
}

impl Csr {
    /// The number of rows.
    pub fn nrows(&self) -> usize {
        self.row_ptr.len() - 1
    }

    /// Stored entries.
    pub fn nnz(&self) -> usize {
        self.col.len()
    }

    /// Row `i`'s column indices and values.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.row_ptr[i]..self.row_ptr[i + 1];
        (&self.col[r.clone()], &self.val[r])
    }

    /// M = I − Λ_II for `weights` with rows and columns in `order` (`order[new]` is the old
    /// interior slot; `slot`: each global index's interior slot, `u32::MAX` for boundary
    /// points); duplicate targets are summed.
    pub fn from_weights(weights: &Weights, slot: &[u32], order: &[u32]) -> Csr {
        let n = order.len();
        let mut position = vec![0u32; n];
        for (new, &old) in order.iter().enumerate() {
            position[old as usize] = new as u32;
        }
        // Each global index's column, so that a row's entries cost one scattered read each
        // instead of two dependent ones (at 1M unknowns the rows' reads are most of the time).
        let column: Vec<u32> = slot
            .iter()
            .map(|&s| {
                if s == u32::MAX {
                    u32::MAX
                } else {
                    position[s as usize]
                }
            })
            .collect();
        build_rows(n, n, Vec::<(u32, f64)>::new, |entries, k, col, val| {
            entries.clear();
            entries.push((k as u32, 1.0));
            let (targets, values) = weights.row(order[k] as usize);
            for (&j, &w) in targets.iter().zip(values) {
                let c = column[j as usize];
                if c != u32::MAX {
                    entries.push((c, -w));
                }
            }
            entries.sort_unstable_by_key(|e| e.0);
            push_summed(entries, col, val);
        })
    }

    /// The position of each row's diagonal entry, `usize::MAX` where it is not stored.
    pub fn diagonal_positions(&self) -> Vec<usize> {
        (0..self.nrows())
            .map(|i| {
                let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
                self.col[lo..hi]
                    .binary_search(&(i as u32))
                    .map_or(usize::MAX, |p| lo + p)
            })
            .collect()
    }

    /// y = A x.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
            *yi = self.col[lo..hi]
                .iter()
                .zip(&self.val[lo..hi])
                .map(|(&c, &v)| v * x[c as usize])
                .sum();
        }
    }

    /// Aᵀ (rows come out sorted, as they are visited in order).
    pub fn transpose(&self) -> Csr {
        let mut row_ptr = vec![0usize; self.ncols + 1];
        for &c in &self.col {
            row_ptr[c as usize + 1] += 1;
        }
        for c in 0..self.ncols {
            row_ptr[c + 1] += row_ptr[c];
        }
        let mut fill = row_ptr.clone();
        let mut col = vec![0u32; self.nnz()];
        let mut val = vec![0.0; self.nnz()];
        for i in 0..self.nrows() {
            for p in self.row_ptr[i]..self.row_ptr[i + 1] {
                let c = self.col[p] as usize;
                col[fill[c]] = i as u32;
                val[fill[c]] = self.val[p];
                fill[c] += 1;
            }
        }
        Csr {
            row_ptr,
            col,
            val,
            ncols: self.nrows(),
        }
    }

    /// A B by rows (Gustavson): row i of the product is Σ_j a_ij · row j of B.
    pub fn multiply(&self, b: &Csr) -> Csr {
        build_rows(
            self.nrows(),
            b.ncols,
            || vec![usize::MAX; b.ncols],
            |marker, i, col, val| {
                let start = col.len();
                let (ca, va) = self.row(i);
                for (&j, &a) in ca.iter().zip(va) {
                    let (cb, vb) = b.row(j as usize);
                    for (&k, &v) in cb.iter().zip(vb) {
                        let at = marker[k as usize];
                        if at == usize::MAX || at < start {
                            marker[k as usize] = col.len();
                            col.push(k);
                            val.push(a * v);
                        } else {
                            val[at] += a * v;
                        }
                    }
                }
                sort_row(&mut col[start..], &mut val[start..]);
            },
        )
    }
}

/// A matrix whose rows are padded to one width, for the products the multigrid repeats in
/// every cycle (its sweeps, transfers and M x).
///
/// In compressed rows each row's inner loop ends after a different count, and the branch
/// that ends it is mispredicted about once a row (perf, on the 100k-point lpsp system's 2 to
/// 14 entries a row). Here the first `width` entries of every row sit in one fixed-size
/// slot, a shorter row padded with zero values on its own last column (so the padding reads
/// nothing the row does not), and the few longer rows keep their remaining entries in an
/// overflow list. Each row's sum runs in the same order as over the compressed row, so every
/// product is bit for bit the same.
/// The width minimizes a cost model: a stored or overflowing entry costs 1 and a row that
/// overflows, like every compressed row, [`MISPREDICT`] more. `pargcn bench --kernels`
/// (row `geometry/sparse.rs`: ten sweeps and M x on the lpsp systems, padded to 8) times the
/// two layouts: 1.18–1.49× faster at 20k unknowns and 1.14–1.22× at 100k over seven runs
/// on 2026-12-19 (one at 100k 0.95×).
#[derive(Debug, Clone, Default)]
pub struct PaddedRows {
    width: usize,
    col: Vec<u32>,
    val: Vec<f64>,
    /// Row i's entries beyond `width` are `overflow_col/val[overflow_ptr[i]..overflow_ptr[i + 1]]`.
    overflow_ptr: Vec<usize>,
    overflow_col: Vec<u32>,
    overflow_val: Vec<f64>,
    nnz: usize,
}

/// The cost of a row whose loop ends at an unforeseen count, in stored entries (about 15
/// cycles of a mispredicted branch against 3 of a gathered multiply–add): [`PaddedRows`].
pub const MISPREDICT: usize = 5;

impl PaddedRows {
    /// `a` laid out at the width of least modelled cost.
    pub fn new(a: &Csr) -> PaddedRows {
        let n = a.nrows();
        let length = |i: usize| a.row_ptr[i + 1] - a.row_ptr[i];
        let longest = (0..n).map(length).max().unwrap_or(0);
        let mut rows_of_length = vec![0usize; longest + 1];
        (0..n).for_each(|i| rows_of_length[length(i)] += 1);
        let cost = |w: usize| -> usize {
            let over: usize = (w + 1..=longest)
                .map(|l| rows_of_length[l] * (l - w + MISPREDICT))
                .sum();
            n * w + over
        };
        let width = (1..=longest.max(1)).min_by_key(|&w| cost(w)).unwrap_or(1);
        // The slots fill in parallel (at 1M unknowns, a fifth of a second a matrix on one
        // thread); the few overflowing rows are gathered after.
        let mut col = vec![0u32; n * width];
        let mut val = vec![0.0; n * width];
        col.par_chunks_mut(width)
            .zip(val.par_chunks_mut(width))
            .enumerate()
            .with_min_len(4096)
            .for_each(|(i, (col, val))| {
                let (c, v) = a.row(i);
                let kept = c.len().min(width);
                col[..kept].copy_from_slice(&c[..kept]);
                val[..kept].copy_from_slice(&v[..kept]);
                col[kept..].fill(c.last().copied().unwrap_or(0));
            });
        let mut out = PaddedRows {
            width,
            col,
            val,
            overflow_ptr: Vec::with_capacity(n + 1),
            overflow_col: Vec::new(),
            overflow_val: Vec::new(),
            nnz: a.nnz(),
        };
        out.overflow_ptr.push(0);
        for i in 0..n {
            let (c, v) = a.row(i);
            if c.len() > width {
                out.overflow_col.extend_from_slice(&c[width..]);
                out.overflow_val.extend_from_slice(&v[width..]);
            }
            out.overflow_ptr.push(out.overflow_col.len());
        }
        out
    }

    /// The number of rows.
    pub fn nrows(&self) -> usize {
        self.overflow_ptr.len() - 1
    }

    /// Stored entries of the matrix it was laid out from (padding not counted).
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// The width of every row's slot.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Σ_j a_ij x_j, summed in column order.
    #[inline(always)]
    pub fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let width = self.width;
        let slot = i * width..(i + 1) * width;
        let mut sum: f64 = self.col[slot.clone()]
            .iter()
            .zip(&self.val[slot])
            .map(|(&c, &v)| v * x[c as usize])
            .sum();
        let (lo, hi) = (self.overflow_ptr[i], self.overflow_ptr[i + 1]);
        if lo != hi {
            for (&c, &v) in self.overflow_col[lo..hi]
                .iter()
                .zip(&self.overflow_val[lo..hi])
            {
                sum += v * x[c as usize];
            }
        }
        sum
    }

    /// y = A x.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = self.row_dot(i, x);
        }
    }
}

/// Appends `entries` (sorted by column) to a row, summing repeated columns.
pub fn push_summed(entries: &[(u32, f64)], col: &mut Vec<u32>, val: &mut Vec<f64>) {
    let start = col.len();
    for &(c, v) in entries {
        if col.len() > start && *col.last().unwrap() == c {
            *val.last_mut().unwrap() += v;
        } else {
            col.push(c);
            val.push(v);
        }
    }
}

/// A matrix of `nrows` rows by `row(state, i, col, val)`, which appends row i's entries in
/// column order (`state` from `init`, one per block of rows); the blocks are built in
/// parallel from [`super::PARALLEL_ROWS`] rows and joined.
pub fn build_rows<S>(
    nrows: usize,
    ncols: usize,
    init: impl Fn() -> S + Sync,
    row: impl Fn(&mut S, usize, &mut Vec<u32>, &mut Vec<f64>) + Sync,
) -> Csr {
    let block = |rows: std::ops::Range<usize>| {
        let mut state = init();
        let mut ends = Vec::with_capacity(rows.len());
        let (mut col, mut val) = (Vec::new(), Vec::new());
        for i in rows {
            row(&mut state, i, &mut col, &mut val);
            ends.push(col.len());
        }
        (ends, col, val)
    };
    let blocks: Vec<(Vec<usize>, Vec<u32>, Vec<f64>)> = if nrows < super::PARALLEL_ROWS {
        vec![block(0..nrows)]
    } else {
        let size = nrows.div_ceil(4 * rayon::current_num_threads()).max(1024);
        (0..nrows.div_ceil(size))
            .into_par_iter()
            .map(|b| block(b * size..((b + 1) * size).min(nrows)))
            .collect()
    };
    let nnz = blocks.iter().map(|b| b.1.len()).sum();
    let mut out = Csr {
        row_ptr: Vec::with_capacity(nrows + 1),
        col: Vec::with_capacity(nnz),
        val: Vec::with_capacity(nnz),
        ncols,
    };
    out.row_ptr.push(0);
    for (ends, col, val) in blocks {
        let base = out.col.len();
        out.row_ptr.extend(ends.iter().map(|e| base + e));
        out.col.extend_from_slice(&col);
        out.val.extend_from_slice(&val);
    }
    out
}

/// Sorts one row's entries by column.
fn sort_row(col: &mut [u32], val: &mut [f64]) {
    if col.windows(2).all(|w| w[0] < w[1]) {
        return;
    }
    let mut entries: Vec<(u32, f64)> = col.iter().copied().zip(val.iter().copied()).collect();
    entries.sort_unstable_by_key(|e| e.0);
    for (k, (c, v)) in entries.into_iter().enumerate() {
        col[k] = c;
        val[k] = v;
    }
}

/// `x` (one value per interior slot) in `order`'s numbering (`order[row]` is the slot).
pub fn to_order(order: &[u32], x: &[f64]) -> Vec<f64> {
    order.iter().map(|&k| x[k as usize]).collect()
}

/// [`to_order`] undone.
pub fn from_order(order: &[u32], x: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; x.len()];
    for (&k, &v) in order.iter().zip(x) {
        out[k as usize] = v;
    }
    out
}

/// A breadth-first order of the interior slots over M's pattern, from slot 0 and from each
/// slot not reached yet: on clouds in random input order (many scans, every synthetic
/// cloud) it gives ILU(0) a useful elimination order and the sweeps locality in memory.
pub fn breadth_first_order(weights: &Weights, slot: &[u32], n: usize) -> Vec<u32> {
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut head = 0;
    for root in 0..n {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        order.push(root as u32);
        while head < order.len() {
            let k = order[head] as usize;
            head += 1;
            for &j in weights.row(k).0 {
                let s = slot[j as usize];
                if s != u32::MAX && !seen[s as usize] {
                    seen[s as usize] = true;
                    order.push(s);
                }
            }
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense(a: &Csr) -> Vec<Vec<f64>> {
        let mut d = vec![vec![0.0; a.ncols]; a.nrows()];
        for (i, row) in d.iter_mut().enumerate() {
            let (c, v) = a.row(i);
            for (&c, &v) in c.iter().zip(v) {
                row[c as usize] += v;
            }
        }
        d
    }

    fn sample(rows: usize, cols: usize, seed: usize) -> Csr {
        let mut row_ptr = vec![0];
        let (mut col, mut val) = (Vec::new(), Vec::new());
        for i in 0..rows {
            for c in 0..cols {
                if (i * 7 + c * 3 + seed).is_multiple_of(4) {
                    col.push(c as u32);
                    val.push(((i * 5 + c * 11 + seed) % 9) as f64 - 4.0);
                }
            }
            row_ptr.push(col.len());
        }
        Csr {
            row_ptr,
            col,
            val,
            ncols: cols,
        }
    }

    /// The padded layout's products equal the compressed rows' bit for bit, whatever width
    /// the cost model picks: rows of 0 to 20 entries, rectangular, values of both signs.
    #[test]
    fn padded_rows_multiply_bit_for_bit_as_compressed_rows_do() {
        for (rows, cols, seed) in [(40, 30, 0), (60, 12, 3), (25, 80, 5)] {
            let mut a = sample(rows, cols, seed);
            // Vary the row lengths more than `sample` does: drop a prefix of some rows.
            let mut row_ptr = vec![0];
            let (mut col, mut val) = (Vec::new(), Vec::new());
            for i in 0..a.nrows() {
                let (c, v) = a.row(i);
                let skip = (i * 5) % (c.len() + 1);
                col.extend_from_slice(&c[skip..]);
                val.extend(v[skip..].iter().map(|v| v * 0.37 + 1e-3 * i as f64));
                row_ptr.push(col.len());
            }
            a = Csr {
                row_ptr,
                col,
                val,
                ncols: cols,
            };
            let p = PaddedRows::new(&a);
            assert!(p.width() >= 1 && p.nnz() == a.nnz());
            let x: Vec<f64> = (0..cols).map(|k| ((k * 13) % 7) as f64 - 2.9).collect();
            let (mut y, mut z) = (vec![0.0; rows], vec![1.0; rows]);
            a.apply(&x, &mut y);
            p.apply(&x, &mut z);
            // Bit for bit, but for the sign of an exact zero (an empty row's sum).
            for i in 0..rows {
                assert!(
                    y[i].to_bits() == z[i].to_bits() || (y[i] == 0.0 && z[i] == 0.0),
                    "row {i}: {} vs {}",
                    y[i],
                    z[i]
                );
            }
        }
    }

    /// The product and the transpose against the dense definitions.
    #[test]
    fn products_and_transposes_match_dense_arithmetic() {
        let (a, b) = (sample(7, 5, 1), sample(5, 6, 2));
        let (da, db, dc) = (dense(&a), dense(&b), dense(&a.multiply(&b)));
        for i in 0..7 {
            for k in 0..6 {
                let expect: f64 = (0..5).map(|j| da[i][j] * db[j][k]).sum();
                assert_eq!(dc[i][k], expect);
            }
        }
        let t = dense(&a.transpose());
        for i in 0..7 {
            for j in 0..5 {
                assert_eq!(t[j][i], da[i][j]);
            }
        }
        let c = a.multiply(&b);
        for i in 0..c.nrows() {
            assert!(c.row(i).0.windows(2).all(|w| w[0] < w[1]));
        }
    }
}

//! Compressed sparse rows of M = I − Λ_II and the few products on them that the iterative
//! solves need: the matrix–vector product, the transpose and the sparse product (Gustavson
//! 1978) that builds the multigrid's coarse systems. One implementation, shared by ILU(0)
//! ([`super::ilu`]) and the multigrid ([`super::amg`]).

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
        build_rows(n, n, Vec::<(u32, f64)>::new, |entries, k, col, val| {
            entries.clear();
            entries.push((k as u32, 1.0));
            let (targets, values) = weights.row(order[k] as usize);
            for (&j, &w) in targets.iter().zip(values) {
                let s = slot[j as usize];
                if s != u32::MAX {
                    entries.push((position[s as usize], -w));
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

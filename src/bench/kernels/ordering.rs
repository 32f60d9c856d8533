//! `pargcn bench --kernels`' row for the M-matrix LU's ordering (`geometry/mmatrix_lu.rs`):
//! AMD against a geometric nested dissection from the points' unit-cube coordinates, which
//! issue 15 asked to try. The dissection lives here, beside the row, because it lost: it is
//! the alternative the row times, not a solver of the library.

use super::{KernelRow, lpsp_system, paired, params_difference, reps_at};
use crate::geometry::{Cloud, ParameterSystem, Role, Solver, Weights};

/// Leaves of the dissection: sets this small are eliminated in slot order.
const LEAF: usize = 32;

/// The first lpsp solve by the M-matrix LU (analysis, factorization and solve) with AMD's
/// ordering against the nested dissection's (its own time included), at 2k and 12k unknowns
/// (the LU's range under `Solver::Auto`).
pub(super) fn nested_dissection(reps: usize) -> Result<Vec<KernelRow>, String> {
    let mut rows = Vec::new();
    for interior in [2_000, 12_000] {
        let (cloud, weights) = lpsp_system(interior)?;
        let solve = |ordering: Option<Vec<usize>>| {
            ParameterSystem::new(&cloud, &weights)
                .with_ordering(ordering)
                .solve(&cloud, &weights, Solver::Lu, None)
                .map_err(|e| e.to_string())
        };
        let ((chosen_ms, amd), (alternative_ms, nd)) = paired(
            reps_at(interior, reps),
            || solve(None),
            || solve(Some(geometric_nested_dissection(&cloud, &weights))),
        );
        let (amd, nd) = (amd?, nd?);
        rows.push(KernelRow {
            code: "geometry/mmatrix_lu.rs".into(),
            case: format!("first lpsp solve (M-matrix LU), {interior} unknowns"),
            chosen: "AMD".into(),
            chosen_ms,
            alternative: "geometric nested dissection".into(),
            alternative_ms,
            difference: Some(params_difference(&amd, &nd)),
        });
    }
    Ok(rows)
}

/// An elimination order of the interior slots by nested dissection on the points: each set
/// is split at the median of its widest coordinate; the points of the lower half with a
/// neighbour in the upper half (in the pattern of M + Mᵀ) form the separator, eliminated
/// after both halves, which are dissected in turn down to [`LEAF`] points.
fn geometric_nested_dissection(cloud: &Cloud, weights: &Weights) -> Vec<usize> {
    let n = cloud.interior.len();
    let (start, adjacent) = symmetric_pattern(cloud, weights);
    let position: Vec<[f64; 3]> = cloud
        .interior
        .iter()
        .map(|&i| cloud.points[i as usize])
        .collect();
    // The upper half of the set being split, marked by the split's number.
    let mut upper = vec![u32::MAX; n];
    let mut split = 0u32;
    let mut order = Vec::with_capacity(n);
    // Depth first, a set's separator after its halves: (set, separator) on the stack, the
    // separator pushed back once both halves are done.
    enum Task {
        Dissect(Vec<usize>),
        Emit(Vec<usize>),
    }
    let mut stack = vec![Task::Dissect((0..n).collect())];
    while let Some(task) = stack.pop() {
        let mut set = match task {
            Task::Emit(separator) => {
                order.extend(separator);
                continue;
            }
            Task::Dissect(set) if set.len() <= LEAF => {
                order.extend(set);
                continue;
            }
            Task::Dissect(set) => set,
        };
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for &k in &set {
            for a in 0..3 {
                lo[a] = lo[a].min(position[k][a]);
                hi[a] = hi[a].max(position[k][a]);
            }
        }
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        let middle = set.len() / 2;
        set.select_nth_unstable_by(middle, |&a, &b| {
            position[a][axis].total_cmp(&position[b][axis])
        });
        split += 1;
        for &k in &set[middle..] {
            upper[k] = split;
        }
        let high = set.split_off(middle);
        let (separator, low): (Vec<usize>, Vec<usize>) = set.into_iter().partition(|&k| {
            adjacent[start[k]..start[k + 1]]
                .iter()
                .any(|&j| upper[j as usize] == split)
        });
        stack.push(Task::Emit(separator));
        stack.push(Task::Dissect(high));
        stack.push(Task::Dissect(low));
    }
    order
}

/// The pattern of M + Mᵀ off the diagonal over interior slots, in compressed rows.
fn symmetric_pattern(cloud: &Cloud, weights: &Weights) -> (Vec<usize>, Vec<u32>) {
    let n = cloud.interior.len();
    let edges = || {
        (0..n).flat_map(move |k| {
            weights
                .row(k)
                .0
                .iter()
                .filter_map(move |&j| match cloud.roles[j as usize] {
                    Role::Interior(s) => Some((k, s as usize)),
                    Role::Boundary(_) => None,
                })
        })
    };
    let mut start = vec![0usize; n + 1];
    for (k, s) in edges() {
        start[k + 1] += 1;
        start[s + 1] += 1;
    }
    for k in 0..n {
        start[k + 1] += start[k];
    }
    let mut next = start.clone();
    let mut adjacent = vec![0u32; start[n]];
    for (k, s) in edges() {
        adjacent[next[k]] = s as u32;
        next[k] += 1;
        adjacent[next[s]] = k as u32;
        next[s] += 1;
    }
    (start, adjacent)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dissection is a permutation of the slots, and the LU on it gives AMD's answer.
    #[test]
    fn the_dissection_orders_every_unknown_once() {
        let (cloud, weights) = lpsp_system(3_000).unwrap();
        let order = geometric_nested_dissection(&cloud, &weights);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..3_000).collect::<Vec<_>>());
        assert_ne!(order, sorted);
        let solve = |ordering| {
            ParameterSystem::new(&cloud, &weights)
                .with_ordering(ordering)
                .solve(&cloud, &weights, Solver::Lu, None)
                .unwrap()
        };
        let (amd, nd) = (solve(None), solve(Some(order)));
        let largest = params_difference(&amd, &nd);
        assert!(largest < 1e-12, "{largest}");
    }
}

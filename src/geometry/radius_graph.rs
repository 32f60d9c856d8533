//! The radius graph of DESIGN §1.2 (paper eq. 1): for each interior point i, the neighbourhood
//! N_i = { j : 0 < ‖p_i − p_j‖ < r }, with no cap on its size, as directed edges (i, j).
//!
//! Only interior points have outgoing edges; boundary points are sinks. Storage is CSR over
//! interior slots, the edge order (row by row; within a row the order of the search, a grid
//! of cells up to [`GRID_POINTS`] points and a k-d tree beyond, deterministic for a given
//! cloud, not sorted: sorting cost a third of the stage) is the order of the network's
//! line-graph vertices and of every per-edge array in the library.

use super::cloud::{Cloud, Role};
use crate::error::{Error, Result};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// The most directed edges a radius graph may have: beyond it the radius is refused (a
/// radius near the cloud's size would link every pair and exhaust memory). 50M edges take
/// 200 MB here and about ten times that in the stages after.
pub const MAX_EDGES: usize = 50_000_000;

/// Up to this many points the graph is found by a grid of cells instead of the k-d tree.
/// `pargcn bench --kernels` times both on eight of the bench's clouds a size (two runs,
/// 2026-12-20), the tree's time over the grid's: 1.40–1.62 at 264 points, 1.61–1.85 at 2k,
/// 1.43–1.50 at 8k (the grid on one core, the tree's queries on both); at 16k the tree
/// wins by 1.39–1.45, where [`GRID_SIDE`] makes the cells wider than the radius.
pub const GRID_POINTS: usize = 8_192;

/// The most cells a side of [`rows_by_grid`]'s grid has: a radius far below the points'
/// spacing makes the cells larger than the radius rather than too many. At the bench's
/// scaled radius, 32 keeps the cells one radius wide up to about [`GRID_POINTS`] points.
const GRID_SIDE: usize = 32;

/// The radius `radius` refused for linking more than [`MAX_EDGES`] pairs.
fn too_many_edges(cloud: &Cloud, radius: f64) -> Error {
    Error::InvalidOption {
        field: "radius",
        reason: format!(
            "radius {radius} links more than {MAX_EDGES} pairs of points ({} points); use a smaller radius (typical: 0.2·√(264/m) = {:.3})",
            cloud.len(),
            0.2 * (264.0 / cloud.len() as f64).sqrt()
        ),
    }
}

/// The rows of a small cloud's radius graph from a grid of cubic cells at least `radius` a
/// side over the points' bounding box: a point's neighbours lie in its own cell and the 26
/// around it. A row lists them cell by cell: the point's own row of three cells (along x)
/// first, then the other eight rows in (z, y) order, each cell's points in index order. On
/// a few hundred points this does in one pass over a few candidates what
/// the k-d tree does with a tree walk per query, and needs no tree.
pub(crate) fn rows_by_grid(cloud: &Cloud, radius: f64) -> (Vec<usize>, Vec<u32>) {
    let points = &cloud.points;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for d in 0..3 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let extent = (0..3).map(|d| hi[d] - lo[d]).fold(0.0, f64::max);
    let side = radius.max(extent / GRID_SIDE as f64);
    let cells_along = |d: usize| (((hi[d] - lo[d]) / side) as usize + 1).min(GRID_SIDE + 1);
    let dims = [cells_along(0), cells_along(1), cells_along(2)];
    let coordinate = |p: &[f64; 3], d: usize| (((p[d] - lo[d]) / side) as usize).min(dims[d] - 1);
    let cell_of =
        |p: &[f64; 3]| (coordinate(p, 2) * dims[1] + coordinate(p, 1)) * dims[0] + coordinate(p, 0);
    // Counting sort of the points by cell, index order kept within a cell.
    let mut starts = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
    for p in points {
        starts[cell_of(p) + 1] += 1;
    }
    for c in 1..starts.len() {
        starts[c] += starts[c - 1];
    }
    let mut fill = starts.clone();
    let mut sorted = vec![0u32; points.len()];
    // The points themselves in cell order too: a row's candidates are then read in one pass
    // over adjacent memory, with no index to follow (the m = 264 graph stage 0.147–0.151 →
    // 0.112 ms, `pargcn bench`'s 200-point row, three rounds of 6,000-run medians).
    let mut sorted_points = vec![[0.0; 3]; points.len()];
    for (j, p) in points.iter().enumerate() {
        let c = cell_of(p);
        sorted[fill[c] as usize] = j as u32;
        sorted_points[fill[c] as usize] = *p;
        fill[c] += 1;
    }
    let r2 = radius * radius;
    let mut offsets = Vec::with_capacity(cloud.interior.len() + 1);
    offsets.push(0);
    let mut targets = Vec::new();
    for &i in &cloud.interior {
        let p = points[i as usize];
        let at = [coordinate(&p, 0), coordinate(&p, 1), coordinate(&p, 2)];
        let around = |d: usize| at[d].saturating_sub(1)..=(at[d] + 1).min(dims[d] - 1);
        let (x0, x1) = around(0).into_inner();
        // The point's own row of cells first: its nearer neighbours lead the row, and the
        // Delaunay ring's gift wrap, which pays a mispredicted branch for each new best
        // candidate, meets its likely ring early (the m = 264 weights stage 0.481–0.482 →
        // 0.466–0.470 ms, 3,000-run medians; rows sorted by distance gave 0.43 but the sort
        // cost 0.21 ms, and the edge rows before the corner rows gave nothing more).
        let others = around(2)
            .flat_map(|z| around(1).map(move |y| (z, y)))
            .filter(|&zy| zy != (at[2], at[1]));
        for (z, y) in std::iter::once((at[2], at[1])).chain(others) {
            let row = (z * dims[1] + y) * dims[0];
            // The cells x0..=x1 of this row are adjacent in `sorted`.
            let span = starts[row + x0] as usize..starts[row + x1 + 1] as usize;
            // Every candidate is written and the end moves past the ones inside the
            // ball: about a third of them are, a branch on it would be mispredicted.
            let mut end = targets.len();
            targets.resize(end + span.len(), 0);
            for (&j, q) in sorted[span.clone()].iter().zip(&sorted_points[span]) {
                let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
                targets[end] = j;
                end += (d2 < r2 && d2 > 0.0) as usize;
            }
            targets.truncate(end);
        }
        offsets.push(targets.len());
        if targets.len() > MAX_EDGES {
            break; // refused by the caller
        }
    }
    (offsets, targets)
}

/// The rows of the radius graph from a k-d tree over all m points; queries run in parallel
/// for large clouds. They run in slot order, which a large cloud numbers in Z-order
/// ([`super::cloud::SPATIAL_SLOTS`]): a query then walks much the path through the tree, and
/// reads much the leaves, that the one before did. A row lists its neighbours in the tree's
/// visiting order. Past [`MAX_EDGES`] edges it stops, and the rows are short.
pub(crate) fn rows_by_tree(cloud: &Cloud, radius: f64) -> Result<(Vec<usize>, Vec<u32>)> {
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(&cloud.points).map_err(|e| Error::InvalidOption {
            field: "points",
            reason: e.to_string(),
        })?;
    let r2 = radius * radius;
    let row = |k: usize, out: &mut Vec<u32>| {
        let i = cloud.interior[k];
        tree.query(&cloud.points[i as usize])
            .within::<SquaredEuclidean<f64>>(r2)
            .exclusive_boundaries()
            .unsorted()
            .visit(|nb| {
                if nb.distance > 0.0 {
                    out.push(nb.item);
                }
            });
    };
    let n = cloud.interior.len();
    let total = std::sync::atomic::AtomicUsize::new(0);
    let too_many = |added: usize| {
        total.fetch_add(added, std::sync::atomic::Ordering::Relaxed) + added > MAX_EDGES
    };
    let mut offsets = Vec::with_capacity(n + 1);
    offsets.push(0);
    let mut targets = Vec::new();
    if n < super::PARALLEL_ROWS {
        for k in 0..n {
            let before = targets.len();
            row(k, &mut targets);
            if too_many(targets.len() - before) {
                break;
            }
            offsets.push(targets.len());
        }
    } else {
        let one = |k: usize| {
            let mut v = Vec::new();
            if total.load(std::sync::atomic::Ordering::Relaxed) <= MAX_EDGES {
                row(k, &mut v);
                too_many(v.len());
            }
            v
        };
        let rows: Vec<Vec<u32>> = super::map_rows(n, || (), |_, k| one(k));
        targets.reserve(rows.iter().map(Vec::len).sum());
        for r in rows {
            targets.extend_from_slice(&r);
            offsets.push(targets.len());
        }
    }
    if total.load(std::sync::atomic::Ordering::Relaxed) > MAX_EDGES {
        return Err(too_many_edges(cloud, radius));
    }
    Ok((offsets, targets))
}

/// Each row of CSR rows `offsets`/`targets` as a sorted set: how the tests and the bench
/// compare two searches, whose orders within a row differ.
#[cfg(any(test, all(feature = "server", feature = "train")))]
pub(crate) fn neighbour_sets(offsets: &[usize], targets: &[u32]) -> Vec<Vec<u32>> {
    offsets
        .windows(2)
        .map(|w| {
            let mut row = targets[w[0]..w[1]].to_vec();
            row.sort_unstable();
            row
        })
        .collect()
}

/// Directed edges (i, j), i interior, in CSR form over interior slots.
#[derive(Debug, Clone, PartialEq)]
pub struct RadiusGraph {
    /// The radius r the graph was built with (unit-cube frame).
    pub radius: f64,
    /// Row k (interior slot k) owns edges `offsets[k]..offsets[k + 1]`; length n + 1.
    pub offsets: Vec<usize>,
    /// The global index j of each edge's head, in the search's order within a row.
    pub targets: Vec<u32>,
}

impl RadiusGraph {
    /// Builds the graph: up to [`GRID_POINTS`] points from a grid of cells
    /// ([`rows_by_grid`]), beyond with a k-d tree over all m points ([`rows_by_tree`]).
    ///
    /// The ball is open (`‖p_i − p_j‖ < r`, exactly as eq. 1), and `j ≠ i` by `0 < ‖·‖`.
    pub fn build(cloud: &Cloud, radius: f64) -> Result<RadiusGraph> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::InvalidOption {
                field: "radius",
                reason: format!("must be a positive finite number, got {radius}"),
            });
        }
        let (offsets, targets) = if cloud.len() <= GRID_POINTS {
            rows_by_grid(cloud, radius)
        } else {
            rows_by_tree(cloud, radius)?
        };
        if targets.len() > MAX_EDGES {
            return Err(too_many_edges(cloud, radius));
        }
        Ok(RadiusGraph {
            radius,
            offsets,
            targets,
        })
    }

    /// The number of directed edges |E|.
    pub fn edge_count(&self) -> usize {
        self.targets.len()
    }

    /// Each edge once, as (i, j) in global indices: an edge between two interior points
    /// appears in both their rows (the ball is symmetric) and is kept as i < j; an edge to a
    /// boundary point appears once, with the interior point first.
    pub fn undirected_pairs(&self, cloud: &Cloud) -> Vec<[u32; 2]> {
        let mut pairs = Vec::new();
        for (k, &i) in cloud.interior.iter().enumerate() {
            for &j in self.neighbours(k) {
                let j_interior = matches!(cloud.roles[j as usize], Role::Interior(_));
                if !j_interior || i < j {
                    pairs.push([i, j]);
                }
            }
        }
        pairs
    }

    /// The neighbours of interior slot `k` (global indices).
    pub fn neighbours(&self, k: usize) -> &[u32] {
        &self.targets[self.offsets[k]..self.offsets[k + 1]]
    }

    /// Fails with [`Error::CutOffPoints`] when some interior point has no path to the boundary.
    pub fn check_reachability(&self, cloud: &Cloud) -> Result<()> {
        let cut = cut_off_points(cloud, &self.offsets, &self.targets);
        if cut.is_empty() {
            return Ok(());
        }
        let count = cut.len();
        Err(Error::CutOffPoints {
            points: cut.into_iter().take(20).collect(),
            count,
            radius: self.radius,
        })
    }
}

/// Global indices (ascending) of the interior points with no directed path to a boundary
/// point in the CSR graph `offsets`/`targets` over interior slots.
///
/// Floater and Reimers (2001, Prop. 3.3): (I − Λ_II) is nonsingular exactly when every
/// interior point reaches the boundary. A search backwards from all boundary points over the
/// reversed edges, O(|E|); for a radius graph, whose edges between interior points come in
/// pairs, those are the rows' own edges.
pub fn cut_off_points(cloud: &Cloud, offsets: &[usize], targets: &[u32]) -> Vec<usize> {
    let n = cloud.interior.len();
    // The ball is symmetric, so an interior point's predecessors (the k with an edge k → j)
    // are its own interior neighbours, and the search runs on the rows themselves. Building
    // the reversed graph instead scattered every edge to a random place: 2.2–3.1 s of the
    // 1M-point graph stage, against 0.7 s for this (three runs each, a busy evening; the
    // 1M table of docs/performance.md has the stage before and after).
    let mut reached = vec![0u64; cloud.len().div_ceil(64)];
    let is_reached = |reached: &[u64], j: usize| reached[j / 64] >> (j % 64) & 1 == 1;
    let mark = |reached: &mut [u64], j: usize| reached[j / 64] |= 1 << (j % 64);
    for &b in &cloud.boundary {
        mark(&mut reached, b as usize);
    }
    // The interior points with an edge to the boundary (so far only it is marked), then
    // whatever reaches those.
    let mut queue: Vec<usize> = (0..n)
        .filter(|&k| {
            targets[offsets[k]..offsets[k + 1]]
                .iter()
                .any(|&j| is_reached(&reached, j as usize))
        })
        .collect();
    for &k in &queue {
        mark(&mut reached, cloud.interior[k] as usize);
    }
    while let Some(k) = queue.pop() {
        for &j in &targets[offsets[k]..offsets[k + 1]] {
            if !is_reached(&reached, j as usize) {
                mark(&mut reached, j as usize);
                if let Role::Interior(slot) = cloud.roles[j as usize] {
                    queue.push(slot as usize);
                }
            }
        }
    }
    let mut cut: Vec<usize> = cloud
        .interior
        .iter()
        .map(|&i| i as usize)
        .filter(|&i| !is_reached(&reached, i))
        .collect();
    cut.sort_unstable();
    debug_assert!(
        cut.iter()
            .all(|&g| matches!(cloud.roles[g], Role::Interior(_)))
    );
    cut
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Rng;

    /// The grid finds the k-d tree's neighbours exactly: on random points, on a regular grid
    /// whose spacing is the radius (pairs at distance r up to rounding, on the open ball's
    /// edge), and at radii from below the spacing to beyond the cloud.
    #[test]
    fn the_grid_finds_the_trees_neighbours() {
        let mut rng = Rng::new(11);
        let random: Vec<[f64; 3]> = (0..400)
            .map(|_| [rng.uniform(), rng.uniform(), 0.3 * rng.uniform()])
            .collect();
        let lattice: Vec<[f64; 3]> = (0..81)
            .map(|k| [(k % 9 + 1) as f64 * 0.1, (k / 9 + 1) as f64 * 0.1, 0.0])
            .collect();
        for (points, radii) in [
            (random, vec![1e-4, 0.03, 0.1, 0.25, 2.0]),
            (lattice, vec![0.05, 0.1, 0.1 * 2f64.sqrt(), 0.15, 1.5]),
        ] {
            // The unit square's corners as the boundary, after the points.
            let m = points.len();
            let mut points = points;
            points.extend([
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ]);
            let uv = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
            let cloud = Cloud::new(&points, &[m, m + 1, m + 2, m + 3], &uv).unwrap();
            for radius in radii {
                let (go, gt) = rows_by_grid(&cloud, radius);
                let (to, tt) = rows_by_tree(&cloud, radius).unwrap();
                assert_eq!(
                    neighbour_sets(&go, &gt),
                    neighbour_sets(&to, &tt),
                    "m = {m}, radius {radius}"
                );
                assert_eq!(go.len(), cloud.interior.len() + 1);
            }
        }
    }
}

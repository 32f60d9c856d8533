//! The radius graph of DESIGN §1.2 (paper eq. 1): for each interior point i, the neighbourhood
//! N_i = { j : 0 < ‖p_i − p_j‖ < r }, with no cap on its size, as directed edges (i, j).
//!
//! Only interior points have outgoing edges; boundary points are sinks. Storage is CSR over
//! interior slots, the edge order (row by row; within a row the k-d tree's visiting order,
//! deterministic for a given cloud, not sorted: sorting cost a third of the stage) is the
//! order of the network's line-graph vertices and of every per-edge array in the library.

use super::cloud::{Cloud, Role};
use crate::error::{Error, Result};
use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// The most directed edges a radius graph may have: beyond it the radius is refused (a
/// radius near the cloud's size would link every pair and exhaust memory). 50M edges take
/// 200 MB here and about ten times that in the stages after.
pub const MAX_EDGES: usize = 50_000_000;

/// Directed edges (i, j), i interior, in CSR form over interior slots.
#[derive(Debug, Clone, PartialEq)]
pub struct RadiusGraph {
    /// The radius r the graph was built with (unit-cube frame).
    pub radius: f64,
    /// Row k (interior slot k) owns edges `offsets[k]..offsets[k + 1]`; length n + 1.
    pub offsets: Vec<usize>,
    /// The global index j of each edge's head, in k-d tree order within a row.
    pub targets: Vec<u32>,
}

impl RadiusGraph {
    /// Builds the graph with a k-d tree over all m points; queries run in parallel for large clouds.
    /// They run in slot order, which a large cloud numbers in Z-order
    /// ([`super::cloud::SPATIAL_SLOTS`]): a query then walks much the path through the tree,
    /// and reads much the leaves, that the one before did.
    ///
    /// The ball is open (`‖p_i − p_j‖ < r`, exactly as eq. 1), and `j ≠ i` by `0 < ‖·‖`.
    pub fn build(cloud: &Cloud, radius: f64) -> Result<RadiusGraph> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::InvalidOption {
                field: "radius",
                reason: format!("must be a positive finite number, got {radius}"),
            });
        }
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&cloud.points)
            .map_err(|e| Error::InvalidOption {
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
        let edges = total.load(std::sync::atomic::Ordering::Relaxed);
        if edges > MAX_EDGES {
            return Err(Error::InvalidOption {
                field: "radius",
                reason: format!(
                    "radius {radius} links more than {MAX_EDGES} pairs of points ({} points); use a smaller radius (typical: 0.2·√(264/m) = {:.3})",
                    cloud.len(),
                    0.2 * (264.0 / cloud.len() as f64).sqrt()
                ),
            });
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
    // README's 1M table has the stage before and after).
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

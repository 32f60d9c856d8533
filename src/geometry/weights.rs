//! Parameterization weights λ_ij (DESIGN §1.3): for each interior point a convex combination
//! of neighbours, stored as a row-stochastic sparse matrix over interior slots.
//!
//! `uniform` and `recd` (reciprocal distance) live on the radius graph. `lpsp` (local
//! projection + shape preserving, Floater & Reimers 2001 §4) projects {p_i} ∪ N_i onto its
//! least-squares plane, takes i's 1-ring in the Delaunay triangulation of the projection
//! ([`origin_ring`], equal to spade's ring without building the triangulation), and puts
//! Floater's shape-preserving weights on it, measured on the 3D points.
//!
//! **Open rings.** When p_i's projection lies on the hull of its projected neighbourhood (an
//! interior point near a gap in the boundary samples), its ring is a fan, not a star, and no
//! convex combination of it reproduces p_i. The rule here, also used by post-processing:
//! close the fan (its first and last neighbours are taken as consecutive, the 3D angle between
//! them joining the angle sum) and compute shape-preserving weights of that star; should that
//! fail too (a fan of fewer than three points, or a degenerate one), reciprocal-distance
//! weights over the ring, or over N_i if the ring is empty. [`Weights::fallbacks`] counts
//! the points that took any of these rules.

use super::cloud::Cloud;
use super::delaunay::{InvertedPoints, Ring, origin_ring};
use super::least_squares_plane::Plane;
use super::radius_graph::RadiusGraph;
use super::shape_preserving::{StarBuffers, shape_preserving_weights};
use crate::error::Result;

/// The closed-form weight rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WeightMethod {
    /// λ_ij = 1/|N_i|.
    Uniform,
    /// λ_ij ∝ 1/‖p_i − p_j‖.
    Recd,
    /// Local projection + shape-preserving weights.
    Lpsp,
}

impl WeightMethod {
    /// All closed-form methods, in the order of the paper's tables.
    pub const ALL: [WeightMethod; 3] = [
        WeightMethod::Uniform,
        WeightMethod::Recd,
        WeightMethod::Lpsp,
    ];

    /// The name used in requests and tables.
    pub fn name(self) -> &'static str {
        match self {
            WeightMethod::Uniform => "uniform",
            WeightMethod::Recd => "recd",
            WeightMethod::Lpsp => "lpsp",
        }
    }
}

/// A row-stochastic sparse matrix Λ over interior slots: row k holds the convex combination
/// for interior point `cloud.interior[k]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Row k spans `offsets[k]..offsets[k + 1]`; length n + 1.
    pub offsets: Vec<usize>,
    /// Global index of each neighbour j.
    pub targets: Vec<u32>,
    /// λ_ij, positive, each row summing to 1.
    pub values: Vec<f64>,
    /// How many rows used the open-ring fallback (see the module docs).
    pub fallbacks: usize,
}

impl Weights {
    /// Weights on the radius graph's own edges (`values[e]` for edge e), as the network and
    /// the training adjoint produce them.
    pub fn on_graph(graph: &RadiusGraph, values: Vec<f64>) -> Weights {
        assert_eq!(values.len(), graph.edge_count(), "one weight per edge");
        Weights {
            offsets: graph.offsets.clone(),
            targets: graph.targets.clone(),
            values,
            fallbacks: 0,
        }
    }

    /// The closed-form weights of `method` for `cloud` on `graph`.
    pub fn compute(method: WeightMethod, cloud: &Cloud, graph: &RadiusGraph) -> Weights {
        match method {
            WeightMethod::Uniform => {
                let values = (0..cloud.interior.len())
                    .flat_map(|k| {
                        let d = graph.neighbours(k).len();
                        std::iter::repeat_n(1.0 / d as f64, d)
                    })
                    .collect();
                Weights::on_graph(graph, values)
            }
            WeightMethod::Recd => {
                let mut values = Vec::with_capacity(graph.edge_count());
                for (k, &i) in cloud.interior.iter().enumerate() {
                    let p = cloud.points[i as usize];
                    let start = values.len();
                    values.extend(
                        graph
                            .neighbours(k)
                            .iter()
                            .map(|&j| 1.0 / dist(p, cloud.points[j as usize])),
                    );
                    normalize(&mut values[start..]);
                }
                Weights::on_graph(graph, values)
            }
            WeightMethod::Lpsp => local_projection_weights(cloud, graph),
        }
    }

    /// Assembles rows computed independently (`rows[k]` = (targets, values, fell back)).
    pub fn from_rows(rows: Vec<(Vec<u32>, Vec<f64>, bool)>) -> Weights {
        use rayon::prelude::*;
        // At 1M rows the check and the freeing of the rows took most of the assembly's
        // 170 ms on one thread: both run on all cores, the copy alone stays serial.
        let large = rows.len() >= super::PARALLEL_ROWS;
        let any_repeat = if large {
            rows.par_iter().any(|r| has_repeat(&r.0))
        } else {
            rows.iter().any(|r| has_repeat(&r.0))
        };
        let nnz = rows.iter().map(|r| r.0.len()).sum();
        let mut w = Weights {
            offsets: Vec::with_capacity(rows.len() + 1),
            targets: Vec::with_capacity(nnz),
            values: Vec::with_capacity(nnz),
            fallbacks: 0,
        };
        w.offsets.push(0);
        for (t, v, fell_back) in &rows {
            let start = w.targets.len();
            w.targets.extend_from_slice(t);
            w.values.extend_from_slice(v);
            if any_repeat {
                merge_repeats(&mut w.targets, &mut w.values, start);
            }
            w.offsets.push(w.targets.len());
            w.fallbacks += *fell_back as usize;
        }
        if large {
            rows.into_par_iter().for_each(drop);
        }
        w
    }

    /// These weights on the edges of `graph` (which must contain every target of a row
    /// among the neighbours of the same interior point), in the graph's edge order; an edge
    /// without a weight (outside the LPSP ring, say) gets 0.
    pub fn onto_graph(&self, graph: &RadiusGraph) -> Vec<f64> {
        let mut out = vec![0.0; graph.edge_count()];
        for k in 0..self.offsets.len() - 1 {
            let base = graph.offsets[k];
            let neighbours = graph.neighbours(k);
            for (&j, &w) in self.row(k).0.iter().zip(self.row(k).1) {
                if let Some(e) = neighbours.iter().position(|&n| n == j) {
                    out[base + e] += w;
                }
            }
        }
        out
    }

    /// Row k as (targets, values).
    pub fn row(&self, k: usize) -> (&[u32], &[f64]) {
        let r = self.offsets[k]..self.offsets[k + 1];
        (&self.targets[r.clone()], &self.values[r])
    }

    /// Every row named by its interior point's global index, the values as bits, sorted by
    /// point: equal for two slot orders of one cloud exactly when they give each point the
    /// same row (the check of [`super::cloud::SPATIAL_SLOTS`]). For the tests and the bench
    /// only.
    #[cfg(any(test, all(feature = "server", feature = "train")))]
    pub(crate) fn by_point(&self, cloud: &Cloud) -> Vec<(u32, Vec<u32>, Vec<u64>)> {
        let mut rows: Vec<_> = (0..self.offsets.len() - 1)
            .map(|k| {
                let (targets, values) = self.row(k);
                let bits = values.iter().map(|w| w.to_bits()).collect();
                (cloud.interior[k], targets.to_vec(), bits)
            })
            .collect();
        rows.sort_unstable();
        rows
    }
}

/// Scratch buffers reused across the points handled by one thread.
#[derive(Default)]
pub(crate) struct StarScratch {
    ring: Ring,
    ring_points: Vec<[f64; 3]>,
    weights: Vec<f64>,
    flat: StarBuffers,
    projected: Vec<[f64; 2]>,
    local: Vec<[f64; 3]>,
    inverted: InvertedPoints,
}

/// Appends to `values` the shape-preserving weights for the star (`centre`, ring given by
/// global indices into `points`), with the open-ring rule of the module docs. Returns
/// whether it fell back.
pub(crate) fn star_weights(
    points: &[[f64; 3]],
    centre: [f64; 3],
    ring: &Ring,
    scratch: &mut StarScratch,
    values: &mut Vec<f64>,
) -> bool {
    scratch.ring_points.clear();
    scratch
        .ring_points
        .extend(ring.neighbours.iter().map(|&j| points[j as usize]));
    let ok = shape_preserving_weights(
        centre,
        &scratch.ring_points,
        &mut scratch.weights,
        &mut scratch.flat,
    )
    .is_ok();
    if ok {
        values.extend_from_slice(&scratch.weights);
        return !ring.closed;
    }
    let start = values.len();
    values.extend(scratch.ring_points.iter().map(|&q| 1.0 / dist(centre, q)));
    normalize(&mut values[start..]);
    true
}

/// One row computed apart: (targets, values, fell back).
type Row = (Vec<u32>, Vec<f64>, bool);

/// Weights whose row k is appended by `row(state, k, targets, values)`, which returns whether
/// it fell back; `state` comes from `init`, one per thread. Below
/// [`super::PARALLEL_ROWS`] the rows are appended in place, in one pass: 264 points' two
/// rows of small vectors each, allocated, copied and freed, cost a few percent of the m = 264
/// call. From there on rows are computed on all cores and assembled by
/// [`Weights::from_rows`]. Either way a target repeated in a row is merged ([`merge_repeats`]).
pub(crate) fn weights_by_rows<S, I, F>(n: usize, init: I, row: F) -> Result<Weights>
where
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize, &mut Vec<u32>, &mut Vec<f64>) -> Result<bool> + Sync + Send,
{
    if n >= super::PARALLEL_ROWS {
        let rows: Vec<Result<Row>> = super::map_rows(n, init, |s, k| {
            let (mut targets, mut values) = (Vec::new(), Vec::new());
            let fell_back = row(s, k, &mut targets, &mut values)?;
            Ok((targets, values, fell_back))
        });
        return Ok(Weights::from_rows(rows.into_iter().collect::<Result<_>>()?));
    }
    let mut state = init();
    let mut w = Weights {
        offsets: Vec::with_capacity(n + 1),
        targets: Vec::new(),
        values: Vec::new(),
        fallbacks: 0,
    };
    w.offsets.push(0);
    for k in 0..n {
        let start = w.targets.len();
        let fell_back = row(&mut state, k, &mut w.targets, &mut w.values)?;
        merge_repeats(&mut w.targets, &mut w.values, start);
        w.offsets.push(w.targets.len());
        w.fallbacks += fell_back as usize;
    }
    Ok(w)
}

/// Whether a row names a target twice.
fn has_repeat(targets: &[u32]) -> bool {
    (1..targets.len()).any(|k| targets[..k].contains(&targets[k]))
}

/// Merges the repeated targets of the row `targets[start..]`, each at its first position with
/// the sum of its values. A target twice in one row would be two entries at one position of
/// the sparse matrix; no rule here produces that, but the solve must never see it.
fn merge_repeats(targets: &mut Vec<u32>, values: &mut Vec<f64>, start: usize) {
    if !has_repeat(&targets[start..]) {
        return;
    }
    let (t, v) = (targets.split_off(start), values.split_off(start));
    for (k, (&j, &x)) in t.iter().zip(&v).enumerate() {
        if !t[..k].contains(&j) {
            targets.push(j);
            values.push(x);
        } else if let Some(p) = targets[start..].iter().position(|&seen| seen == j) {
            values[start + p] += x;
        }
    }
}

fn local_projection_weights(cloud: &Cloud, graph: &RadiusGraph) -> Weights {
    let by_distance =
        |centre: [f64; 3], nbrs: &[u32], targets: &mut Vec<u32>, values: &mut Vec<f64>| {
            targets.extend_from_slice(nbrs);
            let start = values.len();
            values.extend(
                nbrs.iter()
                    .map(|&j| 1.0 / dist(centre, cloud.points[j as usize])),
            );
            normalize(&mut values[start..]);
        };
    let weights = weights_by_rows(
        cloud.interior.len(),
        StarScratch::default,
        |scratch, k, targets, values| {
            let i = cloud.interior[k];
            let centre = cloud.points[i as usize];
            let nbrs = graph.neighbours(k);
            if nbrs.len() <= 2 {
                // One or two neighbours: the only sensible convex combination is by distance.
                by_distance(centre, nbrs, targets, values);
                return Ok(nbrs.len() == 2);
            }
            // The neighbourhood relative to p_i, gathered once for the plane and the projection.
            scratch.local.clear();
            scratch.local.extend(nbrs.iter().map(|&j| {
                let q = cloud.points[j as usize];
                [q[0] - centre[0], q[1] - centre[1], q[2] - centre[2]]
            }));
            let plane = Plane::fit(std::iter::once([0.0; 3]).chain(scratch.local.iter().copied()));
            let c = plane.project([0.0; 3]);
            scratch.projected.clear();
            scratch.projected.extend(scratch.local.iter().map(|&q| {
                let q = plane.project(q);
                [q[0] - c[0], q[1] - c[1]]
            }));
            origin_ring(&scratch.projected, &mut scratch.ring, &mut scratch.inverted);
            if scratch.ring.neighbours.is_empty() {
                by_distance(centre, nbrs, targets, values);
                return Ok(true);
            }
            for t in scratch.ring.neighbours.iter_mut() {
                *t = nbrs[*t as usize];
            }
            let ring = std::mem::take(&mut scratch.ring);
            let fell_back = star_weights(&cloud.points, centre, &ring, scratch, values);
            targets.extend_from_slice(&ring.neighbours);
            scratch.ring = ring;
            Ok(fell_back)
        },
    );
    weights.expect("the lpsp rows do not fail")
}

pub(crate) fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn normalize(v: &mut [f64]) {
    let s: f64 = v.iter().sum();
    v.iter_mut().for_each(|x| *x /= s);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows appended in place (below `PARALLEL_ROWS`) or computed apart (from there) are the
    /// rows that `from_rows` assembles, a repeated target merged the same way, and an error
    /// in any row is the whole call's.
    #[test]
    fn rows_appended_in_place_are_the_assembled_rows() {
        for n in [5, 2 * super::super::PARALLEL_ROWS + 1] {
            let row = |k: usize| -> (Vec<u32>, Vec<f64>, bool) {
                let k32 = k as u32;
                if k % 4 == 1 {
                    (vec![k32, 9, k32, 9], vec![0.125, 0.25, 0.5, 0.125], true)
                } else {
                    (vec![k32 + 1, k32 + 2], vec![0.75, 0.25], false)
                }
            };
            let expected = Weights::from_rows((0..n).map(row).collect());
            let appended = weights_by_rows(
                n,
                || (),
                |_, k, targets, values| {
                    let (t, v, fell_back) = row(k);
                    targets.extend(t);
                    values.extend(v);
                    Ok(fell_back)
                },
            )
            .unwrap();
            assert_eq!(appended.offsets, expected.offsets);
            assert_eq!(appended.targets, expected.targets);
            assert_eq!(appended.values, expected.values);
            assert_eq!(appended.fallbacks, expected.fallbacks);
            assert_eq!(appended.row(1), (&[1u32, 9][..], &[0.625, 0.375][..]));
            let failed = weights_by_rows(
                n,
                || (),
                |_, k, _, _| {
                    if k == n - 1 {
                        Err(crate::error::Error::SolveFailed {
                            reason: "row".into(),
                        })
                    } else {
                        Ok(false)
                    }
                },
            );
            assert!(failed.is_err());
        }
    }

    /// A target twice in a row is one entry with the summed weight, on the serial and the
    /// parallel path alike, and rows without one are laid end to end unchanged.
    #[test]
    fn assembled_rows_merge_a_repeated_target() {
        for n in [3, 3 * super::super::PARALLEL_ROWS] {
            let row = |k: usize| -> (Vec<u32>, Vec<f64>, bool) {
                let k32 = k as u32;
                (
                    vec![k32 + 1, k32 + 2],
                    vec![0.75, 0.25],
                    k.is_multiple_of(3),
                )
            };
            let mut rows: Vec<_> = (0..n).map(row).collect();
            let clean = Weights::from_rows(rows.clone());
            assert_eq!(clean.offsets.len(), n + 1);
            assert_eq!(clean.targets.len(), 2 * n);
            assert_eq!(clean.fallbacks, n.div_ceil(3));
            for k in 0..n {
                assert_eq!(clean.row(k), (&rows[k].0[..], &rows[k].1[..]));
            }
            rows[n - 1] = (vec![7, 9, 7], vec![0.25, 0.5, 0.25], false);
            let merged = Weights::from_rows(rows.clone());
            assert_eq!(merged.row(n - 1), (&[7u32, 9][..], &[0.5, 0.5][..]));
            assert_eq!(merged.row(0), clean.row(0));
        }
    }
}

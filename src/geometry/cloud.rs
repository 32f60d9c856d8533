//! The validated point cloud: points in the unit-cube frame, which of them are boundary points,
//! and the boundary parameters the caller fixed (DESIGN §1.1, §5).
//!
//! Validation happens once, here, so that every later stage may assume finite, distinct
//! points, at least three boundary points with distinct in-range indices, and boundary
//! parameters in [0, 1]². Each violation is its own [`Error`] naming the point or position.

use crate::error::{Error, Result};

/// The affine map between the caller's coordinates and the unit-cube frame:
/// `x_unit = (x - offset) / scale`, one scale for all axes so that shapes are not distorted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// The per-axis minimum of the caller's points.
    pub offset: [f64; 3],
    /// The largest per-axis extent of the caller's points.
    pub scale: f64,
}

impl Frame {
    /// The frame that maps `points` into the unit cube: subtract the per-axis minimum, divide
    /// by the largest extent. A cloud of coincident points (extent 0) keeps scale 1.
    pub fn of(points: &[[f64; 3]]) -> Frame {
        let (lo, hi) = bounds(points);
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        Frame {
            offset: lo,
            scale: if extent > 0.0 { extent } else { 1.0 },
        }
    }

    /// The caller's coordinates to the unit-cube frame.
    pub fn to_unit(&self, p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|a| (p[a] - self.offset[a]) / self.scale)
    }

    /// The unit-cube frame back to the caller's coordinates.
    pub fn to_caller(&self, p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|a| p[a] * self.scale + self.offset[a])
    }
}

/// The per-axis minimum and maximum of `points`.
fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}

/// Where a point sits in the linear system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The `k`-th unknown: row and column `k` of (I − Λ_II).
    Interior(u32),
    /// The `k`-th boundary point, whose parameter the caller fixed.
    Boundary(u32),
}

/// A validated cloud in the unit-cube frame.
///
/// Indices into `points` are the caller's indices throughout the library ("global" indices);
/// interior points are numbered 0..n ("interior slots") in input order, or from
/// [`SPATIAL_SLOTS`] interior points in Z-order of their positions.
#[derive(Debug, Clone)]
pub struct Cloud {
    /// All m points, in the unit-cube frame, in the caller's order.
    pub points: Vec<[f64; 3]>,
    /// The caller's frame.
    pub frame: Frame,
    /// For each point, its role.
    pub roles: Vec<Role>,
    /// Global indices of the interior points, in slot order.
    pub interior: Vec<u32>,
    /// Whether the slots follow the Z-order of the points ([`SPATIAL_SLOTS`]).
    pub spatial_slots: bool,
    /// Global indices of the boundary points, in the caller's boundary order.
    pub boundary: Vec<u32>,
    /// The fixed parameters of the boundary points, parallel to `boundary`.
    pub boundary_uv: Vec<[f64; 2]>,
}

impl Cloud {
    /// Each global index's interior slot, `u32::MAX` for boundary points: the numbering of
    /// the unknowns that the solves' matrices use.
    pub fn interior_slots(&self) -> Vec<u32> {
        self.roles
            .iter()
            .map(|r| match r {
                Role::Interior(k) => *k,
                Role::Boundary(_) => u32::MAX,
            })
            .collect()
    }

    /// Validates the caller's input and normalizes it to the unit cube.
    ///
    /// `points` in the caller's coordinates, `indices[k]` the point whose parameter is
    /// `uv[k]`. Errors name the first offending point or position, in this order of checks:
    /// empty cloud, non-finite coordinate, boundary lengths, index range, repeated index,
    /// fewer than 3 boundary points, uv range, a boundary polygon that crosses itself,
    /// duplicate points, an extent beyond f64.
    pub fn new(points: &[[f64; 3]], indices: &[usize], uv: &[[f64; 2]]) -> Result<Cloud> {
        Cloud::new_in(points, indices, uv, SPATIAL_SLOTS)
    }

    /// [`Cloud::new`], with the interior slots in Z-order from `spatial_from` interior points
    /// (0: always, `usize::MAX`: never; for tests and `pargcn bench --kernels`).
    pub(crate) fn new_in(
        points: &[[f64; 3]],
        indices: &[usize],
        uv: &[[f64; 2]],
        spatial_from: usize,
    ) -> Result<Cloud> {
        check_finite(points)?;
        if indices.len() != uv.len() {
            return Err(Error::BoundaryLengthMismatch {
                indices: indices.len(),
                uv: uv.len(),
            });
        }
        let m = points.len();
        let first_position = boundary_positions(indices, m)?;
        if indices.len() < 3 {
            return Err(Error::TooFewBoundaryPoints {
                count: indices.len(),
                needed: 3,
            });
        }
        for (position, q) in uv.iter().enumerate() {
            if !q.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
                return Err(Error::UvOutOfRange { position, uv: *q });
            }
        }
        if let Some((first, second)) = super::boundary_polygon::first_crossing(uv) {
            return Err(Error::BoundaryNotSimple { first, second });
        }
        let frame = distinct_frame(points)?;
        let mut roles = Vec::with_capacity(m);
        let mut interior = Vec::with_capacity(m - indices.len());
        for (i, &fp) in first_position.iter().enumerate() {
            if fp == u32::MAX {
                roles.push(Role::Interior(interior.len() as u32));
                interior.push(i as u32);
            } else {
                roles.push(Role::Boundary(fp));
            }
        }
        let points: Vec<[f64; 3]> = points.iter().map(|&p| frame.to_unit(p)).collect();
        let spatial_slots = interior.len() >= spatial_from;
        if spatial_slots {
            interior = z_order(&points, &interior);
            for (k, &i) in interior.iter().enumerate() {
                roles[i as usize] = Role::Interior(k as u32);
            }
        }
        Ok(Cloud {
            points,
            frame,
            roles,
            interior,
            spatial_slots,
            boundary: indices.iter().map(|&i| i as u32).collect(),
            boundary_uv: uv.to_vec(),
        })
    }

    /// Checks the points alone (not empty, finite, distinct, of finite extent), in the order
    /// and with the errors of [`Cloud::new`], and returns their frame: what boundary
    /// detection needs before there is a boundary.
    pub fn validate_points(points: &[[f64; 3]]) -> Result<Frame> {
        check_finite(points)?;
        distinct_frame(points)
    }

    /// The number of points m.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the cloud has no points (never true for a validated cloud).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// From this many interior points the interior slots follow the Z-order (Morton order) of the
/// points instead of the input order, which is random on many scans and on every synthetic
/// cloud. Every stage walks the slots in order: the radius graph's k-d tree queries, the
/// weights' reads of each row's neighbours, the assembly of M and post-processing's rows
/// (whose triangulation takes the points in slot order too, `postprocess_weights`). In
/// slot order those then touch what the row before touched, instead of missing the cache at
/// every row once the cloud outgrows it. The lpsp pipeline on the bench's 1M cloud, input
/// order and Z-order alternating, four runs each (2026-12-20, a slow day): 18.7–21.8 s
/// against 17.4–18.3 s; graph 2.6–3.3 → 1.6–2.3 s, weights 2.4–3.1 → 1.8–2.0 s,
/// post-processing 6.8–8.3 → 6.8–7.6 s, the solve 5.4–6.7 s either way. At 100k, 1.55–1.65 s
/// either way (graph 164–210 → 160–174 ms, weights 219–263 → 214–217 ms). `pargcn bench
/// --kernels` times the radius graph and the lpsp weights at 300k both ways. The solves
/// number their unknowns breadth-first over M in either case (`sparse::breadth_first_order`):
/// numbered in Z-order instead, the multigrid's aggregates came out worse and the 1M solves
/// took 2.4–3.4 s longer. Parameters are reported by global index, so the order only moves
/// rounding (the unit test below), but rounding is what decides a collapsed cluster's
/// post-processing triangulation (points whose first-solve parameters agree to 1e-11): on
/// the bench's 100k cloud, which has one, the fit MSE went from 2.82557e-6 to 2.82856e-6,
/// as it did when the first solve's tolerance moved.
pub const SPATIAL_SLOTS: usize = 50_000;

/// `interior` (global indices) sorted by the Z-order key of their points on the grid of 2²¹
/// cells a side over the unit cube, ties (points within one cell of 5e-7) in input order.
fn z_order(points: &[[f64; 3]], interior: &[u32]) -> Vec<u32> {
    use rayon::prelude::*;
    let mut keyed: Vec<(u64, u32)> = interior
        .par_iter()
        .map(|&i| (z_key(points[i as usize]), i))
        .collect();
    keyed.par_sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// The Morton key of the cell of `p` (unit-cube frame) on the grid of 2²¹ cells a side: the
/// cell's coordinates with their bits interleaved, x lowest.
fn z_key(p: [f64; 3]) -> u64 {
    const BITS: u32 = 21;
    // The low 21 bits of x, three apart.
    fn spread(x: u64) -> u64 {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    }
    let cells = (1u64 << BITS) as f64;
    let last = (1u64 << BITS) - 1;
    // The unit cube's far faces (coordinate 1) belong to the last cell.
    let c = p.map(|x| ((x * cells).max(0.0) as u64).min(last));
    spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2
}

/// Boundary `indices` into a cloud of `m` points checked, each in range and none repeated
/// (else the error naming the first that is not): the position in `indices` of each of the
/// `m` points, `u32::MAX` for the others. The caller's boundary, with uv or to be ordered.
pub fn boundary_positions(indices: &[usize], m: usize) -> Result<Vec<u32>> {
    let mut first_position = vec![u32::MAX; m];
    for (position, &index) in indices.iter().enumerate() {
        if index >= m {
            return Err(Error::BoundaryIndexOutOfRange {
                position,
                index,
                points: m,
            });
        }
        if first_position[index] != u32::MAX {
            let first_position = first_position[index] as usize;
            return Err(Error::BoundaryIndexRepeated {
                position,
                index,
                first_position,
            });
        }
        first_position[index] = position as u32;
    }
    Ok(first_position)
}

/// The first checks of [`Cloud::new`]: some points, every coordinate finite.
fn check_finite(points: &[[f64; 3]]) -> Result<()> {
    if points.is_empty() {
        return Err(Error::EmptyCloud);
    }
    for (i, p) in points.iter().enumerate() {
        if let Some(axis) = p.iter().position(|c| !c.is_finite()) {
            return Err(Error::NonFiniteCoordinate { point: i, axis });
        }
    }
    Ok(())
}

/// The last checks of [`Cloud::new`]: no two points alike, an extent within f64; then the
/// frame.
fn distinct_frame(points: &[[f64; 3]]) -> Result<Frame> {
    if let Some((first, second)) = first_duplicate(points) {
        return Err(Error::DuplicatePoints { first, second });
    }
    let frame = Frame::of(points);
    if !frame.scale.is_finite() {
        let (lo, hi) = bounds(points);
        let axis = (0..3).find(|&a| !(hi[a] - lo[a]).is_finite()).unwrap_or(0);
        return Err(Error::ExtentOverflow { axis });
    }
    Ok(frame)
}

/// The first pair of points with bit-identical coordinates, as (smaller, larger) index,
/// choosing the pair whose larger index is smallest. O(m log m).
fn first_duplicate(points: &[[f64; 3]]) -> Option<(usize, usize)> {
    let key = |p: &[f64; 3]| p.map(|c| if c == 0.0 { 0u64 } else { c.to_bits() });
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_unstable_by_key(|&i| (key(&points[i as usize]), i));
    order
        .windows(2)
        .filter(|w| key(&points[w[0] as usize]) == key(&points[w[1] as usize]))
        .map(|w| (w[0] as usize, w[1] as usize))
        .min_by_key(|&(_, b)| b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{
        RadiusGraph, Solver, WeightMethod, Weights, postprocess, solve_params_with_ordering,
    };
    use crate::synth::{CloudSpec, bezier_cloud};

    /// The same 5,000 interior points with their slots in input order and in Z-order: the
    /// slots are a permutation in nondecreasing Morton key, the radius graph and the lpsp
    /// weights are the same bit for bit once rows are named by their points, and the
    /// parameters (by global index) agree to rounding, post-processed or not.
    #[test]
    fn z_order_slots_change_only_rounding() {
        let spec = CloudSpec {
            degree: 3,
            interior: 5_000,
            noise: 1e-3,
        };
        let s = bezier_cloud(&spec, 11);
        let build = |from| Cloud::new_in(&s.points, &s.boundary, &s.boundary_uv(), from);
        let (input, z) = (build(usize::MAX).unwrap(), build(0).unwrap());
        assert_eq!(
            Cloud::new(&s.points, &s.boundary, &s.boundary_uv())
                .unwrap()
                .interior,
            input.interior
        );
        let mut sorted = z.interior.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, input.interior);
        assert_ne!(
            z.interior, input.interior,
            "the orders must differ to test anything"
        );
        let keys: Vec<u64> = z
            .interior
            .iter()
            .map(|&i| z_key(z.points[i as usize]))
            .collect();
        assert!(keys.windows(2).all(|w| w[0] <= w[1]));
        for (k, &i) in z.interior.iter().enumerate() {
            assert_eq!(z.roles[i as usize], Role::Interior(k as u32));
        }

        let radius = 0.2 * (200.0 / 5_000f64).sqrt();
        let lpsp = |cloud: &Cloud| {
            let graph = RadiusGraph::build(cloud, radius).unwrap();
            Weights::compute(WeightMethod::Lpsp, cloud, &graph)
        };
        let (wa, wb) = (lpsp(&input), lpsp(&z));
        assert_eq!(wa.by_point(&input), wb.by_point(&z));

        let solve = |cloud: &Cloud, weights: &Weights, post: bool| {
            let (mut params, reuse) =
                solve_params_with_ordering(cloud, weights, Solver::Auto).unwrap();
            if post {
                postprocess(cloud, &mut params, Solver::Auto, Some(reuse)).unwrap();
            }
            params
        };
        for post in [false, true] {
            let (pa, pb) = (solve(&input, &wa, post), solve(&z, &wb, post));
            let largest = pa
                .iter()
                .zip(&pb)
                .flat_map(|(p, q)| [(p[0] - q[0]).abs(), (p[1] - q[1]).abs()])
                .fold(0.0, f64::max);
            assert!(
                largest < 1e-10,
                "post-processed: {post}, parameters differ by {largest}"
            );
        }
    }
}

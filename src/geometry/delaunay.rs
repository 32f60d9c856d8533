//! Planar Delaunay triangulations (spade) of indexed points, and the 1-ring of a vertex in
//! counter-clockwise order: the neighbourhoods of LPSP's local projection (§1.3) and of the
//! global post-processing triangulation (§1.5).
//!
//! spade silently drops duplicate positions and renumbers, so every vertex carries its own
//! index; a caller learns which indices were dropped from [`Triangulation::vertex_of`].
//!
//! LPSP needs the ring of one point in the triangulation of its ~25 projected neighbours, for
//! every interior point. [`origin_ring`] computes exactly that ring without triangulating:
//! inversion about the point maps circles through it to lines, so an empty circumcircle
//! through the point and q_j becomes a supporting line of the inverted set at q_j', and the
//! Delaunay neighbours are the vertices of the convex hull of the inverted points and the
//! point itself (Brown 1979). The point lies on the hull of its neighbourhood exactly when it
//! is a vertex of that hull, which opens the ring. A test checks it against spade's ring.

use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation as _};

#[derive(Debug, Clone, Copy)]
struct Indexed {
    position: Point2<f64>,
    index: u32,
}

impl HasPosition for Indexed {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.position
    }
}

/// The neighbours of a vertex in counter-clockwise order.
///
/// A closed ring surrounds its vertex. An open ring (the vertex lies on the convex hull)
/// lists its neighbours from one hull edge to the other, counter-clockwise across the
/// triangles, so the gap is between the last and the first neighbour.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ring {
    pub neighbours: Vec<u32>,
    pub closed: bool,
}

impl Ring {
    /// The same ring with a closed one rotated so that its least index comes first (an
    /// open ring's start is fixed): two rings are the same exactly when these are equal.
    pub fn canonical(&self) -> Ring {
        let mut neighbours = self.neighbours.clone();
        if self.closed
            && let Some(m) = (0..neighbours.len()).min_by_key(|&t| neighbours[t])
        {
            neighbours.rotate_left(m);
        }
        Ring {
            neighbours,
            closed: self.closed,
        }
    }
}

/// A coordinate as the triangulation holds it: below spade's smallest magnitude, 0 (see
/// [`Triangulation::new`]).
fn snap(c: f64) -> f64 {
    if c.abs() < spade::MIN_ALLOWED_VALUE {
        0.0
    } else {
        c
    }
}

/// A position that no triangulation can hold (non-finite or beyond spade's range).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TriangulationError {
    pub vertex: usize,
}

/// A Delaunay triangulation whose vertices keep caller-given indices.
pub struct Triangulation {
    dt: DelaunayTriangulation<Indexed>,
    /// spade's vertex handle index for each caller index, `u32::MAX` where it was dropped.
    handle: Vec<u32>,
}

impl Triangulation {
    /// Triangulates `positions[k]` as vertex `k`; a duplicate position keeps its first
    /// occurrence only.
    ///
    /// spade refuses coordinates of magnitude below 2⁻¹⁴² (and the whole bulk load with
    /// them): such coordinates are taken as 0 here, 1e-43 being far below any distance that
    /// tells parameters in [0, 1]² apart. Positions must be finite and below 2²⁰¹; for
    /// anything else the error names the first offending vertex.
    pub fn new(
        positions: impl ExactSizeIterator<Item = [f64; 2]>,
    ) -> Result<Triangulation, TriangulationError> {
        Triangulation::new_in_order(positions, None)
    }

    /// [`Triangulation::new`], the vertices handed to spade in `order` (a permutation of
    /// the indices) instead of index order; of duplicate positions the first in `order` is
    /// kept. spade's bulk load inserts in its own sweep order but keeps its vertex records
    /// in ours, so an order that follows space keeps the records that one insertion reads
    /// near each other in memory: the bench's 1M lpsp parameters, in the cloud's Z-ordered
    /// slots instead of input order, took 1.1–1.7 s instead of 1.6–2.4 s (two runs each,
    /// 2026-12-20), the same parameters after post-processing.
    pub fn new_in_order(
        positions: impl ExactSizeIterator<Item = [f64; 2]>,
        order: Option<&[u32]>,
    ) -> Result<Triangulation, TriangulationError> {
        let len = positions.len();
        let mut vertices: Vec<Indexed> = Vec::with_capacity(len);
        for (k, p) in positions.enumerate() {
            let p = p.map(snap);
            if !p.iter().all(|c| c.abs() <= spade::MAX_ALLOWED_VALUE) {
                return Err(TriangulationError { vertex: k });
            }
            vertices.push(Indexed {
                position: Point2::new(p[0], p[1]),
                index: k as u32,
            });
        }
        debug_assert!(
            order.is_none_or(|o| o.len() == len),
            "an order of every index"
        );
        if let Some(order) = order.filter(|o| o.len() == len) {
            vertices = order.iter().map(|&k| vertices[k as usize]).collect();
        }
        let dt = DelaunayTriangulation::bulk_load_stable(vertices)
            .map_err(|_| TriangulationError { vertex: 0 })?;
        let mut handle = vec![u32::MAX; len];
        for v in dt.vertices() {
            handle[v.data().index as usize] = v.fix().index() as u32;
        }
        Ok(Triangulation { dt, handle })
    }

    /// The triangles, as caller indices, each counter-clockwise.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        self.dt
            .inner_faces()
            .map(|f| f.vertices().map(|v| v.data().index))
            .collect()
    }

    /// spade's handle index of vertex `k`, or `None` if `k` was a dropped duplicate.
    pub fn vertex_of(&self, k: usize) -> Option<usize> {
        self.handle
            .get(k)
            .filter(|&&h| h != u32::MAX)
            .map(|&h| h as usize)
    }

    /// The caller index of the vertex at spade position `position`, for finding the
    /// survivor of a dropped duplicate.
    pub fn index_at(&self, p: [f64; 2]) -> Option<u32> {
        self.dt
            .locate_vertex(Point2::new(snap(p[0]), snap(p[1])))
            .map(|v| v.data().index)
    }

    /// The 1-ring of vertex `k`, counter-clockwise; empty if `k` was dropped or the
    /// triangulation has a single vertex.
    pub fn ring(&self, k: usize) -> Ring {
        let mut ring = Ring::default();
        self.ring_into(k, &mut ring);
        ring
    }

    /// [`Triangulation::ring`] into a reused buffer.
    pub fn ring_into(&self, k: usize, ring: &mut Ring) {
        ring.neighbours.clear();
        ring.closed = false;
        let Some(h) = self.vertex_of(k) else { return };
        let v = self
            .dt
            .vertex(spade::handles::FixedVertexHandle::from_index(h));
        let edges: Vec<_> = v.out_edges().collect();
        if edges.is_empty() {
            return;
        }
        // The face left of out-edge e_k lies between e_k and e_{k+1} (counter-clockwise).
        let gap = edges.iter().position(|e| e.face().is_outer());
        let start = gap.map_or(0, |g| g + 1);
        for t in 0..edges.len() {
            let e = edges[(start + t) % edges.len()];
            ring.neighbours.push(e.to().data().index);
        }
        ring.closed = gap.is_none() && edges.len() >= 3;
    }
}

/// The Delaunay 1-ring of the origin in the triangulation of {0} ∪ `points` (see the module
/// docs), as indices into `points`, counter-clockwise. Points at the origin (or so close that
/// their inversion overflows) are ignored, as a triangulation would drop them; of several
/// points at one position the first is kept.
///
/// The hull is gift wrapping with `robust`'s exact orientation test on the inverted
/// coordinates, so it is a true convex polygon of those (rounded) points: no neighbour twice,
/// none out of angular order, whatever ties the input holds. Ties matter because regular grids
/// are everywhere in real data: the four points of a grid square are cocircular, so their
/// inversions are collinear up to rounding, and a wrap that decides each turn with inexact
/// arithmetic can loop or skip. Points exactly on a hull edge are left out (one valid choice
/// among the equal Delaunay triangulations). When the origin lies on a hull edge without being
/// a vertex (its neighbourhood lies in a closed half-plane), the ring is open at that edge.
///
/// The wrap passes over every point: with its one error bound a step costs a few cycles a
/// point, and a throw-away filter before it (the disk inscribed in the octagon of extreme
/// points, used from 48 points until 2026-12-23, or the quadrilateral of the four extremes)
/// costs more than the passes it shortens at every size, because a star's hull has about six
/// vertices whatever its size (`pargcn bench --kernels` times the wrap against spade).
pub fn origin_ring(points: &[[f64; 2]], ring: &mut Ring, scratch: &mut InvertedPoints) {
    ring.neighbours.clear();
    ring.closed = false;
    let InvertedPoints { x, y, index, hull } = scratch;
    x.clear();
    y.clear();
    index.clear();
    // Entry 0 is the origin itself.
    x.push(0.0);
    y.push(0.0);
    index.push(u32::MAX);
    // Almost every neighbourhood inverts whole: the coordinates are then computed in
    // passes without a branch (the divisions two at a time), and checked after.
    let r2 = |q: &[f64; 2]| q[0] * q[0] + q[1] * q[1];
    x.extend(points.iter().map(|q| q[0] / r2(q)));
    y.extend(points.iter().map(|q| q[1] / r2(q)));
    // Checked without a short circuit, so that the check too runs without a branch a point.
    let whole = x
        .iter()
        .zip(y.iter())
        .fold(true, |whole, (a, b)| whole & a.is_finite() & b.is_finite());
    let mut start = 0;
    if whole {
        index.extend(0..points.len() as u32);
        let mut nearest = f64::INFINITY;
        for (k, q) in points.iter().enumerate() {
            let d2 = r2(q);
            if d2 < nearest {
                (start, nearest) = (k + 1, d2);
            }
        }
    } else {
        x.truncate(1);
        y.truncate(1);
        let mut nearest = f64::INFINITY;
        for (k, q) in points.iter().enumerate() {
            let r2 = r2(q);
            let (ix, iy) = (q[0] / r2, q[1] / r2);
            if r2 > 0.0 && ix.is_finite() && iy.is_finite() {
                if r2 < nearest {
                    (start, nearest) = (x.len(), r2);
                }
                x.push(ix);
                y.push(iy);
                index.push(k as u32);
            }
        }
    }
    let n = x.len();
    if n < 3 {
        ring.neighbours.extend(index.iter().skip(1));
        return;
    }
    // Gift wrapping from the farthest inverted point (the nearest neighbour, `start`, always a
    // hull vertex: a point of largest norm lies inside no segment of the others), counter-clockwise:
    // the next vertex has no point strictly to its right; on a tie (collinear, orientation
    // exactly 0) the farther one, so hull edges hold no vertex in their middle. The
    // orientation test is exact ([`next_vertex`]), so the wrap is a true convex polygon and
    // comes back to its start within n steps; the bound is only a guard.
    let at = |i: usize| robust::Coord { x: x[i], y: y[i] };
    hull.clear();
    let mut current = start;
    // Every coordinate, and so every offset between two points, is at most the start's
    // norm ρ in magnitude (2ρ, less one rounding): so the terms of every orientation
    // determinant of the wrap are at most 4ρ² each, and Shewchuk's bound on the error of
    // its float value at most `ORIENT_BOUND` × 8ρ² (with a margin for the roundings of the
    // offsets and of ρ² itself). One bound for the whole wrap instead of one a determinant
    // halves the work of a step: most determinants are far beyond it.
    let bound = ORIENT_BOUND * 8.0 * (x[start] * x[start] + y[start] * y[start]) * (1.0 + 1e-9);
    loop {
        if hull.len() > n {
            hull.clear();
            ring.neighbours.clear();
            return; // unreachable with an exact predicate; the caller's fallback rule applies
        }
        hull.push(current);
        let from = (x[current], y[current]);
        let Some(next) = next_vertex(x, y, from, bound) else {
            break;
        };
        // Back at the start (or at a point on its very position, which the start shadows).
        if x[next] == x[start] && y[next] == y[start] {
            break;
        }
        current = next;
    }
    let len = hull.len();
    if len < 3 {
        // All points on one line through the origin's neighbourhood: no triangle, no star.
        ring.neighbours
            .extend(hull.iter().filter(|&&h| h != 0).map(|&h| index[h]));
        return;
    }
    let open_after = hull.iter().position(|&h| h == 0).or_else(|| {
        // The origin on the edge (hull[e], hull[e + 1]): open between them.
        (0..len)
            .find(|&e| robust::orient2d(at(hull[e]), at(hull[(e + 1) % len]), at(0)) == 0.0)
            .map(|e| {
                hull.insert(e + 1, 0);
                e + 1
            })
    });
    let len = hull.len();
    match open_after {
        None => {
            ring.closed = true;
            ring.neighbours.extend(hull.iter().map(|&h| index[h]));
        }
        Some(o) => {
            ring.neighbours
                .extend((1..len).map(|t| index[hull[(o + t) % len]]));
        }
    }
}

/// [`origin_ring`]'s answer the long way, for comparing with it: spade's triangulation of
/// {0} ∪ `points`, and the origin's ring in it as indices into `points`. None where a
/// position cannot be triangulated.
pub fn triangulated_origin_ring(points: &[[f64; 2]]) -> Option<Ring> {
    let all: Vec<[f64; 2]> = std::iter::once([0.0, 0.0])
        .chain(points.iter().copied())
        .collect();
    let mut ring = Triangulation::new(all.into_iter()).ok()?.ring(0);
    ring.neighbours.iter_mut().for_each(|t| *t -= 1);
    Some(ring)
}

/// The next hull vertex after `from`, as an index into the points `x`, `y`: the point off
/// `from` with no other strictly to the right of the edge to it, the farther on a tie. None
/// when every point lies on `from`. A determinant beyond `bound` (an upper bound on
/// Shewchuk's error bound for every determinant of these points) has its float sign; within
/// it, the exact predicate decides.
fn next_vertex(x: &[f64], y: &[f64], (px, py): (f64, f64), bound: f64) -> Option<usize> {
    // The first point off the current position (the current point itself among them: its
    // offset is exactly zero), then every later one against the best so far.
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let first = (0..n).find(|&k| x[k] != px || y[k] != py)?;
    let at = |k: usize| robust::Coord { x: x[k], y: y[k] };
    let from = robust::Coord { x: px, y: py };
    let (mut best, mut nx, mut ny) = (first, x[first] - px, y[first] - py);
    // A plain index loop: `enumerate().skip()` kept a counter and a test a step.
    for k in first + 1..n {
        let (sx, sy) = (x[k] - px, y[k] - py);
        let det = nx * sy - ny * sx;
        // Most points lie certainly left of the edge to the best so far.
        if det > bound {
            continue;
        }
        let better = if det < -bound {
            true
        } else if sx == 0.0 && sy == 0.0 {
            // On the current position (the current point itself): never the next vertex.
            false
        } else {
            // A tie or a near tie, as among cocircular neighbours: the exact predicate.
            let turn = robust::orient2d(from, at(best), at(k));
            turn < 0.0 || (turn == 0.0 && sx * sx + sy * sy > nx * nx + ny * ny)
        };
        if better {
            (best, nx, ny) = (k, sx, sy);
        }
    }
    Some(best)
}

/// Shewchuk's error bound for the float orientation determinant, (3 + 16ε)ε with ε = 2⁻⁵³:
/// beyond it times the magnitude of its terms, the determinant's sign is exact.
const ORIENT_BOUND: f64 = (3.0 + 16.0 * f64::EPSILON / 2.0) * f64::EPSILON / 2.0;

/// The inverted points of [`origin_ring`], kept between calls to avoid allocation.
#[derive(Debug, Clone, Default)]
pub struct InvertedPoints {
    x: Vec<f64>,
    y: Vec<f64>,
    index: Vec<u32>,
    hull: Vec<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Rng;

    /// The insertion order changes no triangle of points in general position, and of two
    /// points at one position the one first in the order is kept (both ways round).
    #[test]
    fn the_insertion_order_keeps_the_triangulation() {
        let mut rng = Rng::new(9);
        let mut pts: Vec<[f64; 2]> = (0..2_000).map(|_| [rng.uniform(), rng.uniform()]).collect();
        let (a, b) = (17u32, pts.len() as u32);
        pts.push(pts[a as usize]);
        let mut shuffled: Vec<u32> = (0..=b).collect();
        for k in (1..shuffled.len()).rev() {
            shuffled.swap(k, (rng.uniform() * (k + 1) as f64) as usize % (k + 1));
        }
        let mut reversed = shuffled.clone();
        reversed.reverse();
        // The triangles as sorted index triples, `from` renamed `to`.
        let triangles = |t: &Triangulation, from: u32, to: u32| {
            let mut v: Vec<[u32; 3]> = t
                .triangles()
                .into_iter()
                .map(|f| {
                    let mut f = f.map(|k| if k == from { to } else { k });
                    f.sort_unstable();
                    f
                })
                .collect();
            v.sort_unstable();
            v
        };
        let plain = Triangulation::new(pts.iter().copied()).unwrap();
        assert!(plain.vertex_of(a as usize).is_some() && plain.vertex_of(b as usize).is_none());
        let expected = triangles(&plain, u32::MAX, 0);
        for order in [&shuffled, &reversed] {
            let t = Triangulation::new_in_order(pts.iter().copied(), Some(order)).unwrap();
            let (kept, dropped) = match order.iter().find(|&&k| k == a || k == b) {
                Some(&k) if k == a => (a, b),
                _ => (b, a),
            };
            assert!(t.vertex_of(kept as usize).is_some());
            assert!(t.vertex_of(dropped as usize).is_none());
            assert_eq!(t.index_at(pts[a as usize]), Some(kept));
            assert_eq!(triangles(&t, b, a), expected);
        }
    }

    #[test]
    fn inversion_ring_equals_spade_ring() {
        let mut rng = Rng::new(3);
        let mut scratch = InvertedPoints::default();
        let mut open = 0;
        for trial in 0..1500 {
            let k = 3 + trial % 118;
            // Centre at the origin; an offset puts it near or on the hull, and a half-plane
            // on an edge of it.
            let pts: Vec<[f64; 2]> = match trial % 3 {
                0 | 1 => {
                    let shift = if trial % 3 == 0 { 0.0 } else { 0.8 };
                    (0..k)
                        .map(|_| [rng.uniform() * 2.0 - 1.0 + shift, rng.uniform() * 2.0 - 1.0])
                        .collect()
                }
                _ => (0..k)
                    .map(|_| [rng.uniform(), rng.uniform() * 2.0 - 1.0])
                    .collect(),
            };
            let expected = triangulated_origin_ring(&pts).unwrap();
            let mut got = Ring::default();
            origin_ring(&pts, &mut got, &mut scratch);
            assert_eq!(got.canonical(), expected.canonical(), "trial {trial}");
            open += !got.closed as usize;
        }
        assert!(open > 50, "the test must exercise open rings too ({open})");
    }

    /// Grid neighbourhoods, rotated and shifted by rounding-size amounts: every ring is a
    /// star (each neighbour once, angles strictly increasing through one turn), whichever
    /// of the equal triangulations the ties pick.
    #[test]
    fn cocircular_neighbourhoods_give_simple_stars() {
        let mut scratch = InvertedPoints::default();
        let mut ring = Ring::default();
        for trial in 0..2000 {
            let angle = trial as f64 * 0.013;
            let (c, s) = (angle.cos(), angle.sin());
            let h = 1.0 / (3 + trial % 57) as f64;
            let pts: Vec<[f64; 2]> = (-3i32..=3)
                .flat_map(|j| (-3i32..=3).map(move |i| (i, j)))
                .filter(|&(i, j)| (i, j) != (0, 0))
                .map(|(i, j)| {
                    let (x, y) = (i as f64 * h, j as f64 * h);
                    [c * x - s * y, s * x + c * y]
                })
                .collect();
            origin_ring(&pts, &mut ring, &mut scratch);
            assert!(ring.closed, "trial {trial}");
            let mut seen = ring.neighbours.clone();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(
                seen.len(),
                ring.neighbours.len(),
                "trial {trial}: a repeated neighbour"
            );
            let turn: f64 = (0..ring.neighbours.len())
                .map(|k| {
                    let a = pts[ring.neighbours[k] as usize];
                    let b = pts[ring.neighbours[(k + 1) % ring.neighbours.len()] as usize];
                    let step = (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]);
                    assert!(step > 0.0 && step < std::f64::consts::PI, "trial {trial}");
                    step
                })
                .sum();
            assert!(
                (turn - std::f64::consts::TAU).abs() < 1e-9,
                "trial {trial}: {turn}"
            );
        }
    }
}

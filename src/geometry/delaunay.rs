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

/// A Delaunay triangulation whose vertices keep caller-given indices.
pub struct Triangulation {
    dt: DelaunayTriangulation<Indexed>,
    /// spade's vertex handle index for each caller index, `u32::MAX` where it was dropped.
    handle: Vec<u32>,
}

impl Triangulation {
    /// Triangulates `positions[k]` as vertex `k`. Positions must be finite; a duplicate
    /// position keeps its first occurrence only.
    pub fn new(positions: impl ExactSizeIterator<Item = [f64; 2]>) -> Triangulation {
        let len = positions.len();
        let vertices: Vec<Indexed> = positions
            .enumerate()
            .map(|(k, p)| Indexed {
                position: Point2::new(p[0], p[1]),
                index: k as u32,
            })
            .collect();
        // Finite inputs of magnitude far below spade's limit cannot fail to insert.
        let dt = DelaunayTriangulation::bulk_load_stable(vertices).unwrap_or_default();
        let mut handle = vec![u32::MAX; len];
        for v in dt.vertices() {
            handle[v.data().index as usize] = v.fix().index() as u32;
        }
        Triangulation { dt, handle }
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
            .locate_vertex(Point2::new(p[0], p[1]))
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
/// docs), as indices into `points`, counter-clockwise. Points at the origin are ignored,
/// as a triangulation would drop them.
///
/// The hull is found by gift wrapping, O(k·h) for h ≈ 6 ring vertices, from the farthest
/// inverted point (the nearest neighbour, always a Delaunay neighbour). Wrapping picks, among
/// candidates on one line, the farthest: collinear inverted points (cocircular ones before
/// inversion) are left out, one valid choice among the equal Delaunay triangulations.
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
    let mut start = 0;
    let mut farthest = 0.0;
    for (k, q) in points.iter().enumerate() {
        let r2 = q[0] * q[0] + q[1] * q[1];
        if r2 > 0.0 {
            if 1.0 / r2 > farthest {
                farthest = 1.0 / r2;
                start = x.len();
            }
            x.push(q[0] / r2);
            y.push(q[1] / r2);
            index.push(k as u32);
        }
    }
    let n = x.len();
    if n < 3 {
        ring.neighbours.extend(index.iter().skip(1));
        return;
    }
    hull.clear();
    let mut current = start;
    loop {
        if hull.len() > n {
            break; // cannot happen for finite input; a guard against an endless wrap
        }
        hull.push(current);
        let (ax, ay) = (x[current], y[current]);
        let mut next = if current == 0 { 1 } else { 0 };
        let (mut nx, mut ny) = (x[next] - ax, y[next] - ay);
        for i in 0..n {
            let (sx, sy) = (x[i] - ax, y[i] - ay);
            let c = nx * sy - ny * sx;
            // Counter-clockwise wrapping: `next` must have every point on its left; on a tie,
            // the farther point.
            let better = c < 0.0 || (c == 0.0 && sx * sx + sy * sy > nx * nx + ny * ny);
            if better && i != current {
                next = i;
                nx = sx;
                ny = sy;
            }
        }
        current = next;
        if current == start {
            break;
        }
    }
    let len = hull.len();
    match hull.iter().position(|&h| h == 0) {
        None => {
            ring.closed = len >= 3;
            ring.neighbours.extend(hull.iter().map(|&h| index[h]));
        }
        Some(o) => {
            ring.neighbours
                .extend((1..len).map(|t| index[hull[(o + t) % len]]));
        }
    }
}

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

    /// Rotates a ring so that its smallest index comes first (for a closed ring) or leaves
    /// it (open rings have a fixed start), for comparing ring orders.
    fn canonical(r: &Ring) -> Ring {
        let mut n = r.neighbours.clone();
        if r.closed && !n.is_empty() {
            let m = n
                .iter()
                .enumerate()
                .min_by_key(|x| x.1)
                .map(|x| x.0)
                .unwrap();
            n.rotate_left(m);
        }
        Ring {
            neighbours: n,
            closed: r.closed,
        }
    }

    #[test]
    fn inversion_ring_equals_spade_ring() {
        let mut rng = Rng::new(3);
        let mut scratch = InvertedPoints::default();
        let mut open = 0;
        for trial in 0..500 {
            let k = 3 + trial % 30;
            // Centre at the origin; an offset half of the time puts it near or on the hull.
            let shift = if trial % 2 == 0 { 0.0 } else { 0.8 };
            let pts: Vec<[f64; 2]> = (0..k)
                .map(|_| [rng.uniform() * 2.0 - 1.0 + shift, rng.uniform() * 2.0 - 1.0])
                .collect();
            let tri = Triangulation::new(
                std::iter::once([0.0, 0.0])
                    .chain(pts.iter().copied())
                    .collect::<Vec<_>>()
                    .into_iter(),
            );
            let mut expected = tri.ring(0);
            expected.neighbours.iter_mut().for_each(|t| *t -= 1);
            let mut got = Ring::default();
            origin_ring(&pts, &mut got, &mut scratch);
            assert_eq!(canonical(&got), canonical(&expected), "trial {trial}");
            open += !got.closed as usize;
        }
        assert!(open > 50, "the test must exercise open rings too ({open})");
    }
}

//! Planar Delaunay triangulations (spade) of indexed points, and the 1-ring of a vertex in
//! counter-clockwise order: the neighbourhoods of LPSP's local projection (§1.3) and of the
//! global post-processing triangulation (§1.5).
//!
//! spade silently drops duplicate positions and renumbers, so every vertex carries its own
//! index; a caller learns which indices were dropped from [`Triangulation::vertex_of`].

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
            .map(|(k, p)| Indexed { position: Point2::new(p[0], p[1]), index: k as u32 })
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
        self.handle.get(k).filter(|&&h| h != u32::MAX).map(|&h| h as usize)
    }

    /// The caller index of the vertex at spade position `position`, for finding the
    /// survivor of a dropped duplicate.
    pub fn index_at(&self, p: [f64; 2]) -> Option<u32> {
        self.dt.locate_vertex(Point2::new(p[0], p[1])).map(|v| v.data().index)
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
        let v = self.dt.vertex(spade::handles::FixedVertexHandle::from_index(h));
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

//! The boundary of a cloud that came without one: its outer loop, four corners, and
//! chord-length parameters on the edges of [0, 1]² (DESIGN §5.1).
//!
//! The loop is a χ-shape (Duckham et al. 2008, "Efficient generation of simple polygons for
//! characterizing the shape of a set of points in the plane"): the cloud is projected onto its
//! least-squares plane and Delaunay-triangulated, and boundary triangles are peeled off,
//! longest boundary edge first (by its 3D length), while that edge is longer than 1.6 times
//! the local spacing at both its ends (the median length of the triangulation's edges there)
//! and the triangle's third vertex is not yet on the boundary. The second condition keeps
//! the region a simple polygon, so the result is always one closed loop without repeated
//! vertices; the first makes a boundary edge that skips a sample a gap to peel, and one
//! between neighbouring samples a side to keep, whether the boundary is sampled more
//! densely than the interior, less densely, or alike.
//!
//! The projection must be one-to-one for this to mean anything: the method is for open,
//! disk-like patches that are height fields over their best-fit plane, which is what a
//! tensor-product patch fitted to the cloud can represent anyway. A closed or folded cloud
//! shows itself as triangles that join distant layers (3D circumradius beyond the radius)
//! across much of the triangulation, and is refused with the share it found; a cloud in several
//! pieces (its radius graph is not connected) is refused with the number of pieces. Inner holes
//! are components of such wide triangles away from the loop, at least half a neighbourhood
//! disc in area (a lone sparse spot is sampling, not a hole); they stay interior and are
//! counted.
//!
//! The χ-shape's loop is then refined ([`refine`]) to the points near it whose neighbours, seen
//! in their tangent plane, leave an angular gap of more than 162°, ordered by their closest
//! points along the loop: the χ-shape decides the topology (one loop, which way round), the
//! angular gap which points are on the boundary.
//!
//! Corners are the loop's four sharpest turns, measured between chords that reach 1/32 of
//! the perimeter either way, no two closer than 1/8 of the perimeter along the loop. The loop
//! runs counter-clockwise seen from the plane's normal, oriented so that its largest
//! component is positive (so the fitted surface's Su × Sv points that way too), and corner 0
//! (at uv (0, 0)) is the corner with the smallest point index, unless the caller names the
//! corners.

use crate::error::{Error, Result};
use crate::geometry::delaunay::Triangulation;
use crate::geometry::least_squares_plane::Plane;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::collections::{BinaryHeap, HashMap};
use std::num::NonZero;

/// A boundary found for a cloud: the loop from corner 0, counter-clockwise, with its uv.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectedBoundary {
    pub indices: Vec<usize>,
    pub uv: Vec<[f64; 2]>,
    /// The corner points, at uv (0, 0), (1, 0), (1, 1), (0, 1).
    pub corners: [usize; 4],
    /// Inner holes found (always 0 when the caller gave the boundary points).
    pub holes: usize,
}

/// The share of the triangulation that may join distant layers before the cloud counts as
/// closed or folded.
const MAX_LAYER_SHARE: f64 = 0.25;
/// The angular gap beyond which a point near the χ-shape's loop is a boundary point (162°: at
/// most about 0.16 of its neighbourhood's reach inside the boundary). Measured on both case
/// clouds: the closest-point MSE after correction is flat for 150°–162° and 24–32 neighbours,
/// and degrades below 20 neighbours. Keeping χ-shape vertices with smaller gaps (down to 90°)
/// puts interior points near the hull's corners on the loop. The price: a notch narrower than
/// about two neighbourhood reaches has its inner corners cut (their points, which see the
/// other wall, stay interior).
const BOUNDARY_GAP: f64 = 0.9 * std::f64::consts::PI;
/// The neighbours whose directions give a point's angular gap.
const GAP_NEIGHBOURS: usize = 24;
/// The most boundary points [`detect`] orders when the caller gives them without uv.
pub const MAX_ORDERED: usize = 5000;

/// The boundary of `points` (unit-cube frame, validated: finite and distinct).
///
/// `given`: the caller's boundary points, to be ordered into a loop, or `None` to find the
/// outer loop. `corners`: the caller's four corners, which must lie on the loop in its order
/// (either direction), or `None` to choose the sharpest turns.
pub fn detect(
    points: &[[f64; 3]],
    radius: f64,
    given: Option<&[usize]>,
    corners: Option<[usize; 4]>,
) -> Result<DetectedBoundary> {
    let plane = oriented_plane(points);
    let flat: Vec<[f64; 2]> = points.iter().map(|&p| plane.project(p)).collect();
    let (mut lp, holes) = match given {
        None => outer_loop(points, &flat, radius)?,
        Some(indices) => (order_loop(points, &flat, indices)?, 0),
    };
    if lp.len() < 4 {
        return Err(Error::TooFewBoundaryPoints {
            count: lp.len(),
            needed: 4,
        });
    }
    let corner_positions = match corners {
        Some(c) => named_corners(points, &mut lp, c)?,
        None => sharpest_turns(points, &lp),
    };
    let n = lp.len();
    lp.rotate_left(corner_positions[0]);
    let c: Vec<usize> = corner_positions
        .iter()
        .map(|&p| (p + n - corner_positions[0]) % n)
        .collect();
    let uv = chord_length_uv(points, &lp, [c[0], c[1], c[2], c[3]]);
    Ok(DetectedBoundary {
        corners: [lp[c[0]], lp[c[1]], lp[c[2]], lp[c[3]]],
        indices: lp,
        uv,
        holes,
    })
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The least-squares plane with its normal's largest component positive (a right-handed
/// frame either way).
fn oriented_plane(points: &[[f64; 3]]) -> Plane {
    let mut plane = Plane::fit(points.iter().copied());
    let n = plane.normal;
    let largest = (0..3)
        .max_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs()))
        .unwrap_or(2);
    if n[largest] < 0.0 {
        plane.normal = n.map(|x| -x);
        plane.e2 = plane.e2.map(|x| -x);
    }
    plane
}

/// f64 ordered for the heap (lengths are finite).
#[derive(PartialEq)]
struct Length(f64);
impl Eq for Length {}
impl PartialOrd for Length {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Length {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// The χ-shape's loop (counter-clockwise in the plane), and the number of inner holes.
fn outer_loop(points: &[[f64; 3]], flat: &[[f64; 2]], radius: f64) -> Result<(Vec<usize>, usize)> {
    let tree: ImmutableKdTree<f64, 3> =
        ImmutableKdTree::new_from_slice(points).map_err(|e| Error::InvalidOption {
            field: "points",
            reason: e.to_string(),
        })?;
    pieces(points, &tree, radius)?;
    let tri = Triangulation::new(flat.iter().copied()).map_err(|e| Error::NotADisk {
        reason: format!(
            "point {} cannot be triangulated in the best-fit plane",
            e.vertex
        ),
    })?;
    let triangles = tri.triangles();
    if triangles.is_empty() {
        return Err(Error::NotADisk {
            reason: "all points lie on one line: a curve, not a surface".into(),
        });
    }
    let len = |a: u32, b: u32| dist(points[a as usize], points[b as usize]);

    let mut owner: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * triangles.len());
    for (t, v) in triangles.iter().enumerate() {
        for k in 0..3 {
            owner.insert((v[k], v[(k + 1) % 3]), t as u32);
        }
    }
    let mut alive = vec![true; triangles.len()];
    let mut on_loop = vec![false; points.len()];
    let mut heap = BinaryHeap::new();
    for (&(a, b), _) in owner.iter() {
        if !owner.contains_key(&(b, a)) {
            on_loop[a as usize] = true;
            heap.push((Length(len(a, b)), a, b));
        }
    }
    let spacing = local_spacing(points.len(), &triangles, &len);
    while let Some((Length(l), a, b)) = heap.pop() {
        if l <= PEEL_RATIO * spacing[a as usize].max(spacing[b as usize]) {
            continue;
        }
        let t = owner[&(a, b)] as usize;
        if !alive[t] {
            continue;
        }
        let v = triangles[t];
        let c = v[(v.iter().position(|&x| x == a).unwrap() + 2) % 3];
        if on_loop[c as usize] {
            continue;
        }
        alive[t] = false;
        on_loop[c as usize] = true;
        for (x, y) in [(c, b), (a, c)] {
            if let Some(&u) = owner.get(&(x, y))
                && alive[u as usize]
            {
                heap.push((Length(len(x, y)), x, y));
            }
        }
    }

    let twin_alive = |a: u32, b: u32| owner.get(&(b, a)).is_some_and(|&u| alive[u as usize]);
    let mut next: HashMap<u32, u32> = HashMap::new();
    for (t, v) in triangles.iter().enumerate() {
        if !alive[t] {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            if !twin_alive(a, b) {
                next.insert(a, b);
            }
        }
    }
    let start = *next.keys().min().expect("a triangulation has a boundary");
    let mut lp = vec![start as usize];
    let mut at = next[&start];
    while at != start {
        if lp.len() > next.len() {
            return Err(Error::NotADisk {
                reason: "the outer boundary does not close".into(),
            });
        }
        lp.push(at as usize);
        at = next[&at];
    }

    // Long triangles: inner holes, or layers joined across a fold.
    let open: Vec<bool> = triangles
        .iter()
        .enumerate()
        .map(|(t, v)| alive[t] && circumradius(v.map(|i| points[i as usize])) > radius)
        .collect();
    let kept = alive.iter().filter(|&&a| a).count();
    let open_count = open.iter().filter(|&&o| o).count();
    if open_count as f64 > MAX_LAYER_SHARE * kept as f64 {
        return Err(Error::NotADisk {
            reason: format!(
                "{open_count} of its {kept} triangles span gaps wider than the radius {radius:.3}: \
                 the cloud is closed, or folds over its best-fit plane, so it has no single outer boundary"
            ),
        });
    }
    let mut seen = vec![false; triangles.len()];
    let mut holes = 0;
    for t0 in 0..triangles.len() {
        if !open[t0] || seen[t0] {
            continue;
        }
        let mut stack = vec![t0];
        seen[t0] = true;
        let mut touches_loop = false;
        let mut area = 0.0;
        while let Some(t) = stack.pop() {
            let v = triangles[t];
            area += triangle_area(v.map(|i| points[i as usize]));
            for k in 0..3 {
                let (a, b) = (v[k], v[(k + 1) % 3]);
                match owner.get(&(b, a)) {
                    Some(&u) if alive[u as usize] => {
                        let u = u as usize;
                        if open[u] && !seen[u] {
                            seen[u] = true;
                            stack.push(u);
                        }
                    }
                    _ => touches_loop = true,
                }
            }
        }
        // A lone sparse spot (one or two triangles just over the radius) is sampling, not a
        // hole: a hole is at least half a neighbourhood disc across.
        let disc = std::f64::consts::PI * radius * radius;
        holes += (!touches_loop && area >= disc / 2.0) as usize;
    }
    Ok((refine(points, &tree, lp), holes))
}

/// A triangle's area (in 3D), by Heron's formula.
fn triangle_area(p: [[f64; 3]; 3]) -> f64 {
    let (a, b, c) = (dist(p[1], p[2]), dist(p[0], p[2]), dist(p[0], p[1]));
    let s = (a + b + c) / 2.0;
    (s * (s - a) * (s - b) * (s - c)).max(0.0).sqrt()
}

/// The radius of a triangle's circumcircle (in 3D): a Delaunay triangle's circumcircle is
/// empty, so one wider than the radius graph's neighbourhood is a gap in the sampling.
fn circumradius(p: [[f64; 3]; 3]) -> f64 {
    let (a, b, c) = (dist(p[1], p[2]), dist(p[0], p[2]), dist(p[0], p[1]));
    let area = triangle_area(p);
    if area > 0.0 {
        a * b * c / (4.0 * area)
    } else {
        f64::INFINITY
    }
}

/// A point's largest angular gap between its nearest neighbours, seen in their tangent plane:
/// about π on a boundary, 3π/2 at a corner, small inside.
fn angular_gap(points: &[[f64; 3]], tree: &ImmutableKdTree<f64, 3>, i: usize) -> f64 {
    let near: Vec<usize> = tree
        .query(&points[i])
        .nearest_n::<SquaredEuclidean<f64>>(NonZero::new(GAP_NEIGHBOURS + 1).unwrap())
        .execute()
        .iter()
        .map(|r| r.item as usize)
        .filter(|&j| j != i)
        .collect();
    if near.len() < 3 {
        return std::f64::consts::TAU;
    }
    let plane = Plane::fit(
        near.iter()
            .map(|&j| points[j])
            .chain(std::iter::once(points[i])),
    );
    let p = points[i];
    let mut angles: Vec<f64> = near
        .iter()
        .map(|&j| {
            let d = [
                points[j][0] - p[0],
                points[j][1] - p[1],
                points[j][2] - p[2],
            ];
            let x = d[0] * plane.e1[0] + d[1] * plane.e1[1] + d[2] * plane.e1[2];
            let y = d[0] * plane.e2[0] + d[1] * plane.e2[1] + d[2] * plane.e2[2];
            y.atan2(x)
        })
        .collect();
    angles.sort_unstable_by(f64::total_cmp);
    let wrap = angles[0] + std::f64::consts::TAU - angles[angles.len() - 1];
    angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::max)
}

/// The χ-shape's loop made to run through the cloud's true boundary points: of the loop and
/// its vertices' nearest neighbours, those whose angular gap exceeds [`BOUNDARY_GAP`], in the
/// order of their closest points along the loop.
///
/// The χ-shape alone goes wrong where the boundary is sampled more coarsely than the interior
/// next to it (every scan whose edge was traced separately, both case clouds): an interior
/// point just inside a concave stretch of the projected boundary is on the loop, and a
/// boundary point behind it is not. The angular gap tells them apart in 3D. The χ-shape loop
/// is kept when fewer than half its vertices would survive.
fn refine(points: &[[f64; 3]], tree: &ImmutableKdTree<f64, 3>, lp: Vec<usize>) -> Vec<usize> {
    let n = lp.len();
    let mut arc = vec![0.0; n + 1];
    for k in 0..n {
        arc[k + 1] = arc[k] + dist(points[lp[k]], points[lp[(k + 1) % n]]);
    }
    let mut position: HashMap<usize, f64> = HashMap::new();
    let place = |q: usize, k: usize| {
        // q's closest point on the loop's two edges at vertex k, as an arc length.
        let p = points[q];
        let mut best = (dist(p, points[lp[k]]), arc[k]);
        for (a, b, start) in [
            (
                (k + n - 1) % n,
                k,
                if k == 0 { arc[n - 1] } else { arc[k - 1] },
            ),
            (k, (k + 1) % n, arc[k]),
        ] {
            let (pa, pb) = (points[lp[a]], points[lp[b]]);
            let e = [pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]];
            let l2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
            if l2 == 0.0 {
                continue;
            }
            let t = (((p[0] - pa[0]) * e[0] + (p[1] - pa[1]) * e[1] + (p[2] - pa[2]) * e[2]) / l2)
                .clamp(0.0, 1.0);
            let c = [pa[0] + t * e[0], pa[1] + t * e[1], pa[2] + t * e[2]];
            let d = dist(p, c);
            if d < best.0 {
                best = (d, start + t * l2.sqrt());
            }
        }
        best
    };
    let mut nearest: HashMap<usize, (f64, f64)> = HashMap::new();
    for (k, &v) in lp.iter().enumerate() {
        nearest.insert(v, (0.0, arc[k]));
        let near = tree
            .query(&points[v])
            .nearest_n::<SquaredEuclidean<f64>>(NonZero::new(GAP_NEIGHBOURS + 1).unwrap())
            .execute();
        for r in near {
            let q = r.item as usize;
            let (d, s) = place(q, k);
            let entry = nearest.entry(q).or_insert((f64::INFINITY, 0.0));
            if d < entry.0 {
                *entry = (d, s);
            }
        }
    }
    for (q, (_, s)) in nearest {
        if angular_gap(points, tree, q) > BOUNDARY_GAP {
            position.insert(q, s);
        }
    }
    if position.len() * 2 < n || position.len() < 4 {
        return lp;
    }
    let mut refined: Vec<(f64, usize)> = position.into_iter().map(|(q, s)| (s, q)).collect();
    refined.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    refined.into_iter().map(|(_, q)| q).collect()
}

/// How much longer than the edges around its ends a boundary edge must be to be peeled.
const PEEL_RATIO: f64 = 1.6;

/// The median 3D length of the triangulation's edges at each vertex: the local sampling
/// spacing, against which a boundary edge counts as a gap or as a side. (The median, since the
/// few long edges a vertex has across a notch or the hull must not count as its spacing.)
fn local_spacing(m: usize, triangles: &[[u32; 3]], len: &dyn Fn(u32, u32) -> f64) -> Vec<f64> {
    let mut incident: Vec<Vec<f64>> = vec![Vec::new(); m];
    for v in triangles {
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let l = len(a, b);
            incident[a as usize].push(l);
            incident[b as usize].push(l);
        }
    }
    incident
        .into_iter()
        .map(|mut e| {
            if e.is_empty() {
                return 0.0;
            }
            let mid = e.len() / 2;
            *e.select_nth_unstable_by(mid, f64::total_cmp).1
        })
        .collect()
}

/// Refuses a cloud that the radius does not connect (union-find over its radius graph).
fn pieces(points: &[[f64; 3]], tree: &ImmutableKdTree<f64, 3>, radius: f64) -> Result<()> {
    let m = points.len();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    let mut parent: Vec<u32> = (0..m as u32).collect();
    let mut near = Vec::new();
    for (i, p) in points.iter().enumerate() {
        near.clear();
        tree.query(p)
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .exclusive_boundaries()
            .unsorted()
            .visit(|nb| near.push(nb.item));
        for &j in &near {
            let (a, b) = (root(&mut parent, i as u32), root(&mut parent, j));
            parent[a as usize] = b;
        }
    }
    let mut sizes: HashMap<u32, usize> = HashMap::new();
    for x in 0..m as u32 {
        *sizes.entry(root(&mut parent, x)).or_default() += 1;
    }
    if sizes.len() > 1 {
        let mut sizes: Vec<usize> = sizes.into_values().collect();
        sizes.sort_unstable_by(|a, b| b.cmp(a));
        return Err(Error::SeveralPieces {
            pieces: sizes.len(),
            sizes: sizes.into_iter().take(5).collect(),
            radius,
        });
    }
    Ok(())
}

/// The caller's boundary points as a loop: the nearest-neighbour tour improved by 2-opt
/// (3D lengths), counter-clockwise in the plane.
fn order_loop(points: &[[f64; 3]], flat: &[[f64; 2]], indices: &[usize]) -> Result<Vec<usize>> {
    crate::geometry::cloud::boundary_positions(indices, points.len())?;
    if indices.len() > MAX_ORDERED {
        return Err(Error::InvalidOption {
            field: "boundary.indices",
            reason: format!(
                "{} points to order; at most {MAX_ORDERED} without uv (give their uv, or leave the boundary out)",
                indices.len()
            ),
        });
    }
    let n = indices.len();
    if n < 4 {
        return Err(Error::TooFewBoundaryPoints {
            count: n,
            needed: 4,
        });
    }
    let d = |a: usize, b: usize| dist(points[a], points[b]);
    let mut tour = Vec::with_capacity(n);
    let mut used = vec![false; n];
    let mut at = 0;
    used[0] = true;
    tour.push(indices[0]);
    for _ in 1..n {
        let (k, _) = (0..n)
            .filter(|&k| !used[k])
            .map(|k| (k, d(indices[at], indices[k])))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        used[k] = true;
        tour.push(indices[k]);
        at = k;
    }
    for _pass in 0..32 {
        let mut improved = false;
        for i in 0..n - 1 {
            for j in i + 2..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                let (a, b, c, e) = (tour[i], tour[i + 1], tour[j], tour[(j + 1) % n]);
                if d(a, c) + d(b, e) < d(a, b) + d(c, e) - 1e-12 {
                    tour[i + 1..=j].reverse();
                    improved = true;
                }
            }
        }
        if !improved {
            break;
        }
    }
    let area: f64 = (0..n)
        .map(|k| {
            let (p, q) = (flat[tour[k]], flat[tour[(k + 1) % n]]);
            p[0] * q[1] - q[0] * p[1]
        })
        .sum();
    if area < 0.0 {
        tour.reverse();
    }
    Ok(tour)
}

/// Positions in the loop of the four sharpest turns, in loop order, the first being the
/// corner with the smallest point index.
fn sharpest_turns(points: &[[f64; 3]], lp: &[usize]) -> [usize; 4] {
    let n = lp.len();
    let p = |k: usize| points[lp[k % n]];
    let edge: Vec<f64> = (0..n).map(|k| dist(p(k), p(k + 1))).collect();
    let perimeter: f64 = edge.iter().sum();
    let reach = perimeter / 32.0;
    let turn = |k: usize| {
        let (mut back, mut s) = (k, 0.0);
        loop {
            back = (back + n - 1) % n;
            s += edge[back];
            if s >= reach || back == (k + 1) % n {
                break;
            }
        }
        let (mut ahead, mut s) = (k, 0.0);
        loop {
            s += edge[ahead];
            ahead = (ahead + 1) % n;
            if s >= reach || ahead == (k + n - 1) % n {
                break;
            }
        }
        let (a, b, c) = (p(back), p(k), p(ahead));
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - b[0], c[1] - b[1], c[2] - b[2]];
        let cos = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2])
            / ((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
                * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
        cos.clamp(-1.0, 1.0).acos()
    };
    let mut arc = vec![0.0; n];
    for k in 1..n {
        arc[k] = arc[k - 1] + edge[k - 1];
    }
    let mut order: Vec<(usize, f64)> = (0..n).map(|k| (k, turn(k))).collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut chosen: Vec<usize> = Vec::with_capacity(4);
    for separation in [perimeter / 8.0, perimeter / 32.0, 0.0] {
        for &(k, _) in &order {
            if chosen.len() == 4 {
                break;
            }
            let far = chosen.iter().all(|&c| {
                let d = (arc[k] - arc[c]).abs();
                c != k && d.min(perimeter - d) >= separation
            });
            if far {
                chosen.push(k);
            }
        }
    }
    chosen.sort_unstable();
    let first = (0..4).min_by_key(|&k| lp[chosen[k]]).unwrap();
    std::array::from_fn(|k| chosen[(first + k) % 4])
}

/// The positions of the caller's corners in the loop, reversing the loop if the corners run
/// against it.
fn named_corners(points: &[[f64; 3]], lp: &mut [usize], corners: [usize; 4]) -> Result<[usize; 4]> {
    for (k, &c) in corners.iter().enumerate() {
        if let Some(j) = corners[..k].iter().position(|&x| x == c) {
            return Err(Error::BoundaryCorner {
                position: k,
                index: c,
                reason: format!("repeats corner {j}"),
            });
        }
    }
    let position_of = |lp: &[usize]| -> Result<[usize; 4]> {
        let mut out = [0; 4];
        for (k, &c) in corners.iter().enumerate() {
            out[k] = match lp.iter().position(|&x| x == c) {
                Some(p) => p,
                None => {
                    let nearest =
                        lp.iter()
                            .copied()
                            .filter(|_| c < points.len())
                            .min_by(|&a, &b| {
                                dist(points[a], points[c]).total_cmp(&dist(points[b], points[c]))
                            });
                    return Err(Error::BoundaryCorner {
                        position: k,
                        index: c,
                        reason: match nearest {
                            Some(q) => format!(
                                "is not on the boundary loop; the nearest boundary point is {q}"
                            ),
                            None => format!("names no point (the cloud has {})", points.len()),
                        },
                    });
                }
            };
        }
        Ok(out)
    };
    let n = lp.len();
    let cyclic = |p: [usize; 4]| {
        let r: Vec<usize> = p.iter().map(|&x| (x + n - p[0]) % n).collect();
        r[1] < r[2] && r[2] < r[3]
    };
    let p = position_of(lp)?;
    if cyclic(p) {
        return Ok(p);
    }
    lp.reverse();
    let p = position_of(lp)?;
    if cyclic(p) {
        return Ok(p);
    }
    Err(Error::BoundaryCorner {
        position: 2,
        index: corners[2],
        reason: "the four corners are not in loop order (either way round)".into(),
    })
}

/// Chord-length uv along each side: corner k to corner k + 1 on the k-th edge of [0, 1]²,
/// counter-clockwise from (0, 0). `c[0]` is 0.
fn chord_length_uv(points: &[[f64; 3]], lp: &[usize], c: [usize; 4]) -> Vec<[f64; 2]> {
    let n = lp.len();
    let mut uv = vec![[0.0; 2]; n];
    for side in 0..4 {
        let (from, to) = (c[side], if side == 3 { n } else { c[side + 1] });
        let mut arc = vec![0.0];
        for k in from..to {
            let l = dist(points[lp[k]], points[lp[(k + 1) % n]]);
            arc.push(arc.last().unwrap() + l);
        }
        let total = *arc.last().unwrap();
        for k in from..to {
            let t = if total > 0.0 {
                arc[k - from] / total
            } else {
                0.0
            };
            uv[k] = match side {
                0 => [t, 0.0],
                1 => [1.0, t],
                2 => [1.0 - t, 1.0],
                _ => [0.0, 1.0 - t],
            };
        }
    }
    uv
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, lift: impl Fn(f64, f64) -> f64) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f64 / (n - 1) as f64, j as f64 / (n - 1) as f64);
                pts.push([x, y, lift(x, y)]);
            }
        }
        pts
    }

    #[test]
    fn a_grids_boundary_is_its_outer_ring_with_its_corners() {
        let n = 9;
        let pts = grid(n, |x, y| 0.1 * x * y);
        let d = detect(&pts, 0.5, None, None).unwrap();
        assert_eq!(d.indices.len(), 4 * (n - 1));
        let mut corners = d.corners;
        corners.sort_unstable();
        assert_eq!(corners, [0, n - 1, n * (n - 1), n * n - 1]);
        assert_eq!(d.corners[0], 0);
        for (&i, uv) in d.indices.iter().zip(&d.uv) {
            let p = pts[i];
            // Corner 0 at the origin, counter-clockwise seen from +z: uv = xy on this grid.
            assert!(
                (uv[0] - p[0]).abs() < 0.02 && (uv[1] - p[1]).abs() < 0.02,
                "{i}: {uv:?} vs {p:?}"
            );
        }
        assert_eq!(d.holes, 0);
    }

    #[test]
    fn given_boundary_points_in_any_order_are_ordered_into_the_loop() {
        let n = 7;
        let pts = grid(n, |_, _| 0.0);
        let found = detect(&pts, 0.5, None, None).unwrap();
        let mut shuffled = found.indices.clone();
        shuffled.reverse();
        shuffled.rotate_left(5);
        shuffled.swap(0, 7);
        let ordered = detect(&pts, 0.5, Some(&shuffled), None).unwrap();
        assert_eq!(ordered.indices, found.indices);
        assert_eq!(ordered.uv, found.uv);
    }

    #[test]
    fn named_corners_set_the_orientation_and_off_loop_corners_are_refused() {
        let n = 6;
        let pts = grid(n, |_, _| 0.0);
        let c = [n - 1, 0, n * (n - 1), n * n - 1];
        let d = detect(&pts, 0.5, None, Some(c)).unwrap();
        assert_eq!(d.corners, c);
        assert_eq!(d.indices[0], n - 1);
        let centre = n * 2 + 2;
        let err = detect(&pts, 0.5, None, Some([0, n - 1, n * n - 1, centre])).unwrap_err();
        assert!(
            matches!(err, Error::BoundaryCorner { position: 3, .. }),
            "{err:?}"
        );
        let err = detect(&pts, 0.5, None, Some([0, n * n - 1, n - 1, n * (n - 1)])).unwrap_err();
        assert!(matches!(err, Error::BoundaryCorner { .. }), "{err:?}");
    }

    #[test]
    fn a_notch_is_followed_and_a_hole_is_counted() {
        let n = 21;
        let h = 1.0 / (n - 1) as f64;
        let pts: Vec<[f64; 3]> = grid(n, |_, _| 0.0)
            .into_iter()
            .filter(|p| {
                let notch = p[0] > 0.3 - 1e-9 && p[0] < 0.7 + 1e-9 && p[1] > 0.6 - 1e-9;
                let hole = (p[0] - 0.5).powi(2) + (p[1] - 0.25).powi(2) < 0.15f64.powi(2);
                !notch && !hole
            })
            .collect();
        let d = detect(&pts, 3.0 * h, None, None).unwrap();
        assert_eq!(d.holes, 1);
        // The notch's floor (y just below 0.6) and its walls are on the loop.
        let on = |x: f64, y: f64| {
            d.indices
                .iter()
                .any(|&i| (pts[i][0] - x).abs() < 1e-9 && (pts[i][1] - y).abs() < 1e-9)
        };
        assert!(
            on(0.5, 0.55) && on(0.25, 0.8) && on(0.75, 0.8),
            "{:?}",
            d.indices
        );
    }

    #[test]
    fn pieces_and_closed_clouds_are_refused() {
        let mut pts = grid(6, |_, _| 0.0);
        pts.extend(
            grid(6, |_, _| 0.0)
                .into_iter()
                .map(|p| [p[0] + 3.0, p[1], 0.0]),
        );
        let err = detect(&pts, 0.5, None, None).unwrap_err();
        assert!(
            matches!(err, Error::SeveralPieces { pieces: 2, .. }),
            "{err:?}"
        );
        let mut sphere = Vec::new();
        for i in 0..400 {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / 400.0;
            let r = (1.0 - z * z).sqrt();
            let t = i as f64 * 2.399963;
            sphere.push([r * t.cos(), r * t.sin(), z]);
        }
        let err = detect(&sphere, 0.35, None, None).unwrap_err();
        assert!(matches!(err, Error::NotADisk { .. }), "{err:?}");
    }
}

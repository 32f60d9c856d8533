//! Whether the boundary parameters, joined in the caller's order, form a simple closed
//! polygon. A boundary that crosses itself (points given out of order, say) has no interior
//! for the parameterization to fill: the solve still answers, with parameters that fold, and
//! the fit is silently poor. So [`super::Cloud::new`] refuses it, naming two edges that meet.
//!
//! Edges are bucketed on a uniform grid over their bounding boxes, so a boundary of b points
//! costs about O(b) tests; every test is exact (`robust`'s orientation predicate).

use robust::{Coord, orient2d};

/// The first pair of edges (i, j), i < j, that meet other than at the vertex two consecutive
/// edges share; edge k runs from `uv[k]` to `uv[(k + 1) % b]`.
pub fn first_crossing(uv: &[[f64; 2]]) -> Option<(usize, usize)> {
    let b = uv.len();
    if b < 3 {
        return None;
    }
    let cells = ((b as f64).sqrt().ceil() as usize).clamp(1, 1024);
    let (lo, hi) = uv.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), q| {
            (
                [lo[0].min(q[0]), lo[1].min(q[1])],
                [hi[0].max(q[0]), hi[1].max(q[1])],
            )
        },
    );
    let cell_of = |x: f64, a: usize| -> usize {
        let extent = hi[a] - lo[a];
        if extent <= 0.0 {
            return 0;
        }
        (((x - lo[a]) / extent * cells as f64) as usize).min(cells - 1)
    };
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); cells * cells];
    for k in 0..b {
        let (p, q) = (uv[k], uv[(k + 1) % b]);
        let (x0, x1) = (cell_of(p[0].min(q[0]), 0), cell_of(p[0].max(q[0]), 0));
        let (y0, y1) = (cell_of(p[1].min(q[1]), 1), cell_of(p[1].max(q[1]), 1));
        for y in y0..=y1 {
            for x in x0..=x1 {
                buckets[y * cells + x].push(k as u32);
            }
        }
    }
    let mut best: Option<(usize, usize)> = None;
    for bucket in &buckets {
        for (s, &i) in bucket.iter().enumerate() {
            for &j in &bucket[s + 1..] {
                let (i, j) = (i.min(j) as usize, i.max(j) as usize);
                if best.is_some_and(|x| x <= (i, j)) {
                    continue;
                }
                if edges_meet(uv, i, j) {
                    best = Some((i, j));
                }
            }
        }
    }
    best
}

/// Whether edges i < j meet anywhere but at a vertex they share as neighbours.
fn edges_meet(uv: &[[f64; 2]], i: usize, j: usize) -> bool {
    let b = uv.len();
    let at = |k: usize| Coord {
        x: uv[k % b][0],
        y: uv[k % b][1],
    };
    let (a, a2, c, c2) = (at(i), at(i + 1), at(j), at(j + 1));
    if j == i + 1 || (i == 0 && j == b - 1) {
        // Neighbours share one vertex; they overlap beyond it only if collinear and folding
        // back (the far end of one lies on the other).
        let (shared, p, q) = if j == i + 1 { (a2, a, c2) } else { (a, a2, c) };
        return orient2d(p, shared, q) == 0.0 && dot(p, shared, q) > 0.0;
    }
    segments_meet(a, a2, c, c2)
}

/// (p − s)·(q − s): positive when p and q lie on the same side of s along their line.
fn dot(p: Coord<f64>, s: Coord<f64>, q: Coord<f64>) -> f64 {
    (p.x - s.x) * (q.x - s.x) + (p.y - s.y) * (q.y - s.y)
}

/// Closed segments [p, q] and [r, s] share a point.
fn segments_meet(p: Coord<f64>, q: Coord<f64>, r: Coord<f64>, s: Coord<f64>) -> bool {
    let (d1, d2) = (orient2d(p, q, r), orient2d(p, q, s));
    let (d3, d4) = (orient2d(r, s, p), orient2d(r, s, q));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let within = |a: Coord<f64>, b: Coord<f64>, c: Coord<f64>| {
        c.x >= a.x.min(b.x) && c.x <= a.x.max(b.x) && c.y >= a.y.min(b.y) && c.y <= a.y.max(b.y)
    };
    (d1 == 0.0 && within(p, q, r))
        || (d2 == 0.0 && within(p, q, s))
        || (d3 == 0.0 && within(r, s, p))
        || (d4 == 0.0 && within(r, s, q))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(n: usize) -> Vec<[f64; 2]> {
        let mut uv = Vec::new();
        for k in 0..n {
            let t = k as f64 / n as f64;
            uv.extend([[t, 0.0]]);
        }
        for k in 0..n {
            uv.push([1.0, k as f64 / n as f64]);
        }
        for k in 0..n {
            uv.push([1.0 - k as f64 / n as f64, 1.0]);
        }
        for k in 0..n {
            uv.push([0.0, 1.0 - k as f64 / n as f64]);
        }
        uv
    }

    #[test]
    fn a_square_boundary_is_simple_and_a_swap_is_not() {
        for n in [1, 2, 5, 40] {
            assert_eq!(first_crossing(&square(n)), None, "n {n}");
        }
        let mut uv = square(10);
        uv.swap(3, 25);
        let (i, j) = first_crossing(&uv).expect("a swapped pair crosses");
        assert!(i < j);
        // A point revisited (a figure eight touching itself) is not simple either.
        let mut uv = square(10);
        uv[25] = uv[5];
        assert!(first_crossing(&uv).is_some());
        // Folding back along an edge: three collinear points out of order.
        let uv = [[0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [0.5, 1.0]];
        assert!(first_crossing(&uv).is_some());
    }

    #[test]
    fn shuffled_boundaries_are_caught_against_brute_force() {
        let mut rng = crate::synth::Rng::new(9);
        for trial in 0..200 {
            let mut uv = square(3 + trial % 9);
            let (a, b) = (
                (rng.uniform() * uv.len() as f64) as usize % uv.len(),
                (rng.uniform() * uv.len() as f64) as usize % uv.len(),
            );
            uv.swap(a, b);
            let brute = (0..uv.len())
                .flat_map(|i| (i + 1..uv.len()).map(move |j| (i, j)))
                .find(|&(i, j)| edges_meet(&uv, i, j));
            assert_eq!(first_crossing(&uv), brute, "trial {trial}");
        }
    }
}

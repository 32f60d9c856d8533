//! Orthogonal projection of points onto a fitted surface: the closest-point error that CAD
//! tools report, and the projection step of parameter correction (Hoschek 1988).
//!
//! For a point p and a start parameter u₀, Newton's method minimizes f(u) = ½‖S(u) − p‖²
//! over the box [0, 1]² (or along one edge, for a boundary point that slides). The full
//! Hessian (with the S_uu·r terms) is used where it is positive definite, the Gauss–Newton
//! one otherwise; every step is a backtracking line search on f, coordinates at a bound with
//! the gradient pushing outwards are held, and the result is never worse than u₀.

use super::ppform::Evaluator;
use super::surface::{Evaluate, Surface};

/// Where a parameter may move during projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freedom {
    /// Anywhere in [0, 1]².
    Free,
    /// Nowhere: the parameter is kept.
    Fixed,
    /// Along its edge: coordinate `axis` (0 for u, 1 for v) is kept, the other moves in [0, 1].
    Slide { axis: usize },
}

/// A projection result: the parameter and the squared distance ‖S(u) − p‖².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    pub uv: [f64; 2],
    pub distance2: f64,
}

const MAX_ITERATIONS: usize = 30;

/// Newton stops once a step moves the parameter less than this. At 1e-12 the distance is
/// exact to about 1e-12·‖S_u‖, far below any error reported; iterating towards 1e-15, as
/// before, spent its last iterations wandering in f's rounding noise.
const STEP_TOLERANCE: f64 = 1e-12;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn squared_distance(s: [f64; 3], p: [f64; 3]) -> f64 {
    (s[0] - p[0]).powi(2) + (s[1] - p[1]).powi(2) + (s[2] - p[2]).powi(2)
}

fn residual(surface: &impl Evaluate, p: [f64; 3], uv: [f64; 2]) -> f64 {
    squared_distance(surface.eval(uv), p)
}

/// Projects `p` onto `surface` starting from `start`, moving as `freedom` allows.
///
/// Each Newton step's first trial is evaluated as a jet, not as S alone: it is accepted on
/// almost every step, and then its jet is the next step's. A step shorter than
/// [`STEP_TOLERANCE`] ends the search before it is evaluated. On car-1132 this took the
/// evaluations per projection from 3.8 jets and 6.3 surface points to about 4 jets.
pub fn project(
    surface: &impl Evaluate,
    p: [f64; 3],
    start: [f64; 2],
    freedom: Freedom,
) -> Projection {
    let start = [start[0].clamp(0.0, 1.0), start[1].clamp(0.0, 1.0)];
    if freedom == Freedom::Fixed {
        return Projection {
            uv: start,
            distance2: residual(surface, p, start),
        };
    }
    let mut uv = start;
    let mut j = surface.jet(uv);
    let mut f = squared_distance(j.s, p);
    for _ in 0..MAX_ITERATIONS {
        let r = [j.s[0] - p[0], j.s[1] - p[1], j.s[2] - p[2]];
        let g = [dot(j.su, r), dot(j.sv, r)];
        let gn = [
            [dot(j.su, j.su), dot(j.su, j.sv)],
            [dot(j.su, j.sv), dot(j.sv, j.sv)],
        ];
        let full = [
            [gn[0][0] + dot(j.suu, r), gn[0][1] + dot(j.suv, r)],
            [gn[1][0] + dot(j.suv, r), gn[1][1] + dot(j.svv, r)],
        ];
        // Which coordinates move: not the one an edge fixes, nor one at a bound whose
        // descent direction points out of the box.
        let mut active = [true, true];
        if let Freedom::Slide { axis } = freedom {
            active[axis] = false;
        }
        for a in 0..2 {
            if (uv[a] <= 0.0 && g[a] > 0.0) || (uv[a] >= 1.0 && g[a] < 0.0) {
                active[a] = false;
            }
        }
        let step = newton_step(&full, &g, active).or_else(|| newton_step(&gn, &g, active));
        let Some(delta) = step else { break };
        // Backtracking: halve until f decreases (the box is enforced by clamping).
        let mut t = 1.0;
        let mut next = None;
        for _ in 0..30 {
            let trial = [
                (uv[0] + t * delta[0]).clamp(0.0, 1.0),
                (uv[1] + t * delta[1]).clamp(0.0, 1.0),
            ];
            let moved = ((trial[0] - uv[0]).powi(2) + (trial[1] - uv[1]).powi(2)).sqrt();
            // A step this short means the foot is reached (or the box stops the descent),
            // so a point already there costs one jet, not thirty halvings.
            if !(moved > STEP_TOLERANCE) {
                break;
            }
            let (ft, jt) = if t == 1.0 {
                let jt = surface.jet(trial);
                (squared_distance(jt.s, p), Some(jt))
            } else {
                (residual(surface, p, trial), None)
            };
            if ft < f {
                next = Some((trial, jt.unwrap_or_else(|| surface.jet(trial)), ft));
                break;
            }
            t *= 0.5;
        }
        let Some((trial, jt, ft)) = next else { break };
        (uv, j, f) = (trial, jt, ft);
    }
    // Only steps that lower f are taken, so the result is never worse than the start.
    Projection { uv, distance2: f }
}

/// The descent step −H⁻¹g restricted to the active coordinates, if H is positive definite
/// there.
fn newton_step(h: &[[f64; 2]; 2], g: &[f64; 2], active: [bool; 2]) -> Option<[f64; 2]> {
    match active {
        [true, true] => {
            let det = h[0][0] * h[1][1] - h[0][1] * h[1][0];
            if !(h[0][0] > 0.0 && det > 1e-14 * h[0][0] * h[1][1].abs().max(1e-300)) {
                return None;
            }
            Some([
                -(h[1][1] * g[0] - h[0][1] * g[1]) / det,
                -(h[0][0] * g[1] - h[1][0] * g[0]) / det,
            ])
        }
        [true, false] => (h[0][0] > 0.0).then(|| [-g[0] / h[0][0], 0.0]),
        [false, true] => (h[1][1] > 0.0).then(|| [0.0, -g[1] / h[1][1]]),
        [false, false] => None,
    }
}

/// From this many points on, splitting the projections across threads costs no more than it
/// saves. `pargcn bench --kernels`, six runs on one day when a projection took 1.5–3.5 µs
/// (the B-form): parallel 0.60–1.31× serial's speed at 512 points (it lost four times),
/// 0.92–1.86× at 2,048 (lost twice); so 2,048, not 512. On the ppform a projection takes
/// about 0.4 µs, and on a busy day (2026-12-18, evening) parallel was 0.94×, 1.08× and 0.90×
/// at 512, 2,048 and 8,192: the threshold is not lower now, and may belong higher.
pub const PARALLEL_POINTS: usize = 2_048;

/// Closest-point errors of `points` with projections started at `params`, every point free:
/// (the projected parameters, MSE per coordinate (1/3m)·Σ d², the largest distance).
///
/// From [`PARALLEL_POINTS`] points on, the projections run in parallel (each is independent,
/// and the sums are taken in order afterwards, so the result does not depend on the threads).
/// They evaluate the surface's ppform where it has one ([`Evaluator`]).
pub fn closest_points(
    surface: &Surface,
    points: &[[f64; 3]],
    params: &[[f64; 2]],
) -> (Vec<Projection>, f64, f64) {
    let parallel = points.len() >= PARALLEL_POINTS;
    let projections = project_free(&Evaluator::new(surface), points, params, parallel);
    let sum: f64 = projections.iter().map(|q| q.distance2).sum();
    let max = projections
        .iter()
        .map(|q| q.distance2)
        .fold(0.0, f64::max)
        .sqrt();
    (projections, sum / (3.0 * points.len().max(1) as f64), max)
}

/// Every point projected freely from its parameters, on this thread or in parallel chunks of
/// at least `PARALLEL_POINTS / 2` (what `pargcn bench --kernels` times the two ways of).
pub(crate) fn project_free(
    surface: &impl Evaluate,
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    parallel: bool,
) -> Vec<Projection> {
    use rayon::prelude::*;
    let one = |(&p, &uv): (&[f64; 3], &[f64; 2])| project(surface, p, uv, Freedom::Free);
    if parallel {
        points
            .par_iter()
            .zip(params.par_iter())
            .with_min_len(PARALLEL_POINTS / 2)
            .map(one)
            .collect()
    } else {
        points.iter().zip(params).map(one).collect()
    }
}

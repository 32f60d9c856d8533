//! Parameter correction (Hoschek 1988; what FreeCAD's `approxSurface` does): alternate
//! projecting every point onto the current surface and refitting at the projected
//! parameters, until the closest-point error stops improving.
//!
//! Each iteration projects, then tries in turn, keeping the first that lowers the error:
//! 1. a **Gauss–Newton step on the parameters** of the separable problem
//!    min_{u, c} Σ ‖S(u_k; c) − p_k‖² (variable projection, Golub & Pereyra 1973, with
//!    Kaufman's Jacobian and Levenberg–Marquardt damping), which converges quadratically on
//!    clouds the surface can fit exactly, where alternating methods crawl;
//! 2. a **tangent-distance refit** (Wang, Pottmann & Liu 2006);
//! 3. the plain **point-distance refit** (Hoschek's alternation).
//!
//! 1 solves a 3K × 3K system coupled across coordinates, sparse (control points couple only
//! where their basis functions overlap: 3 × 3 blocks within (2p + 1) × (2q + 1) windows) and
//! factored by faer's sparse Cholesky, so it runs at every usual pole count (up to
//! [`MAX_GAUSS_NEWTON_ENTRIES`] stored entries: 67 × 67 bicubic poles): on car-1132 with 19 × 19
//! poles it ends 20 corrections at 4.3e-10 where plain refits end at 2.6e-9, and with 35 × 35
//! at 2.2e-11 against 6.1e-11. 2 is a dense coupled fit, used up to
//! [`MAX_TANGENT_DISTANCE_UNKNOWNS`] control points; 3 costs one K × K Cholesky.
//!
//! The error tracked is the closest-point MSE (every point projected freely, per coordinate,
//! unit-cube frame). An iteration is kept only if it lowers that error, so the error never
//! increases from one iteration to the next; the loop stops after `iterations`, when the
//! relative improvement falls below `tolerance`, or at the first iteration that would not
//! improve. Boundary points keep the parameters the caller gave them (default) or slide along
//! their edge of [0, 1]² ([`Freedom`]).

pub use super::gauss_newton::MAX_GAUSS_NEWTON_ENTRIES;
use super::gauss_newton::{GaussNewton, Linearization};
use super::least_squares::{
    FitSpec, MAX_TANGENT_DISTANCE_UNKNOWNS, fit_smoothed, fit_tangent_distance,
};
use super::ppform::Evaluator;
use super::projection::{Freedom, closest_points};
use super::surface::Surface;
use super::thin_plate::smoothing_matrix;
use crate::cancel::Cancel;
use crate::error::{Error, Result};

/// The largest number of correction iterations accepted.
pub const MAX_ITERATIONS: usize = 1000;

/// How to correct.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correction {
    pub iterations: usize,
    /// Stop when (e_prev − e) / e_prev < tolerance.
    pub tolerance: f64,
}

impl Correction {
    pub fn validate(&self) -> Result<()> {
        if self.iterations > MAX_ITERATIONS {
            return Err(Error::InvalidOption {
                field: "correction.iterations",
                reason: format!("must be at most {MAX_ITERATIONS}, got {}", self.iterations),
            });
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::InvalidOption {
                field: "correction.tolerance",
                reason: format!("must be a finite number >= 0, got {}", self.tolerance),
            });
        }
        Ok(())
    }
}

/// The corrected fit.
#[derive(Debug, Clone)]
pub struct Corrected {
    pub surface: Surface,
    /// The parameters the surface was last fitted at.
    pub params: Vec<[f64; 2]>,
    /// Closest-point MSE of the final surface and its largest distance.
    pub closest_mse: f64,
    pub closest_max_error: f64,
    /// The closest-point parameters of every point on the final surface.
    pub closest_params: Vec<[f64; 2]>,
    /// Closest-point MSE after each kept iteration (empty if none was kept).
    pub history: Vec<f64>,
}

/// Corrects `surface` (fitted by `spec` to `points` at `params`); `freedom[k]` says how point
/// k's parameter may move. With `correction.iterations == 0` this only measures the
/// closest-point error.
pub fn correct(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    freedom: &[Freedom],
    spec: &FitSpec,
    surface: Surface,
    correction: &Correction,
    cancel: &Cancel,
) -> Result<Corrected> {
    correction.validate()?;
    let (ku, kv) = spec.knots();
    // The fit's smoothing term λE, built once for every refit and Gauss–Newton step.
    let smoothing = (correction.iterations > 0 && spec.smoothing() > 0.0)
        .then(|| smoothing_matrix(&ku, &kv, spec.smoothing()));
    let fit = |params: &[[f64; 2]]| fit_smoothed(points, params, spec, smoothing.as_ref());
    let gauss_newton = (correction.iterations > 0)
        .then(|| GaussNewton::new(spec, smoothing.as_ref()))
        .flatten();
    let (mut projections, mut error, mut max) = closest_points(&surface, points, params);
    let mut current = Corrected {
        surface,
        params: params.to_vec(),
        closest_mse: error,
        closest_max_error: max,
        closest_params: projections.iter().map(|q| q.uv).collect(),
        history: Vec::new(),
    };
    let mut damping = DampingSchedule::default();
    for _ in 0..correction.iterations {
        cancel.check()?;
        let surface = Evaluator::new(&current.surface);
        let moved: Vec<[f64; 2]> = (0..points.len())
            .map(|k| match freedom[k] {
                Freedom::Free => projections[k].uv,
                Freedom::Fixed => current.params[k],
                slide => {
                    super::projection::project(&surface, points[k], current.params[k], slide).uv
                }
            })
            .collect();
        // A tangent-distance step where the coupled system is small enough, else (or if it
        // does not improve) the plain point-distance refit.
        let mut step = None;
        let small = ku.len() * kv.len() <= MAX_TANGENT_DISTANCE_UNKNOWNS;
        let plain = fit(&moved)?;
        if let Some(gn) = &gauss_newton {
            let linearization = Linearization::new(points, &moved, freedom, &plain, gn);
            for level in damping.start()..DAMPING.len() {
                cancel.check()?;
                let Some(stepped) = linearization.step(&moved, gn, DAMPING[level]) else {
                    continue;
                };
                if let Ok(surface) = fit(&stepped) {
                    let (p, e, m) = closest_points(&surface, points, &stepped);
                    if e < error {
                        step = Some((surface, p, e, m, stepped));
                        damping.succeeded(level);
                        break;
                    }
                }
            }
        }
        if step.is_none() && small {
            let normals: Vec<[f64; 3]> = moved
                .iter()
                .map(|&uv| unit_normal(&current.surface, uv))
                .collect();
            for w in TANGENTIAL_WEIGHTS {
                if let Ok(surface) = fit_tangent_distance(points, &moved, &normals, spec, w) {
                    let (p, e, m) = closest_points(&surface, points, &moved);
                    if e < error {
                        step = Some((surface, p, e, m, moved.clone()));
                        break;
                    }
                }
            }
        }
        if step.is_none() {
            let (p, e, m) = closest_points(&plain, points, &moved);
            if e < error {
                step = Some((plain, p, e, m, moved));
            }
        }
        let Some((surface, p, e, m, moved)) = step else {
            break;
        };
        let improvement = (error - e) / error;
        (projections, error, max) = (p, e, m);
        current = Corrected {
            surface,
            params: moved,
            closest_mse: error,
            closest_max_error: max,
            closest_params: projections.iter().map(|q| q.uv).collect(),
            history: std::mem::take(&mut current.history),
        };
        current.history.push(error);
        if improvement < correction.tolerance {
            break;
        }
    }
    Ok(current)
}

/// How a boundary parameter may move when sliding: along its edge, or not at all at a corner
/// or off the edges.
pub fn edge_freedom(uv: [f64; 2]) -> Freedom {
    let on = |t: f64| t == 0.0 || t == 1.0;
    match (on(uv[0]), on(uv[1])) {
        (true, false) => Freedom::Slide { axis: 0 },
        (false, true) => Freedom::Slide { axis: 1 },
        _ => Freedom::Fixed,
    }
}

/// The tangential weights w tried in turn in each tangent-distance step, the first that
/// improves kept: w = 0.05 converged fastest over 20 iterations on the real clouds (0.01
/// often fails to improve, 0.2 and taking the best of several each step improve more at
/// first and less in the end); 0.2 rescues the steps where 0.05 overshoots.
const TANGENTIAL_WEIGHTS: [f64; 2] = [0.05, 0.2];

/// The unit normal S_u × S_v at `uv`, or (0, 0, 0) where the surface is degenerate (then the
/// tangent-distance weight reduces to the point distance scaled by w).
fn unit_normal(surface: &Surface, uv: [f64; 2]) -> [f64; 3] {
    let n = surface.jet(uv).normal();
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l > 0.0 { n.map(|x| x / l) } else { [0.0; 3] }
}

/// Levenberg–Marquardt damping factors μ tried in turn for the Gauss–Newton step.
const DAMPING: [f64; 3] = [1e-8, 1e-3, 1e-1];

/// Which damping an iteration tries first: the one that last succeeded, and one level lower
/// after `patience` first-try successes there, with the patience doubled each time the lower
/// level then fails (Marquardt's rule, on [`DAMPING`]'s levels).
///
/// Each damping tried costs a fit and a projection of every point, most of an iteration. On
/// the 4 × 4 fits of both real clouds μ = 1e-8 failed and 1e-3 succeeded in every one of the
/// 20 iterations, so starting from the bottom each time doubled the loop's cost; on the
/// 19 × 19 fits 1e-8 succeeds until the last iterations. Where a skipped level would have
/// failed, skipping it changes nothing: on those four fits the corrections are bit for bit
/// what trying every level from the bottom computed, in about half the time on the 4 × 4.
/// A cloud that needed damping once and could then converge undamped pays only the lower
/// level's retries, ever more rarely, never a wrong step: each step is still kept only if it
/// lowers the error.
#[derive(Debug)]
struct DampingSchedule {
    level: usize,
    /// First-try successes at `level` since it was reached or last lowered.
    streak: usize,
    patience: usize,
    /// Whether this iteration starts one level below the last success.
    probing: bool,
}

impl Default for DampingSchedule {
    fn default() -> DampingSchedule {
        DampingSchedule {
            level: 0,
            streak: 0,
            patience: 2,
            probing: false,
        }
    }
}

impl DampingSchedule {
    /// The level this iteration tries first.
    fn start(&mut self) -> usize {
        self.probing = self.level > 0 && self.streak >= self.patience;
        if self.probing {
            self.streak = 0;
            self.level - 1
        } else {
            self.level
        }
    }

    /// The iteration succeeded at `level`.
    fn succeeded(&mut self, level: usize) {
        if self.probing {
            if level < self.level {
                self.patience = 2;
            } else {
                self.patience *= 2;
            }
        } else if level == self.level {
            self.streak += 1;
        } else {
            self.streak = 0;
        }
        self.level = level;
    }
}

#[cfg(test)]
mod tests {
    use super::DampingSchedule;

    /// The schedule the 4 × 4 fits meet (the lowest level always fails, the next succeeds):
    /// after the first iteration it starts where the step succeeds, retrying the lower level
    /// after 2, then 4, then 8 first-try successes.
    #[test]
    fn the_damping_schedule_starts_where_the_last_step_succeeded() {
        let mut schedule = DampingSchedule::default();
        let mut starts = Vec::new();
        for _ in 0..20 {
            let start = schedule.start();
            starts.push(start);
            schedule.succeeded(start.max(1));
        }
        let retries: Vec<usize> = (0..20).filter(|&i| starts[i] == 0).collect();
        assert_eq!(retries, [0, 3, 8, 17], "{starts:?}");
        // Where the lowest level succeeds, it is tried first every time.
        let mut schedule = DampingSchedule::default();
        for _ in 0..10 {
            assert_eq!(schedule.start(), 0);
            schedule.succeeded(0);
        }
        // A success after a retry at the lower level stays there and resets the patience.
        let mut schedule = DampingSchedule::default();
        schedule.start();
        schedule.succeeded(2);
        for _ in 0..2 {
            assert_eq!(schedule.start(), 2);
            schedule.succeeded(2);
        }
        assert_eq!(schedule.start(), 1);
        schedule.succeeded(1);
        assert_eq!(schedule.start(), 1);
    }
}

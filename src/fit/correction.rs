//! Parameter correction (Hoschek 1988; what FreeCAD's `approxSurface` does): alternate
//! projecting every point onto the current surface and refitting at the projected
//! parameters, until the closest-point error stops improving.
//!
//! The error tracked is the closest-point MSE (every point projected freely, per coordinate,
//! unit-cube frame). An iteration is kept only if it lowers that error, so the error never
//! increases from one iteration to the next; the loop stops after `iterations`, when the
//! relative improvement falls below `tolerance`, or at the first iteration that would not
//! improve. Boundary points keep the parameters the caller gave them (default) or slide along
//! their edge of [0, 1]² ([`Freedom`]).

use super::least_squares::{FitSpec, MAX_TANGENT_DISTANCE_UNKNOWNS, fit, fit_tangent_distance};
use super::projection::{Freedom, closest_points};
use super::surface::Surface;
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
) -> Result<Corrected> {
    correction.validate()?;
    let (mut projections, mut error, mut max) = closest_points(&surface, points, params);
    let mut current = Corrected {
        surface,
        params: params.to_vec(),
        closest_mse: error,
        closest_max_error: max,
        closest_params: projections.iter().map(|q| q.uv).collect(),
        history: Vec::new(),
    };
    for _ in 0..correction.iterations {
        let moved: Vec<[f64; 2]> = (0..points.len())
            .map(|k| match freedom[k] {
                Freedom::Free => projections[k].uv,
                Freedom::Fixed => current.params[k],
                slide => {
                    super::projection::project(
                        &current.surface,
                        points[k],
                        current.params[k],
                        slide,
                    )
                    .uv
                }
            })
            .collect();
        // A tangent-distance step where the coupled system is small enough, else (or if it
        // does not improve) the plain point-distance refit.
        let (ku, kv) = spec.knots();
        let mut step = None;
        if ku.len() * kv.len() <= MAX_TANGENT_DISTANCE_UNKNOWNS {
            let normals: Vec<[f64; 3]> = moved
                .iter()
                .map(|&uv| unit_normal(&current.surface, uv))
                .collect();
            for w in TANGENTIAL_WEIGHTS {
                if let Ok(surface) = fit_tangent_distance(points, &moved, &normals, spec, w) {
                    let (p, e, m) = closest_points(&surface, points, &moved);
                    if e < error {
                        step = Some((surface, p, e, m));
                        break;
                    }
                }
            }
        }
        if step.is_none() {
            let surface = fit(points, &moved, spec)?;
            let (p, e, m) = closest_points(&surface, points, &moved);
            if e < error {
                step = Some((surface, p, e, m));
            }
        }
        let Some((surface, p, e, m)) = step else {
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
    let j = surface.jet(uv);
    let n = [
        j.su[1] * j.sv[2] - j.su[2] * j.sv[1],
        j.su[2] * j.sv[0] - j.su[0] * j.sv[2],
        j.su[0] * j.sv[1] - j.su[1] * j.sv[0],
    ];
    let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if l > 0.0 { n.map(|x| x / l) } else { [0.0; 3] }
}

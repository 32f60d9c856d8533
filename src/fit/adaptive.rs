//! Fitting to a tolerance: the fewest control points that bring every point within a distance
//! T of the surface, by knot insertion on a tensor-product B-spline (what a CAD user asks for,
//! where a fixed pole count is a guess).
//!
//! The loop starts from one interval per direction ((d₁+1) × (d₂+1) poles: 4 × 4 for bicubic)
//! and alternates fitting and correction with refining:
//! 1. fit at the current parameters and correct ([`correct`]); every point's closest-point
//!    distance says where the surface is off by more than T;
//! 2. the **flagged spans** are the knot intervals, per direction, that hold the closest-point
//!    parameter of a point beyond T; each gets a knot at its midpoint (dyadic splitting, as
//!    G+Smo's `gsHFitting` refines the cells whose points exceed its threshold);
//! 3. a tensor-product knot splits a whole row or column of cells, so the direction matters:
//!    three candidates are fitted, splitting the flagged u spans, the flagged v spans, or both;
//!    each is ranked after a short correction ([`TRIAL_ITERATIONS`]), and the one that removes
//!    the most **excess** Σ max(0, d_k − T)² per control point added (a tie goes to the
//!    cheaper one) is kept and corrected in full. Ranking after the short correction chose the
//!    same knots as ranking after the full one on the case files, in half the time; splitting
//!    only the worst spans as a further candidate used fewer poles on one case and more on
//!    three;
//! 4. stop when every point is within T (`tolerance_met`), when no candidate fits within
//!    `max_poles` or within [`POLES_PER_POINT`] poles per point (beyond, a fit only
//!    interpolates), or when none is left. The excess does not fall monotonically (on a scan's
//!    detected boundary it rose for three refinements before the fit met T at 432 poles), so
//!    a stall is no reason to stop; an unreachable tolerance runs to the cap.
//!
//! Each refinement starts from the parameters the previous fit's correction ended at, so
//! correction is a warm start rather than a fresh alternation. When T is not met the fit with
//! the smallest largest distance seen is returned.
//!
//! Tensor-product insertion refines whole rows and columns of cells; hierarchical (THB) splines,
//! which refine cells alone, are the next step.

use super::basis::KnotVector;
use super::correction::{Corrected, Correction, correct};
use super::least_squares::{FitSpec, MAX_CONTROL_POINTS, fit};
use super::projection::Freedom;
use crate::cancel::Cancel;
use crate::error::{Error, Result};

/// The default cap on the control points of a tolerance fit: the most any fit takes (its
/// normal equations are dense).
pub const DEFAULT_MAX_POLES: usize = MAX_CONTROL_POINTS;

/// What a tolerance fit aims at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// The largest closest-point distance allowed, unit-cube frame.
    pub distance: f64,
    /// The most control points the fit may use.
    pub max_poles: usize,
}

/// The fit a tolerance fit ended with.
#[derive(Debug, Clone)]
pub struct Adaptive {
    /// The surface (its knots non-uniform), the parameters and the closest-point errors.
    pub corrected: Corrected,
    /// The knots as fitted ([`FitSpec::Knots`]).
    pub spec: FitSpec,
    /// The knot insertions behind the returned surface (each one the kept candidate of one
    /// round). When T is not met and an earlier fit came closer, that fit is returned with its
    /// own count: a surface of 16 poles once reported the 8 rounds run after it.
    pub refinements: usize,
    /// Whether every point lies within the tolerance.
    pub tolerance_met: bool,
}

/// Fits `points` (unit-cube frame), starting from `params`, to within `tolerance`; `degree`
/// and `smoothing` as for a uniform B-spline fit, `correction` after every fit. See the
/// module docs.
#[allow(clippy::too_many_arguments)]
pub fn fit_to_tolerance(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    freedom: &[Freedom],
    degree: [usize; 2],
    smoothing: f64,
    tolerance: &Tolerance,
    correction: &Correction,
    cancel: &Cancel,
) -> Result<Adaptive> {
    let t = tolerance.distance;
    if !(t.is_finite() && t > 0.0) {
        return Err(Error::InvalidOption {
            field: "fit.tolerance",
            reason: format!("must be a finite number > 0, got {t}"),
        });
    }
    let mut spec = FitSpec::Knots {
        u: KnotVector::bezier(degree[0]),
        v: KnotVector::bezier(degree[1]),
        smoothing,
    };
    let poles = |s: &FitSpec| {
        let (u, v) = s.knots();
        u.len() * v.len()
    };
    if poles(&spec) > tolerance.max_poles {
        return Err(Error::InvalidOption {
            field: "fit.max_poles",
            reason: format!(
                "must be at least {} for degree {degree:?} (one interval per direction), got {}",
                poles(&spec),
                tolerance.max_poles
            ),
        });
    }
    // Far more poles than points only interpolate, held by the smoothing alone: the
    // refinement stops at POLES_PER_POINT poles per point.
    let cap = tolerance
        .max_poles
        .min((POLES_PER_POINT * points.len()).max(poles(&spec)));
    let mut current = fit_and_correct(points, params, freedom, &spec, correction, cancel)?;
    let mut best: Option<(Corrected, FitSpec, usize)> = None;
    let mut refinements = 0;
    loop {
        if current.closest_max_error <= t {
            return Ok(Adaptive {
                corrected: current,
                spec,
                refinements,
                tolerance_met: true,
            });
        }
        let distances = closest_distances(points, &current);
        let excess = excess(&distances, t);
        let beyond: Vec<([f64; 2], f64)> = current
            .closest_params
            .iter()
            .zip(&distances)
            .filter(|&(_, &d)| d > t)
            .map(|(&uv, &d)| (uv, (d - t).powi(2)))
            .collect();
        let (ku, kv) = spec.knots();
        let spans = [
            flagged_spans(&ku, &beyond, 0),
            flagged_spans(&kv, &beyond, 1),
        ];
        let before = poles(&spec);
        let inserted = [midpoints(&ku, &spans[0]), midpoints(&kv, &spans[1])];
        let mut candidates: Vec<FitSpec> = Vec::new();
        for (du, dv) in [
            (&inserted[0][..], &[][..]),
            (&[][..], &inserted[1][..]),
            (&inserted[0][..], &inserted[1][..]),
        ] {
            let candidate = FitSpec::Knots {
                u: ku.with_knots(du),
                v: kv.with_knots(dv),
                smoothing,
            };
            let after = poles(&candidate);
            if after > before
                && after <= cap
                && candidate.validate().is_ok()
                && !candidates.contains(&candidate)
            {
                candidates.push(candidate);
            }
        }
        // Candidates are ranked after a short correction; the one kept gets the full one.
        let trial = Correction {
            iterations: correction.iterations.min(TRIAL_ITERATIONS),
            ..*correction
        };
        let mut chosen: Option<(f64, usize, Corrected, FitSpec)> = None;
        for candidate in candidates {
            cancel.check()?;
            // A candidate the data cannot determine (an unsmoothed fit with empty spans) is
            // skipped, not an error: another split may still fit.
            let fitted =
                match fit_and_correct(points, &current.params, freedom, &candidate, &trial, cancel)
                {
                    Ok(c) => c,
                    Err(Error::SingularFit { .. } | Error::UnderdeterminedFit { .. }) => continue,
                    Err(e) => return Err(e),
                };
            let after = poles(&candidate);
            let gain = (excess - self::excess(&closest_distances(points, &fitted), t))
                / (after - before) as f64;
            let better = match &chosen {
                None => true,
                Some((g, a, ..)) => gain > *g || (gain == *g && after < *a),
            };
            if better {
                chosen = Some((gain, after, fitted, candidate));
            }
        }
        let chosen = match chosen {
            Some((_, _, fitted, candidate)) if trial == *correction => Some((fitted, candidate)),
            Some((_, _, fitted, candidate)) => Some((
                correct(
                    points,
                    &fitted.params,
                    freedom,
                    &candidate,
                    fitted.surface,
                    &Correction {
                        iterations: correction.iterations - trial.iterations,
                        ..*correction
                    },
                    cancel,
                )?,
                candidate,
            )),
            None => None,
        };
        let Some((fitted, candidate)) = chosen else {
            break;
        };
        if best
            .as_ref()
            .is_none_or(|(b, ..)| current.closest_max_error < b.closest_max_error)
        {
            best = Some((current, spec, refinements));
        }
        current = fitted;
        spec = candidate;
        refinements += 1;
    }
    let (corrected, spec, refinements) = match best {
        Some((b, s, r)) if b.closest_max_error < current.closest_max_error => (b, s, r),
        _ => (current, spec, refinements),
    };
    Ok(Adaptive {
        corrected,
        spec,
        refinements,
        tolerance_met: false,
    })
}

fn fit_and_correct(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    freedom: &[Freedom],
    spec: &FitSpec,
    correction: &Correction,
    cancel: &Cancel,
) -> Result<Corrected> {
    let surface = fit(points, params, spec)?;
    cancel.check()?;
    correct(points, params, freedom, spec, surface, correction, cancel)
}

/// Every point's distance to its closest point on the corrected surface.
fn closest_distances(points: &[[f64; 3]], c: &Corrected) -> Vec<f64> {
    points
        .iter()
        .zip(&c.closest_params)
        .map(|(p, &uv)| {
            let s = c.surface.eval(uv);
            ((s[0] - p[0]).powi(2) + (s[1] - p[1]).powi(2) + (s[2] - p[2]).powi(2)).sqrt()
        })
        .collect()
}

/// Σ max(0, d − t)²: how far the points beyond t are beyond it.
fn excess(distances: &[f64], t: f64) -> f64 {
    distances.iter().map(|&d| (d - t).max(0.0).powi(2)).sum()
}

/// The most control points per point a tolerance fit refines to.
const POLES_PER_POINT: usize = 4;

/// The correction iterations a candidate refinement is ranked after.
const TRIAL_ITERATIONS: usize = 3;

/// The knot intervals of `kv` (span indices, increasing) that hold coordinate `axis` of some
/// flagged parameter, each with the excess of the points it holds.
fn flagged_spans(kv: &KnotVector, flagged: &[([f64; 2], f64)], axis: usize) -> Vec<(usize, f64)> {
    let mut spans: Vec<(usize, f64)> = Vec::new();
    let mut sorted: Vec<(usize, f64)> = flagged
        .iter()
        .map(|(uv, e)| (kv.span(uv[axis]), *e))
        .collect();
    sorted.sort_unstable_by_key(|&(s, _)| s);
    for (s, e) in sorted {
        match spans.last_mut() {
            Some((last, sum)) if *last == s => *sum += e,
            _ => spans.push((s, e)),
        }
    }
    spans
}

/// The midpoints of `spans`.
fn midpoints(kv: &KnotVector, spans: &[(usize, f64)]) -> Vec<f64> {
    spans
        .iter()
        .map(|&(s, _)| 0.5 * (kv.knots[s] + kv.knots[s + 1]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flagged_spans_split_at_their_midpoints() {
        let kv = KnotVector::uniform(3, 4);
        let flagged = [([0.1, 0.9], 1.0), ([0.2, 0.95], 1.0), ([0.6, 0.9], 0.5)];
        let u = flagged_spans(&kv, &flagged, 0);
        assert_eq!(u, vec![(3, 2.0), (5, 0.5)]);
        assert_eq!(midpoints(&kv, &u), vec![0.125, 0.625]);
        assert_eq!(
            midpoints(&kv, &flagged_spans(&kv, &flagged, 1)),
            vec![0.875]
        );
        let refined = kv.with_knots(&[0.125, 0.625]);
        assert_eq!(refined.len(), kv.len() + 2);
        assert!(refined.validate().is_ok());
        assert_eq!(
            refined.breakpoints(),
            vec![0.0, 0.125, 0.25, 0.5, 0.625, 0.75, 1.0]
        );
        // t = 1 belongs to the last span.
        let end = flagged_spans(&kv, &[([1.0, 0.0], 1.0)], 0);
        assert_eq!(midpoints(&kv, &end), vec![0.875]);
    }

    #[test]
    fn knot_vectors_are_checked() {
        let ok = KnotVector::uniform(2, 3);
        assert!(ok.validate().is_ok());
        let mut unsorted = ok.clone();
        unsorted.knots.swap(3, 4);
        assert!(unsorted.validate().unwrap_err().contains("below"));
        let mut unclamped = ok.clone();
        unclamped.knots[0] = -0.5;
        assert!(unclamped.validate().is_err());
        let triple = ok.with_knots(&[1.0 / 3.0, 1.0 / 3.0]);
        assert!(triple.validate().unwrap_err().contains("repeated"));
    }
}

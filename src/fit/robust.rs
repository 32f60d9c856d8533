//! Fits that ignore stray points: real scans carry a few points off the surface (a fixture, a
//! reflection, a second sheet), and one of them is enough to pull a least-squares fit and its
//! largest distance away from the rest.
//!
//! Trimming by concentration steps, as least trimmed squares computes it (Rousseeuw & Van
//! Driessen 2006), on a stiff fit:
//! 1. **detect**: fit the points kept at their parameters, held fixed, with a surface of at
//!    least [`POINTS_PER_POLE`] points per control point ([`detection_spec`]); mark as
//!    outliers the points whose distance to their fitted point is beyond [`CUT`] robust
//!    standard deviations, at most a share q (the farthest first); fit again without them,
//!    until the set stops changing or after [`MAX_ROUNDS`] fits. The fit asked for, with its
//!    correction and its many poles, would not do: correction slides the surface's parameters
//!    to the stray points and bends it through them (on car-1132 with 19 × 19 poles a point
//!    pushed 0.8 off ends within 0.004), where a stiff surface at fixed parameters cannot;
//! 2. **fit** the points kept as asked (correction, tolerance), and measure every point's
//!    closest-point distance to that surface;
//! 3. **readmit** the marked points within the cut of that surface (detail the stiff fit
//!    could not follow, not strays), and fit once more if there are any.
//!
//! The robust standard deviation is 1.4826 times the median distance (the median absolute
//! deviation of a zero-centred residual), so the cut does not grow with the outliers it is
//! meant to find, as an RMS would. Geomagic's trimming removes a fixed share; G+Smo reweights.
//! The cut keeps a clean cloud (nearly) whole, where a fixed share would always drop q·m
//! points.

use super::least_squares::FitSpec;
use super::projection::closest_points;
use super::surface::Surface;
use crate::error::{Error, Result};

/// Points beyond this many robust standard deviations are outliers.
pub const CUT: f64 = 5.0;
/// The most detection fits.
pub const MAX_ROUNDS: usize = 4;
/// The detection fit has at least this many points per control point.
pub const POINTS_PER_POLE: usize = 8;

/// Checks the share q of points a robust fit may ignore.
pub fn validate_share(q: f64) -> Result<()> {
    if !(q.is_finite() && (0.0..0.5).contains(&q)) {
        return Err(Error::InvalidOption {
            field: "fit.outliers",
            reason: format!("must be a share in [0, 0.5), got {q}"),
        });
    }
    Ok(())
}

/// The stiff fit that finds outliers among `m` points for a fit of `degree`: `spec` itself
/// when it has at most m / [`POINTS_PER_POLE`] control points, else the uniform B-spline of
/// the same degree and smoothing with the most levels that do (at least one interval).
pub fn detection_spec(spec: &FitSpec, m: usize) -> FitSpec {
    let poles = |s: &FitSpec| {
        let (u, v) = s.knots();
        u.len() * v.len()
    };
    let most = m / POINTS_PER_POLE;
    if poles(spec) <= most && !matches!(spec, FitSpec::Knots { .. }) {
        return spec.clone();
    }
    let degree = spec.degree();
    let mut levels = 0;
    while levels < super::least_squares::MAX_LEVELS
        && poles(&uniform(degree, levels + 1, spec.smoothing())) <= most
    {
        levels += 1;
    }
    uniform(degree, levels, spec.smoothing())
}

fn uniform(degree: [usize; 2], levels: u32, smoothing: f64) -> FitSpec {
    FitSpec::BSpline {
        degree,
        levels,
        smoothing,
    }
}

/// Fits `points` at `params` robustly, trimming up to a share `q` as outliers (module docs):
/// `detect` is the stiff spec ([`detection_spec`]); `fit(kept)` fits the points of indices
/// `kept` as asked and returns what it fitted, the surface and the kept points' closest-point
/// parameters on it. Returns the last fit and the outliers, increasing.
pub fn trimmed<T>(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    q: f64,
    detect: &FitSpec,
    mut fit: impl FnMut(&[usize]) -> Result<(T, Surface, Vec<[f64; 2]>)>,
) -> Result<(T, Vec<usize>)> {
    validate_share(q)?;
    let m = points.len();
    let most = (q * m as f64).floor() as usize;
    let mut outliers: Vec<usize> = Vec::new();
    if most > 0 {
        for _ in 0..MAX_ROUNDS {
            let kept = complement(m, &outliers);
            let pick = |v: &[[f64; 3]]| kept.iter().map(|&k| v[k]).collect::<Vec<_>>();
            let kept_params: Vec<[f64; 2]> = kept.iter().map(|&k| params[k]).collect();
            // Too few points left for the stiff fit (a share near 0.5 of a tiny cloud): the
            // last set stands.
            let Ok(surface) = super::least_squares::fit(&pick(points), &kept_params, detect) else {
                break;
            };
            let distances: Vec<f64> = points
                .iter()
                .zip(params)
                .map(|(p, &uv)| {
                    let s = surface.eval(uv);
                    ((s[0] - p[0]).powi(2) + (s[1] - p[1]).powi(2) + (s[2] - p[2]).powi(2)).sqrt()
                })
                .collect();
            let next = beyond_cut(&distances, most);
            if next == outliers {
                break;
            }
            outliers = next;
        }
    }
    let (fitted, surface, closest) = fit(&complement(m, &outliers))?;
    if outliers.is_empty() {
        return Ok((fitted, outliers));
    }
    // Readmission: the closest-point distances to the surface asked for, the kept points
    // from their closest points (correction found them), the marked ones projected.
    let kept = complement(m, &outliers);
    let mut starts = params.to_vec();
    for (&k, &uv) in kept.iter().zip(&closest) {
        starts[k] = uv;
    }
    let (projections, _, _) = closest_points(&surface, points, &starts);
    let distances: Vec<f64> = projections.iter().map(|p| p.distance2.sqrt()).collect();
    let cut = cut_of(&distances);
    let still: Vec<usize> = outliers
        .iter()
        .copied()
        .filter(|&k| distances[k] > cut)
        .collect();
    if still.len() == outliers.len() {
        return Ok((fitted, outliers));
    }
    let (fitted, _, _) = fit(&complement(m, &still))?;
    Ok((fitted, still))
}

/// [`CUT`] · 1.4826 · the median of `distances`.
fn cut_of(distances: &[f64]) -> f64 {
    let mut sorted = distances.to_vec();
    sorted.sort_unstable_by(f64::total_cmp);
    CUT * 1.4826 * sorted[sorted.len() / 2]
}

/// The indices (increasing) of at most `most` points, the farthest first, whose distance is
/// beyond [`CUT`] · 1.4826 · median.
fn beyond_cut(distances: &[f64], most: usize) -> Vec<usize> {
    let cut = cut_of(distances);
    let mut order: Vec<usize> = (0..distances.len())
        .filter(|&k| distances[k] > cut)
        .collect();
    order.sort_unstable_by(|&a, &b| distances[b].total_cmp(&distances[a]));
    order.truncate(most);
    order.sort_unstable();
    order
}

/// 0..m without `removed` (increasing).
pub fn complement(m: usize, removed: &[usize]) -> Vec<usize> {
    let mut out = Vec::with_capacity(m - removed.len());
    let mut r = removed.iter().peekable();
    for k in 0..m {
        if r.peek() == Some(&&k) {
            r.next();
        } else {
            out.push(k);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cut_takes_the_far_points_and_at_most_the_share() {
        let mut d = vec![1.0; 100];
        d[7] = 50.0;
        d[3] = 40.0;
        d[90] = 30.0;
        assert_eq!(beyond_cut(&d, 10), vec![3, 7, 90]);
        assert_eq!(beyond_cut(&d, 2), vec![3, 7]);
        assert_eq!(beyond_cut(&vec![1.0; 100], 10), Vec::<usize>::new());
        assert_eq!(complement(6, &[1, 4]), vec![0, 2, 3, 5]);
    }

    #[test]
    fn shares_outside_the_range_are_refused() {
        for q in [-0.1, 0.5, f64::NAN] {
            assert!(validate_share(q).is_err());
        }
        assert!(validate_share(0.01).is_ok());
    }
}

//! A request's work, estimated at the same point as its memory ([`super::memory`]): once its
//! radius graph is built, before the stages that cost. An operator who sets `--max-work` has
//! requests above it refused up front (413, saying what would fit) instead of holding a worker
//! until their time limit.
//!
//! The unit is seconds of one core of the machine the coefficients were measured on (the
//! 2-core development machine, 2026-12-24: lpsp at m = 100k, 0.90 s with E = 3.7M directed
//! edges; pargcn at m = 100k, 6.1 s, 4.6 of them the network; car-1132's 20 corrections of a
//! bicubic B-spline, 75 ms), rounded up. It is a bound to refuse by, not a prediction:
//!
//! | stage | seconds |
//! |---|---|
//! | graph, weights, solve, post-processing (every method) | 0.3 µs·E + 2 µs·m |
//! | pargcn: the network | 1.2 µs·E |
//! | a fit | 20 ns·(d+1)²·m + 1 ns·K²·(d+1)² for K control points |
//! | correction | 4 µs·m·(d+1)²/16 per iteration |
//! | a tolerance fit | its fit and correction, once for each of up to 12 refinements |

use super::run::Method;
use crate::fit::FitSpec;

/// The refinements a tolerance fit is taken to make at most.
const TOLERANCE_ROUNDS: f64 = 12.0;

/// The estimated work, seconds of one core, of `method` on m points with E directed
/// radius-graph edges, then `fit` corrected `corrections` times (a tolerance fit if
/// `tolerance`).
pub fn estimate(
    method: Method,
    m: usize,
    edges: usize,
    fit: Option<&FitSpec>,
    corrections: usize,
    tolerance: bool,
) -> f64 {
    let (m, e) = (m as f64, edges as f64);
    let mut seconds = 0.3e-6 * e + 2e-6 * m;
    if method == Method::Pargcn {
        seconds += 1.2e-6 * e;
    }
    if let Some(spec) = fit {
        let [du, dv] = spec.degree();
        let (ku, kv) = spec.knots();
        let per_point = ((du + 1) * (dv + 1)) as f64;
        let poles = (ku.len() * kv.len()) as f64;
        let one_fit = 20e-9 * per_point * m + 1e-9 * poles * poles * per_point;
        let correction = 4e-6 * m * per_point / 16.0 * corrections as f64;
        let rounds = if tolerance { TOLERANCE_ROUNDS } else { 1.0 };
        seconds += rounds * (one_fit + correction);
    }
    seconds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::WeightMethod;

    #[test]
    fn the_estimate_covers_the_measured_runs() {
        let lpsp = Method::Closed(WeightMethod::Lpsp);
        let fit = FitSpec::Bezier { degree: [3, 3] };
        // (method, m, E, corrections, measured seconds) from the runs named above.
        for (method, m, e, corrections, measured) in [
            (lpsp, 101_272, 3_738_689, 0, 0.90),
            (Method::Pargcn, 101_272, 4_182_792, 0, 6.1),
            (lpsp, 1_132, 60_000, 20, 0.075),
        ] {
            let est = estimate(method, m, e, Some(&fit), corrections, false);
            assert!(
                est >= measured && est <= 3.0 * measured + 0.05,
                "{m}: {est} vs {measured}"
            );
        }
    }
}

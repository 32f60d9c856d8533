//! `eval --tolerance`: the poles a fit to a tolerance uses against the coarsest uniform
//! refinement level that meets the same tolerance, with the times.

use super::Case;
use crate::fit::{Correction, FitSpec};
use crate::geometry::WeightMethod;
use crate::pipeline::{Method, Options, run};
use serde::Serialize;
use std::path::PathBuf;

/// One row of a tolerance table.
#[derive(Debug, Clone, Serialize)]
pub struct ToleranceCell {
    pub set: String,
    /// T in the points' units.
    pub tolerance: f64,
    /// "L3" (uniform, 2^3 intervals per direction) or "adaptive".
    pub fit: String,
    pub poles: usize,
    pub size: [usize; 2],
    /// The largest closest-point distance, points' units.
    pub max_distance: f64,
    pub met: bool,
    pub refinements: usize,
    pub ms: f64,
}

/// The tolerance rows of one case file: uniform levels from 1 up to the first that meets T
/// (or the control-point limit), then the tolerance fit.
pub fn tolerance_cells(
    path: &PathBuf,
    radius: Option<f64>,
    tolerances: &[f64],
    relative: bool,
) -> Result<Vec<ToleranceCell>, String> {
    use crate::fit::least_squares::{DEFAULT_SMOOTHING, MAX_CONTROL_POINTS, MAX_LEVELS};
    use crate::fit::{Tolerance, adaptive::DEFAULT_MAX_POLES};
    let Case {
        cloud, radius, set, ..
    } = Case::load(path, radius)?;
    let scale = cloud.frame.scale;
    let extent = (0..3)
        .map(|a| {
            let (lo, hi) = cloud
                .points
                .iter()
                .fold((f64::MAX, f64::MIN), |(lo, hi), p| {
                    (lo.min(p[a]), hi.max(p[a]))
                });
            (hi - lo) * scale
        })
        .fold(0.0, f64::max);
    let base = Options {
        method: Method::Closed(WeightMethod::Lpsp),
        radius,
        correction: Some(Correction {
            iterations: 20,
            tolerance: 0.0,
        }),
        ..Options::default()
    };
    let mut cells = Vec::new();
    for &t in tolerances {
        let t = if relative { t * extent } else { t };
        let cell = |fit: String, out: &crate::pipeline::Outcome| {
            let s = out.surface.as_ref().expect("a fit was asked for");
            let max_distance = out.closest_max_error.unwrap_or(f64::NAN) * scale;
            ToleranceCell {
                set: set.clone(),
                tolerance: t,
                fit,
                poles: s.control.len(),
                size: [s.u.len(), s.v.len()],
                max_distance,
                met: out
                    .refinement
                    .map_or(max_distance <= t, |r| r.tolerance_met),
                refinements: out.refinement.map_or(0, |r| r.refinements),
                ms: out.timings.total,
            }
        };
        for levels in 1..=MAX_LEVELS {
            let spec = FitSpec::BSpline {
                degree: [3, 3],
                levels,
                smoothing: DEFAULT_SMOOTHING,
            };
            let (ku, kv) = spec.knots();
            if ku.len() * kv.len() > MAX_CONTROL_POINTS {
                break;
            }
            let options = Options {
                fit: Some(spec),
                ..base.clone()
            };
            let out = run(&cloud, &options).map_err(|e| format!("{set} L{levels}: {e}"))?;
            let c = cell(format!("L{levels}"), &out);
            let met = c.met;
            cells.push(c);
            if met {
                break;
            }
        }
        let options = Options {
            fit: Some(FitSpec::BSpline {
                degree: [3, 3],
                levels: 0,
                smoothing: DEFAULT_SMOOTHING,
            }),
            tolerance: Some(Tolerance {
                distance: t / scale,
                max_poles: DEFAULT_MAX_POLES,
            }),
            ..base.clone()
        };
        let out = run(&cloud, &options).map_err(|e| format!("{set} tolerance {t}: {e}"))?;
        cells.push(cell("adaptive".into(), &out));
    }
    Ok(cells)
}

/// The tolerance table of one set.
pub fn tolerance_table(cells: &[ToleranceCell], set: &str) -> String {
    let mut out = String::new();
    let mut tolerances: Vec<f64> = Vec::new();
    for c in cells.iter().filter(|c| c.set == set) {
        if !tolerances.contains(&c.tolerance) {
            tolerances.push(c.tolerance);
        }
    }
    for t in tolerances {
        out += &format!(
            "{set}, T = {t:.4e}: lpsp, bicubic, smoothing 1e-6, 20 corrections\n{:<10}{:>8}{:>10}{:>14}{:>8}{:>13}{:>11}\n",
            "fit", "poles", "size", "max distance", "met", "refinements", "time (ms)"
        );
        let rows: Vec<&ToleranceCell> = cells
            .iter()
            .filter(|c| c.set == set && c.tolerance == t)
            .collect();
        for c in &rows {
            out += &format!(
                "{:<10}{:>8}{:>10}{:>14.4e}{:>8}{:>13}{:>11.0}\n",
                c.fit,
                c.poles,
                format!("{}x{}", c.size[0], c.size[1]),
                c.max_distance,
                if c.met { "yes" } else { "no" },
                c.refinements,
                c.ms
            );
        }
        let uniform = rows.iter().find(|c| c.fit != "adaptive" && c.met);
        let adaptive = rows.iter().find(|c| c.fit == "adaptive");
        match (uniform, adaptive) {
            (Some(u), Some(a)) if a.met => {
                out += &format!(
                    "adaptive / coarsest uniform level meeting T: {} / {} poles = {:.2}\n",
                    a.poles,
                    u.poles,
                    a.poles as f64 / u.poles as f64
                )
            }
            _ => out += "no ratio: a fit did not meet T\n",
        }
        out += "\n";
    }
    out
}

//! `pargcn bench --correction`: parameter correction on the real clouds, the figure that
//! FreeCAD's approxSurface is compared on (20 corrections with sliding boundary; it takes
//! 8 ms on shiphull-264 and 44 ms on car-1132 for the 4 × 4 fit).
//!
//! Each row is one case file and one fit: the lpsp parameters, then 20 corrections with
//! tolerance 0 (so every iteration that improves runs). It reports the median of the
//! correction stage's own time (`timings_ms.correction`), the time per kept iteration, and the
//! closest-point MSE before and after, so that a faster loop is seen to keep the error.

use super::median;
use crate::model::Models;
use crate::pipeline::{Request, parameterize_with};
use std::path::Path;

/// One case and fit.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CorrectionRow {
    pub case: String,
    /// "4x4" (bicubic Bézier) or "19x19" (bicubic B-spline, 4 levels).
    pub fit: String,
    pub points: usize,
    pub reps: usize,
    /// Median ms of the correction stage.
    pub correction_ms: f64,
    /// Iterations kept (of 20).
    pub iterations: usize,
    /// Closest-point MSE after the first kept iteration and after the last (unit-cube frame).
    pub first_mse: f64,
    pub final_mse: f64,
}

/// The fits of the table, as request fields.
fn fits() -> [(&'static str, serde_json::Value); 2] {
    [
        (
            "4x4",
            serde_json::json!({"kind": "bezier", "degree": [3, 3]}),
        ),
        (
            "19x19",
            serde_json::json!({"kind": "bspline", "degree": [3, 3], "levels": 4}),
        ),
    ]
}

/// Measures every case file of `cases` that exists (shiphull-264, car-1132).
pub fn run(cases: &Path, reps: usize) -> Result<Vec<CorrectionRow>, String> {
    let models = Models::default();
    let mut rows = Vec::new();
    for name in ["shiphull-264", "car-1132"] {
        let path = cases.join(format!("{name}.json"));
        let text =
            std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut base: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let object = base
            .as_object_mut()
            .ok_or_else(|| format!("{}: not a JSON object", path.display()))?;
        object.remove("true_uv");
        object.insert("method".into(), "lpsp".into());
        object.insert(
            "correction".into(),
            serde_json::json!({"iterations": 20, "tolerance": 0.0, "boundary": "slide"}),
        );
        for (label, fit) in fits() {
            let mut value = base.clone();
            value["fit"] = fit;
            let request: Request = serde_json::from_value(value).map_err(|e| e.to_string())?;
            let warm = parameterize_with(&request, &models).map_err(|e| e.to_string())?;
            let mut times = Vec::with_capacity(reps);
            for _ in 0..reps.max(1) {
                let answer = parameterize_with(&request, &models).map_err(|e| e.to_string())?;
                times.push(answer.timings_ms.correction);
            }
            let history = warm
                .correction
                .map(|c| c.closest_mse)
                .ok_or("the answer has no correction")?;
            rows.push(CorrectionRow {
                case: name.into(),
                fit: label.into(),
                points: request.points.len(),
                reps: times.len(),
                correction_ms: median(times),
                iterations: history.len(),
                first_mse: history.first().copied().unwrap_or(f64::NAN),
                final_mse: history.last().copied().unwrap_or(f64::NAN),
            });
        }
    }
    Ok(rows)
}

pub fn print(rows: &[CorrectionRow]) {
    println!(
        "lpsp + 20 corrections with sliding boundary, tolerance 0: median ms of the correction stage"
    );
    println!(
        "{:>14} {:>6} {:>7} {:>5} {:>10} {:>8} {:>6} {:>12} {:>12}",
        "case", "fit", "points", "reps", "ms", "ms/iter", "iters", "MSE after 1", "MSE after"
    );
    for r in rows {
        println!(
            "{:>14} {:>6} {:>7} {:>5} {:>10.2} {:>8.2} {:>6} {:>12.4e} {:>12.4e}",
            r.case,
            r.fit,
            r.points,
            r.reps,
            r.correction_ms,
            r.correction_ms / r.iterations.max(1) as f64,
            r.iterations,
            r.first_mse,
            r.final_mse
        );
    }
}

//! The paper's Table 1 (rows a and b) for our implementation on synthetic clouds, and the
//! same table for case files: the MSE of every method at degrees 2..5, of the Bézier patch
//! (the paper's rows a–d) and of the B-spline with 4 levels of uniform refinement (row e),
//! with the paper's own values beside ours, and, for the networks, the ratio of the best
//! PARGCN variant to the best LPSP variant.

use super::{Case, DEGREES, EvalArgs, RowKey, Variant, row_label, several_networks, variants};
use crate::fit::{FitSpec, fit};
use crate::geometry::Cloud;
use crate::model::Checkpoint;
use crate::pipeline::request::default_radius;
use crate::pipeline::{Options, run_with};
use crate::synth::{CloudSpec, Mixture, bezier_cloud};
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

/// One cell of a table.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// "exact", "noisy" or the case file's name.
    pub set: String,
    /// "bezier" (bidegree (d, d)) or "bspline" (bidegree (d, d), [`BSPLINE_LEVELS`] levels,
    /// smoothing [`BSPLINE_SMOOTHING`]).
    pub fit: String,
    pub degree: usize,
    /// "uniform", "recd", "lpsp", "pargcn" or "true_uv".
    pub method: String,
    /// The network of a `pargcn` cell, `name@version`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    pub postprocess: bool,
    pub mean_mse: f64,
    pub clouds: usize,
    /// Interior points that took the open-ring rule, summed over the clouds.
    pub fallbacks: usize,
}

/// The paper's row (e): tensor-product B-splines with 4 levels of uniform refinement
/// (2⁴ intervals a direction; 19 × 19 poles at d = 3), penalized least squares. The paper
/// does not give its penalty; ours is the thin-plate energy at the weight the correction
/// study uses.
pub const BSPLINE_LEVELS: u32 = 4;
pub const BSPLINE_SMOOTHING: f64 = 1e-6;

/// The fits of each cell, by the `fit` name of [`Cell`].
fn fits(degree: usize) -> [(&'static str, FitSpec); 2] {
    [
        (
            "bezier",
            FitSpec::Bezier {
                degree: [degree, degree],
            },
        ),
        (
            "bspline",
            FitSpec::BSpline {
                degree: [degree, degree],
                levels: BSPLINE_LEVELS,
                smoothing: BSPLINE_SMOOTHING,
            },
        ),
    ]
}

/// Per variant, the MSE of both fits of degree `degree` and the fallbacks, on one cloud: one
/// parameterization per variant, then each fit at its parameters.
fn evaluate_cloud(
    cloud: &Cloud,
    radius: f64,
    degree: usize,
    rows: &[Variant],
) -> Result<Vec<([f64; 2], usize)>, String> {
    rows.iter()
        .map(|v| {
            let options = Options {
                method: v.method,
                radius,
                postprocess: v.postprocess,
                fit: None,
                closest: false,
                ..Options::default()
            };
            let out = run_with(cloud, &options, v.net).map_err(|e| e.to_string())?;
            let mse = fits(degree).map(|(_, spec)| {
                fit(&cloud.points, &out.params, &spec)
                    .map_or(f64::NAN, |s| s.errors(&cloud.points, &out.params).0)
            });
            Ok((
                mse,
                out.diagnostics.fallbacks + out.diagnostics.postprocess_fallbacks,
            ))
        })
        .collect()
}

/// The cells of one cloud set at one degree, from the per-cloud results of [`evaluate_cloud`].
fn push_cells(
    cells: &mut Vec<Cell>,
    set: &str,
    degree: usize,
    rows: &[Variant],
    per_cloud: &[Vec<([f64; 2], usize)>],
) {
    for (k, (fit, _)) in fits(degree).iter().enumerate() {
        for (v, row) in rows.iter().enumerate() {
            let n = per_cloud.len();
            cells.push(Cell {
                set: set.into(),
                fit: fit.to_string(),
                degree,
                method: row.method.name().into(),
                model: row.model(),
                postprocess: row.postprocess,
                mean_mse: per_cloud.iter().map(|r| r[v].0[k]).sum::<f64>() / n as f64,
                clouds: n,
                // The parameterization's: the same in both fits' tables.
                fallbacks: per_cloud.iter().map(|r| r[v].1).sum(),
            });
        }
    }
}

/// Cloud c of degree d in the wide set has seed `seed + 1_000_000·d + WIDE_SEEDS + c`: other
/// surfaces than the exact and noisy sets'.
const WIDE_SEEDS: u64 = 500_000;

/// The synthetic Table 1 cells (with `--wide`, the wide set's too).
pub fn synthetic_cells(
    args: &EvalArgs,
    nets: &[&Checkpoint],
    progress: &ProgressBar,
) -> Result<Vec<Cell>, String> {
    let radius = args.radius.unwrap_or(0.2);
    let rows = variants(nets);
    let mut cells = Vec::new();
    for (set, noise) in [("exact", 0.0), ("noisy", args.noise)] {
        for &d in &DEGREES {
            let spec = CloudSpec {
                degree: d,
                interior: args.interior,
                noise,
            };
            let per_cloud: Vec<Vec<([f64; 2], usize)>> = (0..args.clouds)
                .into_par_iter()
                .map(|c| {
                    let s = bezier_cloud(&spec, args.seed + 1_000_000 * d as u64 + c as u64);
                    let cloud = s.to_cloud().map_err(|e| e.to_string())?;
                    let r = evaluate_cloud(&cloud, radius, d, &rows);
                    progress.inc(1);
                    r
                })
                .collect::<Result<_, _>>()?;
            push_cells(&mut cells, set, d, &rows, &per_cloud);
        }
    }
    if args.wide {
        for &d in &DEGREES {
            let mixture = Mixture::wide(vec![d]);
            let per_cloud: Vec<Vec<([f64; 2], usize)>> = (0..args.clouds)
                .into_par_iter()
                .map(|c| {
                    let seed = args.seed + 1_000_000 * d as u64 + WIDE_SEEDS + c as u64;
                    let cloud = mixture
                        .cloud(seed)
                        .1
                        .to_cloud()
                        .map_err(|e| e.to_string())?;
                    let r = args.radius.unwrap_or_else(|| default_radius(cloud.len()));
                    let out = evaluate_cloud(&cloud, r, d, &rows);
                    progress.inc(1);
                    out
                })
                .collect::<Result<_, _>>()?;
            push_cells(&mut cells, "wide", d, &rows, &per_cloud);
        }
    }
    Ok(cells)
}

/// The cells of one case file, with the fits at its `true_uv` when it has them.
pub fn case_cells(
    path: &PathBuf,
    radius: Option<f64>,
    nets: &[&Checkpoint],
) -> Result<Vec<Cell>, String> {
    let Case {
        request,
        cloud,
        radius,
        set,
    } = Case::load(path, radius)?;
    let rows = variants(nets);
    let mut cells = Vec::new();
    for &d in &DEGREES {
        let results = evaluate_cloud(&cloud, radius, d, &rows)?;
        push_cells(&mut cells, &set, d, &rows, &[results]);
        if let Some(truth) = &request.true_uv {
            for (name, spec) in fits(d) {
                let s = fit(&cloud.points, truth, &spec).map_err(|e| e.to_string())?;
                cells.push(Cell {
                    set: set.clone(),
                    fit: name.into(),
                    degree: d,
                    method: "true_uv".into(),
                    model: None,
                    postprocess: false,
                    mean_mse: s.errors(&cloud.points, truth).0,
                    clouds: 1,
                    fallbacks: 0,
                });
            }
        }
    }
    Ok(cells)
}

/// The paper's Table 1, rows (a)–(e): per degree d = 2..5, RECD, LPSP and PARGCN.
pub const PAPER_TABLE: [(&str, [[f64; 3]; 4]); 5] = [
    (
        "(a) exact, m = 264",
        [
            [5.01e-4, 5.75e-5, 1.69e-5],
            [3.44e-4, 2.93e-5, 1.40e-5],
            [2.38e-4, 3.51e-5, 1.34e-5],
            [1.34e-4, 2.60e-5, 1.06e-5],
        ],
    ),
    (
        "(b) noisy, σ = 1e-2",
        [
            [5.00e-4, 5.31e-5, 3.43e-5],
            [3.67e-4, 1.15e-4, 6.41e-5],
            [2.64e-4, 9.14e-5, 5.15e-5],
            [1.58e-4, 7.60e-5, 4.53e-5],
        ],
    ),
    (
        "(c) ship hull, m = 596, r = 0.1",
        [
            [6.80e-4, 1.32e-4, 7.55e-5],
            [2.55e-4, 2.51e-5, 4.10e-5],
            [1.74e-4, 2.27e-5, 1.10e-5],
            [1.20e-4, 1.68e-5, 6.39e-6],
        ],
    ),
    (
        "(d) face, m = 543, Bézier",
        [
            [3.54e-3, 1.55e-3, 8.62e-4],
            [2.25e-3, 7.10e-4, 4.31e-4],
            [1.71e-3, 4.30e-4, 3.57e-4],
            [1.21e-3, 3.37e-4, 2.42e-4],
        ],
    ),
    (
        "(e) face, B-spline, 4 levels",
        [
            [2.68e-4, 8.43e-5, 2.76e-5],
            [2.42e-4, 8.97e-5, 2.52e-5],
            [2.43e-4, 8.13e-5, 2.48e-5],
            [2.31e-4, 8.48e-5, 2.39e-5],
        ],
    ),
];

/// The paper's rows of one line of its Table 1, labelled `paper <method>`, in [`table`]'s
/// columns.
fn paper_rows(row: usize) -> String {
    let (_, values) = PAPER_TABLE[row];
    let mut out = String::new();
    for (k, method) in ["recd", "lpsp", "pargcn"].iter().enumerate() {
        out += &format!("{:<26}", format!("paper {method}"));
        for v in values {
            out += &format!("{:>11.3e}", v[k]);
        }
        out += "\n";
    }
    out
}

/// The whole of the paper's Table 1, for the case files (its ship hull and face are other
/// clouds than ours: for scale, not for comparison cell by cell).
pub fn paper_table() -> String {
    let mut out = format!(
        "The paper's Table 1 (its clouds; mean MSE per coordinate)\n{:<34}",
        "row"
    );
    for d in DEGREES {
        for m in ["recd", "lpsp", "pargcn"] {
            out += &format!("{:>9}", format!("{m}{d}"));
        }
    }
    out += "\n";
    for (label, values) in PAPER_TABLE {
        out += &format!("{label:<34}");
        for v in values.iter().flatten() {
            out += &format!("{v:>9.2e}");
        }
        out += "\n";
    }
    out
}

/// Formats the cells of one set and fit as a table: a row per method variant, a column per
/// degree; `paper` appends that line of the paper's Table 1.
pub fn table(cells: &[Cell], set: &str, fit: &str, title: &str, paper: Option<usize>) -> String {
    let mine: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.set == set && c.fit == fit)
        .collect();
    let mut rows: Vec<RowKey> = Vec::new();
    for c in &mine {
        let key = (c.method.clone(), c.model.clone(), c.postprocess);
        if !rows.contains(&key) {
            rows.push(key);
        }
    }
    let several = several_networks(&rows);
    let mut out = format!("{title}\n{:<26}", "method");
    for d in DEGREES {
        out += &format!("{:>11}", format!("d={d}"));
    }
    out += &format!("{:>11}\n", "fallbacks");
    for (method, model, post) in rows {
        out += &format!(
            "{:<26}",
            row_label(&method, model.as_deref(), post, several)
        );
        let mut fallbacks = 0;
        for d in DEGREES {
            match mine.iter().find(|c| {
                c.degree == d && c.method == method && c.model == model && c.postprocess == post
            }) {
                Some(c) => {
                    out += &format!("{:>11.3e}", c.mean_mse);
                    fallbacks += c.fallbacks;
                }
                None => out += &format!("{:>11}", "-"),
            }
        }
        out += &format!("{fallbacks:>11}\n");
    }
    if let Some(row) = paper {
        out += &paper_rows(row);
    }
    out
}

/// The ratio of each network's best variant (with or without post-processing) to LPSP's best
/// variant, per set, fit and degree: below 1, the network wins the cell.
pub fn best_against_lpsp(cells: &[Cell]) -> String {
    let best = |set: &str, fit: &str, d: usize, method: &str, model: Option<&String>| {
        cells
            .iter()
            .filter(|c| {
                c.set == set
                    && c.fit == fit
                    && c.degree == d
                    && c.method == method
                    && c.model.as_ref() == model
            })
            .map(|c| c.mean_mse)
            .fold(f64::INFINITY, f64::min)
    };
    let mut sets: Vec<(String, String)> = Vec::new();
    let mut models: Vec<String> = Vec::new();
    for c in cells {
        let key = (c.set.clone(), c.fit.clone());
        if !sets.contains(&key) {
            sets.push(key);
        }
        if let Some(m) = &c.model
            && !models.contains(m)
        {
            models.push(m.clone());
        }
    }
    let mut out = format!(
        "Best PARGCN variant / best LPSP variant (with or without post-processing; below 1 the network wins)\n{:<24}{:<20}",
        "set", "model"
    );
    for d in DEGREES {
        out += &format!("{:>9}", format!("d={d}"));
    }
    out += "\n";
    for (set, fit) in &sets {
        for m in &models {
            out += &format!("{:<24}{m:<20}", format!("{set} {fit}"));
            for d in DEGREES {
                let r = best(set, fit, d, "pargcn", Some(m)) / best(set, fit, d, "lpsp", None);
                out += &format!("{r:>9.3}");
            }
            out += "\n";
        }
    }
    out
}

//! The paper's Table 1 (rows a and b) for our implementation on synthetic clouds, and the
//! same table for case files: the Bézier MSE of every method at degrees 2..5.

use super::{Case, DEGREES, EvalArgs, variants};
use crate::fit::{FitSpec, fit};
use crate::geometry::Cloud;
use crate::model::Checkpoint;
use crate::pipeline::{Options, run_with};
use crate::synth::{CloudSpec, bezier_cloud};
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

/// One cell of a table.
#[derive(Debug, Clone, Serialize)]
pub struct Cell {
    /// "exact", "noisy" or the case file's name.
    pub set: String,
    pub degree: usize,
    /// "uniform", "recd", "lpsp" or "true_uv".
    pub method: String,
    pub postprocess: bool,
    pub mean_mse: f64,
    pub clouds: usize,
    /// Interior points that took the open-ring rule, summed over the clouds.
    pub fallbacks: usize,
}

/// The MSE (and fallbacks) of every variant on one cloud at fit degree `degree`.
fn evaluate_cloud(
    cloud: &Cloud,
    radius: f64,
    degree: usize,
    net: Option<&Checkpoint>,
) -> Result<Vec<(f64, usize)>, String> {
    variants(net)
        .into_iter()
        .map(|(method, postprocess)| {
            let options = Options {
                method,
                radius,
                postprocess,
                fit: Some(FitSpec::Bezier {
                    degree: [degree, degree],
                }),
                closest: false,
                ..Options::default()
            };
            let out = run_with(cloud, &options, net).map_err(|e| e.to_string())?;
            Ok((
                out.mse.unwrap_or(f64::NAN),
                out.diagnostics.fallbacks + out.diagnostics.postprocess_fallbacks,
            ))
        })
        .collect()
}

/// The synthetic Table 1 cells.
pub fn synthetic_cells(
    args: &EvalArgs,
    net: Option<&Checkpoint>,
    progress: &ProgressBar,
) -> Result<Vec<Cell>, String> {
    let radius = args.radius.unwrap_or(0.2);
    let mut cells = Vec::new();
    for (set, noise) in [("exact", 0.0), ("noisy", args.noise)] {
        for &d in &DEGREES {
            let spec = CloudSpec {
                degree: d,
                interior: args.interior,
                noise,
            };
            let per_cloud: Vec<Vec<(f64, usize)>> = (0..args.clouds)
                .into_par_iter()
                .map(|c| {
                    let s = bezier_cloud(&spec, args.seed + 1_000_000 * d as u64 + c as u64);
                    let cloud = s.to_cloud().map_err(|e| e.to_string())?;
                    let r = evaluate_cloud(&cloud, radius, d, net);
                    progress.inc(1);
                    r
                })
                .collect::<Result<_, _>>()?;
            for (v, (method, postprocess)) in variants(net).into_iter().enumerate() {
                let mean = per_cloud.iter().map(|r| r[v].0).sum::<f64>() / args.clouds as f64;
                cells.push(Cell {
                    set: set.into(),
                    degree: d,
                    method: method.name().into(),
                    postprocess,
                    mean_mse: mean,
                    clouds: args.clouds,
                    fallbacks: per_cloud.iter().map(|r| r[v].1).sum(),
                });
            }
        }
    }
    Ok(cells)
}

/// The cells of one case file.
pub fn case_cells(
    path: &PathBuf,
    radius: Option<f64>,
    net: Option<&Checkpoint>,
) -> Result<Vec<Cell>, String> {
    let Case {
        request,
        cloud,
        radius,
        set,
    } = Case::load(path, radius)?;
    let mut cells = Vec::new();
    for &d in &DEGREES {
        let results = evaluate_cloud(&cloud, radius, d, net)?;
        for ((mse, fallbacks), (method, postprocess)) in results.into_iter().zip(variants(net)) {
            cells.push(Cell {
                set: set.clone(),
                degree: d,
                method: method.name().into(),
                postprocess,
                mean_mse: mse,
                clouds: 1,
                fallbacks,
            });
        }
        if let Some(truth) = &request.true_uv {
            let s = fit(&cloud.points, truth, &FitSpec::Bezier { degree: [d, d] })
                .map_err(|e| e.to_string())?;
            let mse = s.errors(&cloud.points, truth).0;
            cells.push(Cell {
                set: set.clone(),
                degree: d,
                method: "true_uv".into(),
                postprocess: false,
                mean_mse: mse,
                clouds: 1,
                fallbacks: 0,
            });
        }
    }
    Ok(cells)
}

/// Formats the cells of one set as a table: a row per method variant, a column per degree.
pub fn table(cells: &[Cell], set: &str, title: &str) -> String {
    let mut out = format!("{title}\n{:<16}", "method");
    for d in DEGREES {
        out += &format!("{:>11}", format!("d={d}"));
    }
    out += &format!("{:>11}\n", "fallbacks");
    let mut rows: Vec<(String, bool)> = Vec::new();
    for c in cells.iter().filter(|c| c.set == set) {
        if !rows.contains(&(c.method.clone(), c.postprocess)) {
            rows.push((c.method.clone(), c.postprocess));
        }
    }
    for (method, post) in rows {
        let label = if post {
            format!("{method} + post")
        } else {
            method.clone()
        };
        out += &format!("{label:<16}");
        let mut fallbacks = 0;
        for d in DEGREES {
            match cells.iter().find(|c| {
                c.set == set && c.degree == d && c.method == method && c.postprocess == post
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
    out
}

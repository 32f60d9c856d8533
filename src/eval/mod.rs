//! `pargcn eval`: the paper's Table 1 (rows a and b) for our implementation, and the same
//! table for case files.
//!
//! Synthetic cells: `clouds` clouds per degree d = 2..5 (DESIGN §3; n interior points,
//! r = 0.2), exact and with noise σ; each cloud is parameterized by every method with and
//! without post-processing and fitted by a Bézier patch of its own degree; a cell is the mean
//! MSE per coordinate in the unit-cube frame. Cloud c of degree d has seed
//! `seed + 1_000_000·d + c`, and its noisy twin the same seed, so (a) and (b) share surfaces.
//!
//! Case files: every method at Bézier degrees 2..5, plus the fit at the file's `true_uv`.
//! The radius is the request's, else 0.2·√(264/m), the convention of `shared/cases/README.md`.

use crate::fit::{FitSpec, fit};
use crate::geometry::{Cloud, WeightMethod};
use crate::pipeline::{Method, Options, Request, run};
use crate::synth::{CloudSpec, bezier_cloud};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args, Debug, Clone)]
pub struct EvalArgs {
    /// Clouds per cell.
    #[arg(long, default_value_t = 20)]
    pub clouds: usize,
    /// Interior points per synthetic cloud.
    #[arg(long, default_value_t = 200)]
    pub interior: usize,
    /// Noise σ of row (b).
    #[arg(long, default_value_t = 1e-2)]
    pub noise: f64,
    /// Radius of the radius graph (synthetic clouds: default 0.2).
    #[arg(long)]
    pub radius: Option<f64>,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evaluate these case files instead of synthetic clouds.
    #[arg(long, num_args = 1..)]
    pub cases: Vec<PathBuf>,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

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

pub const DEGREES: [usize; 4] = [2, 3, 4, 5];

fn variants() -> Vec<(Method, bool)> {
    WeightMethod::ALL
        .iter()
        .flat_map(|&w| [(Method::Closed(w), false), (Method::Closed(w), true)])
        .collect()
}

/// The MSE (and fallbacks) of every variant on one cloud at fit degree `degree`.
fn evaluate_cloud(cloud: &Cloud, radius: f64, degree: usize) -> Result<Vec<(f64, usize)>, String> {
    variants()
        .into_iter()
        .map(|(method, postprocess)| {
            let options = Options {
                method,
                radius,
                postprocess,
                fit: Some(FitSpec::Bezier {
                    degree: [degree, degree],
                }),
                ..Options::default()
            };
            let out = run(cloud, &options).map_err(|e| e.to_string())?;
            Ok((
                out.mse.unwrap_or(f64::NAN),
                out.diagnostics.fallbacks + out.diagnostics.postprocess_fallbacks,
            ))
        })
        .collect()
}

/// The synthetic Table 1 cells.
pub fn synthetic_cells(args: &EvalArgs, progress: &ProgressBar) -> Result<Vec<Cell>, String> {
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
                    let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv())
                        .map_err(|e| e.to_string())?;
                    let r = evaluate_cloud(&cloud, radius, d);
                    progress.inc(1);
                    r
                })
                .collect::<Result<_, _>>()?;
            for (v, (method, postprocess)) in variants().into_iter().enumerate() {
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
pub fn case_cells(path: &PathBuf, radius: Option<f64>) -> Result<Vec<Cell>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let request: Request =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let (cloud, _) = request
        .prepare()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let radius = radius
        .or(request.radius)
        .unwrap_or(0.2 * (264.0 / cloud.len() as f64).sqrt());
    let set = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut cells = Vec::new();
    for &d in &DEGREES {
        let results = evaluate_cloud(&cloud, radius, d)?;
        for ((mse, fallbacks), (method, postprocess)) in results.into_iter().zip(variants()) {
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

pub fn main(args: &EvalArgs) -> Result<(), String> {
    let total = if args.cases.is_empty() {
        2 * DEGREES.len() * args.clouds
    } else {
        args.cases.len()
    };
    let progress = ProgressBar::new(total as u64);
    progress.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} clouds, {elapsed} elapsed, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut cells = Vec::new();
    let mut text = String::new();
    if args.cases.is_empty() {
        cells = synthetic_cells(args, &progress)?;
        let r = args.radius.unwrap_or(0.2);
        let m = args.interior + 4 * (args.interior as f64).sqrt().ceil() as usize + 4;
        text += &table(
            &cells,
            "exact",
            &format!(
                "Table 1 (a): exact clouds, n = {} (m = {m}), r = {r}, {} clouds per cell; mean Bézier MSE at the cloud's degree",
                args.interior, args.clouds
            ),
        );
        text += "\n";
        text += &table(
            &cells,
            "noisy",
            &format!(
                "Table 1 (b): noisy clouds, σ = {}, otherwise as (a)",
                args.noise
            ),
        );
    } else {
        for path in &args.cases {
            let c = case_cells(path, args.radius)?;
            let set = c.first().map(|c| c.set.clone()).unwrap_or_default();
            text += &table(
                &c,
                &set,
                &format!("{}: Bézier MSE at degree (d, d)", path.display()),
            );
            text += "\n";
            cells.extend(c);
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&cells).map_err(|e| e.to_string())?
        );
    } else {
        print!("{text}");
    }
    Ok(())
}

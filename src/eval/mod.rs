//! `pargcn eval`: the paper's Table 1 (rows a and b) for our implementation, and the same
//! table for case files.
//!
//! Synthetic cells: `clouds` clouds per degree d = 2..5 (DESIGN §3; n interior points,
//! r = 0.2), exact and with noise σ; each cloud is parameterized by every method with and
//! without post-processing and fitted by a Bézier patch of its own degree; a cell is the mean
//! MSE per coordinate in the unit-cube frame. Cloud c of degree d has seed
//! `seed + 1_000_000·d + c`, and its noisy twin the same seed, so (a) and (b) share surfaces.
//!
//! Case files: every method at Bézier degrees 2..5, plus the fit at the file's `true_uv`;
//! with `--tolerance`, the poles a fit to a tolerance uses against uniform refinement.
//! The radius is the request's, else 0.2·√(264/m), the convention of `shared/cases/README.md`.

use crate::fit::{Correction, FitSpec, fit};
use crate::geometry::{Cloud, WeightMethod};
use crate::model::{Checkpoint, Models};
use crate::pipeline::{Method, Options, Request, run, run_with};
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
    /// Also measure parameter correction: the closest-point MSE after 0, 5 and 20
    /// corrections, for every method (synthetic: Bézier of the cloud's degree; case files:
    /// the bicubic patch (4 × 4 poles) and the 19 × 19 cubic B-spline with smoothing 1e-6).
    #[arg(long)]
    pub corrections: bool,
    /// With --corrections: boundary parameters slide along their edges (default: fixed).
    #[arg(long)]
    pub slide: bool,
    /// Directory of models beside the embedded default (`<name>/<version>/`).
    #[arg(long, env = "PARGCN_MODELS")]
    pub models: Option<PathBuf>,
    /// The network of the `pargcn` rows (`name` or `name@version`; default: the default model).
    #[arg(long)]
    pub model: Option<String>,
    /// Leave the `pargcn` rows out.
    #[arg(long)]
    pub no_network: bool,
    /// With --cases: for each tolerance T (the points' units; see --relative), the poles
    /// uniform refinement (levels 1..6) needs to bring every point within T against the
    /// tolerance fit's, with the times (lpsp, bicubic, smoothing 1e-6, 20 corrections).
    #[arg(long, num_args = 1..)]
    pub tolerance: Vec<f64>,
    /// With --tolerance: each T is a share of the cloud's extent (its bounding box's largest
    /// side) rather than a distance.
    #[arg(long)]
    pub relative: bool,
}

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

/// One cell of a correction table.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionCell {
    pub set: String,
    /// "d=3" (Bézier of that degree), "4x4" or "19x19".
    pub fit: String,
    pub method: String,
    pub postprocess: bool,
    /// Mean closest-point MSE after 0, 5 and 20 corrections.
    pub closest_mse: [f64; 3],
    pub clouds: usize,
}

/// The correction table's fits for case files.
fn case_fits() -> Vec<(String, FitSpec)> {
    vec![
        ("4x4".into(), FitSpec::Bezier { degree: [3, 3] }),
        (
            "19x19".into(),
            FitSpec::BSpline {
                degree: [3, 3],
                levels: 4,
                smoothing: 1e-6,
            },
        ),
    ]
}

/// Closest-point MSE after 0, 5 and 20 corrections of every variant on one cloud.
fn correct_cloud(
    cloud: &Cloud,
    radius: f64,
    spec: FitSpec,
    slide: bool,
) -> Result<Vec<[f64; 3]>, String> {
    variants(None)
        .into_iter()
        .map(|(method, postprocess)| {
            let base = Options {
                method,
                radius,
                postprocess,
                fit: Some(spec.clone()),
                closest: true,
                slide_boundary: slide,
                ..Options::default()
            };
            let e0 = run(cloud, &base)
                .map_err(|e| e.to_string())?
                .closest_mse
                .unwrap_or(f64::NAN);
            let corrected = Options {
                correction: Some(Correction {
                    iterations: 20,
                    tolerance: 0.0,
                }),
                ..base
            };
            let out = run(cloud, &corrected).map_err(|e| e.to_string())?;
            let history = out.correction.unwrap_or_default();
            let e5 = history.get(4).or(history.last()).copied().unwrap_or(e0);
            Ok([e0, e5, out.closest_mse.unwrap_or(e0)])
        })
        .collect()
}

/// Formats correction cells: a row per variant, three columns (0, 5, 20) per fit.
pub fn correction_table(cells: &[CorrectionCell], set: &str, title: &str) -> String {
    let mut fits: Vec<String> = Vec::new();
    for c in cells.iter().filter(|c| c.set == set) {
        if !fits.contains(&c.fit) {
            fits.push(c.fit.clone());
        }
    }
    let mut out = format!("{title}\n{:<16}", "method");
    for f in &fits {
        for k in [0, 5, 20] {
            out += &format!("{:>11}", format!("{f}:{k}"));
        }
    }
    out += "\n";
    for (method, post) in variants(None) {
        let label = if post {
            format!("{} + post", method.name())
        } else {
            method.name().to_string()
        };
        out += &format!("{label:<16}");
        for f in &fits {
            match cells.iter().find(|c| {
                c.set == set && &c.fit == f && c.method == method.name() && c.postprocess == post
            }) {
                Some(c) => c
                    .closest_mse
                    .iter()
                    .for_each(|e| out += &format!("{e:>11.3e}")),
                None => out += &format!("{:>33}", "-"),
            }
        }
        out += "\n";
    }
    out
}

/// The correction cells of the synthetic sets (as [`synthetic_cells`]) or of one case file.
fn correction_cells(
    args: &EvalArgs,
    case: Option<&PathBuf>,
) -> Result<Vec<CorrectionCell>, String> {
    let mut cells = Vec::new();
    let mut push = |set: &str, fit: &str, per_cloud: &[Vec<[f64; 3]>]| {
        for (v, (method, postprocess)) in variants(None).into_iter().enumerate() {
            let mut mean = [0.0; 3];
            for r in per_cloud {
                for k in 0..3 {
                    mean[k] += r[v][k] / per_cloud.len() as f64;
                }
            }
            cells.push(CorrectionCell {
                set: set.into(),
                fit: fit.into(),
                method: method.name().into(),
                postprocess,
                closest_mse: mean,
                clouds: per_cloud.len(),
            });
        }
    };
    match case {
        Some(path) => {
            let Case {
                cloud, radius, set, ..
            } = Case::load(path, args.radius)?;
            for (label, spec) in case_fits() {
                let r = correct_cloud(&cloud, radius, spec, args.slide)?;
                push(&set, &label, &[r]);
            }
        }
        None => {
            let radius = args.radius.unwrap_or(0.2);
            for (set, noise) in [("exact", 0.0), ("noisy", args.noise)] {
                for &d in &DEGREES {
                    let spec = CloudSpec {
                        degree: d,
                        interior: args.interior,
                        noise,
                    };
                    let per_cloud: Vec<Vec<[f64; 3]>> = (0..args.clouds)
                        .into_par_iter()
                        .map(|c| {
                            let s =
                                bezier_cloud(&spec, args.seed + 1_000_000 * d as u64 + c as u64);
                            let cloud = s.to_cloud().map_err(|e| e.to_string())?;
                            correct_cloud(
                                &cloud,
                                radius,
                                FitSpec::Bezier { degree: [d, d] },
                                args.slide,
                            )
                        })
                        .collect::<Result<_, _>>()?;
                    push(set, &format!("d={d}"), &per_cloud);
                }
            }
        }
    }
    Ok(cells)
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

/// Every method with and without post-processing; `pargcn` when a network is given.
fn variants(net: Option<&Checkpoint>) -> Vec<(Method, bool)> {
    let mut v: Vec<(Method, bool)> = WeightMethod::ALL
        .iter()
        .flat_map(|&w| [(Method::Closed(w), false), (Method::Closed(w), true)])
        .collect();
    if net.is_some() {
        v.extend([(Method::Pargcn, false), (Method::Pargcn, true)]);
    }
    v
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

/// A case file, validated, with the radius to use (`--radius`, else the request's, else
/// 0.2·√(264/m)) and its name for the tables.
struct Case {
    request: Request,
    cloud: Cloud,
    radius: f64,
    set: String,
}

impl Case {
    fn load(path: &PathBuf, radius: Option<f64>) -> Result<Case, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("reading {}: {e}", path.display()))?;
        let request: Request =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        let cloud = request
            .prepare()
            .map_err(|e| format!("{}: {e}", path.display()))?
            .cloud;
        let radius = radius
            .or(request.radius)
            .unwrap_or(0.2 * (264.0 / cloud.len() as f64).sqrt());
        let set = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(Case {
            request,
            cloud,
            radius,
            set,
        })
    }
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

pub fn main(args: &EvalArgs) -> Result<(), String> {
    let (models, broken) =
        Models::with_embedded(args.models.as_deref(), &crate::model::inference_device());
    for (path, e) in &broken {
        eprintln!("warning: skipping {}: {e}", path.display());
    }
    let net = if args.no_network {
        None
    } else {
        let c = models
            .select(args.model.as_deref())
            .map_err(|e| e.to_string())?;
        eprintln!("pargcn rows: model {}@{}", c.info.name, c.info.version);
        Some(c)
    };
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
        cells = synthetic_cells(args, net, &progress)?;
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
            let c = case_cells(path, args.radius, net)?;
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
    let mut tolerance = Vec::new();
    if !args.tolerance.is_empty() {
        if args.cases.is_empty() {
            return Err("--tolerance needs --cases".into());
        }
        for path in &args.cases {
            let c = tolerance_cells(path, args.radius, &args.tolerance, args.relative)?;
            let set = c.first().map(|c| c.set.clone()).unwrap_or_default();
            text += "\n";
            text += &tolerance_table(&c, &set);
            tolerance.extend(c);
        }
    }
    let mut corrected = Vec::new();
    if args.corrections {
        let boundary = if args.slide { "sliding" } else { "fixed" };
        if args.cases.is_empty() {
            corrected = correction_cells(args, None)?;
            for set in ["exact", "noisy"] {
                text += "\n";
                text += &correction_table(
                    &corrected,
                    set,
                    &format!(
                        "{set} clouds: mean closest-point MSE after 0, 5 and 20 corrections, Bézier of the cloud's degree, {boundary} boundary"
                    ),
                );
            }
        } else {
            for path in &args.cases {
                let c = correction_cells(args, Some(path))?;
                let set = c.first().map(|c| c.set.clone()).unwrap_or_default();
                text += "\n";
                text += &correction_table(
                    &c,
                    &set,
                    &format!(
                        "{}: closest-point MSE after 0, 5 and 20 corrections, {boundary} boundary",
                        path.display()
                    ),
                );
                corrected.extend(c);
            }
        }
    }
    progress.finish_and_clear();
    if args.json && (args.corrections || !tolerance.is_empty()) {
        let both =
            serde_json::json!({ "table": cells, "corrections": corrected, "tolerance": tolerance });
        println!(
            "{}",
            serde_json::to_string_pretty(&both).map_err(|e| e.to_string())?
        );
    } else if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&cells).map_err(|e| e.to_string())?
        );
    } else {
        print!("{text}");
    }
    Ok(())
}

//! `pargcn eval`: the arguments, the case files and the method variants that its three studies
//! share, and the report. The studies: the paper's Table 1 and the same table for case files
//! (`table.rs`), closest-point MSE after corrections (`correction.rs`), and poles used by a fit
//! to a tolerance against uniform refinement (`tolerance.rs`).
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

mod correction;
mod table;
mod tolerance;

use correction::correction_cells;
pub use correction::{CorrectionCell, correction_table};
pub use table::{Cell, case_cells, synthetic_cells, table};
pub use tolerance::{ToleranceCell, tolerance_cells, tolerance_table};

use crate::geometry::{Cloud, WeightMethod};
use crate::model::{Checkpoint, Models};
use crate::pipeline::{Method, Request};
use indicatif::{ProgressBar, ProgressStyle};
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
            corrected = correction_cells(args, None, net)?;
            for set in ["exact", "noisy"] {
                text += "\n";
                text += &correction_table(
                    &corrected,
                    set,
                    &format!(
                        "{set} clouds: mean closest-point MSE after 0, 5 and 20 corrections, Bézier of the cloud's degree, {boundary} boundary"
                    ),
                    net,
                );
            }
        } else {
            for path in &args.cases {
                let c = correction_cells(args, Some(path), net)?;
                let set = c.first().map(|c| c.set.clone()).unwrap_or_default();
                text += "\n";
                text += &correction_table(
                    &c,
                    &set,
                    &format!(
                        "{}: closest-point MSE after 0, 5 and 20 corrections, {boundary} boundary",
                        path.display()
                    ),
                    net,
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

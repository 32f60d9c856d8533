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
//! With `--wide`, a third set: clouds of the wide training distribution (`Mixture::wide`)
//! at each degree, with the density-scaled radius.
//!
//! Case files: every method at Bézier degrees 2..5, plus the fit at the file's `true_uv`;
//! with `--tolerance`, the poles a fit to a tolerance uses against uniform refinement.
//! The radius is the request's, else 0.2·√(264/m), the convention of `shared/cases/README.md`.

mod correction;
mod table;
mod tolerance;

use correction::correction_cells;
pub use correction::{CorrectionCell, correction_table};
pub use table::{
    BSPLINE_LEVELS, BSPLINE_SMOOTHING, Cell, PAPER_TABLE, best_against_lpsp, case_cells,
    paper_table, synthetic_cells, table,
};
pub use tolerance::{ToleranceCell, tolerance_cells, tolerance_table};

use crate::geometry::{Cloud, WeightMethod};
use crate::model::{Checkpoint, Models};
use crate::pipeline::request::default_radius;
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
    /// The networks of the `pargcn` rows (`name` or `name@version`, one or several; default:
    /// the default model). With several, each has its rows, named `name@version`, and a
    /// last table compares each one's best variant with LPSP's.
    #[arg(long, num_args = 1..)]
    pub model: Vec<String>,
    /// Also score the wide set: per degree, clouds of the distribution `pargcn-d2@2` was
    /// trained on (`synth::Mixture::wide`: n 100..2000, half noisy, clustered, striped and
    /// graded sampling, varying edge counts, holes), r = 0.2·√(264/m) unless --radius.
    #[arg(long)]
    pub wide: bool,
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

/// One row of a table: a method with or without post-processing, and for `pargcn` its network.
#[derive(Clone, Copy)]
struct Variant<'a> {
    method: Method,
    postprocess: bool,
    net: Option<&'a Checkpoint>,
}

impl Variant<'_> {
    /// The network's `name@version`, for `pargcn` rows.
    fn model(&self) -> Option<String> {
        self.net
            .map(|c| format!("{}@{}", c.info.name, c.info.version))
    }
}

/// Every closed-form method with and without post-processing, then each network's two rows.
fn variants<'a>(nets: &[&'a Checkpoint]) -> Vec<Variant<'a>> {
    let closed = WeightMethod::ALL.iter().flat_map(|&w| {
        [false, true].map(|postprocess| Variant {
            method: Method::Closed(w),
            postprocess,
            net: None,
        })
    });
    let networks = nets.iter().flat_map(|&net| {
        [false, true].map(|postprocess| Variant {
            method: Method::Pargcn,
            postprocess,
            net: Some(net),
        })
    });
    closed.chain(networks).collect()
}

/// A table's row key: method, network (`name@version`) and post-processing.
type RowKey = (String, Option<String>, bool);

/// Whether the rows of a table hold more than one network, so that their rows are named.
fn several_networks(rows: &[RowKey]) -> bool {
    let mut models: Vec<&String> = rows.iter().filter_map(|r| r.1.as_ref()).collect();
    models.sort();
    models.dedup();
    models.len() > 1
}

/// The label of a row: `lpsp + post`; a network's rows are `pargcn` when the table has one
/// network and `name@version` when it compares several.
fn row_label(method: &str, model: Option<&str>, postprocess: bool, several: bool) -> String {
    let name = match model {
        Some(m) if several => m,
        _ => method,
    };
    if postprocess {
        format!("{name} + post")
    } else {
        name.to_string()
    }
}

/// A case file, validated, with the radius to use (`--radius`, else the request's, else
/// 0.2·√(264/m)) and its name for the tables.
/// Also `pargcn train --valid-cases`'s reader.
pub(crate) struct Case {
    pub(crate) request: Request,
    pub(crate) cloud: Cloud,
    pub(crate) radius: f64,
    pub(crate) set: String,
}

impl Case {
    pub(crate) fn load(path: &PathBuf, radius: Option<f64>) -> Result<Case, String> {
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
            .unwrap_or_else(|| default_radius(cloud.len()));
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
    let specs: Vec<Option<&str>> = if args.no_network {
        vec![]
    } else if args.model.is_empty() {
        vec![None]
    } else {
        args.model.iter().map(|m| Some(m.as_str())).collect()
    };
    let mut nets: Vec<&Checkpoint> = Vec::new();
    for spec in specs {
        let c = models.select(spec).map_err(|e| e.to_string())?;
        eprintln!("pargcn rows: model {}@{}", c.info.name, c.info.version);
        nets.push(c);
    }
    let nets = &nets[..];
    let total = if args.cases.is_empty() {
        (2 + args.wide as usize) * DEGREES.len() * args.clouds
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
        cells = synthetic_cells(args, nets, &progress)?;
        let r = args.radius.unwrap_or(0.2);
        let m = args.interior + 4 * (args.interior as f64).sqrt().ceil() as usize + 4;
        text += &table(
            &cells,
            "exact",
            "bezier",
            &format!(
                "Table 1 (a): exact clouds, n = {} (m = {m}), r = {r}, {} clouds per cell; mean Bézier MSE at the cloud's degree; the paper's values last",
                args.interior, args.clouds
            ),
            Some(0),
        );
        text += "\n";
        text += &table(
            &cells,
            "noisy",
            "bezier",
            &format!(
                "Table 1 (b): noisy clouds, σ = {}, otherwise as (a)",
                args.noise
            ),
            Some(1),
        );
        if args.wide {
            text += "\n";
            text += &table(
                &cells,
                "wide",
                "bezier",
                &format!(
                    "wide clouds (the training distribution of pargcn-d2@2), {} per cell, r = 0.2·√(264/m); mean Bézier MSE at the cloud's degree",
                    args.clouds
                ),
                None,
            );
        }
        let sets: &[&str] = if args.wide {
            &["exact", "noisy", "wide"]
        } else {
            &["exact", "noisy"]
        };
        for set in sets {
            text += "\n";
            text += &table(
                &cells,
                set,
                "bspline",
                &format!(
                    "{set} clouds, B-spline of bidegree (d, d), {BSPLINE_LEVELS} levels of uniform refinement, smoothing {BSPLINE_SMOOTHING:e} (the paper's row (e) fit)"
                ),
                None,
            );
        }
    } else {
        for path in &args.cases {
            let c = case_cells(path, args.radius, nets)?;
            let set = c.first().map(|c| c.set.clone()).unwrap_or_default();
            text += &table(
                &c,
                &set,
                "bezier",
                &format!("{}: Bézier MSE at degree (d, d)", path.display()),
                None,
            );
            text += "\n";
            text += &table(
                &c,
                &set,
                "bspline",
                &format!(
                    "{}: B-spline of bidegree (d, d), {BSPLINE_LEVELS} levels, smoothing {BSPLINE_SMOOTHING:e}",
                    path.display()
                ),
                None,
            );
            text += "\n";
            cells.extend(c);
            progress.inc(1);
        }
        text += &paper_table();
    }
    if !nets.is_empty() {
        text += "\n";
        text += &best_against_lpsp(&cells);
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
            corrected = correction_cells(args, None, nets)?;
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
                let c = correction_cells(args, Some(path), nets)?;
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

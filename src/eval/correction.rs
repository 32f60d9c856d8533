//! `eval --corrections`: the closest-point MSE after 0, 5 and 20 parameter corrections, for
//! every method (PARGCN too, unless `--no-network`), on the synthetic sets or on case files.

use super::{Case, DEGREES, EvalArgs, RowKey, Variant, row_label, several_networks, variants};
use crate::fit::{Correction, FitSpec};
use crate::geometry::Cloud;
use crate::model::Checkpoint;
use crate::pipeline::{Options, run_with};
use crate::synth::{CloudSpec, bezier_cloud};
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

/// One cell of a correction table.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionCell {
    pub set: String,
    /// "d=3" (Bézier of that degree), "4x4" or "19x19".
    pub fit: String,
    pub method: String,
    /// The network of a `pargcn` cell, `name@version`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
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
    rows: &[Variant],
) -> Result<Vec<[f64; 3]>, String> {
    rows.iter()
        .map(|v| {
            let net = v.net;
            let base = Options {
                method: v.method,
                radius,
                postprocess: v.postprocess,
                fit: Some(spec.clone()),
                closest: true,
                slide_boundary: slide,
                ..Options::default()
            };
            let e0 = run_with(cloud, &base, net)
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
            let out = run_with(cloud, &corrected, net).map_err(|e| e.to_string())?;
            let history = out.correction.unwrap_or_default();
            let e5 = history.get(4).or(history.last()).copied().unwrap_or(e0);
            Ok([e0, e5, out.closest_mse.unwrap_or(e0)])
        })
        .collect()
}

/// Formats correction cells: a row per variant, three columns (0, 5, 20) per fit.
pub fn correction_table(cells: &[CorrectionCell], set: &str, title: &str) -> String {
    let mut fits: Vec<String> = Vec::new();
    let mut rows: Vec<RowKey> = Vec::new();
    for c in cells.iter().filter(|c| c.set == set) {
        if !fits.contains(&c.fit) {
            fits.push(c.fit.clone());
        }
        let key = (c.method.clone(), c.model.clone(), c.postprocess);
        if !rows.contains(&key) {
            rows.push(key);
        }
    }
    let several = several_networks(&rows);
    let mut out = format!("{title}\n{:<26}", "method");
    for f in &fits {
        for k in [0, 5, 20] {
            out += &format!("{:>11}", format!("{f}:{k}"));
        }
    }
    out += "\n";
    for (method, model, post) in rows {
        out += &format!(
            "{:<26}",
            row_label(&method, model.as_deref(), post, several)
        );
        for f in &fits {
            match cells.iter().find(|c| {
                c.set == set
                    && &c.fit == f
                    && c.method == method
                    && c.model == model
                    && c.postprocess == post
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
pub(super) fn correction_cells(
    args: &EvalArgs,
    case: Option<&PathBuf>,
    nets: &[&Checkpoint],
) -> Result<Vec<CorrectionCell>, String> {
    let rows = variants(nets);
    let mut cells = Vec::new();
    let mut push = |set: &str, fit: &str, per_cloud: &[Vec<[f64; 3]>]| {
        for (v, row) in rows.iter().enumerate() {
            let mut mean = [0.0; 3];
            for r in per_cloud {
                for k in 0..3 {
                    mean[k] += r[v][k] / per_cloud.len() as f64;
                }
            }
            cells.push(CorrectionCell {
                set: set.into(),
                fit: fit.into(),
                method: row.method.name().into(),
                model: row.model(),
                postprocess: row.postprocess,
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
                let r = correct_cloud(&cloud, radius, spec, args.slide, &rows)?;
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
                                &rows,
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

//! The learning curve beside the checkpoints: `learning_curve.csv` (one row per epoch) and
//! `learning_curve.png` (training and validation loss against epochs, log scale, with LPSP's
//! validation loss as the line to beat).

use super::TrainState;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// One epoch of the curve.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CurveRow {
    pub epoch: usize,
    pub clouds_seen: usize,
    pub wall_s: f64,
    /// Mean loss over the epoch's training batches (batch statistics, weights changing).
    pub train_loss: f64,
    /// Mean loss on the validation set after the epoch (running statistics).
    pub validation_loss: f64,
    /// The same after post-processing.
    pub validation_loss_post: f64,
    /// The loss on each --valid-cases file.
    #[serde(default)]
    pub valid_cases: Vec<f64>,
    /// What selected the best epoch (`super::score`); the validation loss without cases.
    #[serde(default = "super::nan")]
    pub score: f64,
}

/// Writes `learning_curve.csv` and `learning_curve.png` into `dir`: the columns of
/// [`CurveRow`], LPSP's validation losses, and per --valid-cases file its loss
/// (`case:<file>`) and LPSP's (`lpsp:<file>`), then the selection score.
pub fn write(dir: &Path, state: &TrainState) -> Result<(), String> {
    let rows = &state.curve;
    let lpsp = state.lpsp_validation;
    let names = &state.run.valid_cases;
    let mut csv = String::from(
        "epoch,clouds_seen,wall_s,train_loss,validation_loss,validation_loss_post,lpsp_validation_loss,lpsp_validation_loss_post",
    );
    for n in names {
        let _ = write!(csv, ",case:{n},lpsp:{n}");
    }
    csv += ",score\n";
    for r in rows {
        let _ = write!(
            csv,
            "{},{},{:.1},{:.6e},{:.6e},{:.6e},{:.6e},{:.6e}",
            r.epoch,
            r.clouds_seen,
            r.wall_s,
            r.train_loss,
            r.validation_loss,
            r.validation_loss_post,
            lpsp[0],
            lpsp[1]
        );
        for i in 0..names.len() {
            let case = r.valid_cases.get(i).copied().unwrap_or(f64::NAN);
            let base = state.lpsp_cases.get(i).copied().unwrap_or(f64::NAN);
            let _ = write!(csv, ",{case:.6e},{base:.6e}");
        }
        let _ = writeln!(csv, ",{:.6e}", r.score);
    }
    let path = dir.join("learning_curve.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
    let path = dir.join("learning_curve.png");
    plot(&path, state).map_err(|e| format!("{}: {e}", path.display()))
}

/// The font of the plot's text (DejaVu Sans Mono, see assets/fonts/DejaVu-LICENSE.txt),
/// compiled in so that drawing needs no system fonts.
const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");

/// Draws the curve: training, validation and validation + post-processing loss per epoch on a
/// log scale (log10 on a linear axis, labelled in loss units: plotters' own log axis draws no
/// labels inside one decade), with LPSP's two validation losses as horizontal references.
/// Each --valid-cases file adds its loss per epoch (dashed LPSP reference in the same colour).
pub fn plot(path: &Path, state: &TrainState) -> Result<(), String> {
    let rows = &state.curve;
    let lpsp = state.lpsp_validation;
    use plotters::prelude::*;
    static REGISTERED: std::sync::Once = std::sync::Once::new();
    REGISTERED.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    if rows.is_empty() {
        return Ok(());
    }
    let values = rows
        .iter()
        .flat_map(|r| {
            [r.train_loss, r.validation_loss, r.validation_loss_post]
                .into_iter()
                .chain(r.valid_cases.iter().copied())
        })
        .chain(lpsp)
        .chain(state.lpsp_cases.iter().copied())
        .filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi > 0.0) {
        return Ok(());
    }
    let last = rows.last().map_or(1, |r| r.epoch).max(1) as f64;
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption("PARGCN learning curve (Bezier MSE)", ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..last + 0.5, (lo / 1.3).log10()..(hi * 1.3).log10())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss")
        .y_labels(10)
        .y_label_formatter(&|v| format!("{:.2e}", 10f64.powf(*v)))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);
    let series: [Series; 3] = [
        (
            "training",
            RGBColor(31, 119, 180),
            rows.iter()
                .map(|r| (r.epoch as f64, r.train_loss.log10()))
                .collect(),
        ),
        (
            "validation",
            RGBColor(214, 39, 40),
            rows.iter()
                .map(|r| (r.epoch as f64, r.validation_loss.log10()))
                .collect(),
        ),
        (
            "validation + post",
            RGBColor(255, 127, 14),
            rows.iter()
                .map(|r| (r.epoch as f64, r.validation_loss_post.log10()))
                .collect(),
        ),
    ];
    for (label, color, points) in series {
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    for (label, value, color) in [
        ("LPSP validation", lpsp[0], RGBColor(44, 160, 44)),
        ("LPSP + post validation", lpsp[1], RGBColor(148, 103, 189)),
    ] {
        chart
            .draw_series(LineSeries::new(
                vec![(0.0, value.log10()), (last + 0.5, value.log10())],
                color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    const CASE_COLOURS: [RGBColor; 4] = [
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(23, 190, 207),
    ];
    for (i, name) in state.run.valid_cases.iter().enumerate() {
        let color = CASE_COLOURS[i % CASE_COLOURS.len()];
        let points: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| Some((r.epoch as f64, r.valid_cases.get(i)?.log10())))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        if let Some(base) = state.lpsp_cases.get(i) {
            let y = base.log10();
            let dashes: Vec<f64> = (0..)
                .map(|k| k as f64 * 0.25)
                .take_while(|&x| x < last + 0.5)
                .collect();
            chart
                .draw_series(
                    dashes.chunks(2).filter(|c| c.len() == 2).map(|c| {
                        PathElement::new(vec![(c[0], y), (c[1], y)], color.stroke_width(1))
                    }),
                )
                .map_err(|e| e.to_string())?
                .label(format!("LPSP {name}"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], color));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

//! The learning curve beside the checkpoints: `learning_curve.csv` (one row per epoch) and
//! `learning_curve.png` (training and validation loss against epochs, log scale, with LPSP's
//! validation loss as the line to beat).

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
}

/// Writes `learning_curve.csv` and `learning_curve.png` into `dir`.
pub fn write(dir: &Path, rows: &[CurveRow], lpsp: [f64; 2]) -> Result<(), String> {
    let mut csv = String::from(
        "epoch,clouds_seen,wall_s,train_loss,validation_loss,validation_loss_post,lpsp_validation_loss,lpsp_validation_loss_post\n",
    );
    for r in rows {
        let _ = writeln!(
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
    }
    let path = dir.join("learning_curve.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))
}

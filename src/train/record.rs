//! What a training run leaves on disk, and how it picks up again: the metadata of each
//! checkpoint (model.json's `train` and `metrics` blocks), the per-epoch and best checkpoints,
//! Adam's state and `state.json`, written atomically, and `--resume`.

use super::{TrainArgs, TrainState, curve, io_error};
use crate::model::checkpoint::{self, ModelInfo};
use crate::model::{Pargcn, PargcnConfig};
use burn::optim::{AdamConfig, ModuleOptimizer, OptimizerRecord};
use burn::tensor::{Bytes, Device};
use std::path::Path;

pub(super) fn model_info(
    args: &TrainArgs,
    state: &TrainState,
    epoch: usize,
    kind: &str,
) -> ModelInfo {
    let row = state.curve.iter().find(|r| r.epoch == epoch);
    ModelInfo {
        train: serde_json::json!({
            "trained": true,
            "checkpoint": kind,
            "data": {
                "surfaces": surfaces(args),
                "interior": args.run.interior,
                "interior_max": args.run.interior_max,
                "boundary": if args.run.edge_spread > 1.0 {
                    serde_json::json!(format!("ceil(sqrt n)·f per edge + 4 corners, f log-uniform in [1/{0}, {0}]", args.run.edge_spread))
                } else {
                    serde_json::json!(4 * (args.run.interior as f64).sqrt().ceil() as usize + 4)
                },
                "radius": args.run.radius,
                "radius_rule": if args.run.radius_scaled { "radius·sqrt(264/m)" } else { "fixed" },
                "noise": args.run.noise,
                "noise_max": args.run.noise_max,
                "exact_share": args.run.exact_share,
                "sampling": args.run.sampling,
                "holes": args.run.holes,
                "mixture": args.mixture().describe(),
                "valid_cases": state.run.valid_cases,
                "valid_case_degree": (!args.valid_cases.is_empty()).then_some(args.run.valid_case_degree),
                "train_clouds": args.run.train,
                "validation_clouds": args.run.valid,
                "train_seeds": format!("{}·2^32 + t, t < {}", args.run.seed, args.run.train),
                "validation_seeds": format!("{}·2^32 + 2^31 + v, v < {}", args.run.seed, args.run.valid),
            },
            "batch": args.run.batch,
            "optimizer": format!("Adam, lr {}", args.run.lr),
            // `name@version` of the starting checkpoint, never a path of this machine.
            "init": args.init.as_ref().map(|p| checkpoint_name(p)),
            // The training the starting weights had, so that the record covers the whole
            // history of a fine-tuned model.
            "init_train": args.init.as_ref().and_then(|p| {
                let text = std::fs::read_to_string(p.join("model.json")).ok()?;
                let info: ModelInfo = serde_json::from_str(&text).ok()?;
                Some(serde_json::json!({ "train": info.train, "metrics": info.metrics }))
            }),
            "epoch": epoch,
            "epochs": state.epochs_done,
            "clouds_seen": row.map_or(state.clouds_seen, |r| r.clouds_seen),
            "wall_s": row.map_or(state.wall_s, |r| r.wall_s),
            "device": "cpu (burn flex)",
        }),
        metrics: serde_json::json!({
            "train_loss": row.map(|r| r.train_loss),
            "validation_loss": row.map(|r| r.validation_loss),
            "validation_loss_post": row.map(|r| r.validation_loss_post),
            "lpsp_validation_loss": state.lpsp_validation[0],
            "lpsp_validation_loss_post": state.lpsp_validation[1],
            "valid_cases": row.map(|r| &r.valid_cases),
            "lpsp_valid_cases": &state.lpsp_cases,
            "score": row.map(|r| r.score),
            "selection": if args.valid_cases.is_empty() { "validation loss" } else { "geometric mean of PARGCN/LPSP ratios: synthetic validation set and each valid case" },
            "loss": "Bezier least-squares MSE (1/3m) sum |S(u_k) - p_k|^2 at the network's parameters",
            "learning_curve": "learning_curve.csv",
        }),
        ..ModelInfo::for_directory(
            &args.out,
            args.name.clone(),
            None,
            &args.config(),
            args.run.radius,
            args.run.prior.into(),
            args.run.prior_floor,
        )
    }
}

/// What surfaces the run trained on, in words.
fn surfaces(args: &TrainArgs) -> String {
    if args.run.degrees.is_empty() || args.run.degrees == [args.run.degree] {
        format!(
            "random Bezier of bidegree ({0}, {0}), DESIGN §3",
            args.run.degree
        )
    } else {
        format!(
            "random Bezier of bidegree (d, d), d uniform in {:?}, DESIGN §3; each fitted at its own degree",
            args.run.degrees
        )
    }
}

/// Rewrites the `train` and `metrics` blocks of the best checkpoint's model.json from
/// `state`; the record (and so its sha256) is untouched.
pub(super) fn restate_best(args: &TrainArgs, state: &TrainState) -> Result<(), String> {
    let path = args.out.join("model.json");
    let text = std::fs::read_to_string(&path).map_err(|e| io_error(&path, e))?;
    let mut info: ModelInfo = serde_json::from_str(&text).map_err(|e| io_error(&path, e))?;
    let fresh = model_info(args, state, state.best_epoch, "best");
    info.train = fresh.train;
    info.metrics = fresh.metrics;
    let text = serde_json::to_string_pretty(&info).map_err(|e| e.to_string())?;
    write_atomic(&path, (text + "\n").as_bytes())
}

pub(super) fn save_epoch(
    args: &TrainArgs,
    config: &PargcnConfig,
    model: &Pargcn,
    optimizer: &ModuleOptimizer,
    state: &TrainState,
    best: bool,
) -> Result<(), String> {
    let out = &args.out;
    let epoch = state.epochs_done;
    let dir = out.join("epochs").join(format!("{epoch:04}"));
    checkpoint::save(&dir, model, config, model_info(args, state, epoch, "epoch"))
        .map_err(|e| e.to_string())?;
    if best {
        checkpoint::save(out, model, config, model_info(args, state, epoch, "best"))
            .map_err(|e| e.to_string())?;
    }
    let path = out.join("optimizer.bpk");
    let bytes = optimizer
        .to_record()
        .into_bytes()
        .map_err(|e| io_error(&path, e))?;
    write_atomic(&path, &bytes)?;
    let path = out.join("state.json");
    let text = serde_json::to_string_pretty(state).map_err(|e| e.to_string())?;
    write_atomic(&path, text.as_bytes())?;
    curve::write(out, state)
}

/// Writes through a temporary file and a rename, so an interrupted run never leaves half a
/// state behind.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| io_error(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_error(path, e))
}

pub(super) fn resume(
    args: &TrainArgs,
    device: &Device,
) -> Result<(Pargcn, ModuleOptimizer, TrainState), String> {
    let out = &args.out;
    let path = out.join("state.json");
    let text =
        std::fs::read_to_string(&path).map_err(|e| format!("--resume: {}", io_error(&path, e)))?;
    let mut state: TrainState =
        serde_json::from_str(&text).map_err(|e| format!("--resume: {}", io_error(&path, e)))?;
    if args.settings() != state.run {
        return Err(format!(
            "--resume: {} was started with other settings ({:?}); only --epochs may change",
            out.display(),
            state.run
        ));
    }
    let dir = out.join("epochs").join(format!("{:04}", state.epochs_done));
    let (_, model) = checkpoint::load_trainable(&dir, device).map_err(|e| e.to_string())?;
    let path = out.join("optimizer.bpk");
    let bytes = std::fs::read(&path).map_err(|e| io_error(&path, e))?;
    let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(|e| io_error(&path, e))?;
    let optimizer = AdamConfig::new().init().load_record(record);
    state.epochs = args.epochs;
    tracing::info!(
        epochs_done = state.epochs_done,
        "resuming from {}",
        dir.display()
    );
    Ok((model, optimizer, state))
}

/// `name@version` of the checkpoint in `dir` (from its model.json), else the directory's last
/// two components: provenance that names no path of the machine it ran on.
fn checkpoint_name(dir: &Path) -> String {
    let from_json = std::fs::read_to_string(dir.join("model.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<ModelInfo>(&t).ok())
        .map(|info| format!("{}@{}", info.name, info.version));
    from_json.unwrap_or_else(|| {
        let parts: Vec<String> = dir
            .components()
            .rev()
            .take(2)
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        parts.into_iter().rev().collect::<Vec<_>>().join("/")
    })
}

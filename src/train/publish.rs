//! `pargcn train --publish`: a run's best checkpoint enters a served models directory only
//! when it beats the model it would replace, on the run's own validation set, so that a
//! training job beside a server can never make the served models worse. `--promote` then
//! makes it the directory's default (see `model::registry`'s promotion rule).

use super::{TrainArgs, TrainState, io_error, validation_loss, validation_set};
use crate::model::Models;
use crate::model::checkpoint::name_and_version;
use crate::model::registry::promote;
use crate::train::data::Sample;
use std::path::Path;

/// Publishes the best checkpoint of the run in `args.out` to `target`
/// (`MODELS/<name>/<version>`) if its validation loss is below the baseline's; returns
/// whether it did.
pub(super) fn publish(
    args: &TrainArgs,
    state: &TrainState,
    validation: &[Sample],
    target: &Path,
) -> Result<bool, String> {
    let ((Some(name), Some(version)), Some(models_dir)) = (
        name_and_version(target),
        target.parent().and_then(Path::parent),
    ) else {
        return Err(format!(
            "--publish {}: name a version directory, MODELS/<name>/<version>",
            target.display()
        ));
    };
    if state.best_epoch == 0 {
        return Err("--publish: the run has no trained epoch to publish".into());
    }
    let device = crate::model::inference_device();
    let (models, _) = Models::with_embedded(Some(models_dir), &device);
    let baseline = models
        .select(args.against.as_deref())
        .map_err(|e| format!("--against: {e}"))?;
    let baseline_name = format!("{}@{}", baseline.info.name, baseline.info.version);
    // The baseline on the same clouds, with its own prior's logits.
    let own = (args.run.prior.into(), args.run.prior_floor);
    let theirs = (baseline.info.prior, baseline.info.prior_floor);
    let baseline_loss = if own == theirs {
        validation_loss(&baseline.model, validation)[0]
    } else {
        validation_loss(&baseline.model, &validation_set(args, theirs)?)[0]
    };
    let spec = format!("{name}@{version}");
    if !(state.best_validation < baseline_loss) {
        tracing::warn!(
            validation = state.best_validation,
            baseline = baseline_loss,
            "not published: {spec} does not beat {baseline_name}"
        );
        say(format!(
            "not published: validation loss {:.4e} does not beat {baseline_name}'s {:.4e}",
            state.best_validation, baseline_loss
        ));
        return Ok(false);
    }
    // Written beside the target under a dot-name (which the registry skips), then renamed:
    // a reloading server sees the whole checkpoint or none of it.
    let staging = target.with_file_name(format!(".{version}.publishing"));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| io_error(&staging, e))?;
    for file in ["model.mpk", "learning_curve.csv", "learning_curve.png"] {
        let from = args.out.join(file);
        if from.is_file() {
            std::fs::copy(&from, staging.join(file)).map_err(|e| io_error(&from, e))?;
        }
    }
    let path = args.out.join("model.json");
    let text = std::fs::read_to_string(&path).map_err(|e| io_error(&path, e))?;
    let mut info: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| io_error(&path, e))?;
    info["name"] = name.clone().into();
    info["version"] = version.clone().into();
    info["train"]["published"] = serde_json::json!({
        "validation_loss": state.best_validation,
        "beat": baseline_name,
        "its_validation_loss": baseline_loss,
    });
    let text = serde_json::to_string_pretty(&info).map_err(|e| e.to_string())?;
    std::fs::write(staging.join("model.json"), text + "\n").map_err(|e| io_error(&staging, e))?;
    std::fs::rename(&staging, target).map_err(|e| io_error(target, e))?;
    say(format!(
        "published {spec}: validation loss {:.4e} beats {baseline_name}'s {:.4e}",
        state.best_validation, baseline_loss
    ));
    if args.promote {
        promote(models_dir, &spec, &device)?;
        say(format!(
            "{spec} is the default model of {}",
            models_dir.display()
        ));
    }
    Ok(true)
}

/// One line on stderr in one write. `eprintln!` writes its pieces one by one to the unbuffered
/// stderr, so beside the training summary on stdout (one write per line) a reader of both
/// streams (`docker-compose run`, `2>&1 | grep`) saw "published " land before another line and
/// the rest of it after, and scripts that look for `^published` missed it.
fn say(line: String) {
    use std::io::Write;
    let _ = std::io::stderr().write_all(format!("{line}\n").as_bytes());
}

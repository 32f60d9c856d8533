//! `pargcn train`: unsupervised training of the PARGCN network (DESIGN §3, paper §3.3).
//!
//! Each step: a batch of synthetic clouds (made on a worker thread, [`data`]) as one
//! disjoint graph → the network's λ on the autodiff device → per cloud, the Bézier MSE at
//! the parameters λ gives and its exact gradient ∂L/∂λ in f64 ([`loss`]) → the surrogate
//! Σ λ·g (g detached) backpropagated into the network's parameters → Adam.
//!
//! The output directory is one registry entry, `models/<name>/<version>/`:
//!
//! ```text
//! model.mpk, model.json        the best epoch by validation loss, or with --valid-cases by
//!                              the PARGCN/LPSP score (what the registry serves)
//! epochs/NNNN/model.{mpk,json} every epoch's checkpoint
//! optimizer.bpk, state.json    the last epoch's Adam state and the run's progress (--resume)
//! learning_curve.csv, .png     one row per epoch
//! ```
//!
//! Resuming reloads the last epoch's model (with its parameter ids, which Adam's state refers
//! to), the optimizer state and the progress, and continues with the next epoch; the batch
//! order of an epoch depends only on the seed and the epoch, so a resumed run follows the same
//! path as an uninterrupted one.

pub mod curve;
pub mod data;
pub mod loss;
mod publish;
pub mod record;

use crate::geometry::{Weights, postprocess};
use crate::model::checkpoint;
use crate::model::inference::to_f64;
use crate::model::{Pargcn, PargcnConfig, Prior};
use crate::synth::{DensityKind, Mixture};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use curve::CurveRow;
use data::{Batch, RadiusRule, Sample, epoch_order, for_each_batch, train_seed, validation_seed};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use record::{restate_best, resume, save_epoch};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `pargcn train`'s command line. What defines the run is copied into [`RunSettings`], the
/// part of `state.json` that `--resume` checks; the flags (`--resume`, `--quiet`, `--epochs`,
/// the paths) are not part of it.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct TrainArgs {
    /// What defines the run (recorded, and checked on --resume).
    #[command(flatten)]
    pub run: RunSettings,
    /// Epochs to reach (with --resume: in all, counting those already done).
    #[arg(long, default_value_t = 10)]
    pub epochs: usize,
    /// The checkpoint directory, `models/<name>/<version>`.
    #[arg(long)]
    pub out: PathBuf,
    /// Model name in model.json (default: the directory's parent's name).
    #[arg(long)]
    pub name: Option<String>,
    /// Start from the weights of this checkpoint directory (a fresh optimizer; to fine-tune,
    /// e.g. at a lower --lr) instead of a new initialization.
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Continue the run in --out where it stopped (a directory without one starts afresh).
    #[arg(long)]
    pub resume: bool,
    /// When the run ends, copy its best checkpoint to this version directory of a models
    /// directory (`MODELS/<name>/<version>`), but only if its validation loss beats the
    /// model it would replace (--against, else that directory's default) on this run's
    /// validation set. Nothing is written otherwise, so a served directory only ever gains
    /// versions that won.
    #[arg(long)]
    pub publish: Option<PathBuf>,
    /// With --publish: the model to beat (`name@version`, in the models directory or embedded).
    #[arg(long, requires = "publish")]
    pub against: Option<String>,
    /// With --publish: also make the published version the models directory's default
    /// (its DEFAULT file; a server serving the directory reloads it).
    #[arg(long, requires = "publish")]
    pub promote: bool,
    /// Case files (request JSON with a boundary) scored every epoch beside the synthetic
    /// validation set. With them the best epoch is the one with the lowest geometric mean
    /// of PARGCN/LPSP loss ratios over the synthetic set and each file.
    #[arg(long, num_args = 1..)]
    pub valid_cases: Vec<PathBuf>,
    /// No progress bar (logs only).
    #[arg(long)]
    pub quiet: bool,
}

/// `--sampling`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SamplingArg {
    Uniform,
    Clusters,
    Stripes,
    Gradient,
}

impl From<SamplingArg> for DensityKind {
    fn from(s: SamplingArg) -> DensityKind {
        match s {
            SamplingArg::Uniform => DensityKind::Uniform,
            SamplingArg::Clusters => DensityKind::Clusters,
            SamplingArg::Stripes => DensityKind::Stripes,
            SamplingArg::Gradient => DensityKind::Gradient,
        }
    }
}

/// The settings that define a training run (its data, network and optimizer): recorded in
/// `state.json`, and on `--resume` required to equal the command line's. Fields added after
/// the first version default to the paper's distribution, so earlier state files resume.
#[derive(clap::Args, Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunSettings {
    /// Degree d of the network (K = 2d + 1), and of the training surfaces and the loss's
    /// Bézier fit unless --degrees says otherwise.
    #[arg(long, default_value_t = 2)]
    pub degree: usize,
    /// Degrees of the training surfaces, one drawn per cloud (comma-separated); each cloud's
    /// loss fits a Bézier patch of its own degree. Default: --degree.
    #[arg(long, value_delimiter = ',', num_args = 1..)]
    #[serde(default)]
    pub degrees: Vec<usize>,
    /// Interior points per cloud (with --interior-max, the smallest).
    #[arg(long, default_value_t = 200)]
    pub interior: usize,
    /// Largest number of interior points: n is log-uniform in [--interior, --interior-max].
    #[arg(long)]
    #[serde(default)]
    pub interior_max: Option<usize>,
    /// Radius of the radius graph (with --radius-scaled, at m = 264).
    #[arg(long, default_value_t = 0.2)]
    pub radius: f64,
    /// Scale the radius with the cloud's size, r = --radius·√(264/m): the server's default.
    #[arg(long)]
    #[serde(default)]
    pub radius_scaled: bool,
    /// Noise σ added to the training and validation clouds (with --noise-max, the smallest).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Largest σ: σ is in [--noise, --noise-max], log-uniform when --noise > 0.
    #[arg(long)]
    #[serde(default)]
    pub noise_max: Option<f64>,
    /// Share of exact clouds (σ = 0) beside the noisy ones.
    #[arg(long, default_value_t = 0.0)]
    #[serde(default)]
    pub exact_share: f64,
    /// Densities of the interior parameters, one drawn per cloud (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', num_args = 1.., default_values_t = [SamplingArg::Uniform])]
    #[serde(default = "uniform_sampling")]
    pub sampling: Vec<SamplingArg>,
    /// Boundary points per edge vary: ⌈√n⌉·f, f log-uniform in [1/S, S] (1: the paper's).
    #[arg(long, default_value_t = 1.0)]
    #[serde(default = "one")]
    pub edge_spread: f64,
    /// Up to this many holes per cloud (discs left empty inside the parameter square).
    #[arg(long, default_value_t = 0)]
    #[serde(default)]
    pub holes: usize,
    /// Training clouds per epoch.
    #[arg(long, default_value_t = 1000)]
    pub train: usize,
    /// Validation clouds (other seeds, the same at every epoch).
    #[arg(long, default_value_t = 100)]
    pub valid: usize,
    /// Clouds per optimizer step, batched as one disjoint graph.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Adam's learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Seed of the data, the initialization and the batch order.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Width of the convolutions and of the MLP (64 in the paper).
    #[arg(long, default_value_t = 64)]
    pub hidden: usize,
    /// Logits added before the softmax: `none` (the paper's network) or `lpsp` (a learned
    /// correction of LPSP's weights, starting from them; see `model::Prior`).
    #[arg(long, value_enum, default_value_t = PriorArg::None)]
    #[serde(default = "no_prior")]
    pub prior: PriorArg,
    /// The LPSP prior's weight floor ε in ln(λ_lpsp + ε).
    #[arg(long, default_value_t = crate::model::pargcn::PRIOR_FLOOR)]
    #[serde(default = "default_floor")]
    pub prior_floor: f64,
    /// Degree of the Bézier fit the case files are scored with.
    #[arg(long, default_value_t = 3)]
    #[serde(default = "three")]
    pub valid_case_degree: usize,
    /// The file names (not paths) of --valid-cases, filled in by [`TrainArgs::settings`].
    #[arg(skip)]
    #[serde(default)]
    pub valid_cases: Vec<String>,
}

fn uniform_sampling() -> Vec<SamplingArg> {
    vec![SamplingArg::Uniform]
}

fn one() -> f64 {
    1.0
}

fn three() -> usize {
    3
}

fn no_prior() -> PriorArg {
    PriorArg::None
}

fn default_floor() -> f64 {
    crate::model::pargcn::PRIOR_FLOOR
}

/// `--prior`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PriorArg {
    None,
    Lpsp,
}

impl From<PriorArg> for Prior {
    fn from(p: PriorArg) -> Prior {
        match p {
            PriorArg::None => Prior::None,
            PriorArg::Lpsp => Prior::Lpsp,
        }
    }
}

/// `state.json`: where a run stands, for --resume and for model.json's `train` block.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainState {
    /// `args` in the state files of earlier versions, which also held the flags.
    #[serde(alias = "args")]
    pub run: RunSettings,
    /// The epochs asked for, in all.
    #[serde(default)]
    pub epochs: usize,
    /// Epochs completed.
    pub epochs_done: usize,
    pub clouds_seen: usize,
    pub wall_s: f64,
    pub best_epoch: usize,
    pub best_validation: f64,
    /// LPSP's validation loss (with and without post-processing), for comparison.
    pub lpsp_validation: [f64; 2],
    /// LPSP's loss on each --valid-cases file.
    #[serde(default)]
    pub lpsp_cases: Vec<f64>,
    /// The selection score of the best epoch (see [`score`]); absent in earlier state files,
    /// whose score was the validation loss.
    #[serde(default = "nan")]
    pub best_score: f64,
    pub curve: Vec<CurveRow>,
}

fn nan() -> f64 {
    f64::NAN
}

/// What selects the best epoch: the validation loss alone, or with case files the geometric
/// mean of the PARGCN/LPSP ratios over the synthetic set and each file (ratios, so that a
/// real cloud with MSEs a hundred times the synthetic ones weighs the same).
pub fn score(validation: f64, lpsp: f64, cases: &[f64], lpsp_cases: &[f64]) -> f64 {
    if cases.is_empty() {
        return validation;
    }
    let logs: Vec<f64> = std::iter::once(validation / lpsp)
        .chain(cases.iter().zip(lpsp_cases).map(|(c, l)| c / l))
        .map(f64::ln)
        .collect();
    (logs.iter().sum::<f64>() / logs.len() as f64).exp()
}

impl TrainArgs {
    /// The distribution of the run's training and validation clouds.
    pub fn mixture(&self) -> Mixture {
        Mixture {
            degrees: if self.run.degrees.is_empty() {
                vec![self.run.degree]
            } else {
                self.run.degrees.clone()
            },
            interior: [
                self.run.interior,
                self.run.interior_max.unwrap_or(self.run.interior),
            ],
            noise: [self.run.noise, self.run.noise_max.unwrap_or(self.run.noise)],
            exact_share: self.run.exact_share,
            densities: self.run.sampling.iter().map(|&s| s.into()).collect(),
            edge_spread: self.run.edge_spread,
            holes: self.run.holes,
        }
    }

    fn radius_rule(&self) -> RadiusRule {
        RadiusRule {
            base: self.run.radius,
            scaled: self.run.radius_scaled,
        }
    }

    fn config(&self) -> PargcnConfig {
        PargcnConfig::new()
            .with_degree(self.run.degree)
            .with_hidden(self.run.hidden)
    }

    fn check(&self) -> Result<(), String> {
        let fail = |flag: &str, why: &str| Err(format!("--{flag} {why}"));
        if !(1..=10).contains(&self.run.degree) {
            return fail("degree", "must be in 1..=10");
        }
        if self.run.degrees.iter().any(|d| !(1..=10).contains(d)) {
            return fail("degrees", "must each be in 1..=10");
        }
        if !(1..=10).contains(&self.run.valid_case_degree) {
            return fail("valid-case-degree", "must be in 1..=10");
        }
        if self.run.interior < 4 {
            return fail("interior", "must be at least 4");
        }
        if self.run.interior_max.is_some_and(|n| n < self.run.interior) {
            return fail("interior-max", "must be at least --interior");
        }
        if self
            .run
            .noise_max
            .is_some_and(|s| !(s.is_finite() && s >= self.run.noise))
        {
            return fail("noise-max", "must be a number at least --noise");
        }
        if !(0.0..=1.0).contains(&self.run.exact_share) {
            return fail("exact-share", "must be in [0, 1]");
        }
        if !(self.run.edge_spread.is_finite() && self.run.edge_spread >= 1.0) {
            return fail("edge-spread", "must be at least 1");
        }
        if self.run.holes > 5 {
            return fail("holes", "must be at most 5");
        }
        if !(self.run.radius.is_finite() && self.run.radius > 0.0) {
            return fail("radius", "must be positive");
        }
        if !(self.run.noise.is_finite() && self.run.noise >= 0.0) {
            return fail("noise", "must be non-negative");
        }
        if self.run.train == 0 || self.run.valid == 0 || self.run.batch == 0 || self.run.hidden == 0
        {
            return fail("train/--valid/--batch/--hidden", "must all be positive");
        }
        if !(self.run.lr.is_finite() && self.run.lr > 0.0) {
            return fail("lr", "must be positive");
        }
        Ok(())
    }

    /// What defines the run: all but the epoch target, the paths and the flags.
    pub fn settings(&self) -> RunSettings {
        RunSettings {
            valid_cases: self
                .valid_cases
                .iter()
                .map(|p| {
                    p.file_name()
                        .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
                })
                .collect(),
            ..self.run.clone()
        }
    }
}

/// Runs `pargcn train`.
pub fn main(args: &TrainArgs) -> Result<(), String> {
    if let Some(target) = &args.publish
        && target.join("model.json").exists()
    {
        return Err(format!(
            "--publish {}: a checkpoint is already there; name a new version",
            target.display()
        ));
    }
    let state = train(args)?;
    println!(
        "best epoch {} of {}: validation loss {:.4e} (LPSP {:.4e}, LPSP + post {:.4e}); {} clouds in {:.0} s; checkpoint in {}",
        state.best_epoch,
        state.epochs_done,
        state.best_validation,
        state.lpsp_validation[0],
        state.lpsp_validation[1],
        state.clouds_seen,
        state.wall_s,
        args.out.display()
    );
    Ok(())
}

fn io_error(path: &Path, e: impl std::fmt::Display) -> String {
    format!("{}: {e}", path.display())
}

/// Trains as `args` says and returns the final state (also written to `state.json`).
pub fn train(args: &TrainArgs) -> Result<TrainState, String> {
    args.check()?;
    let device = Device::flex().autodiff();
    let config = args.config();
    let mixture = args.mixture();
    let out = &args.out;
    std::fs::create_dir_all(out).map_err(|e| io_error(out, e))?;

    tracing::info!(clouds = args.run.valid, "generating the validation set");
    let validation = validation_set(args, (args.run.prior.into(), args.run.prior_floor))?;
    let cases = case_set(args, (args.run.prior.into(), args.run.prior_floor))?;

    let resumable = out.join("state.json").is_file();
    if args.resume && !resumable {
        tracing::info!("--resume: {} holds no run yet; starting one", out.display());
    }
    let (mut model, mut optimizer, mut state) = if args.resume && resumable {
        let (model, optimizer, mut state) = resume(args, &device)?;
        if state.best_score.is_nan() {
            state.best_score = state.best_validation;
        }
        (model, optimizer, state)
    } else {
        // burn draws initial weights from its global RNG; seed it for a reproducible run.
        device.seed(args.run.seed);
        let lpsp = lpsp_validation(&validation);
        let lpsp_cases: Vec<f64> = cases
            .iter()
            .map(|c| lpsp_validation(std::slice::from_ref(c))[0])
            .collect();
        tracing::info!(
            lpsp = lpsp[0],
            lpsp_post = lpsp[1],
            ?lpsp_cases,
            "LPSP on the validation set (and the case files)"
        );
        let state = TrainState {
            run: args.settings(),
            epochs: args.epochs,
            epochs_done: 0,
            clouds_seen: 0,
            wall_s: 0.0,
            best_epoch: 0,
            best_validation: f64::INFINITY,
            lpsp_validation: lpsp,
            lpsp_cases,
            best_score: f64::INFINITY,
            curve: Vec::new(),
        };
        let model = match (&args.init, Prior::from(args.run.prior)) {
            (Some(dir), prior) => {
                let (info, model) =
                    checkpoint::load_trainable(dir, &device).map_err(|e| e.to_string())?;
                if info.prior != prior
                    || info.prior_floor != args.run.prior_floor
                    || info.degree != args.run.degree
                    || info.hidden != args.run.hidden
                {
                    return Err(format!(
                        "--init {}: its network (degree {}, hidden {}, prior {:?}, floor {}) differs from this run's",
                        dir.display(),
                        info.degree,
                        info.hidden,
                        info.prior,
                        info.prior_floor
                    ));
                }
                model
            }
            (None, Prior::None) => config.init(&device),
            (None, Prior::Lpsp) => config.init(&device).with_zero_output(),
        };
        let [v, vp] = validation_loss(&model.valid(), &validation);
        tracing::info!(
            validation = v,
            validation_post = vp,
            "the initial network on the validation set"
        );
        (model, AdamConfig::new().init(), state)
    };

    let steps_per_epoch = args.run.train.div_ceil(args.run.batch);
    let remaining = args.epochs.saturating_sub(state.epochs_done);
    let progress = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new((remaining * steps_per_epoch) as u64)
    };
    progress.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps, eta {eta} | {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );

    for epoch in state.epochs_done + 1..=args.epochs {
        let started = Instant::now();
        let seeds: Vec<u64> = epoch_order(args.run.train, args.run.seed, epoch)
            .into_iter()
            .map(|t| train_seed(args.run.seed, t))
            .collect();
        let (mut loss_sum, mut clouds, mut failed) = (0.0, 0usize, 0usize);
        let skipped = for_each_batch(
            &mixture,
            args.radius_rule(),
            (args.run.prior.into(), args.run.prior_floor),
            &seeds,
            args.run.batch,
            |batch| {
                let step = train_step(&model, &batch, &device);
                failed += step.failed;
                if let Some(grads) = step.grads {
                    model = optimizer.step(args.run.lr, model.clone(), grads);
                    loss_sum += step.loss_sum;
                    clouds += batch.samples.len() - step.failed;
                }
                progress.inc(1);
                let rate = (clouds + failed) as f64 / started.elapsed().as_secs_f64();
                progress.set_message(format!(
                    "epoch {epoch}/{} loss {:.3e}, {rate:.1} clouds/s",
                    args.epochs,
                    loss_sum / clouds.max(1) as f64
                ));
                Ok::<(), String>(())
            },
        )?;
        let train_loss = loss_sum / clouds.max(1) as f64;
        let inference = model.valid();
        let [val, val_post] = validation_loss(&inference, &validation);
        let case_losses: Vec<f64> = cases
            .iter()
            .map(|c| validation_loss(&inference, std::slice::from_ref(c))[0])
            .collect();
        let score = score(
            val,
            state.lpsp_validation[0],
            &case_losses,
            &state.lpsp_cases,
        );
        state.epochs_done = epoch;
        state.clouds_seen += clouds;
        state.wall_s += started.elapsed().as_secs_f64();
        let row = CurveRow {
            epoch,
            clouds_seen: state.clouds_seen,
            wall_s: state.wall_s,
            train_loss,
            validation_loss: val,
            validation_loss_post: val_post,
            valid_cases: case_losses.clone(),
            score,
        };
        tracing::info!(
            epoch,
            train_loss,
            validation = val,
            validation_post = val_post,
            ?case_losses,
            score,
            skipped = skipped + failed,
            seconds = started.elapsed().as_secs_f64(),
            "epoch done"
        );
        state.curve.push(row);
        let improved = score < state.best_score;
        if improved {
            state.best_score = score;
            state.best_validation = val;
            state.best_epoch = epoch;
        }
        save_epoch(args, &config, &model, &optimizer, &state, improved)?;
    }
    progress.finish_and_clear();
    // Also when no epoch ran (a resume at its target): redraws the curve and restates the
    // best checkpoint's record (epochs done, clouds seen so far) with this build.
    curve::write(out, &state)?;
    if state.best_epoch > 0 {
        restate_best(args, &state)?;
    }
    if let Some(target) = &args.publish {
        publish::publish(args, &state, &validation, target)?;
    }
    Ok(state)
}

/// The run's validation clouds (the same seeds at every epoch), with `prior`'s logits.
fn validation_set(args: &TrainArgs, prior: (Prior, f64)) -> Result<Vec<Sample>, String> {
    let mixture = args.mixture();
    let validation: Vec<Sample> = (0..args.run.valid)
        .into_par_iter()
        .filter_map(|v| {
            Sample::generate(
                &mixture,
                args.radius_rule(),
                prior,
                validation_seed(args.run.seed, v),
            )
            .ok()
        })
        .collect();
    if validation.is_empty() {
        return Err("no validation cloud could be generated (radius too small?)".into());
    }
    Ok(validation)
}

/// The --valid-cases clouds, scored at --valid-case-degree, read as `pargcn eval --cases`
/// reads them (the radius is the file's, else the server's density-scaled default).
fn case_set(args: &TrainArgs, prior: (Prior, f64)) -> Result<Vec<Sample>, String> {
    args.valid_cases
        .iter()
        .map(|path| {
            let case =
                crate::eval::Case::load(path, None).map_err(|e| format!("--valid-cases: {e}"))?;
            let radius = RadiusRule {
                base: case.radius,
                scaled: false,
            };
            Sample::on_cloud(case.cloud, radius, prior, args.run.valid_case_degree)
                .map_err(|e| format!("--valid-cases {}: {e}", path.display()))
        })
        .collect()
}

/// What one optimizer step produced.
struct Step {
    grads: Option<GradientsParams>,
    /// Sum of the clouds' losses.
    loss_sum: f64,
    /// Clouds whose loss could not be computed (a singular solve or fit), left out.
    failed: usize,
}

/// Forward on the batch, exact ∂L/∂λ per cloud (mean over the batch), backward through the
/// surrogate Σ λ·g.
fn train_step(model: &Pargcn, batch: &Batch, device: &Device) -> Step {
    let (graph, features, prior) = batch.tensors(device);
    let lambda = model.forward_with_prior(&graph, features, prior);
    let values = to_f64(lambda.clone());
    let results: Vec<Option<loss::LossGradient>> = batch
        .samples
        .par_iter()
        .zip(&batch.ranges)
        .map(|(s, r)| {
            let lambda = values.get(r.clone())?;
            if lambda.iter().any(|x| !x.is_finite()) {
                return None;
            }
            loss::loss_and_gradient(&s.cloud, &s.graph, lambda, s.degree)
                .ok()
                .filter(|l| l.loss.is_finite() && l.gradient.iter().all(|g| g.is_finite()))
        })
        .collect();
    let ok = results.iter().filter(|r| r.is_some()).count();
    let failed = results.len() - ok;
    if ok == 0 {
        return Step {
            grads: None,
            loss_sum: 0.0,
            failed,
        };
    }
    let mut g = vec![0f32; batch.edges.len()];
    let mut loss_sum = 0.0;
    for (r, range) in results.iter().zip(&batch.ranges) {
        if let Some(r) = r {
            loss_sum += r.loss;
            for (slot, &x) in g[range.clone()].iter_mut().zip(&r.gradient) {
                *slot = (x / ok as f64) as f32;
            }
        }
    }
    let g = Tensor::<1>::from_data(TensorData::new(g, [batch.edges.len()]), device);
    let grads = (lambda * g).sum().backward();
    Step {
        grads: Some(GradientsParams::from_grads(grads, model)),
        loss_sum,
        failed,
    }
}

/// Mean validation loss of `model` (inference mode), without and with post-processing, each
/// sample fitted at its own degree.
pub fn validation_loss(model: &Pargcn, samples: &[Sample]) -> [f64; 2] {
    let device = Device::flex();
    let mut sums = [0.0; 2];
    let mut count = 0usize;
    for chunk in samples.chunks(16) {
        let batch = Batch::new(chunk.to_vec());
        let (graph, features, prior) = batch.tensors(&device);
        let values = to_f64(model.forward_with_prior(&graph, features, prior));
        for (s, r) in batch.samples.iter().zip(&batch.ranges) {
            let Some(lambda) = values.get(r.clone()) else {
                continue;
            };
            let weights = Weights::on_graph(&s.graph, lambda.to_vec());
            if let Some(l) = losses(s, &weights) {
                sums[0] += l[0];
                sums[1] += l[1];
                count += 1;
            }
        }
    }
    sums.map(|s| s / count.max(1) as f64)
}

/// LPSP's mean loss on `samples`, without and with post-processing.
fn lpsp_validation(samples: &[Sample]) -> [f64; 2] {
    let per: Vec<[f64; 2]> = samples
        .par_iter()
        .filter_map(|s| {
            let w = Weights::compute(crate::geometry::WeightMethod::Lpsp, &s.cloud, &s.graph);
            losses(s, &w)
        })
        .collect();
    let n = per.len().max(1) as f64;
    [
        per.iter().map(|l| l[0]).sum::<f64>() / n,
        per.iter().map(|l| l[1]).sum::<f64>() / n,
    ]
}

/// The Bézier MSE at the parameters of `weights`, and after post-processing them.
fn losses(s: &Sample, weights: &Weights) -> Option<[f64; 2]> {
    let degree = s.degree;
    let solver = crate::geometry::Solver::Auto;
    let params = crate::geometry::solve_params(&s.cloud, weights, solver).ok()?;
    let mut post = params.clone();
    postprocess(&s.cloud, &mut post, solver, None).ok()?;
    let spec = crate::fit::FitSpec::Bezier {
        degree: [degree, degree],
    };
    let mse = |p: &[[f64; 2]]| {
        crate::fit::fit(&s.cloud.points, p, &spec)
            .ok()
            .map(|f| f.errors(&s.cloud.points, p).0)
    };
    Some([mse(&params)?, mse(&post)?])
}

//! Checkpoints (DESIGN §4): `models/<name>/<version>/model.mpk` (the burn record, in burn's
//! burnpack format) beside `model.json` (metadata). Loading checks the record's sha256 and
//! the conventions the network was trained under, and refuses any mismatch with a
//! [`CheckpointError`] that says what differs.

use super::pargcn::{Pargcn, PargcnConfig, Prior};
use burn::module::Module;
use burn::store::ModuleRecord;
use burn::tensor::{Bytes, Device};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::fmt;
use std::path::{Path, PathBuf};

/// The edge features this code computes (see [`super::edge_features`]).
pub const FEATURES: &str = "e_ij = [p_i, p_i - p_j], unit-cube frame";
/// The Laplacian this code applies (see [`super::LineGraph`]).
pub const LAPLACIAN: &str = "line-graph, W = A + A^T, L = -D^-1/2 W D^-1/2 (lambda_max = 2)";

/// `model.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelInfo {
    pub name: String,
    pub version: String,
    /// The training degree d.
    pub degree: usize,
    /// Chebyshev terms K = 2d + 1.
    pub cheb_k: usize,
    /// The radius of the training graphs.
    pub radius: f64,
    pub features: String,
    pub laplacian: String,
    pub hidden: usize,
    pub layers: usize,
    pub parameter_count: usize,
    /// Data spec, seeds, epochs, samples, wall time (free-form; null for an untrained model).
    pub train: serde_json::Value,
    /// Final training and validation loss, the learning curve's file.
    pub metrics: serde_json::Value,
    /// RFC 3339 UTC time of writing.
    pub created: String,
    /// sha256 of model.mpk, lowercase hex.
    pub sha256: String,
    /// Logits added before the softmax (`"none"`, the paper's network, when absent).
    #[serde(default)]
    pub prior: Prior,
    /// The weight floor ε of the LPSP prior, ln(λ_lpsp + ε).
    #[serde(default = "default_floor")]
    pub prior_floor: f64,
}

fn default_floor() -> f64 {
    super::pargcn::PRIOR_FLOOR
}

/// The name and version a checkpoint directory `<name>/<version>/` stands for: the names of
/// its parent and of itself.
pub fn name_and_version(dir: &Path) -> (Option<String>, Option<String>) {
    let component = |p: Option<&Path>| {
        p.and_then(|p| p.file_name())
            .map(|s| s.to_string_lossy().into_owned())
    };
    (component(dir.parent()), component(Some(dir)))
}

impl ModelInfo {
    /// Metadata for a `config` network to be saved in `dir` (`models/<name>/<version>`):
    /// name and version default to the names of the directory's parent and of the directory;
    /// `train` and `metrics` start null, and [`save`] fills in the parameter count, the time
    /// and the sha256.
    pub fn for_directory(
        dir: &Path,
        name: Option<String>,
        version: Option<String>,
        config: &PargcnConfig,
        radius: f64,
        prior: Prior,
        prior_floor: f64,
    ) -> ModelInfo {
        let (dir_name, dir_version) = name_and_version(dir);
        ModelInfo {
            name: name
                .or(dir_name)
                .unwrap_or_else(|| format!("pargcn-d{}", config.degree)),
            version: version.or(dir_version).unwrap_or_else(|| "0".into()),
            degree: config.degree,
            cheb_k: config.cheb_k(),
            radius,
            features: FEATURES.into(),
            laplacian: LAPLACIAN.into(),
            hidden: config.hidden,
            layers: config.layers,
            parameter_count: 0,
            train: serde_json::Value::Null,
            metrics: serde_json::Value::Null,
            created: String::new(),
            sha256: String::new(),
            prior,
            prior_floor,
        }
    }

    /// The network configuration these metadata describe.
    pub fn config(&self) -> PargcnConfig {
        PargcnConfig::new()
            .with_degree(self.degree)
            .with_hidden(self.hidden)
            .with_layers(self.layers)
    }
}

/// Why a checkpoint was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckpointError {
    Io {
        path: PathBuf,
        reason: String,
    },
    /// model.json is not valid metadata.
    Metadata {
        path: PathBuf,
        reason: String,
    },
    /// model.mpk does not match the sha256 in model.json.
    Corrupt {
        path: PathBuf,
        expected: String,
        actual: String,
    },
    /// A convention of model.json differs from this code's.
    Convention {
        field: &'static str,
        expected: String,
        found: String,
    },
    /// The record does not fit the network model.json describes.
    Record {
        reason: String,
    },
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointError::Io { path, reason } => write!(f, "{}: {reason}", path.display()),
            CheckpointError::Metadata { path, reason } => {
                write!(f, "{}: invalid model metadata: {reason}", path.display())
            }
            CheckpointError::Corrupt {
                path,
                expected,
                actual,
            } => write!(
                f,
                "{}: sha256 {actual} does not match model.json's {expected}; the file is corrupt or was replaced",
                path.display()
            ),
            CheckpointError::Convention {
                field,
                expected,
                found,
            } => {
                write!(
                    f,
                    "model.json: {field} is {found}, but this build expects {expected}"
                )
            }
            CheckpointError::Record { reason } => {
                write!(f, "model.mpk does not fit model.json: {reason}")
            }
        }
    }
}

impl std::error::Error for CheckpointError {}

/// A loaded, verified model in inference mode.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    pub info: ModelInfo,
    pub model: Pargcn,
    /// Where the model's tensors live; inputs must be built there.
    pub device: Device,
    /// The directory it was loaded from (`None`: compiled into the binary, or built in memory).
    pub source: Option<PathBuf>,
    /// `model` frozen for CPU inference, made on first use ([`Checkpoint::frozen`]).
    pub frozen: std::sync::OnceLock<std::sync::Arc<super::frozen::Frozen>>,
}

impl Checkpoint {
    /// The model frozen for CPU inference ([`super::frozen`]), made once.
    pub fn frozen(&self) -> &super::frozen::Frozen {
        self.frozen
            .get_or_init(|| std::sync::Arc::new(super::frozen::Frozen::new(&self.model)))
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The current UTC time as RFC 3339 (seconds), without a calendar crate.
pub fn now_rfc3339() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil-from-days (Howard Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The record bytes of `model`.
pub fn record_bytes(model: &Pargcn) -> Result<Vec<u8>, CheckpointError> {
    let bytes = model
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| CheckpointError::Record {
            reason: e.to_string(),
        })?;
    Ok(bytes.to_vec())
}

/// Writes `model` to `dir` (created if needed) as model.mpk + model.json; fills in the
/// metadata's conventions, parameter count, creation time and sha256, and returns them.
pub fn save(
    dir: &Path,
    model: &Pargcn,
    config: &PargcnConfig,
    mut info: ModelInfo,
) -> Result<ModelInfo, CheckpointError> {
    let io = |path: &Path, e: std::io::Error| CheckpointError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let bytes = record_bytes(model)?;
    info.degree = config.degree;
    info.cheb_k = config.cheb_k();
    info.hidden = config.hidden;
    info.layers = config.layers;
    info.features = FEATURES.into();
    info.laplacian = LAPLACIAN.into();
    info.parameter_count = model.parameter_count();
    info.created = now_rfc3339();
    info.sha256 = sha256_hex(&bytes);
    let mpk = dir.join("model.mpk");
    std::fs::write(&mpk, &bytes).map_err(|e| io(&mpk, e))?;
    let json = dir.join("model.json");
    let text = serde_json::to_string_pretty(&info).map_err(|e| CheckpointError::Metadata {
        path: json.clone(),
        reason: e.to_string(),
    })?;
    std::fs::write(&json, text + "\n").map_err(|e| io(&json, e))?;
    Ok(info)
}

/// Loads and verifies the checkpoint in `dir`.
pub fn load(dir: &Path, device: &Device) -> Result<Checkpoint, CheckpointError> {
    let (text, bytes, json, mpk) = read_files(dir)?;
    let mut checkpoint = from_parts(&text, bytes, device, &json, &mpk)?;
    checkpoint.source = Some(dir.to_path_buf());
    Ok(checkpoint)
}

/// Loads and verifies a checkpoint from its two files' contents (for an embedded model);
/// `json_path` and `mpk_path` only name them in errors.
pub fn from_parts(
    json: &str,
    bytes: Vec<u8>,
    device: &Device,
    json_path: &Path,
    mpk_path: &Path,
) -> Result<Checkpoint, CheckpointError> {
    let (info, model) = verified(json, bytes, device, json_path, mpk_path)?;
    Ok(Checkpoint {
        info,
        model: model.valid(),
        device: device.clone(),
        source: None,
        frozen: Default::default(),
    })
}

/// Loads and verifies the checkpoint in `dir` as it was saved, in training mode (to resume
/// training on an autodiff `device`); the parameters keep their saved ids, which the
/// optimizer's state refers to.
pub fn load_trainable(dir: &Path, device: &Device) -> Result<(ModelInfo, Pargcn), CheckpointError> {
    let (text, bytes, json, mpk) = read_files(dir)?;
    verified(&text, bytes, device, &json, &mpk)
}

/// model.json's text and model.mpk's bytes in `dir`, with their paths.
fn read_files(dir: &Path) -> Result<(String, Vec<u8>, PathBuf, PathBuf), CheckpointError> {
    let io = |path: &Path, e: std::io::Error| CheckpointError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    };
    let json = dir.join("model.json");
    let text = std::fs::read_to_string(&json).map_err(|e| io(&json, e))?;
    let mpk = dir.join("model.mpk");
    let bytes = std::fs::read(&mpk).map_err(|e| io(&mpk, e))?;
    Ok((text, bytes, json, mpk))
}

fn verified(
    json: &str,
    bytes: Vec<u8>,
    device: &Device,
    json_path: &Path,
    mpk_path: &Path,
) -> Result<(ModelInfo, Pargcn), CheckpointError> {
    let info: ModelInfo = serde_json::from_str(json).map_err(|e| CheckpointError::Metadata {
        path: json_path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let actual = sha256_hex(&bytes);
    if actual != info.sha256 {
        return Err(CheckpointError::Corrupt {
            path: mpk_path.to_path_buf(),
            expected: info.sha256.clone(),
            actual,
        });
    }
    let conventions = [
        ("features", FEATURES.to_string(), info.features.clone()),
        ("laplacian", LAPLACIAN.to_string(), info.laplacian.clone()),
        (
            "cheb_k",
            (2 * info.degree + 1).to_string(),
            info.cheb_k.to_string(),
        ),
    ];
    for (field, expected, found) in conventions {
        if expected != found {
            return Err(CheckpointError::Convention {
                field,
                expected,
                found,
            });
        }
    }
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
        CheckpointError::Record {
            reason: e.to_string(),
        }
    })?;
    let model = info
        .config()
        .init(device)
        .try_load_record(record)
        .map_err(|e| CheckpointError::Record {
            reason: e.to_string(),
        })?;
    if model.parameter_count() != info.parameter_count {
        return Err(CheckpointError::Convention {
            field: "parameter_count",
            expected: model.parameter_count().to_string(),
            found: info.parameter_count.to_string(),
        });
    }
    Ok((info, model))
}

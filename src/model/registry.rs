//! The models a process can use: the default model compiled into the binary, plus every
//! `<name>/<version>/` checkpoint under a directory, chosen per request as `name` or
//! `name@version`. [`Models::reload`] builds the next set from the directory without losing
//! what works: a checkpoint that fails to load keeps its previous good version serving.
//!
//! Promotion is explicit: a new version in the directory is served when a request names it,
//! and becomes the default only when the directory's `DEFAULT` file (or the server's
//! `--default-model`) names it. Without either, the default is the embedded model's
//! `name@version`, so that a training job writing `pargcn-d2/2` beside it changes nothing
//! until someone promotes it (`pargcn model promote`, or `pargcn train --publish --promote`).

use super::checkpoint::{Checkpoint, CheckpointError, from_parts, load, name_and_version};
use crate::error::{Error, Result};
use burn::tensor::Device;
use std::path::{Path, PathBuf};

/// The name of the default model, used when a request names none.
pub const DEFAULT_MODEL: &str = "pargcn-d2";

/// The file of a models directory that names its default model: one line, `name@version`.
pub const DEFAULT_FILE: &str = "DEFAULT";

/// Loaded, verified checkpoints.
#[derive(Debug, Clone, Default)]
pub struct Models {
    pub entries: Vec<Checkpoint>,
    /// The promoted default (`name@version` or `name`), when one is set; it names a loaded
    /// model (see [`Models::pin`]).
    pub default: Option<String>,
}

/// The shipped default model (`models/pargcn-d2/1`), compiled into the binary.
const EMBEDDED_JSON: &str = include_str!("../../models/pargcn-d2/1/model.json");
const EMBEDDED_MPK: &[u8] = include_bytes!("../../models/pargcn-d2/1/model.mpk");
/// The embedded model's name and version: its directory's (a test checks its model.json).
pub const EMBEDDED_NAME: (&str, &str) = ("pargcn-d2", "1");

/// The default model compiled into the binary, verified like any checkpoint.
pub fn embedded(device: &Device) -> std::result::Result<Checkpoint, CheckpointError> {
    from_parts(
        EMBEDDED_JSON,
        EMBEDDED_MPK.to_vec(),
        device,
        Path::new("<embedded>/model.json"),
        Path::new("<embedded>/model.mpk"),
    )
}

impl Models {
    /// The embedded default model and, if `dir` is given, every checkpoint under it (a
    /// checkpoint there with the embedded one's name and version replaces it).
    pub fn with_embedded(
        dir: Option<&Path>,
        device: &Device,
    ) -> (Models, Vec<(PathBuf, CheckpointError)>) {
        Models::reload(dir, &Models::default(), device)
    }

    /// The next set of models: the embedded default, then every checkpoint under `dir`. A
    /// checkpoint directory that fails to load is reported and, if `previous` held a model
    /// from that directory, the previous one stays in the set.
    pub fn reload(
        dir: Option<&Path>,
        previous: &Models,
        device: &Device,
    ) -> (Models, Vec<(PathBuf, CheckpointError)>) {
        let mut broken = Vec::new();
        let mut models = Models::default();
        match embedded(device) {
            Ok(c) => models.entries.push(c),
            Err(e) => broken.push((PathBuf::from("<embedded>"), e)),
        }
        if let Some(dir) = dir {
            for d in checkpoint_dirs(dir) {
                match load_in_place(&d, device) {
                    Ok(c) => models.entries.push(c),
                    Err(e) => {
                        if let Some(old) = previous
                            .entries
                            .iter()
                            .find(|c| c.source.as_deref() == Some(&d))
                        {
                            models.entries.push(old.clone());
                        }
                        broken.push((d, e));
                    }
                }
            }
            // The directory's promoted default; one that names no loaded model is reported
            // and the previous default stays.
            let file = dir.join(DEFAULT_FILE);
            if let Ok(text) = std::fs::read_to_string(&file) {
                let spec = text.lines().next().unwrap_or("").trim().to_string();
                models.default = previous.default.clone();
                if let Err(e) = models.pin(&spec, &file) {
                    broken.push((file, e));
                }
            }
        }
        // A directory's model shadows an embedded one of the same name and version.
        let on_disk: Vec<(String, String)> = models
            .entries
            .iter()
            .filter(|c| c.source.is_some())
            .map(|c| (c.info.name.clone(), c.info.version.clone()))
            .collect();
        models.entries.retain(|c| {
            c.source.is_some() || !on_disk.contains(&(c.info.name.clone(), c.info.version.clone()))
        });
        (models, broken)
    }

    /// Loads every `<dir>/<name>/<version>/model.json` checkpoint; broken ones are returned
    /// beside the good ones, so that one bad file does not hide the rest.
    pub fn load_dir(dir: &Path, device: &Device) -> (Models, Vec<(PathBuf, CheckpointError)>) {
        let mut models = Models::default();
        let mut broken = Vec::new();
        for d in checkpoint_dirs(dir) {
            match load_in_place(&d, device) {
                Ok(c) => models.entries.push(c),
                Err(e) => broken.push((d, e)),
            }
        }
        (models, broken)
    }

    /// Makes `spec` (`name@version` or `name`) the default, if it names a loaded model;
    /// otherwise the default is unchanged and the error says why (`source`: where the spec
    /// came from, for the message).
    pub fn pin(&mut self, spec: &str, source: &Path) -> std::result::Result<(), CheckpointError> {
        match self.select(Some(spec)) {
            Ok(_) => {
                self.default = Some(spec.to_string());
                Ok(())
            }
            Err(e) => Err(CheckpointError::Metadata {
                path: source.to_path_buf(),
                reason: format!(
                    "the default model {spec:?} is not loaded ({e}); the default stays {}",
                    self.default.as_deref().unwrap_or("the embedded model")
                ),
            }),
        }
    }

    /// The model a request names (`name` or `name@version`; the highest version of a name),
    /// or the default: the promoted one ([`Models::default`]), else the embedded model's
    /// `name@version`, else the highest version of [`DEFAULT_MODEL`], else of the first name.
    pub fn select(&self, spec: Option<&str>) -> Result<&Checkpoint> {
        if spec.is_none() {
            if let Some(pinned) = &self.default {
                return self.select(Some(pinned));
            }
            let embedded = EMBEDDED_NAME;
            if let Some(c) = self
                .entries
                .iter()
                .find(|c| (c.info.name.as_str(), c.info.version.as_str()) == embedded)
            {
                return Ok(c);
            }
        }
        let unavailable = |reason: String| Error::MethodUnavailable {
            method: "pargcn".into(),
            reason,
        };
        if self.entries.is_empty() {
            return Err(unavailable(
                "no model is loaded; pass a model directory (`--models DIR`, holding <name>/<version>/model.json) or use lpsp, recd or uniform".into(),
            ));
        }
        let (name, version) = match spec {
            Some(s) => match s.split_once('@') {
                Some((n, v)) => (n.to_string(), Some(v.to_string())),
                None => (s.to_string(), None),
            },
            None => {
                let name = if self.entries.iter().any(|c| c.info.name == DEFAULT_MODEL) {
                    DEFAULT_MODEL
                } else {
                    &self.entries[0].info.name
                };
                (name.to_string(), None)
            }
        };
        let found = self
            .entries
            .iter()
            .filter(|c| {
                c.info.name == name && version.as_ref().is_none_or(|v| &c.info.version == v)
            })
            .max_by(|a, b| version_order(&a.info.version, &b.info.version));
        found.ok_or_else(|| Error::UnknownModel {
            requested: spec.unwrap_or(&name).to_string(),
            available: self.names(),
        })
    }

    /// `name@version` of every loaded model.
    pub fn names(&self) -> Vec<String> {
        self.entries
            .iter()
            .map(|c| format!("{}@{}", c.info.name, c.info.version))
            .collect()
    }
}

/// Makes `spec` (`name@version`) the default of the models directory `dir`: checks that the
/// checkpoint is there and loads, then writes `dir/DEFAULT` through a rename (a reloading
/// server never reads half a file).
pub fn promote(dir: &Path, spec: &str, device: &Device) -> std::result::Result<(), String> {
    let Some((name, version)) = spec.split_once('@') else {
        return Err(format!("{spec:?}: name the model as name@version"));
    };
    load_in_place(&dir.join(name).join(version), device).map_err(|e| e.to_string())?;
    let file = dir.join(DEFAULT_FILE);
    let tmp = dir.join(format!(".{DEFAULT_FILE}.tmp"));
    std::fs::write(&tmp, format!("{spec}\n"))
        .and_then(|_| std::fs::rename(&tmp, &file))
        .map_err(|e| format!("{}: {e}", file.display()))
}

/// Versions compare numerically when both are numbers, else as text.
fn version_order(a: &str, b: &str) -> std::cmp::Ordering {
    match (a.parse::<u64>(), b.parse::<u64>()) {
        (Ok(x), Ok(y)) => x.cmp(&y),
        _ => a.cmp(b),
    }
}

/// The checkpoint in `<name>/<version>/`, whose model.json must say that name and version: a
/// copied directory whose metadata still names its source would otherwise serve (and shadow)
/// a model it is not.
fn load_in_place(dir: &Path, device: &Device) -> std::result::Result<Checkpoint, CheckpointError> {
    let c = load(dir, device)?;
    let (name, version) = name_and_version(dir);
    let (name, version) = (name.unwrap_or_default(), version.unwrap_or_default());
    if c.info.name != name || c.info.version != version {
        return Err(CheckpointError::Metadata {
            path: dir.join("model.json"),
            reason: format!(
                "it names {}@{} but lies in {name}/{version}/; set its name and version to the directory's",
                c.info.name, c.info.version
            ),
        });
    }
    Ok(c)
}

/// Every `<dir>/<name>/<version>/` holding a model.json, sorted. Names and versions that
/// begin with a dot are skipped: a training run's working directory (`.runs/`) and a
/// checkpoint being published (`.2.publishing/`) are not models yet.
pub fn checkpoint_dirs(dir: &Path) -> Vec<PathBuf> {
    let visible = |e: &std::fs::DirEntry| !e.file_name().to_string_lossy().starts_with('.');
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| visible(e) && e.path().is_dir())
        .flat_map(|name| {
            std::fs::read_dir(name.path())
                .into_iter()
                .flatten()
                .flatten()
                .filter(visible)
                .map(|v| v.path())
        })
        .filter(|v| v.join("model.json").is_file())
        .collect();
    dirs.sort();
    dirs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_model_is_the_one_its_name_says() {
        let c = embedded(&crate::model::inference_device()).unwrap();
        assert_eq!(
            (c.info.name.as_str(), c.info.version.as_str()),
            EMBEDDED_NAME
        );
    }
}

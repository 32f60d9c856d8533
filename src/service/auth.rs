//! Who may call the API, for operators who expose the server beyond their own network:
//! `--api-keys FILE` (one key a line; blank lines and `#` comments skipped) makes
//! `/v1/parameterize` and `/v1/models` answer 401 problem+json without
//! `Authorization: Bearer <key>` or with a key not in the file. The probes (`/healthz`,
//! `/readyz`), the viewer and its examples, `/openapi.yaml` and `/metrics` stay open (the
//! metrics can move to their own address with `--metrics-addr`). Off by default.
//!
//! A key is compared in constant time (`subtle`) against the SHA-256 of every key in the file,
//! so that neither a key's length nor how much of it matches shows in the answer's timing; the
//! file holds the keys themselves, as a Secret mounts them. The file is reloaded when it
//! changes (polled with the models) and on SIGHUP; a file that cannot be read keeps the keys
//! there were. With keys on, each key may have `--max-connections-per-client` requests in
//! flight at once (then 429): the per-client limit counted per key, not per address, since
//! many callers may share one proxy's address.

use super::problem::Problem;
use axum::http::{HeaderMap, StatusCode, header};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, RwLock};
use std::time::SystemTime;
use subtle::ConstantTimeEq;

/// The keys of `--api-keys`, reloaded when their file changes.
pub struct ApiKeys {
    path: PathBuf,
    digests: RwLock<Vec<[u8; 32]>>,
    stamp: Mutex<Option<(u64, SystemTime)>>,
    in_flight: Arc<Mutex<HashMap<[u8; 32], usize>>>,
    per_key: usize,
}

/// One request of a key in flight, counted until dropped.
pub struct KeyInFlight {
    counts: Arc<Mutex<HashMap<[u8; 32], usize>>>,
    digest: [u8; 32],
}

impl Drop for KeyInFlight {
    fn drop(&mut self) {
        let mut counts = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = counts.get_mut(&self.digest) {
            *n -= 1;
            if *n == 0 {
                counts.remove(&self.digest);
            }
        }
    }
}

fn read_keys(path: &Path) -> Result<Vec<[u8; 32]>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("--api-keys {}: {e}", path.display()))?;
    let digests: Vec<[u8; 32]> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|k| Sha256::digest(k.as_bytes()).into())
        .collect();
    if digests.is_empty() {
        return Err(format!(
            "--api-keys {}: the file holds no key (one a line)",
            path.display()
        ));
    }
    Ok(digests)
}

fn stamp(path: &Path) -> Option<(u64, SystemTime)> {
    let m = std::fs::metadata(path).ok()?;
    Some((m.len(), m.modified().unwrap_or(SystemTime::UNIX_EPOCH)))
}

impl ApiKeys {
    /// The keys of `path`; an error if it cannot be read or holds none.
    pub fn load(path: &Path, per_key: usize) -> Result<ApiKeys, String> {
        let digests = read_keys(path)?;
        Ok(ApiKeys {
            path: path.to_path_buf(),
            digests: RwLock::new(digests),
            stamp: Mutex::new(stamp(path)),
            in_flight: Default::default(),
            per_key: per_key.max(1),
        })
    }

    /// Rereads the file if it changed since the last read (`force`: in any case); a file that
    /// cannot be read keeps the old keys. Returns whether the keys were replaced.
    pub fn reload(&self, force: bool) -> bool {
        let now = stamp(&self.path);
        {
            let last = self.stamp.lock().unwrap_or_else(|e| e.into_inner());
            if !force && *last == now {
                return false;
            }
        }
        match read_keys(&self.path) {
            Ok(digests) => {
                let count = digests.len();
                *self.digests.write().unwrap_or_else(|e| e.into_inner()) = digests;
                *self.stamp.lock().unwrap_or_else(|e| e.into_inner()) = now;
                tracing::info!(keys = count, "API keys reloaded");
                true
            }
            Err(e) => {
                tracing::error!(error = %e, "API keys not reloaded; the old keys stay");
                false
            }
        }
    }

    /// Whether `key` is one of the keys, compared in constant time with every one of them.
    fn accepts(&self, key: &str) -> Option<[u8; 32]> {
        let digest: [u8; 32] = Sha256::digest(key.as_bytes()).into();
        let digests = self.digests.read().unwrap_or_else(|e| e.into_inner());
        let mut found = subtle::Choice::from(0);
        for d in digests.iter() {
            found |= d.ct_eq(&digest);
        }
        bool::from(found).then_some(digest)
    }

    /// The request's key checked: its slot among the key's requests in flight, or the 401
    /// (no key, a wrong key) or 429 (the key's requests at their cap) to answer. (A `Problem`
    /// is the answer itself, as in the handlers: boxing it would only add an allocation.)
    #[allow(clippy::result_large_err)]
    pub fn admit(&self, headers: &HeaderMap) -> Result<KeyInFlight, Problem> {
        let unauthorized = |detail: &str| {
            Problem::new(
                StatusCode::UNAUTHORIZED,
                "unauthorized",
                "Unauthorized",
                detail.to_string(),
            )
            .with_field("Authorization")
        };
        let Some(value) = headers.get(header::AUTHORIZATION) else {
            return Err(unauthorized(
                "this server takes requests with an API key: send `Authorization: Bearer <key>`",
            ));
        };
        let value = value.to_str().unwrap_or("");
        let key = value
            .split_once(' ')
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, key)| key.trim())
            .filter(|k| !k.is_empty());
        let Some(key) = key else {
            return Err(unauthorized(
                "the Authorization header is not `Bearer <key>`",
            ));
        };
        let Some(digest) = self.accepts(key) else {
            return Err(unauthorized("the API key is not one this server accepts"));
        };
        let mut counts = self.in_flight.lock().unwrap_or_else(|e| e.into_inner());
        let n = counts.entry(digest).or_default();
        if *n >= self.per_key {
            let mut p = Problem::new(
                StatusCode::TOO_MANY_REQUESTS,
                "too-many-requests",
                "Too many requests",
                format!(
                    "this API key already has {} requests in flight (--max-connections-per-client); wait for one to answer",
                    self.per_key
                ),
            );
            p.retry_after = Some(1);
            return Err(p);
        }
        *n += 1;
        Ok(KeyInFlight {
            counts: self.in_flight.clone(),
            digest,
        })
    }
}

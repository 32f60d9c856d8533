//! Fuzzing of the request decoders and the pipeline, on stable Rust: one entry point per
//! target that takes raw bytes and must never panic, and a seeded mutator that makes bytes
//! from valid seeds (the case files as JSON and protobuf) for a bounded loop.
//!
//! The same entry points are the `cargo fuzz` targets in `fuzz/` (libFuzzer, coverage
//! guided); `tests/fuzz.rs` runs the bounded loop in `cargo test` (`PARGCN_FUZZ_SECONDS`, 20 s
//! by default) so that every CI run fuzzes a little.
//!
//! What a target asserts: no panic; and an answer, when there is one, holds only finite
//! numbers. A run is held to a memory limit and cancelled after [`RUN_SECONDS`], as the server
//! holds it, so that a slow input is not mistaken for a hang.

use crate::cancel::Cancel;
use crate::model::Models;
use crate::pipeline::{Bounds, Request, parameterize_bounded};
use crate::service::proto::{request_from_proto, v1};
use crate::synth::Rng;
use prost::Message;
use std::time::Duration;

/// The longest one pipeline run may take before it is cancelled.
pub const RUN_SECONDS: f64 = 5.0;
/// The memory one run may need.
pub const RUN_MEMORY: u64 = 1 << 30;

/// What one input came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The decoder refused it.
    Undecodable,
    /// Decoded; the pipeline refused it with a typed error.
    Refused,
    /// Decoded and answered.
    Answered,
}

/// A JSON body, as `POST /v1/parameterize` takes it.
pub fn json_target(bytes: &[u8], models: &Models) -> Outcome {
    match Request::from_json(bytes) {
        Ok(request) => run(&request, models),
        Err(_) => Outcome::Undecodable,
    }
}

/// A protobuf body.
pub fn protobuf_target(bytes: &[u8], models: &Models) -> Outcome {
    let Ok(message) = v1::ParameterizeRequest::decode(bytes) else {
        return Outcome::Undecodable;
    };
    match request_from_proto(message) {
        Ok(request) => run(&request, models),
        Err(_) => Outcome::Undecodable,
    }
}

fn run(request: &Request, models: &Models) -> Outcome {
    let cancel = Cancel::new();
    let timer = {
        let cancel = cancel.clone();
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let handle = std::thread::spawn(move || {
            if rx
                .recv_timeout(Duration::from_secs_f64(RUN_SECONDS))
                .is_err()
            {
                cancel.cancel();
            }
        });
        (tx, handle)
    };
    let bounds = Bounds {
        cancel,
        memory: Some(std::sync::Arc::new(crate::pipeline::memory::Budget::new(
            RUN_MEMORY,
        ))),
    };
    let result = parameterize_bounded(request, models, bounds);
    let _ = timer.0.send(());
    let _ = timer.1.join();
    match result {
        Ok(response) => {
            assert!(
                response.check_finite().is_ok(),
                "an answer with a non-finite number: {:?}",
                response.check_finite()
            );
            Outcome::Answered
        }
        Err(_) => Outcome::Refused,
    }
}

/// Makes inputs from seeds: byte-level edits for the decoders, and for JSON seeds also edits
/// of the parsed value (numbers set to the ends of f64, entries dropped or repeated, types
/// swapped), which reach far deeper into the pipeline than random bytes do.
pub struct Mutator {
    rng: Rng,
}

const EXTREMES: [f64; 12] = [
    0.0, -0.0, 1.0, -1.0, 1e-300, 5e-324, 1e-100, 1e300, -1.7e308, 1.7e308, 0.5, 1e-12,
];

impl Mutator {
    pub fn new(seed: u64) -> Mutator {
        Mutator {
            rng: Rng::new(seed),
        }
    }

    fn below(&mut self, n: usize) -> usize {
        (self.rng.next_u64() % n.max(1) as u64) as usize
    }

    /// A byte-level mutation of `seed`.
    pub fn bytes(&mut self, seed: &[u8]) -> Vec<u8> {
        let mut b = seed.to_vec();
        for _ in 0..1 + self.below(4) {
            let at = self.below(b.len() + 1);
            match self.below(6) {
                0 => b.truncate(at),
                1 if at < b.len() => b[at] ^= 1 << self.below(8),
                2 => b.insert(at.min(b.len()), self.rng.next_u64() as u8),
                3 if at < b.len() => {
                    b.remove(at);
                }
                4 => {
                    let from = self.below(seed.len());
                    let len = self.below(64).min(seed.len() - from);
                    let piece = seed[from..from + len].to_vec();
                    b.splice(at..at, piece);
                }
                _ if at < b.len() => b[at] = b"0123456789-+.eE[]{},\":"[self.below(21)],
                _ => {}
            }
        }
        b
    }

    /// A structural mutation of a JSON value.
    pub fn json(&mut self, seed: &serde_json::Value) -> serde_json::Value {
        let mut v = seed.clone();
        for _ in 0..1 + self.below(3) {
            self.edit(&mut v, 0);
        }
        v
    }

    fn edit(&mut self, v: &mut serde_json::Value, depth: usize) {
        use serde_json::Value;
        let descend = depth < 4 && self.below(4) != 0;
        match v {
            Value::Object(map) if descend && !map.is_empty() => {
                let k = map
                    .keys()
                    .nth(self.below(map.len()))
                    .cloned()
                    .unwrap_or_default();
                if let Some(child) = map.get_mut(&k) {
                    self.edit(child, depth + 1);
                }
            }
            Value::Array(items) if descend && !items.is_empty() => {
                let i = self.below(items.len());
                match self.below(5) {
                    0 => {
                        items.remove(i);
                    }
                    1 => {
                        let copy = items[i].clone();
                        items.insert(self.below(items.len() + 1), copy);
                    }
                    2 => {
                        let j = self.below(items.len());
                        items.swap(i, j);
                    }
                    _ => self.edit(&mut items[i], depth + 1),
                }
            }
            _ => {
                *v = match self.below(8) {
                    0 => Value::Null,
                    1 => Value::Bool(self.below(2) == 0),
                    2 => Value::from(self.rng.next_u64() >> self.below(64)),
                    3 => Value::String("x".repeat(self.below(40))),
                    4 => Value::Array(vec![]),
                    5 => serde_json::json!({}),
                    _ => Value::from(EXTREMES[self.below(EXTREMES.len())]),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_deterministic_and_change_the_seed() {
        let seed = br#"{"points": [[0, 0, 0]], "boundary": {"indices": [0], "uv": [[0, 0]]}}"#;
        let (mut a, mut b) = (Mutator::new(3), Mutator::new(3));
        let changed = (0..50).filter(|_| {
            let x = a.bytes(seed);
            assert_eq!(x, b.bytes(seed));
            x != seed
        });
        assert!(changed.count() > 25);
    }
}

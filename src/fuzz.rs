//! Fuzzing of the request decoders and the pipeline, on stable Rust: one entry point per
//! target that takes raw bytes and must never panic, and a seeded mutator that makes bytes
//! from valid seeds (the case files as JSON and protobuf) for a bounded loop.
//!
//! The same entry points are the `cargo fuzz` targets in `fuzz/` (libFuzzer, coverage
//! guided); `tests/fuzz.rs` runs the bounded loop in `cargo test` (`PARGCN_FUZZ_CASES`, 30,000 cases
//! by default) so that every CI run fuzzes a little.
//!
//! What a target asserts: no panic; and an answer, when there is one, holds only finite
//! numbers. A run is held to a memory limit and cancelled after [`RUN_SECONDS`], as the server
//! holds it, so that a slow input is not mistaken for a hang.

use crate::cancel::Cancel;
use crate::formats::{PointFormat, read_points_at_most};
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
        max_work: None,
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

/// A point file of `format`, as a reader takes it: no panic, and every point read finite.
/// At most [`READER_POINTS`] points are taken, as a server with that `--max-points` would.
pub fn reader_target(bytes: &[u8], format: PointFormat) -> Outcome {
    match read_points_at_most(bytes, format, READER_POINTS) {
        Ok(points) => {
            assert!(
                points.iter().flatten().all(|c| c.is_finite()),
                "a reader returned a non-finite coordinate"
            );
            Outcome::Answered
        }
        Err(_) => Outcome::Refused,
    }
}

/// The most points [`reader_target`] lets a reader take.
pub const READER_POINTS: usize = 1 << 20;

/// The boundary of [`multipart_target`]'s bodies.
pub const MULTIPART_BOUNDARY: &str = "pargcn-fuzz-boundary";

/// A `multipart/form-data` body with [`MULTIPART_BOUNDARY`], as `POST /v1/parameterize` takes
/// it: the form's parts and the point file they carry, up to the request (not the pipeline).
pub fn multipart_target(bytes: &[u8]) -> Outcome {
    static RUNTIME: std::sync::OnceLock<tokio::runtime::Runtime> = std::sync::OnceLock::new();
    let runtime = RUNTIME.get_or_init(|| {
        tokio::runtime::Builder::new_current_thread()
            .build()
            .expect("a current-thread runtime")
    });
    let body = axum::body::Bytes::copy_from_slice(bytes);
    let decoded = runtime.block_on(crate::service::handlers::multipart_request(
        body,
        MULTIPART_BOUNDARY.to_string(),
        READER_POINTS,
        false,
    ));
    match decoded {
        Ok(_) => Outcome::Answered,
        Err(_) => Outcome::Undecodable,
    }
}

/// Valid files of every point format, each named by its fuzz target (`ply`, `pcd`, `xyz`,
/// `obj`, `las`, `e57`, `multipart`): the seeds of `fuzz/`'s reader corpora.
pub fn reader_seeds() -> Vec<(&'static str, Vec<u8>)> {
    let mut rng = Rng::new(7);
    let points: Vec<[f64; 3]> = (0..24)
        .map(|_| std::array::from_fn(|_| (rng.next_u64() % 2000) as f64 / 100.0 - 10.0))
        .collect();
    let lines = |sep: &str| {
        points
            .iter()
            .map(|p| format!("{}{sep}{}{sep}{}\n", p[0], p[1], p[2]))
            .collect::<String>()
    };
    let mut out = vec![
        ("ply", crate::formats::ply::write_binary(&points)),
        (
            "ply",
            format!(
                "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n{}3 0 1 2\n",
                points.len(),
                points
                    .iter()
                    .map(|p| format!("{} {} {} 7\n", p[0], p[1], p[2]))
                    .collect::<String>()
            )
            .into_bytes(),
        ),
        ("xyz", lines(" ").into_bytes()),
        ("xyz", format!("x,y,z\n{}", lines(",")).into_bytes()),
        (
            "xyz",
            format!("x;y;z\n{}", lines(";").replace('.', ",")).into_bytes(),
        ),
        ("xyz", format!("{}\n{}", points.len(), lines(" ")).into_bytes()),
        (
            "obj",
            format!("# mesh\n{}f 1 2 3\n", lines(" ").lines().map(|l| format!("v {l}\n")).collect::<String>())
                .into_bytes(),
        ),
    ];
    let pcd = |data: &str| {
        format!(
            "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
            n = points.len()
        )
    };
    let mut binary = pcd("binary").into_bytes();
    let mut ascii = pcd("ascii");
    for p in &points {
        for c in p {
            binary.extend_from_slice(&(*c as f32).to_le_bytes());
        }
        binary.extend_from_slice(&7u32.to_le_bytes());
        ascii.push_str(&format!("{} {} {} 7\n", p[0], p[1], p[2]));
    }
    out.push(("pcd", binary));
    out.push(("pcd", ascii.into_bytes()));
    for compressed in [false, true] {
        out.push((
            "las",
            crate::formats::las::write(&points, (1, 2), compressed),
        ));
    }
    out.push(("e57", crate::formats::e57::write(&points, &|xml| xml)));
    let form = |parts: &[(&str, Option<&str>, &[u8])]| multipart_body(MULTIPART_BOUNDARY, parts);
    let xyz = lines(" ").into_bytes();
    out.push(("multipart", form(&[("cloud", Some("scan.xyz"), &xyz)])));
    out.push((
        "multipart",
        form(&[
            ("cloud", Some("scan.ply"), &out[0].1.clone()),
            ("options", None, br#"{"method": "lpsp", "fit": null}"#),
        ]),
    ));
    out
}

/// A multipart/form-data body with `boundary` of (name, file name, data) parts: the seeds of
/// [`multipart_target`], and the soak's forms.
pub fn multipart_body(boundary: &str, parts: &[(&str, Option<&str>, &[u8])]) -> Vec<u8> {
    let mut body = Vec::new();
    for (name, file, data) in parts {
        let disposition = match file {
            Some(f) => format!("form-data; name=\"{name}\"; filename=\"{f}\""),
            None => format!("form-data; name=\"{name}\""),
        };
        body.extend_from_slice(
            format!("--{boundary}\r\nContent-Disposition: {disposition}\r\n\r\n").as_bytes(),
        );
        body.extend_from_slice(data);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    body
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

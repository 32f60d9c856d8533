//! LAZ decompression in a child process, so that a hostile `.laz` cannot take the server down.
//!
//! `laz` decodes a corrupt stream into states its authors did not foresee. Most end in a
//! panic, which [`super::las::read`] catches; but one cannot be caught: its GPS-time decoders
//! (`las/gps.rs`, formats 1, 3 and 6+) recurse once per "switch to another sequence" symbol, and
//! a stream that keeps switching recurses until the stack overflows, which aborts the whole
//! process (found by the `las` fuzz target under AddressSanitizer; docs/performance.md, "The
//! reader fuzz campaign"). An abort cannot be caught in-process, so a program that reads
//! untrusted LAZ (the server and the CLI call [`isolate`] at start) decompresses it in a
//! child: the `pargcn laz-child` command,
//! which reads the file on stdin and answers its points, or its [`ReadError`], on stdout and
//! stderr. A child that crashes or runs past [`Isolation::timeout`] is a malformed file (422),
//! and the server goes on.
//!
//! The header is still checked in the parent first ([`super::las`]'s `check_header`), so a
//! child is started only for a file whose promises its bytes can keep, and the parent reads at
//! most the points the caller allows. A library user who never calls [`isolate`] decompresses
//! in-process, as before.

use super::{Location, PointFormat, ReadError};
use std::ffi::OsString;
use std::io::{Read, Write};
use std::process::{Command, ExitCode, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

const FORMAT: PointFormat = PointFormat::Las;
/// The exit status of a child that answers a [`ReadError`] on stderr.
const READ_ERROR: u8 = 3;

/// How LAZ is decompressed out of process: the command that runs `laz-child` (the program and
/// its leading arguments; the point limit is appended), and how long a child may take.
#[derive(Debug, Clone)]
pub struct Isolation {
    pub command: Vec<OsString>,
    pub timeout: Duration,
}

static ISOLATION: OnceLock<Isolation> = OnceLock::new();

/// From now on, this process decompresses LAZ in children run by `isolation` (the first call
/// wins). The server and the CLI call it with their own executable's `laz-child`.
pub fn isolate(isolation: Isolation) {
    let _ = ISOLATION.set(isolation);
}

/// This process's own `laz-child`, with `timeout`: the isolation the binary uses.
pub fn own_child(timeout: Duration) -> Option<Isolation> {
    let exe = std::env::current_exe().ok()?;
    Some(Isolation {
        command: vec![exe.into(), "laz-child".into()],
        timeout,
    })
}

/// The points of the LAZ file `bytes` decompressed by a child, or `None` when this process
/// decompresses in-process ([`isolate`] was not called).
pub(super) fn decompress(
    bytes: &[u8],
    max_points: usize,
) -> Option<Result<Vec<[f64; 3]>, ReadError>> {
    Some(ISOLATION.get()?.decompress(bytes, max_points))
}

/// Children running at once, and the wake-up of those waiting for a turn.
static RUNNING: (std::sync::Mutex<usize>, std::sync::Condvar) =
    (std::sync::Mutex::new(0), std::sync::Condvar::new());

/// A turn to run a child: at most one per core at once, since each holds its file and its
/// points beside the parent's copy and a burst of LAZ uploads would otherwise start as many
/// processes as there are blocking threads. Given back on drop.
struct Turn;

impl Turn {
    fn take() -> Turn {
        let most = std::thread::available_parallelism().map_or(2, |n| n.get().max(2));
        let (count, freed) = &RUNNING;
        let mut running = count.lock().unwrap_or_else(|e| e.into_inner());
        while *running >= most {
            running = freed.wait(running).unwrap_or_else(|e| e.into_inner());
        }
        *running += 1;
        Turn
    }
}

impl Drop for Turn {
    fn drop(&mut self) {
        let (count, freed) = &RUNNING;
        *count.lock().unwrap_or_else(|e| e.into_inner()) -= 1;
        freed.notify_one();
    }
}

impl Isolation {
    /// The points of the LAZ file `bytes`, at most `max_points`, decompressed by a child.
    pub fn decompress(&self, bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
        let _turn = Turn::take();
        let failed = |what: String| {
            ReadError::whole(
                FORMAT,
                format!("the compressed point data could not be decompressed: {what}"),
            )
        };
        let (program, args) = self
            .command
            .split_first()
            .ok_or_else(|| failed("no decompressor command is configured".into()))?;
        let mut child = Command::new(program)
            .args(args)
            .arg(max_points.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| failed(format!("starting the decompressor failed: {e}")))?;
        let (Some(mut stdin), Some(stdout), Some(stderr)) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take())
        else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(failed("the decompressor's pipes were not opened".into()));
        };
        // The child may answer (an early error) before it has read all of its input, so the
        // input is written beside the reading; the watchdog kills a child past its time, which
        // closes its pipes and ends the reads.
        let input = bytes.to_vec();
        let writer = std::thread::spawn(move || {
            let _ = stdin.write_all(&input);
        });
        let (done, finished) = std::sync::mpsc::channel::<()>();
        let timeout = self.timeout;
        let watchdog = std::thread::spawn(move || {
            let late = matches!(
                finished.recv_timeout(timeout),
                Err(std::sync::mpsc::RecvTimeoutError::Timeout)
            );
            if late {
                let _ = child.kill();
            }
            (child.wait(), late)
        });
        let most = 24 * (max_points as u64 + 1);
        let errors = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = stderr.take(64 << 10).read_to_string(&mut text);
            text
        });
        let mut out = Vec::new();
        let read = stdout.take(most).read_to_end(&mut out);
        let text = errors.join().unwrap_or_default();
        let _ = done.send(());
        let _ = writer.join();
        let (status, late) = watchdog
            .join()
            .map_err(|_| failed("the decompressor's watchdog failed".into()))?;
        let status =
            status.map_err(|e| failed(format!("waiting for the decompressor failed: {e}")))?;
        if late {
            return Err(failed(format!(
                "decompressing took longer than {} s",
                timeout.as_secs_f64()
            )));
        }
        if status.success() {
            read.map_err(|e| failed(format!("reading the decompressor's answer failed: {e}")))?;
            return points_of(&out, max_points)
                .ok_or_else(|| failed("its answer is garbled".into()));
        }
        if status.code() == Some(i32::from(READ_ERROR))
            && let Some(e) = error_of(&text)
        {
            return Err(e);
        }
        Err(failed(crashed(&status)))
    }
}

/// What ended a child that gave no answer, in words.
fn crashed(status: &std::process::ExitStatus) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(signal) = status.signal() {
            return format!(
                "the decompressor crashed on it (signal {signal}); the file is corrupt"
            );
        }
    }
    format!("the decompressor failed on it ({status}); the file is corrupt")
}

fn points_of(out: &[u8], max_points: usize) -> Option<Vec<[f64; 3]>> {
    if !out.len().is_multiple_of(24) || out.len() / 24 > max_points {
        return None;
    }
    Some(
        out.chunks_exact(24)
            .map(|c| {
                let x = |k: usize| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap());
                [x(0), x(1), x(2)]
            })
            .collect(),
    )
}

fn error_json(e: &ReadError) -> String {
    let (line, byte) = match e.location {
        Some(Location::Line(l)) => (Some(l as u64), None),
        Some(Location::Byte(b)) => (None, Some(b)),
        None => (None, None),
    };
    serde_json::json!({
        "line": line,
        "byte": byte,
        "message": e.message,
        "exceeds": e.exceeds,
    })
    .to_string()
}

fn error_of(text: &str) -> Option<ReadError> {
    let v: serde_json::Value = serde_json::from_str(text.lines().last()?).ok()?;
    let location = match (v["line"].as_u64(), v["byte"].as_u64()) {
        (Some(l), _) => Some(Location::Line(l as usize)),
        (None, Some(b)) => Some(Location::Byte(b)),
        _ => None,
    };
    let exceeds = v["exceeds"]
        .as_array()
        .and_then(|a| Some((a.first()?.as_u64()?, a.get(1)?.as_u64()? as usize)));
    Some(ReadError {
        format: FORMAT.name(),
        location,
        message: v["message"].as_str()?.to_string(),
        exceeds,
    })
}

/// The `laz-child` command: the LAS/LAZ file on stdin, read in-process with at most
/// `max_points` points; its points on stdout as little-endian f64 triples, or its
/// [`ReadError`] as one JSON line on stderr with exit status 3.
pub fn child_main(max_points: usize) -> ExitCode {
    // The panics the reader catches are its answer, not news for stderr.
    std::panic::set_hook(Box::new(|_| {}));
    let mut bytes = Vec::new();
    if let Err(e) = std::io::stdin().read_to_end(&mut bytes) {
        eprintln!("reading stdin: {e}");
        return ExitCode::FAILURE;
    }
    match super::las::read_in_process(&bytes, max_points) {
        Ok(points) => {
            let mut out = Vec::with_capacity(24 * points.len());
            for p in &points {
                for c in p {
                    out.extend_from_slice(&c.to_le_bytes());
                }
            }
            match std::io::stdout().lock().write_all(&out) {
                Ok(()) => ExitCode::SUCCESS,
                Err(_) => ExitCode::FAILURE,
            }
        }
        Err(e) => {
            eprintln!("{}", error_json(&e));
            ExitCode::from(READ_ERROR)
        }
    }
}

//! A request's peak memory, estimated once its radius graph is built and before the stages
//! that need the memory run, so that a request too large for the server is refused with a
//! reason (413) instead of taking the process down or swapping it to a crawl.
//!
//! The model is linear in the points m and the directed edges E, per method, fitted to the
//! peaks `pargcn bench` and `pargcn bench --network` measured (2 cores, jemalloc; lpsp at
//! m = 2k/100k and 1M, the network at E = 82k/832k/4.2M; remeasured 2026-12-18 when the
//! multigrid replaced the large LUs) and rounded up; it errs on the large side, by up to
//! 1.6× + 64 MiB (the test below):
//!
//! | stage | bytes |
//! |---|---|
//! | anything | 48 MiB + 1 KiB·m (the request, the cloud, the answer) |
//! | lpsp, and every post-processing | 20 B·E + 0.5 KiB·m (the M-matrix LU up to 12k unknowns, the multigrid above) |
//! | uniform, recd, pargcn: the solve on the radius graph's pattern | 300 B·E + 8 KiB·m (an LU's fill) up to 1k unknowns, 80 B·E + 1.5 KiB·m above (the multigrid: M and its hierarchy; 60 B·E until 2026-12-24, when uniform at m = 20k, r = 0.1 peaked 16 % above that estimate) |
//! | pargcn: the network | 800 B·E (the frozen forward of `model::frozen`: two [E, 64] f32 blocks and per-edge vectors) |
//! | a fit | 16 B·(d+1)²·m + 16 B·K² for K control points |

use super::run::Method;
use crate::cancel::Cancel;
use crate::error::Result;
use crate::fit::FitSpec;
use crate::geometry::WeightMethod;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// Memory shared by every run of a server: one run may need at most `limit` bytes, and the
/// runs going on at once together too. A run reserves its estimate before its weights and
/// gives it back when it ends; a run that does not fit beside the others waits (checking its
/// cancellation, so the time limit still holds).
#[derive(Debug)]
pub struct Budget {
    pub limit: u64,
    /// Bytes reserved and held now, and how many runs wait for some.
    state: Mutex<State>,
    /// Woken whenever bytes are given back.
    freed: Condvar,
}

#[derive(Debug, Default)]
struct State {
    reserved: u64,
    waiting: usize,
}

/// Bytes reserved from a [`Budget`], given back on drop.
#[derive(Debug)]
pub struct Reservation<'a> {
    budget: &'a Budget,
    bytes: u64,
}

/// How often a waiting run looks at its cancellation token, which has no way to wake it.
const CANCEL_CHECK: Duration = Duration::from_millis(20);

impl Budget {
    pub fn new(limit: u64) -> Budget {
        Budget {
            limit,
            state: Mutex::new(State::default()),
            freed: Condvar::new(),
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        // The state is two counters, consistent after every update: a panic elsewhere while
        // the lock was held leaves nothing half-done.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Bytes reserved now.
    pub fn reserved(&self) -> u64 {
        self.state().reserved
    }

    /// Runs waiting for their reservation now.
    pub fn waiting(&self) -> usize {
        self.state().waiting
    }

    /// Reserves `bytes` (at most `limit`), waiting while the runs already going on hold too
    /// much (woken when they give bytes back); `Err(Cancelled)` if `cancel` is set meanwhile.
    pub fn reserve(&self, bytes: u64, cancel: &Cancel) -> Result<Reservation<'_>> {
        let mut state = self.state();
        state.waiting += 1;
        let outcome = loop {
            if state.reserved + bytes <= self.limit || state.reserved == 0 {
                state.reserved += bytes;
                break Ok(Reservation {
                    budget: self,
                    bytes,
                });
            }
            if let Err(e) = cancel.check() {
                break Err(e);
            }
            state = self
                .freed
                .wait_timeout(state, CANCEL_CHECK)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        };
        state.waiting -= 1;
        outcome
    }

    fn give_back(&self, bytes: u64) {
        self.state().reserved -= bytes;
        self.freed.notify_all();
    }
}

impl Drop for Reservation<'_> {
    fn drop(&mut self) {
        self.budget.give_back(self.bytes);
    }
}

/// Bytes held in a [`Budget`] without waiting, by what already exists and must be kept (an
/// answer until its last byte is written), given back on drop. Runs that start meanwhile wait
/// for it as for any reservation.
#[derive(Debug)]
pub struct Held {
    budget: std::sync::Arc<Budget>,
    bytes: u64,
}

impl Budget {
    /// Holds `bytes` at once, over the limit if it must: they are already allocated.
    pub fn hold(budget: &std::sync::Arc<Budget>, bytes: u64) -> Held {
        budget.state().reserved += bytes;
        Held {
            budget: budget.clone(),
            bytes,
        }
    }
}

impl Drop for Held {
    fn drop(&mut self) {
        self.budget.give_back(self.bytes);
    }
}

/// Budgets compare equal when they are the same budget (so `Options` stays comparable).
impl PartialEq for Budget {
    fn eq(&self, other: &Budget) -> bool {
        std::ptr::eq(self, other)
    }
}

const KIB: f64 = 1024.0;
const MIB: f64 = 1024.0 * 1024.0;

/// The estimated peak in bytes of running `method` with `fit` on m points, n of them interior,
/// with E directed radius-graph edges.
pub fn estimate(
    method: Method,
    m: usize,
    interior: usize,
    edges: usize,
    fit: Option<&FitSpec>,
) -> u64 {
    let (m, n, e) = (m as f64, interior as f64, edges as f64);
    // The M-matrix LU up to AUTO_MLU_SPARSE unknowns, the multigrid (M, its hierarchy and
    // BiCGSTAB's vectors) above.
    let sparse_solve = |per_row_edges: f64| per_row_edges * 20.0 + 0.5 * KIB * n;
    // The radius graph's whole pattern: an LU's fill, or from AUTO_MLU_SMALL unknowns the
    // multigrid's copy of M and its hierarchy (what Solver::Auto runs there).
    let dense_solve = if interior > crate::geometry::solve::AUTO_MLU_SMALL {
        80.0 * e + 1.5 * KIB * n
    } else {
        300.0 * e + 8.0 * KIB * n
    };
    let base = 48.0 * MIB + KIB * m;
    let weights_and_solve = match method {
        Method::Closed(WeightMethod::Lpsp) => sparse_solve(e),
        Method::Closed(_) => dense_solve,
        // The frozen forward's two [E, 64] f32 blocks and its per-edge vectors.
        Method::Pargcn => 800.0 * e + dense_solve,
    };
    // Post-processing runs after the first system is freed: the larger of the two counts.
    let post = sparse_solve(6.0 * n);
    let fit = fit.map_or(0.0, |spec| {
        let [du, dv] = spec.degree();
        let (ku, kv) = spec.knots();
        let k = (ku.len() * kv.len()) as f64;
        16.0 * ((du + 1) * (dv + 1)) as f64 * m + 16.0 * k * k
    });
    (base + weights_and_solve.max(post) + fit) as u64
}

/// The most points a request can have and still fit in `limit` bytes: the estimate's fixed
/// part and its per-point kilobyte, the least any method needs. Point-file readers are held to
/// it (with `--max-points`) before they allocate, so that a file's header cannot promise more
/// than the memory could ever run.
pub fn max_points_within(limit: u64) -> usize {
    ((limit as f64 - 48.0 * MIB).max(0.0) / KIB) as usize
}

/// Bytes as people read them (`1.5 GiB`, `640 MiB`): the errors' own rule.
pub use crate::error::human;

/// A size from the command line: bytes, or a number with K, M, G or T (powers of 1024).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let (number, unit) = match t.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => (&t[..i], t[i..].to_ascii_uppercase()),
        None => (t, String::new()),
    };
    let scale = match unit.trim_end_matches("IB").trim_end_matches('B') {
        "" => 1u64,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        "T" => 1 << 40,
        _ => return Err(format!("'{text}': the unit must be K, M, G or T")),
    };
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a size (bytes, or a number with K, M, G or T)"))?;
    if !(value.is_finite() && value > 0.0) {
        return Err(format!("'{text}' must be positive"));
    }
    Ok((value * scale as f64) as u64)
}

/// The memory this process may use: the cgroup's limit where one is set (a container), else
/// the machine's (MemTotal), or `None` where neither can be read.
pub fn available() -> Option<u64> {
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            .map(|kib| kib * 1024)
    });
    match (cgroup, total) {
        (Some(c), Some(t)) => Some(c.min(t)),
        (c, t) => c.or(t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_covers_the_measured_peaks() {
        // (method, m, interior, edges, measured peak MiB) from the benches named above.
        let lpsp = Method::Closed(WeightMethod::Lpsp);
        let fit = FitSpec::Bezier { degree: [3, 3] };
        for (method, m, n, e, peak) in [
            (lpsp, 2_184, 2_000, 73_774, 20.0),
            (lpsp, 101_272, 100_000, 3_738_689, 178.0),
            (Method::Pargcn, 2_184, 2_000, 82_266, 86.5),
            (Method::Pargcn, 20_572, 20_000, 831_771, 781.0),
            (Method::Pargcn, 101_272, 100_000, 4_182_792, 2_743.0),
            // `pargcn parameterize` of a jittered 143 × 143 grid at r = 0.1, peak RSS.
            (
                Method::Closed(WeightMethod::Uniform),
                20_449,
                20_077,
                11_257_648,
                890.2,
            ),
        ] {
            let est = estimate(method, m, n, e, Some(&fit)) as f64 / MIB;
            assert!(
                est >= peak && est <= 1.6 * peak + 64.0,
                "{m}: {est} vs {peak}"
            );
        }
    }

    #[test]
    fn a_budget_holds_the_runs_going_on_together() {
        let budget = Budget::new(100);
        let never = Cancel::default();
        let a = budget.reserve(60, &never).unwrap();
        assert_eq!(budget.reserved(), 60);
        // 60 + 50 > 100: the second waits until the first ends.
        std::thread::scope(|s| {
            let waiting = s.spawn(|| budget.reserve(50, &never).map(|r| r.bytes));
            while budget.waiting() == 0 {
                std::thread::yield_now();
            }
            assert_eq!(budget.reserved(), 60, "it must not have reserved yet");
            drop(a);
            assert_eq!(waiting.join().unwrap(), Ok(50));
        });
        assert_eq!(budget.reserved(), 0);
        // A waiting run that is cancelled gives up.
        let _held = budget.reserve(90, &never).unwrap();
        let cancel = Cancel::new();
        cancel.cancel();
        assert_eq!(
            budget.reserve(20, &cancel).map(|r| r.bytes),
            Err(crate::Error::Cancelled)
        );
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("1024"), Ok(1024));
        assert_eq!(parse_size("8G"), Ok(8 << 30));
        assert_eq!(parse_size("1.5 GiB"), Ok(3 << 29));
        assert_eq!(parse_size("640m"), Ok(640 << 20));
        assert!(parse_size("12 parsecs").is_err());
        assert!(parse_size("-1G").is_err());
    }
}

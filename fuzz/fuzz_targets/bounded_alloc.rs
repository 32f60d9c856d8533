//! The readers' allocation bound, held by the global allocator of every reader target: no
//! single allocation (or reallocation) may exceed twice the input's size plus [`CONSTANT`].
//! One that does prints what it asked for and aborts, so libFuzzer keeps the input as a crash.
//!
//! The constant is what a reader may hold whatever its input: the LAS reader's 4 MiB chunk of
//! records, an E57 data packet's decoded points (a 64 KiB packet of one-bit fields decodes to
//! about half a million points), and the points vector of a compressed file, which
//! `pargcn::fuzz::READER_POINTS` caps at 2^20 points (24 MiB). A header's promise (4 GiB from a
//! 227-byte LAS header, 64 GiB of LAZ chunk table) is far beyond it.
//!
//! The largest allocation above twice the input seen so far is written to the file that
//! `PARGCN_FUZZ_ALLOC_LOG` names, when set, each time it grows: the figure the README reports.
//!
//! Panics: libFuzzer's Rust glue installs a hook that aborts at any panic, before it unwinds.
//! The LAS reader catches what `laz` panics on in a corrupt compressed stream (its decoder
//! asserts on bits it did not expect) and answers a malformed file, as the server does; so
//! [`bounded`] puts a hook in its place that counts and reports each panic and lets it unwind.
//! A panic that no reader catches still reaches the glue's `catch_unwind`, which aborts: it is
//! a crash as before. The panics caught are counted in the file `PARGCN_FUZZ_PANIC_LOG` names.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

pub const CONSTANT: usize = 64 << 20;

static LIMIT: AtomicUsize = AtomicUsize::new(usize::MAX);
static INPUT: AtomicUsize = AtomicUsize::new(0);
static LARGEST_EXCESS: AtomicUsize = AtomicUsize::new(0);

pub struct Bounded;

impl Bounded {
    fn check(size: usize) {
        let limit = LIMIT.load(Ordering::Relaxed);
        if limit == usize::MAX {
            return;
        }
        let input = INPUT.load(Ordering::Relaxed);
        let excess = size.saturating_sub(2 * input);
        if excess > LARGEST_EXCESS.fetch_max(excess, Ordering::Relaxed) {
            // Off the limit while logging: the log's own allocations are not the reader's.
            LIMIT.store(usize::MAX, Ordering::Relaxed);
            if let Ok(path) = std::env::var("PARGCN_FUZZ_ALLOC_LOG") {
                let _ = std::fs::write(
                    path,
                    format!("largest allocation above 2x input: {excess} bytes (input {input} bytes, allocation {size})\n"),
                );
            }
            LIMIT.store(limit, Ordering::Relaxed);
        }
        if size > limit {
            LIMIT.store(usize::MAX, Ordering::Relaxed);
            eprintln!(
                "allocation of {size} bytes for an input of {input} bytes: over 2x the input + {CONSTANT}"
            );
            std::process::abort();
        }
    }
}

// SAFETY: every call is forwarded to the system allocator unchanged; the check only reads
// atomics (and, rarely, writes a log with the limit lifted).
unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        Self::check(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        Self::check(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        Self::check(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

static PANICS: AtomicUsize = AtomicUsize::new(0);

/// Replaces the aborting panic hook, once, with one that counts, prints and unwinds.
fn count_panics() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        std::panic::set_hook(Box::new(|info| {
            let n = PANICS.fetch_add(1, Ordering::Relaxed) + 1;
            eprintln!("panic {n} (unwinding; a reader may catch it): {info}");
            if let Ok(path) = std::env::var("PARGCN_FUZZ_PANIC_LOG") {
                let _ = std::fs::write(path, format!("panics unwound: {n}\n"));
            }
        }));
    });
}

/// Runs `f` on an input of `len` bytes with the bound in force.
pub fn bounded<T>(len: usize, f: impl FnOnce() -> T) -> T {
    count_panics();
    INPUT.store(len, Ordering::Relaxed);
    LIMIT.store(2 * len + CONSTANT, Ordering::Relaxed);
    let out = f();
    LIMIT.store(usize::MAX, Ordering::Relaxed);
    out
}

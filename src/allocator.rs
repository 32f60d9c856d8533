//! The binary's global allocator, jemalloc (tikv-jemallocator), and what it holds.
//!
//! The binary installs it (`#[global_allocator]` in `main.rs`); the library never does, so a
//! program linking pargcn keeps its own allocator. Its options are compiled in from
//! `.cargo/config.toml` (`JEMALLOC_SYS_WITH_MALLOC_CONF`), and `_RJEM_MALLOC_CONF` overrides
//! them at run time:
//! - `thp:always`, `metadata_thp:auto`: transparent huge pages for its mappings. The network
//!   on a large cloud allocates and frees blocks of hundreds of MiB, and 4 KiB pages made each
//!   one fault in 512 times more often;
//! - `background_thread:true`, `dirty_decay_ms:1000`, `muzzy_decay_ms:1000`: freed pages go
//!   back to the kernel from a background thread within about two seconds, so a server that
//!   served one large cloud returns to its idle size on its own, with no call from the
//!   pipeline (`tests/lifecycle.rs` checks it through `/metrics`).
//!
//! Why jemalloc (issue 15). It replaced a hand-written allocator: the system allocator below
//! 8 MiB, and above it huge-page mappings parked in a cache for the next allocation of the same
//! size, emptied when a forward pass ended. The issue kept that one only if it won by more than
//! 10 %. On `pargcn bench --network`, one child process per size, two rounds each, back to back
//! on the 2-core machine (ms and MiB, PARGCN end to end / peak resident set):
//!
//! | allocator | 20k points | 100k points |
//! |---|---|---|
//! | hand-written cache | 5,840, 5,924 / 947 | 30,562, 30,888 / 3,342 |
//! | jemalloc, tuned as above | 5,337, 5,214 / 642–693 | 29,939, 30,829 / 2,724 |
//! | mimalloc | 5,306, 5,573 / 682–754 | 28,206, 32,327 / 2,800 |
//! | mimalloc, large OS pages | 5,487, 5,803 / 649–696 | 27,464, 32,877 / 2,800 |
//!
//! The times agree within the machine's noise (±8 % between rounds), so the hand-written cache
//! did not win, and it held 19–32 % more memory at the peak (the blocks it parked). Between the
//! other two, jemalloc had the lowest peak and tells what it holds through a safe interface
//! ([`held`]), and with it the crate has no unsafe code at all. The mimalloc build stays
//! available to rerun the comparison (`--features mimalloc`).

/// The allocator `main.rs` installs.
pub use tikv_jemallocator::Jemalloc;

/// What the allocator holds, bytes (jemalloc's `stats.*`, refreshed by each call).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Held {
    /// Allocated by the program and not yet freed.
    pub allocated: u64,
    /// In pages the allocator has in use (allocations and the free space between them).
    pub active: u64,
    /// Resident in physical memory: active pages, its metadata, and freed pages not yet
    /// returned to the kernel.
    pub resident: u64,
    /// Address space kept mapped for reuse but not resident.
    pub retained: u64,
}

/// The allocator's statistics now, or `None` where they cannot be read or the binary runs
/// on mimalloc.
pub fn held() -> Option<Held> {
    use tikv_jemalloc_ctl::{epoch, stats};
    if cfg!(feature = "mimalloc") {
        return None;
    }
    epoch::advance().ok()?;
    let held = Held {
        allocated: stats::allocated::read().ok()? as u64,
        active: stats::active::read().ok()? as u64,
        resident: stats::resident::read().ok()? as u64,
        retained: stats::retained::read().ok()? as u64,
    };
    (held.resident > 0).then_some(held)
}

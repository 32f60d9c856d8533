//! A global allocator that keeps freed large blocks for the next allocation of the same size,
//! backed by transparent huge pages.
//!
//! Why: the network on a large cloud allocates and frees one [E, 64] f32 matrix after another
//! (1 GiB each at 100k points). The system allocator returns each to the kernel at once, so
//! every new one is faulted in again 4 KiB at a time and zeroed: measured on the 20k-point
//! network bench, 9.8 million page faults and 25 s of system time against 40 s of user time.
//! Blocks of at least [`LARGE`] bytes are therefore mapped directly, advised as huge pages
//! (512× fewer faults where the kernel grants them), and on free parked in a small cache that
//! the next allocation of the same rounded size takes, until [`release_cached`] returns them
//! (the network calls it when a forward pass ends, so an idle server holds nothing).
//!
//! The binary installs it (`#[global_allocator]` in `main.rs`); the library never does, so a
//! program linking pargcn keeps its own allocator. Everywhere but Linux this is the system
//! allocator.
//!
//! This is the crate's only unsafe code (the `[lints]` table denies it everywhere else): each
//! unsafe block says what it relies on.

#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks this large or larger go through the cache.
pub const LARGE: usize = 8 << 20;

/// At most this many bytes stay parked: enough for the two or three [E, 64] matrices a
/// convolution frees and takes again at 100k points, and a bound on what the cache adds to
/// the peak.
pub const CAP: usize = 3 << 30;

/// The allocator: [`System`] below [`LARGE`], cached huge-page mappings above.
pub struct LargeBlocks;

#[cfg(target_os = "linux")]
mod cache {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Huge page size: mapped sizes are rounded up to it.
    const GRAIN: usize = 2 << 20;
    const SLOTS: usize = 32;

    /// Parked blocks as (address, mapped size); 0 marks an empty slot. A fixed array, because
    /// the allocator must not allocate while holding its own lock.
    static PARKED: Mutex<[(usize, usize); SLOTS]> = Mutex::new([(0, 0); SLOTS]);
    /// Bytes parked now (for [`parked_bytes`]).
    static BYTES: AtomicUsize = AtomicUsize::new(0);

    pub fn rounded(size: usize) -> usize {
        size.div_ceil(GRAIN) * GRAIN
    }

    /// A parked block of exactly `size` mapped bytes, if any.
    pub fn take(size: usize) -> Option<*mut u8> {
        let mut parked = PARKED.lock().ok()?;
        let slot = parked.iter_mut().find(|(a, s)| *a != 0 && *s == size)?;
        let address = slot.0;
        *slot = (0, 0);
        BYTES.fetch_sub(size, Ordering::Relaxed);
        Some(address as *mut u8)
    }

    /// Parks a block; unmaps it when every slot is taken or the cache would exceed
    /// [`super::CAP`].
    pub fn park(address: *mut u8, size: usize) {
        if let Ok(mut parked) = PARKED.lock()
            && BYTES.load(Ordering::Relaxed) + size <= super::CAP
            && let Some(slot) = parked.iter_mut().find(|(a, _)| *a == 0)
        {
            *slot = (address as usize, size);
            BYTES.fetch_add(size, Ordering::Relaxed);
            return;
        }
        unmap(address, size);
    }

    /// Unmaps every parked block.
    pub fn release() {
        let blocks = match PARKED.lock() {
            Ok(mut parked) => std::mem::replace(&mut *parked, [(0, 0); SLOTS]),
            Err(_) => return,
        };
        for (address, size) in blocks {
            if address != 0 {
                BYTES.fetch_sub(size, Ordering::Relaxed);
                unmap(address as *mut u8, size);
            }
        }
    }

    pub fn parked_bytes() -> usize {
        BYTES.load(Ordering::Relaxed)
    }

    /// A fresh mapping of `size` bytes (zeroed by the kernel), or null.
    pub fn map(size: usize) -> *mut u8 {
        // SAFETY: an anonymous private mapping with no address hint; the result is checked.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                size,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return std::ptr::null_mut();
        }
        // SAFETY: advice on the range just mapped; failure only means small pages.
        unsafe {
            libc::madvise(p, size, libc::MADV_HUGEPAGE);
        }
        p.cast()
    }

    pub fn unmap(address: *mut u8, size: usize) {
        // SAFETY: `address` and `size` are exactly a mapping made by `map`.
        unsafe {
            libc::munmap(address.cast(), size);
        }
    }
}

/// Returns every parked block to the kernel.
pub fn release_cached() {
    #[cfg(target_os = "linux")]
    cache::release();
}

/// What an idle process should give back: every parked block, and the C allocator's free heap
/// memory (glibc keeps freed chunks below its dynamic mmap threshold, up to 32 MiB each, in
/// its arenas: without a trim a server that once served a large cloud stays that large).
/// The server calls it when its last running job ends.
pub fn release_idle() {
    release_cached();
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free memory of the C allocator to the kernel.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Bytes parked in the cache now.
pub fn parked_bytes() -> usize {
    #[cfg(target_os = "linux")]
    return cache::parked_bytes();
    #[cfg(not(target_os = "linux"))]
    0
}

fn cached(layout: &Layout) -> bool {
    cfg!(target_os = "linux") && layout.size() >= LARGE && layout.align() <= 4096
}

// SAFETY: small layouts are the system allocator's; large ones are whole page-aligned
// mappings (alignment ≤ 4096 is checked), each owned by one caller between alloc and dealloc.
unsafe impl GlobalAlloc for LargeBlocks {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        #[cfg(target_os = "linux")]
        if cached(&layout) {
            let size = cache::rounded(layout.size());
            return cache::take(size).unwrap_or_else(|| cache::map(size));
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        #[cfg(target_os = "linux")]
        if cached(&layout) {
            let size = cache::rounded(layout.size());
            return match cache::take(size) {
                Some(p) => {
                    // SAFETY: a parked block of at least `layout.size()` bytes, ours now.
                    unsafe { std::ptr::write_bytes(p, 0, layout.size()) };
                    p
                }
                None => cache::map(size),
            };
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        #[cfg(target_os = "linux")]
        if cached(&layout) {
            cache::park(ptr, cache::rounded(layout.size()));
            return;
        }
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller's contract is GlobalAlloc::realloc's.
        let new_layout = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        if !cached(&layout) && !cached(&new_layout) {
            // SAFETY: both sides are the system allocator's.
            return unsafe { System.realloc(ptr, layout, new_size) };
        }
        #[cfg(target_os = "linux")]
        if cached(&layout)
            && cached(&new_layout)
            && cache::rounded(layout.size()) == cache::rounded(new_size)
        {
            return ptr;
        }
        // SAFETY: a fresh block for the new layout, the old contents copied, the old freed.
        unsafe {
            let new = self.alloc(new_layout);
            if !new.is_null() {
                std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
                self.dealloc(ptr, layout);
            }
            new
        }
    }
}

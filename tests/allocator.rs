//! The binary's allocator (`pargcn::allocator::Jemalloc`), installed here as this test
//! program's global allocator: what `held` reports follows what the program allocates and
//! frees, which is what `/metrics` shows an operator.

use pargcn::allocator::{Jemalloc, held};

#[global_allocator]
static ALLOCATOR: Jemalloc = Jemalloc;

#[test]
fn held_follows_allocations_and_frees() {
    let before = held().expect("jemalloc's statistics");
    let block = vec![1u8; 256 << 20];
    let during = held().unwrap();
    assert!(
        during.allocated >= before.allocated + (256 << 20),
        "{before:?} → {during:?}"
    );
    // Written pages are resident, and in pages the allocator has in use.
    assert!(during.active >= during.allocated && during.resident >= 256 << 20);
    assert_eq!(block.iter().map(|&b| b as usize).sum::<usize>(), 256 << 20);
    drop(block);
    let after = held().unwrap();
    assert!(
        after.allocated + (200 << 20) < during.allocated,
        "{during:?} → {after:?}"
    );
}

//! libFuzzer target: a point file through the PLY reader (`pargcn::fuzz::reader_target`),
//! every allocation held to twice the input plus a constant (`bounded_alloc`). Run:
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run ply -s none corpus/ply`.
#![no_main]

#[path = "bounded_alloc.rs"]
mod bounded_alloc;

use libfuzzer_sys::fuzz_target;
use pargcn::formats::PointFormat;

#[global_allocator]
static ALLOCATOR: bounded_alloc::Bounded = bounded_alloc::Bounded;

fuzz_target!(|data: &[u8]| {
    bounded_alloc::bounded(data.len(), || {
        pargcn::fuzz::reader_target(data, PointFormat::Ply);
    });
});

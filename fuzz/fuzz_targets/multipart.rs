//! libFuzzer target: a multipart/form-data body through the server's form decoder and the
//! point-file reader it names (`pargcn::fuzz::multipart_target`), every allocation held to
//! twice the input plus a constant (`bounded_alloc`). Run:
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run multipart -s none corpus/multipart`.
#![no_main]

#[path = "bounded_alloc.rs"]
mod bounded_alloc;

use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOCATOR: bounded_alloc::Bounded = bounded_alloc::Bounded;

fuzz_target!(|data: &[u8]| {
    bounded_alloc::bounded(data.len(), || {
        pargcn::fuzz::multipart_target(data);
    });
});

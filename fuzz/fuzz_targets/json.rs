//! libFuzzer target: a JSON body through the strict decoder and the pipeline
//! (`pargcn::fuzz::json_target`). Run: `RUSTC_BOOTSTRAP=1 cargo fuzz run json -s none`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pargcn::model::Models;
use std::sync::OnceLock;

fn models() -> &'static Models {
    static MODELS: OnceLock<Models> = OnceLock::new();
    MODELS.get_or_init(|| Models::with_embedded(None, &burn::tensor::Device::flex()).0)
}

fuzz_target!(|data: &[u8]| {
    pargcn::fuzz::json_target(data, models());
});

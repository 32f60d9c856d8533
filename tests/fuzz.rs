//! A bounded fuzzing loop on stable Rust (`pargcn::fuzz`): mutated JSON and protobuf bodies
//! made from the case files, through the decoders and the pipeline, `PARGCN_FUZZ_CASES` of
//! them (30,000 by default, about 12 s here: the same work on every machine; CI runs the
//! default). A panic, or an answer with a
//! number that is not finite, fails the test; the input is written to
//! `target/fuzz-failures/` to replay. The seeds are also written as `fuzz/`'s libFuzzer corpus.
//!
//! The point-file readers and the multipart decoder get a loop of their own, bounded by a
//! count of cases (the same work on every machine), from `pargcn::fuzz::reader_seeds`.

mod common;

use pargcn::formats::PointFormat;
use pargcn::fuzz::{
    Mutator, Outcome, json_target, multipart_target, protobuf_target, reader_seeds, reader_target,
};
use prost::Message;

fn seeds() -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    for method in ["lpsp", "uniform", "pargcn"] {
        let mut v: serde_json::Value = serde_json::from_str(&common::shiphull()).unwrap();
        v["method"] = method.into();
        v.as_object_mut().unwrap().remove("correction");
        out.push(v);
    }
    let mut v = out[0].clone();
    v["fit"] = serde_json::json!({"kind": "bspline", "degree": [2, 2], "levels": 2});
    v["correction"] = serde_json::json!({"iterations": 3, "boundary": "slide"});
    out.push(v);
    out
}

fn protobuf_of(v: &serde_json::Value) -> Vec<u8> {
    let mut r: pargcn::pipeline::Request = serde_json::from_value(v.clone()).unwrap();
    r.method = pargcn::pipeline::MethodName::Lpsp;
    pargcn::service::proto::request_to_proto(&r).encode_to_vec()
}

#[test]
fn mutated_requests_never_panic_and_answers_are_finite() {
    let cases: usize = std::env::var("PARGCN_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30_000);
    let (models, _) = pargcn::model::Models::with_embedded(None, &burn::tensor::Device::flex());
    let seeds = seeds();
    let json_seeds: Vec<Vec<u8>> = seeds.iter().map(|v| v.to_string().into_bytes()).collect();
    let proto_seeds: Vec<Vec<u8>> = seeds.iter().map(protobuf_of).collect();
    write_seed_corpus(&json_seeds, &proto_seeds);
    let mut mutator = Mutator::new(
        std::env::var("PARGCN_FUZZ_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(1),
    );
    let mut counts = std::collections::BTreeMap::<(&str, String), usize>::new();
    for case in 0..cases {
        let s = case % seeds.len();
        let (target, input): (&str, Vec<u8>) = match case % 3 {
            0 => (
                "json-value",
                mutator.json(&seeds[s]).to_string().into_bytes(),
            ),
            1 => ("json-bytes", mutator.bytes(&json_seeds[s])),
            _ => ("protobuf", mutator.bytes(&proto_seeds[s])),
        };
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match target {
            "protobuf" => protobuf_target(&input, &models),
            _ => json_target(&input, &models),
        }));
        let outcome = match result {
            Ok(o) => o,
            Err(_) => keep_failure(target, case, &input),
        };
        *counts.entry((target, format!("{outcome:?}"))).or_default() += 1;
    }
    println!("{cases} cases: {counts:?}");
    // The loop must reach the pipeline, not only the decoders.
    let answered: usize = counts
        .iter()
        .filter(|((_, o), _)| o == &format!("{:?}", Outcome::Answered))
        .map(|(_, n)| n)
        .sum();
    assert!(answered > 0, "{counts:?}");
}

/// The seeds as the libFuzzer corpus of `fuzz/` (git-ignored), for `cargo fuzz run json
/// fuzz/corpus/json` after a test run.
fn write_seed_corpus(json: &[Vec<u8>], protobuf: &[Vec<u8>]) {
    let root = common::root().join("fuzz/corpus");
    for (target, seeds) in [("json", json), ("protobuf", protobuf)] {
        let dir = root.join(target);
        if std::fs::create_dir_all(&dir).is_ok() {
            for (k, bytes) in seeds.iter().enumerate() {
                let _ = std::fs::write(dir.join(format!("seed-{k}")), bytes);
            }
        }
    }
}

/// The format a reader seed's target reads.
fn format_of(target: &str) -> Option<PointFormat> {
    Some(match target {
        "ply" => PointFormat::Ply,
        "pcd" => PointFormat::Pcd,
        "xyz" => PointFormat::Text,
        "obj" => PointFormat::Obj,
        "las" => PointFormat::Las,
        "e57" => PointFormat::E57,
        _ => return None,
    })
}

#[test]
fn mutated_point_files_and_forms_never_panic() {
    let cases: usize = std::env::var("PARGCN_FUZZ_READER_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let seeds = reader_seeds();
    // Every seed is read as it is: the loop starts from files the readers take.
    for (target, bytes) in &seeds {
        let outcome = match format_of(target) {
            Some(format) => reader_target(bytes, format),
            None => multipart_target(bytes),
        };
        assert_eq!(outcome, Outcome::Answered, "the {target} seed");
    }
    let root = common::root().join("fuzz/corpus");
    for (k, (target, bytes)) in seeds.iter().enumerate() {
        let dir = root.join(target);
        if std::fs::create_dir_all(&dir).is_ok() {
            let _ = std::fs::write(dir.join(format!("seed-{k}")), bytes);
        }
    }
    let mut mutator = Mutator::new(2);
    let mut counts = std::collections::BTreeMap::<(&str, String), usize>::new();
    for case in 0..cases {
        let (target, seed) = &seeds[case % seeds.len()];
        let input = mutator.bytes(seed);
        let result =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match format_of(target) {
                Some(format) => reader_target(&input, format),
                None => multipart_target(&input),
            }));
        let Ok(outcome) = result else {
            keep_failure(target, case, &input)
        };
        *counts.entry((target, format!("{outcome:?}"))).or_default() += 1;
    }
    println!("{cases} cases: {counts:?}");
}

/// Writes the input of a case that panicked to `target/fuzz-failures/`, and fails the test.
fn keep_failure(target: &str, case: usize, input: &[u8]) -> ! {
    let dir = common::root().join("target/fuzz-failures");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{target}-{case}"));
    std::fs::write(&path, input).unwrap();
    panic!(
        "case {case} ({target}) panicked; input in {}",
        path.display()
    );
}

//! The cheap rules of ARCHITECTURE.md that grep can check: every file says why it exists,
//! the geometry and the fit know nothing of networks, serialization or HTTP, no test is
//! skipped, and the README's test command is the one CI runs.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["src", "tests", "benches"] {
        let d = root().join(dir);
        if d.is_dir() {
            rust_files(&d, &mut files);
        }
    }
    files
}

#[test]
fn every_file_starts_with_a_module_doc() {
    for path in sources() {
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with("//!"),
            "{} must open with a //! comment saying why it exists",
            path.display()
        );
    }
}

#[test]
fn geometry_and_fit_know_nothing_of_networks_serialization_or_http() {
    let forbidden = [
        "burn",
        "axum",
        "tokio",
        "hyper",
        "tower",
        "serde",
        "crate::pipeline",
        "crate::eval",
        "crate::bench",
        "crate::formats",
        "las::",
        "e57::",
    ];
    for stage in ["src/geometry", "src/fit", "src/synth"] {
        let mut files = Vec::new();
        rust_files(&root().join(stage), &mut files);
        assert!(!files.is_empty());
        for path in files {
            let text = std::fs::read_to_string(&path).unwrap();
            for line in text
                .lines()
                .filter(|l| l.trim_start().starts_with("use ") || l.contains("::"))
            {
                for word in forbidden {
                    assert!(
                        !line.contains(word),
                        "{} uses {word}: {line}",
                        path.display()
                    );
                }
            }
        }
    }
    // The fit does not know how parameters were found.
    let mut files = Vec::new();
    rust_files(&root().join("src/fit"), &mut files);
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            !text.contains("crate::geometry"),
            "{} depends on the geometry",
            path.display()
        );
    }
}

/// Lines of the Rust files under `stage` that mention any of `words` in code (`use` lines and
/// paths).
fn mentions(stage: &str, words: &[&str]) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(&root().join(stage), &mut files);
    assert!(!files.is_empty(), "{stage} has no Rust files");
    let mut hits = Vec::new();
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .filter(|l| l.trim_start().starts_with("use ") || l.contains("::"))
        {
            for word in words {
                if line.contains(word) {
                    hits.push(format!("{}: {line}", path.display()));
                }
            }
        }
    }
    hits
}

#[test]
fn the_service_knows_nothing_of_how_a_weight_is_computed() {
    // The service calls the pipeline and the registry; it never reaches into the geometry,
    // the fit, the network's tensors or the trainer.
    let hits = mentions(
        "src/service",
        &[
            "crate::geometry",
            "crate::fit",
            "crate::train",
            "burn::",
            "crate::synth",
        ],
    );
    assert!(hits.is_empty(), "{hits:#?}");
    // The model, the trainer and the file formats know no HTTP.
    for stage in ["src/model", "src/train", "src/formats"] {
        let hits = mentions(
            stage,
            &["axum", "tokio", "hyper", "tower", "crate::service"],
        );
        assert!(hits.is_empty(), "{hits:#?}");
    }
}

#[test]
fn no_test_is_skipped_and_no_file_is_a_grab_bag() {
    let me = root().join("tests/tidy.rs");
    for path in sources().into_iter().filter(|p| *p != me) {
        let text = std::fs::read_to_string(&path).unwrap();
        for marker in ["#[ignore", "#[should_panic"] {
            assert!(!text.contains(marker), "{} has {marker}", path.display());
        }
        let name = path.file_name().unwrap().to_string_lossy();
        assert!(
            !["utils.rs", "helpers.rs", "misc.rs"].contains(&name.as_ref()),
            "{}",
            path.display()
        );
    }
}

#[test]
fn ci_runs_the_readme_test_command() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let ci = std::fs::read_to_string(root().join(".ci/run")).unwrap();
    let command = "cargo test --release";
    assert!(readme.contains(command), "README.md must give `{command}`");
    assert!(
        ci.lines().any(|l| l.trim_start().starts_with(command)),
        ".ci/run must run `{command}`"
    );
}

#[test]
fn unsafe_code_is_the_allocators_and_only_the_binary_installs_it() {
    // The library's and the binary's sources (tests/allocator.rs installs it for its own test).
    let mut files = Vec::new();
    rust_files(&root().join("src"), &mut files);
    assert!(!files.is_empty());
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        let name = path
            .strip_prefix(root())
            .unwrap()
            .to_string_lossy()
            .replace('\\', "/");
        let code: Vec<&str> = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect();
        if name != "src/allocator.rs" {
            assert!(
                !code.iter().any(|l| l.contains("unsafe ")),
                "{name} has unsafe code"
            );
        }
        if name != "src/main.rs" {
            assert!(
                !code.iter().any(|l| l.contains("#[global_allocator]")),
                "{name} installs a global allocator"
            );
        }
    }
}

/// Checkpoint metadata records provenance as `name@version` or a path relative to the
/// repository, never an absolute path of the machine that trained it.
#[test]
fn model_metadata_names_no_absolute_path() {
    let models = root().join("models");
    for name in std::fs::read_dir(&models).unwrap() {
        for version in std::fs::read_dir(name.unwrap().path()).unwrap() {
            let path = version.unwrap().path().join("model.json");
            let Ok(text) = std::fs::read_to_string(&path) else {
                continue;
            };
            let value: serde_json::Value = serde_json::from_str(&text).unwrap();
            let mut strings = Vec::new();
            collect_strings(&value, &mut strings);
            for s in strings {
                assert!(
                    !s.starts_with('/') && !s.contains(":\\") && !s.contains(" /"),
                    "{}: '{s}' is an absolute path",
                    path.display()
                );
            }
        }
    }
}

fn collect_strings(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Array(a) => a.iter().for_each(|x| collect_strings(x, out)),
        serde_json::Value::Object(o) => o.values().for_each(|x| collect_strings(x, out)),
        _ => {}
    }
}

#[test]
fn the_embedded_examples_are_the_case_files_and_the_viewer_names_no_other_host() {
    for name in ["shiphull-264", "car-1132"] {
        let embedded = std::fs::read(root().join(format!("assets/examples/{name}.json"))).unwrap();
        let case = std::fs::read(root().join(format!("../shared/cases/real/{name}.json"))).unwrap();
        assert!(
            embedded == case,
            "assets/examples/{name}.json differs from the case file"
        );
    }
    for file in ["index.html", "viewer.js", "viewer.css"] {
        let text = std::fs::read_to_string(root().join("assets/viewer").join(file)).unwrap();
        for other in ["http://", "https://", "//cdn", "@import"] {
            assert!(!text.contains(other), "assets/viewer/{file} names {other}");
        }
    }
}

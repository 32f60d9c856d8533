//! The cheap rules of ARCHITECTURE.md that a reader of the sources can check: every file says
//! why it exists, the geometry and the fit know nothing of networks, serialization or HTTP
//! (read from whole `use` items, not single lines), no test is skipped, and the README's test
//! command is the one CI runs.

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

/// The module path of a source file: `src/geometry/solve.rs` is `crate::geometry::solve`,
/// `src/fit/mod.rs` is `crate::fit`.
fn module_of(path: &Path) -> Vec<String> {
    let rel = path.strip_prefix(root().join("src")).unwrap();
    let mut module = vec!["crate".to_string()];
    for part in rel.with_extension("").iter() {
        let part = part.to_string_lossy();
        if part != "mod" && part != "lib" && part != "main" {
            module.push(part.to_string());
        }
    }
    module
}

/// Splits `a, b::{c, d}, e` at the commas outside braces.
fn split_top(list: &str) -> Vec<&str> {
    let (mut depth, mut start, mut parts) = (0usize, 0usize, Vec::new());
    for (i, c) in list.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&list[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts.push(&list[start..]);
    parts
        .into_iter()
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .collect()
}

/// Every path a use tree names: `a::{b, c::{d as e, self}}` is `a::b`, `a::c::d`, `a::c`.
fn expand_use_tree(prefix: &str, tree: &str, out: &mut Vec<String>) {
    let tree = tree.trim();
    let join = |a: &str, b: &str| {
        if a.is_empty() {
            b.to_string()
        } else if b == "self" {
            a.to_string()
        } else {
            format!("{a}::{b}")
        }
    };
    match tree.find('{') {
        Some(open) => {
            let head = tree[..open].trim().trim_end_matches("::");
            let close = tree.rfind('}').expect("a use tree's braces close");
            let prefix = join(prefix, head);
            for item in split_top(&tree[open + 1..close]) {
                expand_use_tree(&prefix, item, out);
            }
        }
        None => {
            let path = tree.split(" as ").next().unwrap().trim();
            out.push(join(prefix, path));
        }
    }
}

/// The absolute paths of every `use` item in `text` (however many lines each spans), with
/// `self::` and `super::` resolved against `module`.
fn use_paths(text: &str, module: &[String]) -> Vec<String> {
    let code: String = text
        .lines()
        .map(|l| l.split("//").next().unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    let mut paths = Vec::new();
    let mut rest = code.as_str();
    while let Some(at) = rest.find("use ") {
        let before = rest[..at].trim_end();
        let item_start = before.is_empty()
            || before.ends_with(';')
            || before.ends_with('}')
            || before.ends_with('{')
            || before.ends_with(']')
            || before.ends_with("pub")
            || before.ends_with(')');
        let after = &rest[at + 4..];
        let Some(end) = after.find(';') else { break };
        if item_start {
            let mut expanded = Vec::new();
            expand_use_tree("", &after[..end].replace('\n', " "), &mut expanded);
            for path in expanded {
                let mut parts: Vec<&str> = path.split("::").map(str::trim).collect();
                let mut base: Vec<String> = Vec::new();
                if parts[0] == "self" || parts[0] == "super" {
                    base = module.to_vec();
                    while parts.first() == Some(&"super") {
                        base.pop();
                        parts.remove(0);
                    }
                    if parts.first() == Some(&"self") {
                        parts.remove(0);
                    }
                }
                base.extend(parts.iter().map(|p| p.to_string()));
                paths.push(base.join("::"));
            }
        }
        rest = &after[end..];
    }
    paths
}

#[test]
fn use_items_are_read_whole() {
    let module = vec!["crate".to_string(), "fit".to_string(), "basis".to_string()];
    let text = "use std::io;\nuse crate::{\n    fit::Surface, // the patch\n    model::{\n        Pargcn as Net, self},\n};\nuse super::super::train::Step;\nfn f() { let _ = 1; }\n";
    assert_eq!(
        use_paths(text, &module),
        [
            "std::io",
            "crate::fit::Surface",
            "crate::model::Pargcn",
            "crate::model",
            "crate::train::Step",
        ]
    );
}

#[test]
fn geometry_and_fit_know_nothing_of_networks_serialization_or_http() {
    // Crates and stages: a `use` item naming one, however it is grouped or spread over lines.
    let forbidden = [
        "burn",
        "axum",
        "tokio",
        "hyper",
        "tower",
        "serde",
        "serde_json",
        "prost",
        "las",
        "e57",
        "crate::model",
        "crate::train",
        "crate::service",
        "crate::pipeline",
        "crate::eval",
        "crate::bench",
        "crate::formats",
    ];
    let names = |path: &str, word: &str| path == word || path.starts_with(&format!("{word}::"));
    for stage in [
        "src/geometry",
        "src/boundary",
        "src/fit",
        "src/synth",
        "src/shape",
    ] {
        let mut files = Vec::new();
        rust_files(&root().join(stage), &mut files);
        assert!(!files.is_empty());
        for path in files {
            let text = std::fs::read_to_string(&path).unwrap();
            let module = module_of(&path);
            for used in use_paths(&text, &module) {
                for word in forbidden {
                    assert!(!names(&used, word), "{} uses {used}", path.display());
                }
                // The fit does not know how parameters were found.
                if stage == "src/fit" {
                    assert!(
                        !names(&used, "crate::geometry"),
                        "{} depends on the geometry: {used}",
                        path.display()
                    );
                }
                // The geometry is below the boundary finder and the shape.
                if stage == "src/geometry" {
                    for above in ["crate::boundary", "crate::shape"] {
                        assert!(!names(&used, above), "{} uses {used}", path.display());
                    }
                }
            }
            // Paths written out in code, without a `use`.
            for line in text
                .lines()
                .filter(|l| !l.trim_start().starts_with("//") && l.contains("::"))
            {
                for word in forbidden {
                    assert!(
                        !line.contains(&format!("{word}::")),
                        "{} uses {word}: {line}",
                        path.display()
                    );
                }
                if stage == "src/fit" {
                    assert!(
                        !line.contains("crate::geometry"),
                        "{} depends on the geometry: {line}",
                        path.display()
                    );
                }
            }
        }
    }
}

/// The `use` items and code lines of the Rust files under `stage` that name any of `words`.
fn mentions(stage: &str, words: &[&str]) -> Vec<String> {
    let mut files = Vec::new();
    rust_files(&root().join(stage), &mut files);
    assert!(!files.is_empty(), "{stage} has no Rust files");
    let mut hits = Vec::new();
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        for used in use_paths(&text, &module_of(&path)) {
            for word in words {
                if used.starts_with(word.trim_end_matches("::")) {
                    hits.push(format!("{}: use {used}", path.display()));
                }
            }
        }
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
fn no_unsafe_code_and_only_the_binary_installs_the_allocator() {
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
        assert!(
            !code
                .iter()
                .any(|l| l.contains("unsafe ") || l.contains("unsafe(")),
            "{name} has unsafe code"
        );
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

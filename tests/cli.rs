//! The `pargcn` binary as a user runs it: exit codes, stdout, one-line errors.

use std::io::Write;
use std::process::{Command, Stdio};

fn pargcn() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pargcn"))
}

/// Runs `pargcn ARGS`, asserting that it succeeds; returns its output.
fn run_ok(args: &[&str]) -> std::process::Output {
    let out = pargcn().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "pargcn {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `pargcn parameterize -` with `body` on standard input.
fn parameterize_stdin(body: &str) -> std::process::Output {
    let mut child = pargcn()
        .args(["parameterize", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(body.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn shiphull() -> String {
    format!(
        "{}/../shared/cases/real/shiphull-264.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn parameterize_prints_a_response() {
    let out = run_ok(&["parameterize", &shiphull(), "--method", "lpsp"]);
    let response: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(response["params"].as_array().unwrap().len(), 264);
    assert_eq!(response["method"], "lpsp");
    let mse = response["mse"].as_f64().unwrap();
    assert!(
        (mse / 1.185e-5 - 1.0).abs() < 0.03,
        "bicubic lpsp + post on the ship hull: {mse}"
    );
    assert_eq!(
        response["surface"]["control_points"]
            .as_array()
            .unwrap()
            .len(),
        16
    );
    assert!(response["param_error"]["rms"].as_f64().unwrap() < 0.1);
}

#[test]
fn parameterize_reads_stdin() {
    let body = r#"{"points": [[0,0,0],[1,0,0],[1,1,0],[0,1,0],[0.5,0.5,0.2]],
                   "boundary": {"indices": [0,1,2,3], "uv": [[0,0],[1,0],[1,1],[0,1]]},
                   "method": "recd", "radius": 2.0, "fit": null}"#;
    let out = parameterize_stdin(body);
    assert!(out.status.success());
    let response: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let uv = &response["params"][4];
    assert!(
        (uv[0].as_f64().unwrap() - 0.5).abs() < 1e-12
            && (uv[1].as_f64().unwrap() - 0.5).abs() < 1e-12
    );
}

#[test]
fn bad_input_is_a_one_line_error_and_a_failure() {
    for (body, needle) in [
        (
            r#"{"points": [[0,0,0]], "boundary": {"indices": [0, 0, 0], "uv": [[0,0],[1,0],[0,1]]}}"#,
            "boundary.indices[1]",
        ),
        (
            r#"{"points": [[0,0,0],[1,0,0],[0,1,0]], "boundary": {"indices": [0,1,2], "uv": [[0,0],[1,0],[0,1]]}, "model": "nonexistent@3"}"#,
            "model 'nonexistent@3' is not loaded",
        ),
        (r#"{"points": "#, "malformed request"),
    ] {
        let out = parameterize_stdin(body);
        assert!(!out.status.success());
        assert!(out.stdout.is_empty());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{err}");
    }
    let out = pargcn()
        .args(["parameterize", "/nonexistent.json"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}

#[test]
fn eval_prints_table_one_and_json() {
    let out = run_ok(&["eval", "--clouds", "2", "--interior", "60", "--wide"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Table 1 (a)") && text.contains("Table 1 (b)"));
    // The wide set: its own tables and its lines in the ratio table.
    assert!(
        text.contains("wide clouds (the training distribution"),
        "{text}"
    );
    assert!(text.contains("wide clouds, B-spline of bidegree"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("wide bezier")), "{text}");
    for row in ["uniform", "recd + post", "lpsp + post", "pargcn + post"] {
        assert!(text.lines().any(|l| l.starts_with(row)), "{row} in\n{text}");
    }
    // The paper's rows (a) beside ours, and the B-spline tables.
    assert!(
        text.lines()
            .any(|l| l.starts_with("paper pargcn") && l.contains("1.690e-5")),
        "{text}"
    );
    assert!(text.contains("exact clouds, B-spline of bidegree (d, d), 4 levels"));
    assert!(text.contains("Best PARGCN variant / best LPSP variant"));
    let out = run_ok(&["eval", "--json", "--cases", &shiphull()]);
    let cells: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    // (8 variants, the embedded network's two among them, + true_uv) × 2 fits × 4 degrees.
    assert_eq!(cells.len(), 72);
    let find = |method: &str, fit: &str, d: usize| {
        cells
            .iter()
            .find(|c| {
                c["method"] == method
                    && c["fit"] == fit
                    && c["degree"] == d
                    && c["postprocess"] == false
            })
            .unwrap_or_else(|| panic!("no {method} {fit} d={d}"))["mean_mse"]
            .as_f64()
            .unwrap()
    };
    assert!(find("pargcn", "bezier", 3).is_finite());
    assert!((find("recd", "bezier", 2) / 7.893e-4 - 1.0).abs() < 0.01);
    // 361 poles (smoothed) against 16: at the same parameters, the B-spline fits closer.
    for method in ["lpsp", "true_uv"] {
        assert!(find(method, "bspline", 3) < 0.1 * find(method, "bezier", 3));
    }
}

/// Two networks side by side: each has its rows, named, and the best-against-LPSP table has
/// a line per network and fit; on the ship hull the LPSP-prior network is within a few per
/// cent of LPSP, the paper-schedule network (no prior, far less training) behind it.
#[test]
fn eval_compares_several_networks() {
    let models = format!("{}/models", env!("CARGO_MANIFEST_DIR"));
    let out = run_ok(&[
        "eval",
        "--cases",
        &shiphull(),
        "--models",
        &models,
        "--model",
        "pargcn-d2@1",
        "pargcn-d2-paper@1",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    for row in ["pargcn-d2@1 + post", "pargcn-d2-paper@1 + post"] {
        assert!(text.lines().any(|l| l.starts_with(row)), "{row} in\n{text}");
    }
    assert!(text.contains("(e) face, B-spline, 4 levels"));
    let ratio = |label: &str| -> Vec<f64> {
        let line = text
            .lines()
            .find(|l| l.starts_with(label))
            .unwrap_or_else(|| panic!("{label} in\n{text}"));
        line.split_whitespace()
            .rev()
            .take(4)
            .map(|x| x.parse().unwrap())
            .collect()
    };
    for r in ratio("shiphull-264 bezier     pargcn-d2@1 ") {
        assert!((0.9..1.05).contains(&r), "{r}");
    }
    for r in ratio("shiphull-264 bezier     pargcn-d2-paper@1") {
        assert!(r > 1.0, "{r}");
    }
}

#[test]
fn eval_tolerance_compares_the_adaptive_fit_with_uniform_levels() {
    let out = run_ok(&[
        "eval",
        "--no-network",
        "--cases",
        &shiphull(),
        "--tolerance",
        "1e-3",
        "--relative",
        "--json",
    ]);
    let all: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = all["tolerance"].as_array().unwrap();
    // Uniform levels up to the first that meets T (L3 on shiphull-264), then the adaptive fit.
    let fits: Vec<&str> = rows.iter().map(|r| r["fit"].as_str().unwrap()).collect();
    assert_eq!(fits, ["L1", "L2", "L3", "adaptive"], "{all}");
    let t = rows[0]["tolerance"].as_f64().unwrap();
    assert!((t / (1e-3 * 0.8167737522292526) - 1.0).abs() < 1e-9, "{t}");
    for r in rows {
        let met = r["met"].as_bool().unwrap();
        assert_eq!(met, r["max_distance"].as_f64().unwrap() <= t, "{r}");
    }
    assert!(rows[3]["met"].as_bool().unwrap());
    assert!(rows[3]["poles"].as_u64().unwrap() * 2 <= rows[2]["poles"].as_u64().unwrap());
}

#[test]
fn bench_prints_its_table() {
    let out = run_ok(&["bench", "--sizes", "200", "--reps", "3"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("peak MiB") && text.contains("BiCGSTAB"));
    // --network takes --reps too.
    let out = run_ok(&[
        "bench",
        "--network",
        "--sizes",
        "200",
        "--reps",
        "2",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(rows[0]["reps"], 2, "{rows}");
    assert!(rows[0]["frozen"].as_f64().unwrap() > 0.0, "{rows}");
    // --lpsp-only skips the dense methods; the ILU(0) tables stay, at rounding residuals.
    let out = run_ok(&[
        "bench",
        "--sizes",
        "200",
        "--reps",
        "2",
        "--lpsp-only",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(rows[0]["uniform_total"].is_null(), "{rows}");
    for residual in ["post_ilu_residual", "ilu_residual", "lu_residual"] {
        assert!(
            rows[0][residual].as_f64().unwrap() < 1e-12,
            "{residual}: {rows}"
        );
    }
    // --correction: both real clouds, both fits, each correction kept and improving.
    let cases = format!("{}/../shared/cases/real", env!("CARGO_MANIFEST_DIR"));
    let out = run_ok(&[
        "bench",
        "--correction",
        "--cases",
        &cases,
        "--reps",
        "1",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 4, "{rows}");
    for row in rows.as_array().unwrap() {
        let (first, last) = (
            row["first_mse"].as_f64().unwrap(),
            row["final_mse"].as_f64().unwrap(),
        );
        assert!(row["iterations"].as_u64().unwrap() >= 1, "{row}");
        assert!(
            last <= first && last > 0.0 && row["correction_ms"].as_f64().unwrap() > 0.0,
            "{row}"
        );
    }
    // --kernels: every choice a code comment justifies, timed against its alternative; the
    // two answers agree (the SIMD kernels bit for bit), so a faster wrong kernel fails here.
    let out = run_ok(&["bench", "--kernels", "--reps", "1", "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    for code in [
        "model/line_graph_ops.rs",
        "model/inference.rs",
        "model/frozen.rs",
        "main.rs",
        "geometry/postprocess.rs",
        "fit/projection.rs",
        "fit/ppform.rs",
        "geometry/cloud.rs",
        "geometry/mmatrix_lu.rs",
        "geometry/delaunay.rs",
        "geometry/solve.rs",
        "geometry/sparse.rs",
        "geometry/radius_graph.rs",
        "service/state.rs",
    ] {
        assert!(rows.iter().any(|r| r["code"] == code), "{code}: {rows:?}");
    }
    // The server's light requests run inline, against the work pool.
    assert!(
        rows.iter()
            .any(|r| r["code"] == "service/state.rs" && r["chosen"] == "inline"),
        "{rows:?}"
    );
    for row in rows {
        assert!(
            row["chosen_ms"].as_f64().unwrap() > 0.0
                && row["alternative_ms"].as_f64().unwrap() > 0.0,
            "{row}"
        );
        if let Some(d) = row["difference"].as_f64() {
            let exact = row["code"] == "model/line_graph_ops.rs"
                || row["code"] == "geometry/sparse.rs"
                || row["code"] == "geometry/radius_graph.rs";
            // The output layer's two summation orders: f32 rounding of 64 terms near 1.
            let bound = if row["code"] == "model/frozen.rs" {
                1e-4
            } else {
                1e-9
            };
            assert!(if exact { d == 0.0 } else { d < bound }, "{row}");
        }
    }
}

#[test]
fn eval_corrections_has_pargcn_rows() {
    let out = run_ok(&["eval", "--cases", &shiphull(), "--corrections", "--json"]);
    let all: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cells = all["corrections"].as_array().unwrap();
    for post in [false, true] {
        for fit in ["4x4", "19x19"] {
            let c = cells
                .iter()
                .find(|c| c["method"] == "pargcn" && c["postprocess"] == post && c["fit"] == fit)
                .unwrap_or_else(|| panic!("no pargcn row (post {post}, {fit}): {all}"));
            let e: Vec<f64> = (0..3)
                .map(|k| c["closest_mse"][k].as_f64().unwrap())
                .collect();
            // Correction never worsens the closest-point error it minimizes.
            assert!(e[2] <= e[0] && e[2] > 0.0, "{c}");
        }
    }
}

#[test]
fn model_init_info_and_pargcn_parameterize() {
    let dir = std::env::temp_dir().join(format!("pargcn-cli-models-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("pargcn-d2").join("7");
    let (out_s, dir_s) = (
        out.to_string_lossy().into_owned(),
        dir.to_string_lossy().into_owned(),
    );
    run_ok(&["model", "init", "--degree", "2", "--out", &out_s]);
    // A second init does not overwrite the checkpoint unless told to.
    let again = pargcn()
        .args(["model", "init", "--degree", "2", "--out", &out_s])
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    run_ok(&["model", "init", "--degree", "2", "--out", &out_s, "--force"]);
    // A reader that goes away at once (`model info | head -c 0`): a quiet success, no panic.
    let mut child = pargcn()
        .args(["model", "info", &out_s])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let closed = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&closed.stderr);
    assert!(
        closed.status.success() && !stderr.contains("panicked"),
        "{stderr}"
    );
    let info = run_ok(&["model", "info", &out_s]);
    let meta: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(meta["parameter_count"], 80_641);
    assert_eq!(
        (meta["name"].as_str(), meta["version"].as_str()),
        (Some("pargcn-d2"), Some("7"))
    );
    let with_dir = [
        "parameterize",
        &shiphull(),
        "--method",
        "pargcn",
        "--models",
        &dir_s,
    ];
    // A new version is not the default until promoted.
    let run = run_ok(&with_dir);
    let response: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(response["model"]["version"], "1");
    run_ok(&["model", "promote", "pargcn-d2@7", "--models", &dir_s]);
    let run = run_ok(&with_dir);
    let response: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(response["model"]["version"], "7");
    // Promoting what is not there is refused, and the default stays.
    let refused = pargcn()
        .args(["model", "promote", "pargcn-d2@8", "--models", &dir_s])
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert_eq!(
        std::fs::read_to_string(dir.join("DEFAULT")).unwrap().trim(),
        "pargcn-d2@7"
    );
    assert_eq!(response["params"].as_array().unwrap().len(), 264);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_soak_and_load_benches_run_and_see_no_unexpected_answer() {
    let cases = common_cases();
    // A short soak: every kind of the mix answered with its expected status, no 5xx.
    let out = run_ok(&["bench", "--soak", "3", "--json", "--cases", &cases]);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["server_errors"], 0, "{report}");
    assert_eq!(
        report["unexpected"].as_array().unwrap().len(),
        0,
        "{report}"
    );
    assert!(report["requests"].as_u64().unwrap() > 13, "{report}");
    // The hostile share ran beside the mix (each of its answers expected, as above), and the
    // light lane's latencies were kept apart.
    assert!(
        report["hostile_requests"].as_u64().unwrap() >= 2,
        "{report}"
    );
    assert!(report["light_requests"].as_u64().unwrap() >= 1, "{report}");
    assert!(report["light_p99_ms"].as_f64().unwrap() > 0.0, "{report}");
    let load = run_ok(&[
        "bench",
        "--load",
        &format!("{cases}/shiphull-264.json"),
        "--requests",
        "10",
        "--json",
    ]);
    let rows: serde_json::Value = serde_json::from_slice(&load.stdout).unwrap();
    let methods: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["method"].as_str().unwrap())
        .collect();
    assert_eq!(methods, ["lpsp", "lpsp (protobuf)", "pargcn"], "{rows}");
    for row in rows.as_array().unwrap() {
        // Each answer was decoded in its own encoding: the pipeline time the server reports.
        for key in [
            "throughput",
            "saturated_throughput",
            "library_throughput",
            "server_pipeline_ms",
        ] {
            let rate = row[key].as_f64().unwrap();
            assert!(rate.is_finite() && rate > 0.0, "{key}: {row}");
        }
    }
}

fn common_cases() -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/cases/real")
        .display()
        .to_string()
}

//! Scans in, CAD out, checked by a real CAD kernel: the two case clouds, without boundary or
//! true parameters, sent as binary PLY scans over real TCP; every STEP and IGES answer read
//! back by Open CASCADE (one valid face, the answered surface to 1e-9 of the cloud's extent)
//! and every OBJ and STL answer parsed with its triangle count.

mod common;

use common::{Server, case_points, multipart, request, root, scan_ply, setup};
use pargcn::pipeline::Response;
use serde_json::json;

fn post(server: &Server, ply: &[u8], options: &str, accept: &str, query: &str) -> common::Reply {
    let (content_type, body) = multipart(&[
        ("cloud", Some("scan.ply"), "application/octet-stream", ply),
        ("options", None, "application/json", options.as_bytes()),
    ]);
    request(
        &server.addr,
        "POST",
        &format!("/v1/parameterize{query}"),
        &[("Content-Type", &content_type), ("Accept", accept)],
        &body,
    )
}

#[test]
fn step_and_iges_answers_read_back_in_open_cascade_as_the_answered_surface() {
    let python = setup("cad/setup-occ.sh");
    let server = Server::start(&[]);
    let out_dir = root().join("target/cad-check");
    std::fs::create_dir_all(&out_dir).unwrap();
    let mut files = Vec::new();
    for case in ["shiphull-264", "car-1132"] {
        let points = case_points(case);
        let ply = scan_ply(&points);
        let extent = common::extent(&points);
        let mut fits = vec![
            ("bezier", json!({"kind": "bezier", "degree": [3, 3]})),
            (
                "bspline",
                json!({"kind": "bspline", "degree": [3, 3], "levels": 4}),
            ),
        ];
        // Non-uniform knots (a tolerance fit), and Open CASCADE's own projection of every
        // point onto the surface read back from STEP and IGES must find it within T.
        let within = 1e-3 * extent;
        if case == "shiphull-264" {
            fits.push(("tolerance", json!({"kind": "bspline", "tolerance": within})));
        }
        for (fit_name, fit) in &fits {
            let options = json!({"fit": fit, "correction": {"iterations": 20}}).to_string();
            let reply = post(&server, &ply, &options, "application/json", "");
            assert_eq!(reply.status, 200, "{}", reply.text());
            let answer: Response = serde_json::from_slice(&reply.body).unwrap();
            let boundary = answer.boundary.as_ref().unwrap();
            assert!(boundary.detected && boundary.corners.is_some());
            // The targets: half of FreeCAD 0.20 approxSurface's closest-point MSE after
            // 20 corrections, which also needs no boundary.
            let target = match (case, *fit_name) {
                ("shiphull-264", "bezier") => Some(3.45e-6 / 2.0),
                ("car-1132", "bezier") => Some(1.00e-5 / 2.0),
                ("car-1132", "bspline") => Some(1.86e-8 / 2.0),
                _ => None,
            };
            if *fit_name == "tolerance" {
                assert_eq!(answer.fit.as_ref().unwrap().tolerance_met, Some(true));
            }
            if let Some(target) = target {
                let got = answer.closest_mse.unwrap();
                assert!(
                    got <= target,
                    "{case} {fit_name}: closest MSE {got:e} above {target:e}"
                );
            }
            let surface = answer.surface.as_ref().unwrap().to_surface();
            let grid: Vec<[f64; 2]> = (0..=10)
                .flat_map(|j| (0..=10).map(move |i| [i as f64 / 10.0, j as f64 / 10.0]))
                .collect();
            let expected: Vec<[f64; 3]> = grid.iter().map(|&uv| surface.eval(uv)).collect();
            for (accept, ext, kind, query, triangles) in [
                ("model/step", "step", "step", "", 0),
                ("model/iges", "igs", "iges", "", 0),
                ("model/obj", "obj", "obj", "?resolution=16", 2 * 16 * 16),
                ("model/stl", "stl", "stl", "", 2 * 64 * 64),
            ] {
                let reply = post(&server, &ply, &options, accept, query);
                assert_eq!(reply.status, 200, "{accept}: {}", reply.text());
                assert_eq!(reply.header("content-type"), Some(accept));
                // The same run as the JSON answer (the pipeline is deterministic).
                let mse: f64 = reply.header("pargcn-closest-mse").unwrap().parse().unwrap();
                assert_eq!(
                    mse,
                    answer.closest_mse.unwrap(),
                    "{case} {fit_name} {accept}"
                );
                if kind == "step" || kind == "iges" {
                    let head = String::from_utf8_lossy(&reply.body[..reply.body.len().min(2000)])
                        .into_owned();
                    assert!(
                        head.contains(&format!("pargcn {}", env!("CARGO_PKG_VERSION"))),
                        "{kind} header names pargcn"
                    );
                }
                let path = out_dir.join(format!("{case}-{fit_name}.{ext}"));
                std::fs::write(&path, &reply.body).unwrap();
                let cloud = (*fit_name == "tolerance").then(|| {
                    json!({
                        "points": points,
                        "within": within,
                    })
                });
                files.push(json!({
                    "cloud": cloud,
                    "path": path.to_string_lossy(),
                    "kind": kind,
                    "degree": [surface.u.degree, surface.v.degree],
                    "poles": [surface.u.len(), surface.v.len()],
                    "grid": grid,
                    "points": expected,
                    "tolerance": 1e-9 * extent,
                    "triangles": triangles,
                }));
            }
        }
    }
    let manifest = out_dir.join("manifest.json");
    std::fs::write(&manifest, json!({ "files": files }).to_string()).unwrap();
    let out = std::process::Command::new(root().join(&python))
        .arg(root().join("tests/cad/occ_check.py"))
        .arg(&manifest)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&out.stdout);
    println!("{report}");
    assert!(
        out.status.success(),
        "Open CASCADE refused some files:\n{report}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(report.lines().filter(|l| l.starts_with("ok ")).count(), 20);
}

#[test]
fn the_freecad_plugin_imports_the_answer_as_one_valid_face() {
    let lib = setup("cad/setup-freecad.sh");
    let server = Server::start(&[]);
    let out = std::process::Command::new("python3")
        .arg(root().join("tests/cad/freecad_check.py"))
        .arg(&lib)
        .arg(format!("http://{}", server.addr))
        .arg(root().join("../shared/cases/real/shiphull-264.json"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success() && stdout.contains("ok: one valid face"),
        "the FreeCAD plugin check failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

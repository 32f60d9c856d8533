//! The web viewer (issue 13): its files and the examples over real TCP, the `report` extras
//! it draws, and the page itself driven in Debian's headless chromium by
//! `tests/viewer/check.mjs` (playwright-core; WebGL on SwiftShader).

mod common;

use common::{Server, root, setup};
use std::process::Command;

#[test]
fn viewer_files_and_examples_are_served_from_the_binary() {
    let server = Server::start(&[]);
    let page = server.get("/");
    assert_eq!(page.status, 200);
    assert!(
        page.header("content-type")
            .unwrap()
            .starts_with("text/html")
    );
    let csp = page.header("content-security-policy").unwrap();
    assert!(csp.contains("default-src 'self'"), "{csp}");
    let html = page.text();
    for hook in ["status", "mse", "closest-mse", "max-error", "method"] {
        assert!(
            html.contains(&format!("id=\"{hook}\"")),
            "no #{hook} in the page"
        );
    }
    // Nothing in the page or its script names another host.
    let script = server.get("/viewer/viewer.js");
    assert_eq!(script.status, 200);
    for text in [&html, &script.text()] {
        assert!(!text.contains("http://") && !text.contains("https://") && !text.contains("//cdn"));
    }
    let three = server.get("/viewer/vendor/three.bundle.min.js");
    assert_eq!(three.status, 200);
    assert!(three.text().starts_with("/* three.js r187"));
    // A fresh copy is not sent again.
    let etag = three.header("etag").unwrap().to_string();
    let again = common::request(
        &server.addr,
        "GET",
        "/viewer/vendor/three.bundle.min.js",
        &[("If-None-Match", &etag)],
        b"",
    );
    assert_eq!(again.status, 304);
    let missing = server.get("/viewer/nothing.js");
    assert_eq!(missing.status, 404);
    assert_eq!(missing.json()["type"], "urn:pargcn:problem:not-found");

    let list = server.get("/v1/examples").json();
    let names: Vec<&str> = list["examples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["shiphull-264", "car-1132"]);
    // A ready request: sent back unchanged, it is answered, with the case's true boundary.
    let example = server.get("/v1/examples/car-1132");
    assert_eq!(example.status, 200);
    let answer = server.post_json(&example.text());
    assert_eq!(answer.status, 200, "{}", answer.text());
    let answer = answer.json();
    assert_eq!(answer["boundary"]["detected"], false);
    assert!(answer["correction"]["iterations"].as_u64().unwrap() > 0);
    let unknown = server.get("/v1/examples/nope");
    assert_eq!(unknown.status, 404);
    assert!(
        unknown.json()["detail"]
            .as_str()
            .unwrap()
            .contains("shiphull-264")
    );
}

#[test]
fn report_returns_distances_the_radius_graph_the_grid_and_the_points() {
    let server = Server::start(&[]);
    let mut request: serde_json::Value =
        serde_json::from_str(&server.get("/v1/examples/shiphull-264").text()).unwrap();
    request["report"] = serde_json::json!(
        {"distances": true, "radius_graph": true, "surface_grid": true, "points": true}
    );
    request["method"] = "lpsp".into();
    let answer = server.post_json(&request.to_string()).json();
    let d: Vec<f64> = serde_json::from_value(answer["distances"].clone()).unwrap();
    let points: Vec<[f64; 3]> = serde_json::from_value(request["points"].clone()).unwrap();
    assert_eq!(d.len(), points.len());
    // The per-point distances are what the summary was made of.
    let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
    let max = d.iter().map(|x| x.abs()).fold(0.0, f64::max);
    // Signed: a fitted surface has points on both sides.
    assert!(d.iter().any(|&x| x > 0.0) && d.iter().any(|&x| x < 0.0));
    let summary = &answer["distance"];
    assert!((rms - summary["rms"].as_f64().unwrap()).abs() <= 1e-12 * rms.max(1.0));
    assert_eq!(max, summary["max"].as_f64().unwrap());
    // Each undirected edge once: twice the interior–interior edges plus the interior–boundary
    // ones are the directed edges the diagnostics count, and every edge is shorter than r
    // (unit-cube frame: the cloud's largest extent is 1).
    let edges: Vec<[usize; 2]> = serde_json::from_value(answer["radius_graph"].clone()).unwrap();
    let boundary: std::collections::HashSet<usize> =
        serde_json::from_value(answer["boundary"]["indices"].clone()).unwrap();
    let directed: usize = edges
        .iter()
        .map(|[_, j]| if boundary.contains(j) { 1 } else { 2 })
        .sum();
    assert_eq!(
        directed as u64,
        answer["diagnostics"]["edges"].as_u64().unwrap()
    );
    let extent = common::extent(&points);
    let r = answer["radius"].as_f64().unwrap() * extent;
    for &[i, j] in &edges {
        assert!(!boundary.contains(&i) && i != j);
        let len = (0..3)
            .map(|a| (points[i][a] - points[j][a]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            len < r * (1.0 + 1e-12),
            "edge {i}-{j} of length {len} ≥ r = {r}"
        );
    }
    // The grid is the surface: a Bézier patch passes through its corner control points, at
    // grid points 0, r, (r + 1)² − 1 − r and (r + 1)² − 1.
    let grid: Vec<[f64; 3]> =
        serde_json::from_value(answer["surface_grid"]["points"].clone()).unwrap();
    let r = answer["surface_grid"]["resolution"].as_u64().unwrap() as usize;
    assert_eq!(grid.len(), (r + 1) * (r + 1));
    let control: Vec<[f64; 3]> =
        serde_json::from_value(answer["surface"]["control_points"].clone()).unwrap();
    let [nu, nv]: [usize; 2] = serde_json::from_value(answer["surface"]["size"].clone()).unwrap();
    let corners = [
        (0, 0),
        (r, nu - 1),
        (r * (r + 1), nu * (nv - 1)),
        (grid.len() - 1, nu * nv - 1),
    ];
    for (g, c) in corners {
        let gap = (0..3)
            .map(|a| (grid[g][a] - control[c][a]).abs())
            .fold(0.0, f64::max);
        assert!(
            gap <= 1e-9 * extent,
            "grid point {g} is {gap} from control point {c}"
        );
    }
    let echoed: Vec<[f64; 3]> = serde_json::from_value(answer["points"].clone()).unwrap();
    assert_eq!(echoed, points);
    // Without `report`, none is sent.
    request.as_object_mut().unwrap().remove("report");
    let plain = server.post_json(&request.to_string()).json();
    for extra in ["distances", "radius_graph", "surface_grid", "points"] {
        assert!(plain.get(extra).is_none(), "{extra} sent unasked");
    }
    request["report"] = serde_json::json!({"distance": true});
    let refused = server.post_json(&request.to_string());
    assert_eq!(refused.status, 400);
    assert!(
        refused.text().contains("did you mean `report.distances`"),
        "{}",
        refused.text()
    );
}

/// The page in a real browser: the example fitted at once, a request file and a point file
/// uploaded, the numbers equal to the API's, the canvas not blank, a bad file's detail shown,
/// the Fit button by keyboard, a phone-sized screen, the page without WebGL, and no request to
/// another origin. Screenshots land in target/viewer/.
#[test]
fn viewer_in_headless_chromium() {
    let node_modules = setup("viewer/setup-browser.sh");
    let server = Server::start(&[]);
    let out = root().join("target/viewer");
    let status = Command::new("node")
        .arg(root().join("tests/viewer/check.mjs"))
        .arg(format!("http://{}", server.addr))
        .arg(&out)
        .arg(root().join("assets/examples/car-1132.json"))
        .env("VIEWER_NODE", &node_modules)
        .status()
        .expect("node runs (the machine's Node.js)");
    assert!(
        status.success(),
        "the viewer's checks failed; see the lines above and {}",
        out.join("results.json").display()
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(results["failures"].as_array().unwrap().len(), 0);
    assert!(out.join("viewer-shiphull.png").exists());
}

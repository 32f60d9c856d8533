//! openapi.yaml tells the truth: real answers of every endpoint (successes and problems) are
//! documented under their status and content type and validate against the spec's schemas;
//! and the spec's request and response fields are the protobuf schema's.

mod common;

use common::{Server, request, shiphull_with};
use serde_json::Value;

fn spec() -> Value {
    let text = std::fs::read_to_string(common::root().join("openapi.yaml")).unwrap();
    serde_norway::from_str(&text).unwrap()
}

fn resolve<'a>(spec: &'a Value, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let mut node = spec;
            for part in r.trim_start_matches("#/").split('/') {
                node = &node[part];
            }
            assert!(!node.is_null(), "dangling $ref {r}");
            resolve(spec, node)
        }
        None => schema,
    }
}

/// Validates `v` against `schema` (a node of the spec) with the `jsonschema` crate, draft
/// 2020-12 as OpenAPI 3.1 says: the whole spec is the root document, so the schema's
/// `#/components/...` references resolve, and every keyword counts (`maximum`, `pattern`,
/// `anyOf`, ...). The error names the instance path.
fn validate(spec: &Value, schema: &Value, v: &Value, path: &str) -> Result<(), String> {
    let mut root = spec.clone();
    root["x-schema-under-test"] = schema.clone();
    root["$ref"] = Value::String("#/x-schema-under-test".into());
    let validator = jsonschema::options()
        .with_draft(jsonschema::Draft::Draft202012)
        .build(&root)
        .map_err(|e| format!("openapi.yaml's schema does not compile: {e}"))?;
    let errors: Vec<String> = validator
        .iter_errors(v)
        .map(|e| format!("{path}{}: {e}", e.instance_path()))
        .collect();
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors.join("; "))
    }
}

/// Checks that `reply` to `method path` is documented and, for JSON bodies, valid.
fn conforms(spec: &Value, template: &str, method: &str, reply: &common::Reply) {
    let operation = &spec["paths"][template][method];
    assert!(
        operation.is_object(),
        "{method} {template} is not in the spec"
    );
    let status = reply.status.to_string();
    let response = resolve(spec, &operation["responses"][&status]);
    assert!(
        response.is_object(),
        "{method} {template}: status {status} is not documented ({})",
        reply.text()
    );
    let media = reply
        .header("content-type")
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let schema = &response["content"][&media]["schema"];
    assert!(
        schema.is_object(),
        "{method} {template} {status}: content type {media} is not documented"
    );
    if media.ends_with("json")
        && let Err(e) = validate(spec, schema, &reply.json(), "$")
    {
        panic!("{method} {template} {status}: {e}");
    }
}

#[test]
fn real_answers_match_the_spec() {
    let spec = spec();
    assert_eq!(spec["openapi"], "3.1.0");
    // The validator itself refuses what it should.
    let problem = &spec["components"]["schemas"]["Problem"];
    assert!(validate(&spec, problem, &serde_json::json!({"type": 1}), "$").is_err());
    let point = &spec["components"]["schemas"]["Point3"];
    assert!(validate(&spec, point, &serde_json::json!([1, 2]), "$").is_err());
    assert!(validate(&spec, point, &serde_json::json!([1, 2, 3.5]), "$").is_ok());
    // Keywords the hand-written subset once skipped: a bound, and a fit of neither kind.
    let request_schema = &spec["components"]["schemas"]["ParameterizeRequest"];
    let mut shiphull: Value = serde_json::from_str(&shiphull_with("lpsp")).unwrap();
    assert!(validate(&spec, request_schema, &shiphull, "$").is_ok());
    shiphull["fit"] = serde_json::json!({"kind": "nurbs"});
    assert!(validate(&spec, request_schema, &shiphull, "$").is_err());
    shiphull["fit"] = serde_json::json!({"kind": "bezier", "outliers": 0.7});
    assert!(validate(&spec, request_schema, &shiphull, "$").is_err());
    shiphull["fit"] = serde_json::json!({"kind": "bspline", "tolerance": 1e-3, "max_poles": 9999});
    assert!(validate(&spec, request_schema, &shiphull, "$").is_err());
    let dir = std::env::temp_dir().join(format!("pargcn-openapi-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("broken/1")).unwrap();
    std::fs::write(dir.join("broken/1/model.json"), "{}").unwrap();
    let server = Server::start(&["--models", dir.to_str().unwrap(), "--max-points", "300"]);
    let get = |path: &str| server.get(path);
    conforms(&spec, "/healthz", "get", &get("/healthz"));
    conforms(&spec, "/readyz", "get", &get("/readyz"));
    let models = get("/v1/models");
    assert_eq!(models.json()["broken"].as_array().unwrap().len(), 1);
    conforms(&spec, "/v1/models", "get", &models);
    conforms(
        &spec,
        "/v1/models/{name}",
        "get",
        &get("/v1/models/pargcn-d2"),
    );
    conforms(&spec, "/v1/models/{name}", "get", &get("/v1/models/none"));
    conforms(&spec, "/metrics", "get", &get("/metrics"));
    conforms(&spec, "/openapi.yaml", "get", &get("/openapi.yaml"));
    conforms(&spec, "/", "get", &get("/"));
    conforms(&spec, "/", "get", &get("/?example=car-1132"));
    conforms(&spec, "/v1/examples", "get", &get("/v1/examples"));
    let example = get("/v1/examples/shiphull-264");
    conforms(&spec, "/v1/examples/{name}", "get", &example);
    conforms(
        &spec,
        "/v1/examples/{name}",
        "get",
        &get("/v1/examples/none"),
    );

    let mut bodies = vec![shiphull_with("lpsp"), shiphull_with("pargcn")];
    let mut with_everything: Value = serde_json::from_str(&shiphull_with("recd")).unwrap();
    with_everything["fit"] =
        serde_json::json!({"kind": "bspline", "degree": [3, 3], "levels": 2, "smoothing": 1e-6});
    with_everything["correction"] = serde_json::json!({"iterations": 2, "boundary": "slide"});
    bodies.push(with_everything.to_string());
    let mut no_fit: Value = serde_json::from_str(&shiphull_with("uniform")).unwrap();
    no_fit["fit"] = Value::Null;
    bodies.push(no_fit.to_string());
    let mut extras: Value = serde_json::from_str(&shiphull_with("lpsp")).unwrap();
    extras["report"] = serde_json::json!(
        {"distances": true, "radius_graph": true, "surface_grid": true, "points": true}
    );
    bodies.push(extras.to_string());
    bodies.push("{\"points\": 3}".into());
    bodies.push(r#"{"points": [[0,0,0]], "boundary": {"indices": [0], "uv": [[0,0]]}}"#.into());
    let mut many: Value = serde_json::from_str(&shiphull_with("lpsp")).unwrap();
    many["points"] = serde_json::json!(vec![[0.0, 0.0, 0.0]; 301]);
    bodies.push(many.to_string());
    for body in &bodies {
        // Requests that the spec calls valid must validate against its request schema.
        if let Ok(v) = serde_json::from_str::<Value>(body) {
            let schema = &spec["paths"]["/v1/parameterize"]["post"]["requestBody"]["content"]["application/json"]
                ["schema"];
            let valid = validate(&spec, schema, &v, "$").is_ok();
            let reply = server.post_json(body);
            if reply.status == 200 {
                assert!(
                    valid,
                    "the spec rejects a request the server accepts: {body}"
                );
            }
            conforms(&spec, "/v1/parameterize", "post", &reply);
        } else {
            conforms(&spec, "/v1/parameterize", "post", &server.post_json(body));
        }
    }
    let refused = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Content-Type", "text/plain")],
        b"x",
    );
    conforms(&spec, "/v1/parameterize", "post", &refused);
    let protobuf = request(
        &server.addr,
        "POST",
        "/v1/parameterize",
        &[("Accept", "application/protobuf")],
        shiphull_with("lpsp").as_bytes(),
    );
    conforms(&spec, "/v1/parameterize", "post", &protobuf);
    drop(server);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The field names of `message NAME { ... }` in the .proto text.
fn proto_fields(proto: &str, name: &str) -> Vec<String> {
    let start = proto
        .find(&format!("message {name} {{"))
        .unwrap_or_else(|| panic!("no message {name}"));
    let body = &proto[start..];
    let body = &body[body.find('{').unwrap() + 1..body.find("\n}").unwrap()];
    body.lines()
        .map(|l| l.trim())
        .filter(|l| !l.starts_with("//") && l.contains('='))
        .map(|l| {
            let words: Vec<&str> = l.split('=').next().unwrap().split_whitespace().collect();
            words.last().unwrap().to_string()
        })
        .collect()
}

#[test]
fn the_spec_and_the_protobuf_schema_agree() {
    let spec = spec();
    let proto =
        std::fs::read_to_string(common::root().join("proto/pargcn/v1/pargcn.proto")).unwrap();
    let properties = |schema: &str| -> Vec<String> {
        let mut p: Vec<String> = spec["components"]["schemas"][schema]["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        p.sort();
        p
    };
    let sorted = |mut v: Vec<String>| {
        v.sort();
        v
    };
    // `no_fit` stands for JSON's `"fit": null`, which protobuf cannot say.
    let mut request = proto_fields(&proto, "ParameterizeRequest");
    request.retain(|f| f != "no_fit");
    // `source` and `description` are the case files' JSON metadata, ignored by the server.
    let mut json_request = properties("ParameterizeRequest");
    json_request.retain(|k| !pargcn::pipeline::request::METADATA_KEYS.contains(&k.as_str()));
    assert_eq!(sorted(request), json_request);
    assert_eq!(
        sorted(proto_fields(&proto, "ParameterizeResponse")),
        properties("ParameterizeResponse")
    );
    assert_eq!(
        sorted(proto_fields(&proto, "Surface")),
        properties("Surface")
    );
    let boundary: Vec<String> = {
        let mut b: Vec<String> = spec["components"]["schemas"]["ParameterizeRequest"]["properties"]
            ["boundary"]["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        b.sort();
        b
    };
    assert_eq!(sorted(proto_fields(&proto, "Boundary")), boundary);
}

/// The request schema's bounds are the server's own: a value just past each bound is refused
/// by the schema and answered 422 naming that field by the server, and a value on the bound
/// passes the schema (and, where it is cheap, the server). A bound that the spec leaves out
/// makes generated clients (and schemathesis) send requests that can only fail.
#[test]
fn the_request_bounds_are_the_servers() {
    let spec = spec();
    let schema = &spec["paths"]["/v1/parameterize"]["post"]["requestBody"]["content"]["application/json"]
        ["schema"];
    let base: Value = serde_json::from_str(&shiphull_with("lpsp")).unwrap();
    let with = |key: &str, value: Value| {
        let mut v = base.clone();
        v[key] = value;
        v
    };
    let bspline = |extra: Value| {
        let mut fit = serde_json::json!({"kind": "bspline", "degree": [3, 3], "levels": 1});
        fit.as_object_mut()
            .unwrap()
            .extend(extra.as_object().unwrap().clone());
        with("fit", fit)
    };
    let bezier = |degree: [usize; 2]| {
        with(
            "fit",
            serde_json::json!({"kind": "bezier", "degree": degree}),
        )
    };
    let correction = |extra: Value| with("correction", extra);
    let max_degree = pargcn::fit::least_squares::MAX_DEGREE;
    let max_levels = pargcn::fit::least_squares::MAX_LEVELS;
    let max_iterations = pargcn::fit::correction::MAX_ITERATIONS;
    // (the field the server names, past the bound, on it, whether the server answers it
    // quickly enough to check here)
    let cases = [
        (
            "radius",
            with("radius", 0.0.into()),
            with("radius", 0.3.into()),
            true,
        ),
        ("fit.degree", bezier([0, 3]), bezier([1, 3]), true),
        (
            "fit.degree",
            bezier([3, max_degree + 1]),
            bezier([3, max_degree]),
            false,
        ),
        (
            "fit.levels",
            bspline(serde_json::json!({"levels": max_levels + 1})),
            bspline(serde_json::json!({"levels": max_levels})),
            false,
        ),
        (
            "fit.smoothing",
            bspline(serde_json::json!({"smoothing": -1e-9})),
            bspline(serde_json::json!({"smoothing": 0.0})),
            true,
        ),
        (
            "correction.iterations",
            correction(serde_json::json!({"iterations": max_iterations + 1})),
            correction(serde_json::json!({"iterations": max_iterations})),
            false,
        ),
        (
            "correction.tolerance",
            correction(serde_json::json!({"iterations": 1, "tolerance": -1e-9})),
            correction(serde_json::json!({"iterations": 1, "tolerance": 0.0})),
            true,
        ),
        (
            "points",
            with("points", serde_json::json!([])),
            base.clone(),
            true,
        ),
    ];
    let server = Server::start(&[]);
    for (field, past, on, answer) in &cases {
        assert!(
            validate(&spec, schema, past, "$").is_err(),
            "the spec accepts {field} past its bound"
        );
        let reply = server.post_json(&past.to_string());
        assert_eq!(reply.status, 422, "{field}: {}", reply.text());
        assert_eq!(reply.json()["field"], *field, "{}", reply.text());
        if let Err(e) = validate(&spec, schema, on, "$") {
            panic!("the spec refuses {field} on its bound: {e}");
        }
        if *answer {
            let reply = server.post_json(&on.to_string());
            assert_eq!(reply.status, 200, "{field} on its bound: {}", reply.text());
        }
    }
}

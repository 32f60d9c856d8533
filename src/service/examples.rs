//! The example clouds of `GET /v1/examples`: the project's real test cases, embedded in the
//! binary (assets/examples/), each served as a ready request that a newcomer (or the viewer's
//! `/?example=NAME`) can send to `POST /v1/parameterize` unchanged.
//!
//! A ready request is the case file as it is (points, its true boundary, `true_uv` so that the
//! answer reports the parameter error, and its `source` and `description`, which requests
//! accept and ignore) plus parameter correction with the default 20 iterations: what the
//! product does best on a cloud of this kind, and what the viewer shows first.

use serde_json::{Value, json};

/// An embedded example: its name and the case file.
struct Example {
    name: &'static str,
    case: &'static str,
}

const EXAMPLES: &[Example] = &[
    Example {
        name: "shiphull-264",
        case: include_str!("../../assets/examples/shiphull-264.json"),
    },
    Example {
        name: "car-1132",
        case: include_str!("../../assets/examples/car-1132.json"),
    },
];

/// The example names, in the order `GET /v1/examples` lists them.
pub fn names() -> impl Iterator<Item = &'static str> {
    EXAMPLES.iter().map(|e| e.name)
}

/// The ready request of example `name`, or `None` when there is none of that name.
pub fn request(name: &str) -> Option<Value> {
    let example = EXAMPLES.iter().find(|e| e.name == name)?;
    let mut request: Value = serde_json::from_str(example.case).expect("embedded case is JSON");
    request["correction"] =
        json!({ "iterations": crate::pipeline::request::DEFAULT_CORRECTION_ITERATIONS });
    Some(request)
}

/// `GET /v1/examples`: every example's name, description, size and source.
pub fn list() -> Value {
    let examples: Vec<Value> = EXAMPLES
        .iter()
        .map(|e| {
            let case: Value = serde_json::from_str(e.case).expect("embedded case is JSON");
            json!({
                "name": e.name,
                "description": case["description"],
                "points": case["points"].as_array().map_or(0, Vec::len),
                "source": case["source"],
                "request": format!("/v1/examples/{}", e.name),
                "viewer": format!("/?example={}", e.name),
            })
        })
        .collect();
    json!({ "examples": examples })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::Request;

    #[test]
    fn every_example_is_a_valid_request() {
        for name in names() {
            let text = request(name).unwrap().to_string();
            let r = Request::from_json(text.as_bytes()).unwrap_or_else(|e| panic!("{name}: {e:?}"));
            assert!(!r.points.is_empty() && r.correction.is_some(), "{name}");
            r.prepare().unwrap_or_else(|e| panic!("{name}: {e}"));
        }
        assert!(request("no-such-example").is_none());
        assert_eq!(list()["examples"].as_array().unwrap().len(), EXAMPLES.len());
    }
}

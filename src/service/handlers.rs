//! The endpoints of DESIGN §5. Parsing, negotiation and limits happen here; the work is one
//! call of [`crate::pipeline::parameterize_bounded`] on the work pool.

use super::metrics::Metrics;
use super::problem::Problem;
use super::proto::{request_from_proto, response_to_proto, v1};
use super::state::AppState;
use crate::pipeline::request::JsonError;
use crate::pipeline::{Bounds, Request, Response as PipelineResponse, parameterize_bounded};
use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use prost::Message;
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// The OpenAPI document, served as is.
pub const OPENAPI: &str = include_str!("../../openapi.yaml");

const PROTOBUF: &str = "application/protobuf";

#[derive(Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Json,
    Protobuf,
}

fn is_protobuf(media: &str) -> bool {
    media == PROTOBUF || media == "application/x-protobuf"
}

fn media_type(value: &str) -> String {
    value
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

/// The body's encoding from Content-Type (absent: JSON). `application/x-www-form-urlencoded`
/// is read as JSON too: it is what `curl --data-binary @cloud.json` sends unless told
/// otherwise, and a form body is never what a client of this API means.
fn request_encoding(headers: &HeaderMap) -> Result<Encoding, Problem> {
    let Some(value) = headers.get(header::CONTENT_TYPE) else {
        return Ok(Encoding::Json);
    };
    let media = media_type(value.to_str().unwrap_or(""));
    if media == "application/json"
        || media.ends_with("+json")
        || media == "application/x-www-form-urlencoded"
    {
        Ok(Encoding::Json)
    } else if is_protobuf(&media) {
        Ok(Encoding::Protobuf)
    } else {
        Err(Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            format!("Content-Type {media} is not application/json or {PROTOBUF}"),
        )
        .with_field("Content-Type"))
    }
}

/// The answer's encoding from Accept: protobuf if it is named before JSON, JSON otherwise.
fn response_encoding(headers: &HeaderMap) -> Result<Encoding, Problem> {
    let Some(value) = headers.get(header::ACCEPT) else {
        return Ok(Encoding::Json);
    };
    let value = value.to_str().unwrap_or("");
    for part in value.split(',') {
        let media = media_type(part);
        let q_zero = part
            .split(';')
            .skip(1)
            .any(|p| p.trim().replace(' ', "") == "q=0");
        if q_zero {
            continue;
        }
        if is_protobuf(&media) {
            return Ok(Encoding::Protobuf);
        }
        if media == "application/json"
            || media == "application/*"
            || media == "*/*"
            || media.ends_with("+json")
        {
            return Ok(Encoding::Json);
        }
    }
    Err(Problem::new(
        StatusCode::NOT_ACCEPTABLE,
        "not-acceptable",
        "Not acceptable",
        format!("Accept {value} names neither application/json nor {PROTOBUF}"),
    )
    .with_field("Accept"))
}

/// The body as sent (`Content-Encoding` absent or `identity`) or gunzipped (`gzip`), with the
/// body limit applied to the decompressed size; any other encoding is a 415.
fn decoded(headers: &HeaderMap, bytes: Bytes, limit: usize) -> Result<Bytes, Problem> {
    let encoding = headers
        .get(header::CONTENT_ENCODING)
        .map(|v| v.to_str().unwrap_or("?").trim().to_ascii_lowercase());
    match encoding.as_deref() {
        None | Some("") | Some("identity") => Ok(bytes),
        Some("gzip") | Some("x-gzip") => {
            use std::io::Read;
            let mut out = Vec::new();
            flate2::read::MultiGzDecoder::new(bytes.as_ref())
                .take(limit as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| {
                    Problem::malformed(format!(
                        "the body is labelled Content-Encoding: gzip but is not valid gzip: {e}"
                    ))
                    .with_field("Content-Encoding")
                })?;
            if out.len() > limit {
                return Err(too_large(limit));
            }
            Ok(Bytes::from(out))
        }
        Some(other) => Err(Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported content encoding",
            format!(
                "Content-Encoding {} is not supported; send the body plain or gzip",
                crate::error::truncated(other)
            ),
        )
        .with_field("Content-Encoding")),
    }
}

fn too_large(limit: usize) -> Problem {
    Problem::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "body-too-large",
        "Request body too large",
        format!(
            "the body exceeds this server's limit of {limit} bytes (--max-body-bytes); send protobuf or a smaller cloud"
        ),
    )
}

/// `POST /v1/parameterize`.
pub async fn parameterize(
    State(state): State<Arc<AppState>>,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, Problem> {
    let limits = state.limits.clone();
    let input = request_encoding(&headers)?;
    let output = response_encoding(&headers)?;
    if let Some(len) = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok())
    {
        if len > limits.max_body_bytes {
            return Err(too_large(limits.max_body_bytes));
        }
    }
    let read = tokio::time::timeout(
        limits.body_timeout,
        axum::body::to_bytes(body, limits.max_body_bytes),
    )
    .await
    .map_err(|_| {
        Problem::new(
            StatusCode::REQUEST_TIMEOUT,
            "body-timeout",
            "Request body too slow",
            format!(
                "the body did not arrive within {:.1} s (--body-timeout); send it faster or in protobuf",
                limits.body_timeout.as_secs_f64()
            ),
        )
    })?;
    let bytes: Bytes = read.map_err(|e| {
        // axum::body::to_bytes wraps http-body-util's Limited, whose error says the limit hit.
        let mut source: Option<&(dyn std::error::Error + 'static)> = Some(&e);
        let mut length_limit = false;
        while let Some(s) = source {
            length_limit |= s.is::<http_body_util::LengthLimitError>();
            source = s.source();
        }
        if length_limit {
            too_large(limits.max_body_bytes)
        } else {
            Problem::malformed(format!("could not read the body: {e}"))
        }
    })?;
    let bytes = decoded(&headers, bytes, limits.max_body_bytes)?;
    let request: Request = match input {
        Encoding::Json => Request::from_json(&bytes).map_err(|e| match e {
            JsonError::Malformed(e) => Problem::malformed(format!("invalid JSON request: {e}")),
            JsonError::Invalid(e) => Problem::from(e),
        })?,
        Encoding::Protobuf => {
            let message = v1::ParameterizeRequest::decode(bytes.as_ref())
                .map_err(|e| Problem::malformed(format!("invalid protobuf request: {e}")))?;
            request_from_proto(message).map_err(Problem::malformed)?
        }
    };
    if request.points.len() > limits.max_points {
        return Err(Problem::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            "too-many-points",
            "Too many points",
            format!(
                "the cloud has {} points; this server accepts at most {} (--max-points)",
                request.points.len(),
                limits.max_points
            ),
        )
        .with_field("points"));
    }
    let models = state.registry.models();
    let result = {
        let _in_flight = InFlight::enter(&state.metrics);
        state
            .pool
            .run(&state.metrics, move |cancel| {
                let memory = limits.memory.clone();
                let bounds = Bounds {
                    cancel,
                    memory: Some(memory),
                };
                parameterize_bounded(&request, &models, bounds)
            })
            .await
    };
    let response = result?.map_err(Problem::from)?;
    observe_stages(&state, &response);
    Ok(encode(&response, output))
}

/// One parameterization in flight for the gauge, left on drop: a request whose client went
/// away (its future dropped mid-await) leaves it too.
struct InFlight<'a>(&'a Metrics);

impl<'a> InFlight<'a> {
    fn enter(metrics: &'a Metrics) -> InFlight<'a> {
        metrics.in_flight.fetch_add(1, Ordering::Relaxed);
        InFlight(metrics)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::Relaxed);
    }
}

fn observe_stages(state: &AppState, r: &PipelineResponse) {
    let t = &r.timings_ms;
    for (stage, ms) in [
        ("graph", t.graph),
        ("weights", t.weights),
        ("solve", t.solve),
        ("postprocess", t.postprocess),
        ("fit", t.fit),
        ("correction", t.correction),
        ("total", t.total),
    ] {
        state.metrics.stage(stage, ms / 1e3);
    }
}

fn encode(r: &PipelineResponse, encoding: Encoding) -> Response {
    match encoding {
        Encoding::Json => match serde_json::to_vec(r) {
            Ok(body) => (
                [(
                    header::CONTENT_TYPE,
                    HeaderValue::from_static("application/json"),
                )],
                body,
            )
                .into_response(),
            Err(e) => Problem::new(
                StatusCode::INTERNAL_SERVER_ERROR,
                "internal",
                "Internal error",
                format!("could not encode the response: {e}"),
            )
            .into_response(),
        },
        Encoding::Protobuf => (
            [(header::CONTENT_TYPE, HeaderValue::from_static(PROTOBUF))],
            response_to_proto(r).encode_to_vec(),
        )
            .into_response(),
    }
}

fn model_summary(c: &crate::model::Checkpoint, default: bool) -> serde_json::Value {
    json!({
        "name": c.info.name,
        "version": c.info.version,
        "degree": c.info.degree,
        "radius": c.info.radius,
        "prior": c.info.prior,
        "parameter_count": c.info.parameter_count,
        "created": c.info.created,
        "sha256": c.info.sha256,
        "source": c.source.as_ref().map_or("embedded".to_string(), |p| p.display().to_string()),
        "default": default,
    })
}

/// `GET /v1/models`.
pub async fn models(State(state): State<Arc<AppState>>) -> Response {
    let models = state.registry.models();
    let default = models
        .select(None)
        .ok()
        .map(|c| (c.info.name.clone(), c.info.version.clone()));
    let list: Vec<serde_json::Value> = models
        .entries
        .iter()
        .map(|c| {
            let is_default = default
                .as_ref()
                .is_some_and(|(n, v)| *n == c.info.name && *v == c.info.version);
            model_summary(c, is_default)
        })
        .collect();
    axum::Json(json!({
        "default": default.map(|(n, v)| format!("{n}@{v}")),
        "models": list,
        "broken": state.registry.broken(),
    }))
    .into_response()
}

/// `GET /v1/models/{name}`: every loaded version of `name` with its full metadata.
pub async fn model(State(state): State<Arc<AppState>>, Path(name): Path<String>) -> Response {
    let models = state.registry.models();
    let versions: Vec<serde_json::Value> = models
        .entries
        .iter()
        .filter(|c| c.info.name == name)
        .map(|c| {
            let mut v = serde_json::to_value(&c.info).unwrap_or_default();
            v["source"] = json!(
                c.source
                    .as_ref()
                    .map_or("embedded".to_string(), |p| p.display().to_string())
            );
            v
        })
        .collect();
    if versions.is_empty() {
        return Problem::new(
            StatusCode::NOT_FOUND,
            "unknown-model",
            "Unknown model",
            format!(
                "no model named '{name}' is loaded; loaded: {}",
                models.names().join(", ")
            ),
        )
        .with_field("name")
        .into_response();
    }
    axum::Json(json!({ "name": name, "versions": versions })).into_response()
}

/// `GET /healthz`: the process answers.
pub async fn healthz() -> Response {
    axum::Json(json!({ "status": "ok" })).into_response()
}

/// `GET /readyz`: ready to serve, with at least one model loaded, and not shutting down.
pub async fn readyz(State(state): State<Arc<AppState>>) -> Response {
    let count = state.registry.models().entries.len();
    if !state.ready.load(Ordering::Relaxed) {
        return Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not-ready",
            "Not ready",
            "the server is starting or shutting down",
        )
        .into_response();
    }
    if count == 0 {
        return Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "not-ready",
            "Not ready",
            "no model is loaded (see GET /v1/models for broken checkpoints)",
        )
        .into_response();
    }
    axum::Json(json!({ "status": "ready", "models": count })).into_response()
}

/// `GET /metrics`.
pub async fn metrics(State(state): State<Arc<AppState>>) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
        )],
        state.metrics.render(),
    )
        .into_response()
}

/// `GET /openapi.yaml`.
pub async fn openapi() -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/yaml"),
        )],
        OPENAPI,
    )
        .into_response()
}

/// Any other path.
pub async fn not_found(uri: axum::http::Uri) -> Problem {
    Problem::new(
        StatusCode::NOT_FOUND,
        "not-found",
        "Not found",
        format!("no endpoint at {}; see GET /openapi.yaml", uri.path()),
    )
}

/// A known path with the wrong method.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Problem {
    Problem::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method-not-allowed",
        "Method not allowed",
        format!(
            "{method} is not served at {}; see GET /openapi.yaml",
            uri.path()
        ),
    )
}

//! The endpoints of DESIGN §5. Parsing, negotiation and limits happen here; the work is one
//! call of [`crate::pipeline::answer`] on the work pool.

// A `Problem` is the answer itself (an RFC 9457 body), built once per failed request: boxing
// it would only add an allocation to the error path.
#![allow(clippy::result_large_err)]

use super::metrics::Metrics;
use super::problem::Problem;
use super::proto::{request_from_proto, response_to_proto, v1};
use super::state::AppState;
use crate::formats::{AnswerFormat, PointFormat, request_from_file, write_answer};
use crate::pipeline::request::JsonError;
use crate::pipeline::{Bounds, Request, Response as PipelineResponse, answer as pipeline_answer};
use axum::body::{Body, Bytes};
use axum::extract::{Path, RawQuery, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use prost::Message;
use serde_json::json;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// The OpenAPI document, served as is.
pub const OPENAPI: &str = include_str!("../../openapi.yaml");

const PROTOBUF: &str = "application/protobuf";

#[derive(Clone, PartialEq, Eq)]
enum Encoding {
    Json,
    Protobuf,
    /// `multipart/form-data` with this boundary: a `cloud` file part and an `options` part.
    Multipart(String),
}

/// What the answer is: the response message, or a file made from it.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Answer {
    Json,
    Protobuf,
    File(AnswerFormat),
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
    } else if media == "multipart/form-data" {
        let boundary = multer::parse_boundary(value.to_str().unwrap_or("")).map_err(|e| {
            Problem::malformed(format!(
                "Content-Type multipart/form-data without a usable boundary: {e}"
            ))
            .with_field("Content-Type")
        })?;
        Ok(Encoding::Multipart(boundary))
    } else {
        Err(Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "Unsupported media type",
            format!(
                "Content-Type {} is not application/json, {PROTOBUF} or multipart/form-data",
                crate::error::truncated(&media)
            ),
        )
        .with_field("Content-Type"))
    }
}

/// The request of a `multipart/form-data` body: the `cloud` part (a point file, its format
/// from the part's file name or content type, or a request JSON) and the optional `options`
/// part (a JSON object of the other request fields).
///
/// Each part may come once: a repeated `cloud` or `options` is a 400 naming it, as an unknown
/// part is, since which of two files the caller meant cannot be known. The point file's reader
/// may take at most `max_points` points.
pub(crate) async fn multipart_request(
    bytes: Bytes,
    boundary: String,
    max_points: usize,
    refuse_laz: bool,
) -> Result<Request, Problem> {
    let stream =
        futures_util::stream::once(async move { Ok::<Bytes, std::convert::Infallible>(bytes) });
    let mut form = multer::Multipart::new(stream, boundary);
    let mut cloud: Option<(Option<PointFormat>, Bytes)> = None;
    let mut options: Option<Bytes> = None;
    let bad = |m: String| Problem::malformed(m).with_field("body");
    while let Some(field) = form
        .next_field()
        .await
        .map_err(|e| bad(format!("invalid multipart/form-data body: {e}")))?
    {
        let name = field.name().unwrap_or("").to_string();
        let repeated = match name.as_str() {
            "cloud" => cloud.is_some(),
            "options" => options.is_some(),
            _ => false,
        };
        if repeated {
            return Err(Problem::malformed(format!(
                "the form has more than one `{name}` part; send each part once"
            ))
            .with_field(name));
        }
        match name.as_str() {
            "cloud" => {
                let file_name = field.file_name().unwrap_or("").to_string();
                let content_type = field.content_type().map(|m| m.essence_str().to_string());
                let format = if file_name.to_ascii_lowercase().ends_with(".json")
                    || content_type.as_deref() == Some("application/json")
                {
                    None
                } else {
                    let format = PointFormat::from_name(&file_name).or_else(|| {
                        content_type
                            .as_deref()
                            .and_then(PointFormat::from_content_type)
                    });
                    match format {
                        Some(f) => Some(f),
                        None => {
                            let named = if file_name.is_empty() {
                                format!(
                                    "content type {}",
                                    content_type.as_deref().unwrap_or("(none)")
                                )
                            } else {
                                format!("file name {file_name:?}")
                            };
                            return Err(Problem::from(crate::Error::UnknownFormat {
                                name: named,
                                known: crate::formats::POINT_EXTENSIONS,
                            }));
                        }
                    }
                };
                let data = field
                    .bytes()
                    .await
                    .map_err(|e| bad(format!("the cloud part cannot be read: {e}")))?;
                cloud = Some((format, data));
            }
            "options" => {
                options = Some(
                    field
                        .bytes()
                        .await
                        .map_err(|e| bad(format!("the options part cannot be read: {e}")))?,
                );
            }
            other => {
                return Err(bad(format!(
                    "unknown form part {:?}; send `cloud` (a point file) and optionally `options` (JSON)",
                    crate::error::truncated(other)
                )));
            }
        }
    }
    let Some((format, data)) = cloud else {
        return Err(bad(
            "the form has no `cloud` part; send the point file as `cloud`".into(),
        ));
    };
    if refuse_laz && format == Some(PointFormat::Las) && crate::formats::las::is_compressed(&data) {
        return Err(Problem::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported-media-type",
            "LAZ not accepted",
            "this server does not decompress LAZ (--refuse-laz); send the points as LAS, PLY or another format",
        )
        .with_field("cloud"));
    }
    // Reading a scan is seconds of CPU for a large one: off the executor's threads.
    let options = options.unwrap_or_default();
    let read =
        tokio::task::spawn_blocking(move || request_from_file(&data, format, &options, max_points))
            .await
            .map_err(|e| {
                tracing::error!(error = %e, "reading a point file failed");
                Problem::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "Internal error",
                    "reading the point file failed unexpectedly; the server logged it",
                )
            })?;
    read.map_err(|e| match e {
        JsonError::Malformed(e) => {
            Problem::malformed(format!("invalid request from the form's parts: {e}"))
                .with_field("body")
        }
        JsonError::Invalid(e) => Problem::from(e),
    })
}

/// The answer from Accept: of the media types it names that this endpoint can give (JSON,
/// protobuf, or a file: STEP, IGES, OBJ, STL, CSV), the one of highest q-value, the first
/// named among equals; none named, JSON. Wildcards: `*/*` and `application/*` are JSON,
/// `model/*` is STEP (the CAD answer), `text/*` is CSV; `q=0` rules a type out.
fn response_encoding(headers: &HeaderMap) -> Result<Answer, Problem> {
    let Some(value) = headers.get(header::ACCEPT) else {
        return Ok(Answer::Json);
    };
    let value = value.to_str().unwrap_or("");
    let mut offered: Vec<(f64, Answer)> = Vec::new();
    for part in value.split(',') {
        let media = media_type(part);
        let q = part
            .split(';')
            .skip(1)
            .filter_map(|p| p.trim().strip_prefix("q=").or(p.trim().strip_prefix("Q=")))
            .filter_map(|q| q.trim().parse::<f64>().ok())
            .last()
            .unwrap_or(1.0);
        if !(q > 0.0) {
            continue;
        }
        let answer = if is_protobuf(&media) {
            Answer::Protobuf
        } else if let Some(format) = AnswerFormat::from_media_type(&media) {
            Answer::File(format)
        } else if media == "application/json"
            || media == "application/*"
            || media == "*/*"
            || media.ends_with("+json")
        {
            Answer::Json
        } else if media == "model/*" {
            Answer::File(AnswerFormat::Step)
        } else if media == "text/*" {
            Answer::File(AnswerFormat::Csv)
        } else {
            continue;
        };
        offered.push((q, answer));
    }
    // Stable: among equal q-values the first named wins.
    offered.sort_by(|a, b| b.0.total_cmp(&a.0));
    if let Some(&(_, answer)) = offered.first() {
        return Ok(answer);
    }
    Err(Problem::new(
        StatusCode::NOT_ACCEPTABLE,
        "not-acceptable",
        "Not acceptable",
        format!(
            "Accept {} names none of application/json, {PROTOBUF}, {}",
            crate::error::truncated(value),
            AnswerFormat::ALL.map(|f| f.media_type()).join(", ")
        ),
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
    RawQuery(query): RawQuery,
    headers: HeaderMap,
    body: Body,
) -> Result<Response, Problem> {
    let limits = state.limits.clone();
    let input = request_encoding(&headers)?;
    let output = response_encoding(&headers)?;
    let resolution = resolution(query.as_deref())?;
    if let Some(len) = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok())
        && len > limits.max_body_bytes
    {
        return Err(too_large(limits.max_body_bytes));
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
        Encoding::Multipart(boundary) => {
            let max_points = limits
                .max_points
                .min(crate::pipeline::memory::max_points_within(
                    limits.memory.limit,
                ));
            multipart_request(bytes, boundary, max_points, limits.refuse_laz).await?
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
    let light = request.is_light();
    let result = {
        let _in_flight = InFlight::enter(&state.metrics);
        state
            .pool
            .run(&state.metrics, light, move |cancel| {
                let memory = limits.memory.clone();
                let bounds = Bounds {
                    cancel,
                    memory: Some(memory),
                    max_work: limits.max_work,
                };
                let context = crate::pipeline::Context::with_models(&models).bounded(bounds);
                let answer = pipeline_answer(&request, &context)?;
                let file = match output {
                    Answer::File(format) => Some(write_answer(
                        format,
                        &answer.shape,
                        &answer.response.params,
                        &request.points,
                        resolution,
                    )?),
                    _ => None,
                };
                Ok::<_, crate::Error>((answer.response, file))
            })
            .await
    };
    let (response, file) = result?.map_err(Problem::from)?;
    observe_stages(&state, &response);
    let answer = match (output, file) {
        (Answer::File(format), Some(file)) => file_answer(&response, format, file),
        (Answer::Protobuf, _) => encode(&response, Encoding::Protobuf),
        _ => encode(&response, Encoding::Json),
    };
    drop(response);
    Ok(counted(&state, answer).await)
}

/// The answer with its body held in the memory budget and the unsent gauges until its last
/// byte is written ([`super::connection::counted_body`]).
async fn counted(state: &AppState, answer: Response) -> Response {
    let (parts, body) = answer.into_parts();
    // The body is one buffer already: collecting it takes that buffer, without a copy.
    match axum::body::to_bytes(body, usize::MAX).await {
        Ok(bytes) => {
            let body = super::connection::counted_body(bytes, &state.limits.memory, &state.metrics);
            Response::from_parts(parts, body)
        }
        Err(e) => Problem::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "Internal error",
            format!("could not hold the answer: {e}"),
        )
        .into_response(),
    }
}

/// `resolution` from the query string (the only parameter this endpoint takes): the mesh
/// grid of OBJ and STL answers.
fn resolution(query: Option<&str>) -> Result<Option<usize>, Problem> {
    let mut resolution = None;
    for pair in query.unwrap_or("").split('&').filter(|p| !p.is_empty()) {
        let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
        if key != "resolution" {
            return Err(Problem::malformed(format!(
                "unknown query parameter {:?}; the only one is `resolution`",
                crate::error::truncated(key)
            ))
            .with_field(key));
        }
        let n: usize = value
            .parse()
            .ok()
            .filter(|n| (1..=crate::formats::mesh::MAX_RESOLUTION).contains(n))
            .ok_or_else(|| {
                Problem::malformed(format!(
                    "resolution must be an integer in 1..={}, got {:?}",
                    crate::formats::mesh::MAX_RESOLUTION,
                    crate::error::truncated(value)
                ))
                .with_field("resolution")
            })?;
        resolution = Some(n);
    }
    Ok(resolution)
}

/// A file answer, with the fit's figures in headers for clients that cannot read them from
/// the file: `Pargcn-Closest-Mse` (unit cube), `Pargcn-Distance-Rms` and `-Max` (caller's
/// units), `Pargcn-Radius`.
fn file_answer(r: &PipelineResponse, format: AnswerFormat, file: Vec<u8>) -> Response {
    let mut response = (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static(format.media_type()),
        )],
        file,
    )
        .into_response();
    let headers = response.headers_mut();
    let disposition = format!("attachment; filename=\"surface.{}\"", format.extension());
    if let Ok(v) = HeaderValue::from_str(&disposition) {
        headers.insert(header::CONTENT_DISPOSITION, v);
    }
    let figures = [
        ("pargcn-closest-mse", r.closest_mse),
        ("pargcn-distance-rms", r.distance.map(|d| d.rms)),
        ("pargcn-distance-max", r.distance.map(|d| d.max)),
        ("pargcn-radius", Some(r.radius)),
    ];
    for (name, value) in figures {
        if let Some(v) = value.and_then(|v| HeaderValue::from_str(&format!("{v:e}")).ok()) {
            headers.insert(name, v);
        }
    }
    response
}

/// One parameterization in flight for the gauge, left on drop: a request whose client went
/// away (its future dropped mid-await) leaves it too.
struct InFlight<'a>(&'a Metrics);

impl<'a> InFlight<'a> {
    fn enter(metrics: &'a Metrics) -> InFlight<'a> {
        metrics.in_flight.inc();
        InFlight(metrics)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.in_flight.dec();
    }
}

fn observe_stages(state: &AppState, r: &PipelineResponse) {
    let t = &r.timings_ms;
    for (stage, ms) in [
        ("boundary", t.boundary),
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
        _ => (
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

/// `GET /v1/models/{name}`: every loaded version of `name` with its full metadata;
/// `{name}@{version}` names one of them.
pub async fn model(
    State(state): State<Arc<AppState>>,
    path: Result<Path<String>, axum::extract::rejection::PathRejection>,
) -> Response {
    let name = match path {
        Ok(Path(name)) => name,
        Err(e) => return path_problem(&e).with_field("name").into_response(),
    };
    let (name, version) = match name.split_once('@') {
        Some((n, v)) => (n.to_string(), Some(v.to_string())),
        None => (name, None),
    };
    let models = state.registry.models();
    let versions: Vec<serde_json::Value> = models
        .entries
        .iter()
        .filter(|c| c.info.name == name && version.as_ref().is_none_or(|v| *v == c.info.version))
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
        let asked = match &version {
            Some(v) => format!(
                "version '{}' of model '{}'",
                crate::error::truncated(v),
                crate::error::truncated(&name)
            ),
            None => format!("model '{}'", crate::error::truncated(&name)),
        };
        return Problem::new(
            StatusCode::NOT_FOUND,
            "unknown-model",
            "Unknown model",
            format!(
                "no {asked} is loaded; loaded: {}",
                models.names().join(", ")
            ),
        )
        .with_field("name")
        .into_response();
    }
    axum::Json(json!({ "name": name, "versions": versions })).into_response()
}

/// The 400 of a path segment that cannot be read (percent-encoded bytes that are not UTF-8).
pub fn path_problem(e: &axum::extract::rejection::PathRejection) -> Problem {
    Problem::malformed(format!("the path cannot be read: {}", e.body_text()))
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

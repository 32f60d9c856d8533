//! Errors as `application/problem+json` (RFC 9457): one stable `type` per kind of failure,
//! a `title`, a `detail` a person can act on, and the offending `field` (a point index, a
//! boundary position, an option) where there is one.
//!
//! The `type` is `urn:pargcn:problem:<kind>`: a stable name, not a page to fetch. The kinds of
//! the pipeline are [`crate::Error::kind`]; the service adds its own (malformed-body,
//! too-many-points, body-too-large, overloaded, timeout, ...), all listed in openapi.yaml.

use crate::error::Error;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// The problem document.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    pub status: u16,
    pub detail: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// Seconds to wait before retrying (503 overloaded; also sent as `Retry-After`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub retry_after: Option<u64>,
}

impl Problem {
    pub fn new(status: StatusCode, kind: &str, title: &str, detail: impl Into<String>) -> Problem {
        Problem {
            kind: format!("urn:pargcn:problem:{kind}"),
            title: title.into(),
            status: status.as_u16(),
            detail: bounded(detail.into()),
            field: None,
            instance: None,
            retry_after: None,
        }
    }

    pub fn with_field(mut self, field: impl Into<String>) -> Problem {
        self.field = Some(bounded(field.into()));
        self
    }

    pub fn malformed(detail: impl Into<String>) -> Problem {
        Problem::new(
            StatusCode::BAD_REQUEST,
            "malformed-body",
            "Malformed request body",
            detail,
        )
    }

    pub fn overloaded(retry_after: u64) -> Problem {
        let mut p = Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "overloaded",
            "Server overloaded",
            "every worker is busy and the queue is full; retry later",
        );
        p.retry_after = Some(retry_after);
        p
    }

    /// Shutdown has begun: the request was not started (or was aborted at the drain bound).
    pub fn shutting_down() -> Problem {
        let mut p = Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "shutting-down",
            "Shutting down",
            "this server is shutting down and did not run the request; send it to another instance or retry",
        );
        p.retry_after = Some(1);
        p
    }

    /// A request whose work had started when shutdown's drain bound passed and stopped it.
    pub fn stopped_at_shutdown() -> Problem {
        let mut p = Problem::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "shutting-down",
            "Shutting down",
            "this server is shutting down and stopped the request before it finished (the drain bound passed); send it to another instance or retry",
        );
        p.retry_after = Some(1);
        p
    }

    pub fn status(&self) -> StatusCode {
        StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR)
    }
}

/// The pipeline's errors: 422 for a cloud or option that cannot be served, 503 when the
/// method needs a model and none is loaded.
impl From<Error> for Problem {
    fn from(e: Error) -> Problem {
        let (status, title) = match &e {
            Error::MethodUnavailable { .. } => {
                (StatusCode::SERVICE_UNAVAILABLE, "Method not available")
            }
            Error::UnknownModel { .. } => (StatusCode::UNPROCESSABLE_ENTITY, "Unknown model"),
            Error::InvalidOption { .. } => (StatusCode::UNPROCESSABLE_ENTITY, "Invalid option"),
            Error::UnknownKey { .. } => (StatusCode::BAD_REQUEST, "Unknown key"),
            Error::UnknownFormat { .. } => (StatusCode::BAD_REQUEST, "Unknown point format"),
            Error::PointFile { .. } => (
                StatusCode::UNPROCESSABLE_ENTITY,
                "Point file cannot be read",
            ),
            Error::TooManyPoints { .. } => (StatusCode::PAYLOAD_TOO_LARGE, "Too many points"),
            Error::WorkLimit { .. } => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "Too much work for this server",
            ),
            Error::MemoryLimit { .. } => (
                StatusCode::PAYLOAD_TOO_LARGE,
                "Too large for this server's memory",
            ),
            // Only shutdown's abort cancels a job whose answer is still awaited (a timeout
            // answers 504 first, a disconnect has no one to answer).
            Error::Cancelled => return Problem::stopped_at_shutdown(),
            Error::NonFiniteOutput { .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, "Answer not finite")
            }
            Error::UnderdeterminedFit { .. } | Error::SingularFit { .. } => {
                (StatusCode::UNPROCESSABLE_ENTITY, "Fit cannot be computed")
            }
            _ => (
                StatusCode::UNPROCESSABLE_ENTITY,
                "Cloud cannot be parameterized",
            ),
        };
        Problem::new(status, e.kind(), title, e.to_string()).with_field(e.field())
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let status = self.status();
        let retry = self.retry_after;
        let body = serde_json::to_vec(&self).unwrap_or_default();
        let mut response = (status, body).into_response();
        let headers = response.headers_mut();
        headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        if let Some(s) = retry {
            headers.insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        response
    }
}

/// The most bytes of a detail or field: a caller's value echoed in a message (a 5 MB model
/// name, a serde error quoting a string) is cut there.
pub const DETAIL_LIMIT: usize = 1024;

fn bounded(mut s: String) -> String {
    if s.len() > DETAIL_LIMIT {
        let mut end = DETAIL_LIMIT;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        s.truncate(end);
        s.push_str("… (cut)");
    }
    s
}

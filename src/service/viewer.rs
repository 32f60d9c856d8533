//! The web viewer of DESIGN §5.1: `GET /` and its files under `/viewer/`, embedded in the
//! binary from assets/viewer/ (the page, its script and style, and the vendored three.js), and
//! the example clouds of `GET /v1/examples`.
//!
//! Every answer of the page carries a Content-Security-Policy that allows nothing from another
//! origin, so that what the issue promises (nothing is loaded from any other host) is also
//! what the browser enforces. The files are served with `no-cache` and an ETag of the binary's
//! version and their content, so a new build is picked up at once.

use super::examples;
use super::problem::Problem;
use axum::extract::Path;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

/// One embedded file: where it is served, its media type, its bytes.
struct Asset {
    path: &'static str,
    media_type: &'static str,
    body: &'static [u8],
}

/// An [`Asset`] from assets/viewer/.
macro_rules! asset {
    ($path:literal, $media_type:literal) => {
        Asset {
            path: $path,
            media_type: $media_type,
            body: include_bytes!(concat!("../../assets/viewer/", $path)),
        }
    };
}

const ASSETS: &[Asset] = &[
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("viewer.js", "text/javascript; charset=utf-8"),
    asset!("viewer.css", "text/css; charset=utf-8"),
    asset!(
        "vendor/three.bundle.min.js",
        "text/javascript; charset=utf-8"
    ),
    asset!("vendor/LICENSE-three.txt", "text/plain; charset=utf-8"),
];

/// Same origin only; `blob:` for the downloads the page makes of its answers, `data:` for
/// images the browser itself makes.
const CSP: &str = "default-src 'self'; img-src 'self' data: blob:; object-src 'none'; \
                   base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

fn serve(asset: &Asset, headers: &HeaderMap) -> Response {
    let etag = format!(
        "\"{}-{:016x}\"",
        env!("CARGO_PKG_VERSION"),
        fnv1a(asset.body)
    );
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag));
    let mut response = if fresh {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        ([(header::CONTENT_TYPE, asset.media_type)], asset.body).into_response()
    };
    let h = response.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    response
}

/// A content hash for the ETag (not for security: the files are the binary's own).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `GET /`: the viewer (`/?example=NAME` opens and fits an example).
pub async fn index(headers: HeaderMap) -> Response {
    serve(&ASSETS[0], &headers)
}

/// `GET /viewer/{path}`: the page's script, style and vendored library.
pub async fn asset(
    path: Result<Path<String>, axum::extract::rejection::PathRejection>,
    headers: HeaderMap,
) -> Response {
    let path = match path {
        Ok(Path(path)) => path,
        Err(e) => {
            return super::handlers::path_problem(&e)
                .with_field("path")
                .into_response();
        }
    };
    match ASSETS.iter().find(|a| a.path == path) {
        Some(asset) => serve(asset, &headers),
        None => Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!("the viewer has no file {path}"),
        )
        .into_response(),
    }
}

/// `GET /v1/examples`.
pub async fn example_list() -> Response {
    axum::Json(examples::list()).into_response()
}

/// `GET /v1/examples/{name}`: a ready request.
pub async fn example(
    path: Result<Path<String>, axum::extract::rejection::PathRejection>,
) -> Response {
    let name = match path {
        Ok(Path(name)) => name,
        Err(e) => {
            return super::handlers::path_problem(&e)
                .with_field("name")
                .into_response();
        }
    };
    match examples::request(&name) {
        Some(request) => axum::Json(request).into_response(),
        None => Problem::new(
            StatusCode::NOT_FOUND,
            "not-found",
            "Not found",
            format!(
                "no example named '{}'; the examples are {}",
                crate::error::truncated(&name),
                examples::names().collect::<Vec<_>>().join(", ")
            ),
        )
        .with_field("name")
        .into_response(),
    }
}

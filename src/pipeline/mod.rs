//! The whole pipeline behind one function, [`parameterize`], that the CLI and the server call:
//! request in, response out, every failure a typed [`crate::Error`].

pub mod request;
pub mod response;
pub mod run;

pub use request::{Boundary, BoundaryMode, CorrectionRequest, FitRequest, MethodName, Request};
pub use response::Response;
pub use run::{DEFAULT_RADIUS, Diagnostics, Method, Options, Outcome, Timings, run};

use crate::error::Result;
use std::time::Instant;

/// Validates `request`, runs the pipeline and builds the response.
pub fn parameterize(request: &Request) -> Result<Response> {
    let start = Instant::now();
    let (cloud, options) = request.prepare()?;
    let outcome = run(&cloud, &options)?;
    let mut response = Response::new(
        outcome,
        &cloud.frame,
        options.method.name(),
        options.radius,
        options.postprocess,
        options.fit.as_ref(),
        request.true_uv.as_deref(),
    );
    response.timings_ms.total = start.elapsed().as_secs_f64() * 1e3;
    Ok(response)
}

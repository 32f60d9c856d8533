//! The whole pipeline behind one function, [`parameterize`], that the CLI and the server call:
//! request in, response out, every failure a typed [`crate::Error`].

pub mod boundary;
pub mod memory;
pub mod request;
pub mod response;
pub mod run;
pub mod work;

pub use request::{
    Boundary, BoundaryMode, BoundaryUsed, CorrectionRequest, FitRequest, MethodName, Prepared,
    Report, Request, default_radius,
};
pub use response::Response;
pub use run::{
    DEFAULT_RADIUS, Diagnostics, Method, Options, Outcome, Timings, run, run_with, scaled_radius,
};

use crate::cancel::Cancel;
use crate::error::Result;
use crate::model::Models;
use crate::shape::{FaceErrors, Shape};
use std::time::Instant;

/// Validates `request`, runs the pipeline and builds the response (closed-form methods only;
/// `pargcn` needs [`parameterize_with`]).
pub fn parameterize(request: &Request) -> Result<Response> {
    parameterize_with(request, &Models::default())
}

/// [`parameterize`] with `models` for `"method": "pargcn"` (`model` picks one by `name` or
/// `name@version`).
pub fn parameterize_with(request: &Request, models: &Models) -> Result<Response> {
    parameterize_bounded(request, models, Bounds::default())
}

/// What a server holds a request to: a cancellation token, and a memory limit.
#[derive(Debug, Clone, Default)]
pub struct Bounds {
    /// Once set, the pipeline stops with [`crate::Error::Cancelled`].
    pub cancel: Cancel,
    /// The memory budget the run shares with the others ([`memory::Budget`]); a run whose
    /// [`memory::estimate`] exceeds its limit is [`crate::Error::MemoryLimit`].
    pub memory: Option<std::sync::Arc<memory::Budget>>,
    /// The most work a run may need, seconds of one core ([`work::estimate`]); above it the
    /// run is [`crate::Error::WorkLimit`] before its weights (`None`: no limit).
    pub max_work: Option<f64>,
}

/// [`parameterize_with`] held to `bounds`.
pub fn parameterize_bounded(
    request: &Request,
    models: &Models,
    bounds: Bounds,
) -> Result<Response> {
    answer(request, models, bounds).map(|a| a.response)
}

/// What the pipeline answers: the fitted [`Shape`] (what the CAD and mesh writers take) and
/// the response built from it (what the JSON and protobuf encoders take).
#[derive(Debug, Clone)]
pub struct Answer {
    pub shape: Shape,
    pub response: Response,
}

/// [`parameterize_bounded`], with the shape beside the response.
pub fn answer(request: &Request, models: &Models, bounds: Bounds) -> Result<Answer> {
    let start = Instant::now();
    let stage = Instant::now();
    let (cloud, boundary) = boundary::find(&request.points, &request.boundary, request.radius())?;
    let boundary_ms = stage.elapsed().as_secs_f64() * 1e3;
    let mut options = request.options(&cloud, &boundary)?;
    options.cancel = bounds.cancel;
    options.memory = bounds.memory;
    options.max_work = bounds.max_work;
    let checkpoint = match options.method {
        Method::Pargcn => Some(models.select(request.model.as_deref())?),
        Method::Closed(_) => None,
    };
    let mut outcome = run_with(&cloud, &options, checkpoint)?;
    let radius_graph = outcome.radius_graph.take();
    let asked = request.report;
    let distances = match &outcome.closest_distances {
        Some(d) if asked.distances => Some(d.iter().map(|x| x * cloud.frame.scale).collect()),
        _ => None,
    };
    let surface_grid = match &outcome.surface {
        Some(s) if asked.surface_grid => Some(response::SurfaceGrid::new(s, &cloud.frame)),
        _ => None,
    };
    let shape = match &outcome.surface {
        Some(s) => Shape::single(
            s.map_control(|c| cloud.frame.to_caller(c)),
            &outcome.params,
            FaceErrors {
                mse: outcome.mse,
                max_error: outcome.max_error,
                closest_mse: outcome.closest_mse,
                closest_max_error: outcome.closest_max_error,
            },
        ),
        None => Shape::default(),
    };
    let mut response = Response::new(
        outcome,
        &shape,
        &cloud.frame,
        options.method.name(),
        options.radius,
        options.postprocess,
        options.fit.as_ref(),
        options.outliers,
        request.true_uv.as_deref(),
    );
    response.model = checkpoint.map(|c| response::ModelRef {
        name: c.info.name.clone(),
        version: c.info.version.clone(),
    });
    response.distances = distances;
    response.radius_graph = radius_graph;
    response.surface_grid = surface_grid;
    if asked.points {
        response.points = Some(request.points.clone());
    }
    response.diagnostics.holes = boundary.holes;
    response.boundary = Some(boundary);
    response.timings_ms.boundary = boundary_ms;
    response.timings_ms.total = start.elapsed().as_secs_f64() * 1e3;
    response.check_finite()?;
    Ok(Answer { shape, response })
}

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
#[cfg(feature = "network")]
use crate::model::Models;
use crate::shape::{FaceErrors, Shape};
use std::time::Instant;

/// Validates `request`, runs the pipeline and builds the response (closed-form methods only;
/// `pargcn` needs a [`Context`] with models, [`answer`]).
pub fn parameterize(request: &Request) -> Result<Response> {
    answer(request, &Context::default()).map(|a| a.response)
}

/// [`parameterize`] with `models` for `"method": "pargcn"` (`model` picks one by `name` or
/// `name@version`).
#[cfg(feature = "network")]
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

/// What a run may use beside its request: the networks `"method": "pargcn"` picks from (with
/// the `network` feature; none by default) and the bounds it is held to. The request says what
/// to compute; the context, what the caller lends to compute it.
#[derive(Debug, Clone, Default)]
pub struct Context<'a> {
    #[cfg(feature = "network")]
    pub models: Option<&'a Models>,
    pub bounds: Bounds,
    #[cfg(not(feature = "network"))]
    _models: std::marker::PhantomData<&'a ()>,
}

impl<'a> Context<'a> {
    /// A context with `models` and no bounds.
    #[cfg(feature = "network")]
    pub fn with_models(models: &'a Models) -> Context<'a> {
        Context {
            models: Some(models),
            ..Context::default()
        }
    }

    /// This context held to `bounds`.
    pub fn bounded(self, bounds: Bounds) -> Context<'a> {
        Context { bounds, ..self }
    }
}

/// [`parameterize_with`] held to `bounds`.
#[cfg(feature = "network")]
pub fn parameterize_bounded(
    request: &Request,
    models: &Models,
    bounds: Bounds,
) -> Result<Response> {
    answer(request, &Context::with_models(models).bounded(bounds)).map(|a| a.response)
}

/// What the pipeline answers: the fitted [`Shape`] (what the CAD and mesh writers take) and
/// the response built from it (what the JSON and protobuf encoders take).
#[derive(Debug, Clone)]
pub struct Answer {
    pub shape: Shape,
    pub response: Response,
}

#[cfg(feature = "network")]
fn model_ref(c: &run::Checkpoint) -> response::ModelRef {
    response::ModelRef {
        name: c.info.name.clone(),
        version: c.info.version.clone(),
    }
}

#[cfg(not(feature = "network"))]
fn model_ref(c: &run::Checkpoint) -> response::ModelRef {
    match *c {}
}

/// The one entry point: `request` run in `context`, answered as the fitted shape and the
/// response built from it.
pub fn answer(request: &Request, context: &Context) -> Result<Answer> {
    let start = Instant::now();
    let stage = Instant::now();
    let (cloud, boundary) = boundary::find(&request.points, &request.boundary, request.radius())?;
    let boundary_ms = stage.elapsed().as_secs_f64() * 1e3;
    let mut options = request.options(&cloud, &boundary)?;
    let bounds = context.bounds.clone();
    options.cancel = bounds.cancel;
    options.memory = bounds.memory;
    options.max_work = bounds.max_work;
    #[cfg(feature = "network")]
    let none = Models::default();
    #[cfg(feature = "network")]
    let checkpoint = match options.method {
        Method::Pargcn => Some(
            context
                .models
                .unwrap_or(&none)
                .select(request.model.as_deref())?,
        ),
        Method::Closed(_) => None,
    };
    #[cfg(not(feature = "network"))]
    let checkpoint: Option<&run::Checkpoint> = None;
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
    response.model = checkpoint.map(model_ref);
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

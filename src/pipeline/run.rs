//! The pipeline of DESIGN §1 on a validated cloud: radius graph → weights → solve →
//! post-processing → fit, with the time of each stage. The CLI, the evaluation, the benchmark
//! and (later) the server all run clouds through [`run`].

use super::memory::{Budget, Reservation};
use crate::cancel::Cancel;
use crate::error::{Error, Result};
use crate::fit::robust::{complement, detection_spec, trimmed};
use crate::fit::{
    Corrected, Correction, FitSpec, Freedom, Surface, Tolerance, correct, edge_freedom, fit,
    fit_to_tolerance, project,
};
use crate::geometry::Role;
use crate::geometry::{
    Cloud, ParameterSystem, RadiusGraph, Solver, WeightMethod, Weights, postprocess,
    solve_params_on, solve_params_with_ordering,
};
#[cfg(feature = "network")]
pub use crate::model::Checkpoint;
#[cfg(feature = "network")]
use crate::model::inference::{SINGLE_THREAD_EDGES, network_weights_until};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;

/// The default radius r of the radius graph (unit-cube frame), as in the paper.
pub const DEFAULT_RADIUS: f64 = 0.2;

/// The radius for a cloud of `interior` points that keeps the neighbourhoods of the paper's
/// n = 200 at r = 0.2 as clouds grow, r = 0.2·√(200/n): the scale convention of every
/// benchmark and large-cloud test.
pub fn scaled_radius(interior: usize) -> f64 {
    DEFAULT_RADIUS * (200.0 / interior.max(1) as f64).sqrt()
}

/// Which weights to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// A closed-form rule.
    Closed(WeightMethod),
    /// The PARGCN network.
    Pargcn,
}

impl Method {
    /// The name used in requests and tables.
    pub fn name(self) -> &'static str {
        match self {
            Method::Closed(w) => w.name(),
            Method::Pargcn => "pargcn",
        }
    }
}

/// How to run the pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub method: Method,
    pub radius: f64,
    pub postprocess: bool,
    /// `None`: parameters only.
    pub fit: Option<FitSpec>,
    /// Fit to a tolerance ([`crate::fit::adaptive`]): the knots of the B-spline `fit` are
    /// chosen by refinement from one interval per direction (its levels are not used), each
    /// fit corrected by `correction`.
    pub tolerance: Option<Tolerance>,
    /// Fit robustly, ignoring at most this share of the points ([`crate::fit::robust`]).
    pub outliers: Option<f64>,
    pub solver: Solver,
    /// Measure the closest-point error of the fit (orthogonal projection of every point).
    pub closest: bool,
    /// Parameter correction after the fit (implies `closest`).
    pub correction: Option<Correction>,
    /// During correction, boundary points slide along their edge instead of keeping the
    /// caller's parameters.
    pub slide_boundary: bool,
    /// Checked between stages, in every correction iteration and between the network's
    /// layers on large clouds; once set, the pipeline returns [`Error::Cancelled`]. The
    /// longest stretch between two checks is one factorization, one fit or one layer.
    pub cancel: Cancel,
    /// The memory the run may take, shared with the runs going on beside it: its
    /// [`super::memory::estimate`] is checked against the limit and reserved once the radius
    /// graph is built, before the weights (`None`: no limit).
    pub memory: Option<Arc<Budget>>,
    /// The most work the run may need ([`super::work::estimate`], seconds of one core),
    /// checked with the memory (`None`: no limit).
    pub max_work: Option<f64>,
    /// Keep the radius graph's edges in the outcome ([`Outcome::radius_graph`]).
    pub keep_graph: bool,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            method: Method::Closed(WeightMethod::Lpsp),
            radius: DEFAULT_RADIUS,
            postprocess: true,
            fit: Some(FitSpec::Bezier { degree: [3, 3] }),
            tolerance: None,
            outliers: None,
            solver: Solver::Auto,
            closest: true,
            correction: None,
            slide_boundary: false,
            cancel: Cancel::default(),
            memory: None,
            max_work: None,
            keep_graph: false,
        }
    }
}

/// Milliseconds spent in each stage (the response's `timings_ms`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// The cloud validated and its boundary given or found ([`super::boundary::find`]).
    #[serde(default)]
    pub boundary: f64,
    pub graph: f64,
    pub weights: f64,
    pub solve: f64,
    pub postprocess: f64,
    pub fit: f64,
    /// Closest-point projection and parameter correction.
    pub correction: f64,
    pub total: f64,
}

/// Counts that tell how the cloud was handled (the response's `diagnostics`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    pub interior: usize,
    pub boundary: usize,
    /// Directed edges |E| of the radius graph.
    pub edges: usize,
    /// Interior points whose weights took the open-ring rule (lpsp).
    pub fallbacks: usize,
    /// Interior points whose post-processing weights took the open-ring rule.
    pub postprocess_fallbacks: usize,
    /// Inner holes of a detected boundary (their points stay interior); set by
    /// [`crate::pipeline::parameterize`], which detects it.
    #[serde(default)]
    pub holes: usize,
}

/// What the pipeline produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// All m parameters, input order.
    pub params: Vec<[f64; 2]>,
    /// The fitted surface in the unit-cube frame, if a fit was asked for.
    pub surface: Option<Surface>,
    /// MSE per coordinate and largest distance at `params` (unit-cube frame).
    pub mse: Option<f64>,
    pub max_error: Option<f64>,
    /// Closest-point MSE and largest distance (unit-cube frame), if measured.
    pub closest_mse: Option<f64>,
    pub closest_max_error: Option<f64>,
    /// Every point's signed distance to its closest point on the surface (unit-cube frame;
    /// positive along Su × Sv).
    pub closest_distances: Option<Vec<f64>>,
    /// Closest-point MSE after each kept correction iteration, if correction ran (of the
    /// last fit, for a tolerance fit).
    pub correction: Option<Vec<f64>>,
    /// How a tolerance fit went, if one was asked for.
    pub refinement: Option<Refinement>,
    /// With [`Options::outliers`]: the points the fit ignored (increasing), left out of
    /// `mse`, `max_error`, `closest_*`, the correction history and the tolerance; their
    /// `params` are their projections onto the surface and `closest_distances` has them.
    pub outliers: Option<Vec<usize>>,
    /// The radius graph as undirected pairs (i, j) of input indices, i < j where both are
    /// interior, if [`Options::keep_graph`].
    pub radius_graph: Option<Vec<[u32; 2]>>,
    pub diagnostics: Diagnostics,
    pub timings: Timings,
}

/// How a tolerance fit went ([`Options::tolerance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    pub tolerance: Tolerance,
    pub tolerance_met: bool,
    /// Knot insertions made.
    pub refinements: usize,
    /// The share of points within the tolerance, in [0, 1].
    pub within: f64,
}

/// The run's estimated peak reserved from `budget`, or [`Error::MemoryLimit`] when it exceeds
/// the limit alone, with what would fit.
fn reserve_memory<'a>(
    cloud: &Cloud,
    options: &Options,
    edges: usize,
    budget: &'a Budget,
) -> Result<Reservation<'a>> {
    use super::memory::estimate;
    let (m, n) = (cloud.len(), cloud.interior.len());
    let need = estimate(options.method, m, n, edges, options.fit.as_ref());
    let limit = budget.limit;
    if need <= limit {
        return budget.reserve(need, &options.cancel);
    }
    let lpsp = Method::Closed(WeightMethod::Lpsp);
    let mut advice = Vec::new();
    if options.method != lpsp {
        let alternative = estimate(lpsp, m, n, edges, options.fit.as_ref());
        if alternative <= limit {
            advice.push(format!(
                "method lpsp needs about {}",
                super::memory::human(alternative)
            ));
        }
    }
    advice.push(format!(
        "a smaller radius (edges grow with its square: {edges} at {})",
        options.radius
    ));
    advice.push("fewer points".into());
    Err(Error::MemoryLimit {
        estimate: need,
        limit,
        advice: advice.join(", or "),
    })
}

/// [`Error::WorkLimit`] when the run's estimated work exceeds `limit`, with what would fit.
fn check_work(cloud: &Cloud, options: &Options, edges: usize, limit: f64) -> Result<()> {
    let corrections = options.correction.map_or(0, |c| c.iterations);
    let tolerance = options.tolerance.is_some();
    let work = |method, fit: Option<&FitSpec>, corrections| {
        super::work::estimate(method, cloud.len(), edges, fit, corrections, tolerance)
    };
    let need = work(options.method, options.fit.as_ref(), corrections);
    if need <= limit {
        return Ok(());
    }
    let mut advice = Vec::new();
    let lpsp = Method::Closed(WeightMethod::Lpsp);
    if options.method != lpsp && work(lpsp, options.fit.as_ref(), corrections) <= limit {
        advice.push("method lpsp".to_string());
    }
    if corrections > 0 && work(options.method, options.fit.as_ref(), 0) <= limit {
        advice.push("no correction".to_string());
    }
    advice.push(format!(
        "a smaller radius (edges grow with its square: {edges} at {})",
        options.radius
    ));
    advice.push("fewer points".into());
    Err(Error::WorkLimit {
        estimate: need,
        limit,
        advice: advice.join(", or "),
    })
}

/// One fit of the pipeline's fit stage, on the points given.
struct Fitted {
    surface: Surface,
    /// The parameters the surface was last fitted at.
    params: Vec<[f64; 2]>,
    /// The closest-point errors (and correction), when measured.
    corrected: Option<Corrected>,
    /// For a tolerance fit: (tolerance met, refinements).
    refinement: Option<(bool, usize)>,
    fit_ms: f64,
    correction_ms: f64,
}

/// Fits `points` at `params` as `options` say: a tolerance fit (fitting and correcting
/// alternate with refining; all of its time is the fit's), or the fit, then correction or
/// just the closest-point errors.
fn fit_stage(
    points: &[[f64; 3]],
    params: &[[f64; 2]],
    freedom: &[Freedom],
    spec: &FitSpec,
    options: &Options,
) -> Result<Fitted> {
    let c = options.correction.unwrap_or(Correction {
        iterations: 0,
        tolerance: 0.0,
    });
    if let Some(tolerance) = &options.tolerance {
        let t = Instant::now();
        let adaptive = fit_to_tolerance(
            points,
            params,
            freedom,
            spec.degree(),
            spec.smoothing(),
            tolerance,
            &c,
            &options.cancel,
        )?;
        return Ok(Fitted {
            surface: adaptive.corrected.surface.clone(),
            params: adaptive.corrected.params.clone(),
            corrected: Some(adaptive.corrected),
            refinement: Some((adaptive.tolerance_met, adaptive.refinements)),
            fit_ms: ms(t),
            correction_ms: 0.0,
        });
    }
    let t = Instant::now();
    let s = fit(points, params, spec)?;
    let fit_ms = ms(t);
    options.cancel.check()?;
    if !(options.closest || options.correction.is_some()) {
        return Ok(Fitted {
            surface: s,
            params: params.to_vec(),
            corrected: None,
            refinement: None,
            fit_ms,
            correction_ms: 0.0,
        });
    }
    let t = Instant::now();
    let corrected = correct(points, params, freedom, spec, s, &c, &options.cancel)?;
    Ok(Fitted {
        surface: corrected.surface.clone(),
        params: corrected.params.clone(),
        corrected: Some(corrected),
        refinement: None,
        fit_ms,
        correction_ms: ms(t),
    })
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Runs the pipeline on `cloud`.
pub fn run(cloud: &Cloud, options: &Options) -> Result<Outcome> {
    run_with(cloud, options, None)
}

/// [`run`] with the network `model` for `Method::Pargcn`: the stages in order, each one
/// function below, with a cancellation check between them.
pub fn run_with(cloud: &Cloud, options: &Options, model: Option<&Checkpoint>) -> Result<Outcome> {
    if let Some(spec) = &options.fit {
        spec.validate()?;
    }
    if let Some(c) = &options.correction {
        c.validate()?;
    }
    #[cfg(feature = "network")]
    let _job = crate::model::inference::Job::start();
    let start = Instant::now();
    let rule = weight_rule(options.method, model)?;
    let mut timings = Timings::default();

    let t = Instant::now();
    let graph = RadiusGraph::build(cloud, options.radius)?;
    graph.check_reachability(cloud)?;
    let radius_graph = options.keep_graph.then(|| graph.undirected_pairs(cloud));
    timings.graph = ms(t);
    options.cancel.check()?;
    if let Some(limit) = options.max_work {
        check_work(cloud, options, graph.edge_count(), limit)?;
    }
    let _reserved = match &options.memory {
        Some(budget) => Some(reserve_memory(cloud, options, graph.edge_count(), budget)?),
        None => None,
    };

    let t = Instant::now();
    let (weights, system) = weights_stage(rule, cloud, &graph, options)?;
    timings.weights = ms(t);
    options.cancel.check()?;

    let t = Instant::now();
    let (mut params, reuse) = match &system {
        Some(system) => solve_params_on(system, cloud, &weights, options.solver)?,
        None => solve_params_with_ordering(cloud, &weights, options.solver)?,
    };
    timings.solve = ms(t);
    options.cancel.check()?;

    let mut diagnostics = Diagnostics {
        interior: cloud.interior.len(),
        boundary: cloud.boundary.len(),
        edges: graph.edge_count(),
        fallbacks: weights.fallbacks,
        postprocess_fallbacks: 0,
        holes: 0,
    };
    if options.postprocess {
        let t = Instant::now();
        let post = postprocess(cloud, &mut params, options.solver, Some(reuse))?;
        diagnostics.postprocess_fallbacks = post.fallbacks;
        timings.postprocess = ms(t);
        options.cancel.check()?;
    }

    let f = match &options.fit {
        Some(spec) => fit_outcome(cloud, &mut params, spec, options)?,
        None => FitOutcome::default(),
    };
    timings.fit = f.fit_ms;
    timings.correction = f.correction_ms;
    timings.total = ms(start);
    Ok(Outcome {
        params,
        surface: f.surface,
        mse: f.mse,
        max_error: f.max_error,
        closest_mse: f.closest_mse,
        closest_max_error: f.closest_max_error,
        closest_distances: f.closest_distances,
        correction: f.correction,
        refinement: f.refinement,
        outliers: f.outliers,
        radius_graph,
        diagnostics,
        timings,
    })
}

/// A network checkpoint, in a build without the network (the `network` feature off): a type
/// with no values, so that no run can be handed one and `pargcn` is refused up front.
#[cfg(not(feature = "network"))]
#[derive(Debug)]
pub enum Checkpoint {}

/// The weight rule, with the network it needs resolved up front.
enum Rule<'a> {
    Closed(WeightMethod),
    Network(&'a Checkpoint),
}

/// The rule for `method`; `pargcn` without a model is refused before any work.
fn weight_rule(method: Method, model: Option<&Checkpoint>) -> Result<Rule<'_>> {
    let why = if cfg!(feature = "network") {
        "no model is loaded; pass a model directory or use lpsp, recd or uniform"
    } else {
        "this build has no network (the `network` feature is off); use lpsp, recd or uniform"
    };
    match (method, model) {
        (Method::Pargcn, None) => Err(Error::MethodUnavailable {
            method: "pargcn".into(),
            reason: why.into(),
        }),
        (Method::Pargcn, Some(m)) => Ok(Rule::Network(m)),
        (Method::Closed(w), _) => Ok(Rule::Closed(w)),
    }
}

/// The convex-combination weights on `graph`, and for a large network run the parameter
/// system analysed beside it.
fn weights_stage(
    rule: Rule<'_>,
    cloud: &Cloud,
    graph: &RadiusGraph,
    options: &Options,
) -> Result<(Weights, Option<ParameterSystem>)> {
    #[cfg(not(feature = "network"))]
    let _ = options;
    #[cfg(feature = "network")]
    let stop = || options.cancel.is_cancelled();
    #[cfg(feature = "network")]
    let network = |m| network_weights_until(m, cloud, graph, &stop).ok_or(Error::Cancelled);
    let (weights, system) = match rule {
        Rule::Closed(w) => (Ok::<_, Error>(Weights::compute(w, cloud, graph)), None),
        #[cfg(feature = "network")]
        Rule::Network(m) if graph.edge_count() > SINGLE_THREAD_EDGES => {
            // The network's weights fill the radius graph's whole pattern, which is known
            // before they are: its symbolic analysis (seconds on large clouds) runs beside the
            // network, and the solve only factors numerically. `weights` time includes it.
            std::thread::scope(|scope| {
                let ahead = scope.spawn(|| {
                    let pattern = Weights::on_graph(graph, vec![0.0; graph.edge_count()]);
                    let system = ParameterSystem::new(cloud, &pattern);
                    system.analyze(&pattern, options.solver);
                    system
                });
                let weights = network(m);
                (weights, ahead.join().ok())
            })
        }
        #[cfg(feature = "network")]
        Rule::Network(m) => (network(m), None),
        #[cfg(not(feature = "network"))]
        Rule::Network(m) => match *m {},
    };
    Ok((weights?, system))
}

/// What the fit stage adds to the outcome.
#[derive(Default)]
struct FitOutcome {
    surface: Option<Surface>,
    mse: Option<f64>,
    max_error: Option<f64>,
    closest_mse: Option<f64>,
    closest_max_error: Option<f64>,
    closest_distances: Option<Vec<f64>>,
    correction: Option<Vec<f64>>,
    refinement: Option<Refinement>,
    outliers: Option<Vec<usize>>,
    fit_ms: f64,
    correction_ms: f64,
}

/// How each point may move in correction: interior points freely, boundary points along
/// their edge of the unit square when `slide`, else not at all.
fn freedoms(cloud: &Cloud, slide: bool) -> Vec<Freedom> {
    cloud
        .roles
        .iter()
        .map(|role| match role {
            Role::Interior(_) => Freedom::Free,
            Role::Boundary(b) if slide => edge_freedom(cloud.boundary_uv[*b as usize]),
            Role::Boundary(_) => Freedom::Fixed,
        })
        .collect()
}

/// The fit stage on the whole cloud: the fit (robust when [`Options::outliers`] says so),
/// then its errors at the final `params` (updated in place: corrected, and the outliers
/// projected onto the surface).
fn fit_outcome(
    cloud: &Cloud,
    params: &mut [[f64; 2]],
    spec: &FitSpec,
    options: &Options,
) -> Result<FitOutcome> {
    let freedom = freedoms(cloud, options.slide_boundary);
    let points = &cloud.points;
    let (fitted, trimmed_out) = match options.outliers {
        Some(q) => trimmed(
            points,
            params,
            q,
            &detection_spec(spec, points.len()),
            |kept| {
                let pick = |k: &usize| (points[*k], params[*k], freedom[*k]);
                let (p, (u, f)): (Vec<_>, (Vec<_>, Vec<_>)) =
                    kept.iter().map(pick).map(|(p, u, f)| (p, (u, f))).unzip();
                let fitted = fit_stage(&p, &u, &f, spec, options)?;
                let s = fitted.surface.clone();
                let closest = match &fitted.corrected {
                    Some(c) => c.closest_params.clone(),
                    None => fitted.params.clone(),
                };
                Ok((fitted, s, closest))
            },
        )?,
        None => (fit_stage(points, params, &freedom, spec, options)?, vec![]),
    };
    let kept = complement(points.len(), &trimmed_out);
    let kept_points: Vec<[f64; 3]> = kept.iter().map(|&k| points[k]).collect();
    // The outliers' parameters are their projections onto the surface.
    for &k in &trimmed_out {
        params[k] = project(&fitted.surface, points[k], params[k], Freedom::Free).uv;
    }
    for (i, &k) in kept.iter().enumerate() {
        params[k] = fitted.params[i];
    }
    let (mse, max_error) = fitted.surface.errors(&kept_points, &fitted.params);
    let mut out = FitOutcome {
        mse: Some(mse),
        max_error: Some(max_error),
        outliers: options.outliers.is_some().then(|| trimmed_out.clone()),
        fit_ms: fitted.fit_ms,
        correction_ms: fitted.correction_ms,
        ..FitOutcome::default()
    };
    if let Some(corrected) = &fitted.corrected {
        out.closest_mse = Some(corrected.closest_mse);
        out.closest_max_error = Some(corrected.closest_max_error);
        let mut signed: Vec<f64> = (0..points.len())
            .map(|k| fitted.surface.signed_distance(points[k], params[k]))
            .collect();
        for (i, &k) in kept.iter().enumerate() {
            signed[k] = fitted
                .surface
                .signed_distance(points[k], corrected.closest_params[i]);
        }
        if options.correction.is_some() {
            out.correction = Some(corrected.history.clone());
        }
        if let (Some(tolerance), Some((tolerance_met, refinements))) =
            (&options.tolerance, fitted.refinement)
        {
            let within = kept
                .iter()
                .filter(|&&k| signed[k].abs() <= tolerance.distance)
                .count() as f64
                / kept.len().max(1) as f64;
            out.refinement = Some(Refinement {
                tolerance: *tolerance,
                tolerance_met,
                refinements,
                within,
            });
        }
        out.closest_distances = Some(signed);
    }
    out.surface = Some(fitted.surface);
    Ok(out)
}

//! The pipeline of DESIGN §1 on a validated cloud: radius graph → weights → solve →
//! post-processing → fit, with the time of each stage. The CLI, the evaluation, the benchmark
//! and (later) the server all run clouds through [`run`].

use super::memory::{Budget, Reservation};
use crate::cancel::Cancel;
use crate::error::{Error, Result};
use crate::fit::{
    Correction, FitSpec, Freedom, Surface, Tolerance, correct, edge_freedom, fit, fit_to_tolerance,
};
use crate::geometry::Role;
use crate::geometry::{
    Cloud, ParameterSystem, RadiusGraph, Solver, WeightMethod, Weights, postprocess,
    solve_params_on, solve_params_with_ordering,
};
use crate::model::Checkpoint;
use crate::model::inference::SINGLE_THREAD_EDGES;
use crate::model::inference::network_weights_until;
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
            solver: Solver::Auto,
            closest: true,
            correction: None,
            slide_boundary: false,
            cancel: Cancel::default(),
            memory: None,
            keep_graph: false,
        }
    }
}

/// Milliseconds spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    pub graph: f64,
    pub weights: f64,
    pub solve: f64,
    pub postprocess: f64,
    pub fit: f64,
    /// Closest-point projection and parameter correction.
    pub correction: f64,
    pub total: f64,
}

/// Counts that tell how the cloud was handled.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Diagnostics {
    pub interior: usize,
    pub boundary: usize,
    /// Directed edges |E| of the radius graph.
    pub edges: usize,
    /// Interior points whose weights took the open-ring rule (lpsp).
    pub fallbacks: usize,
    /// Interior points whose post-processing weights took the open-ring rule.
    pub postprocess_fallbacks: usize,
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

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Runs the pipeline on `cloud`.
pub fn run(cloud: &Cloud, options: &Options) -> Result<Outcome> {
    run_with(cloud, options, None)
}

/// [`run`] with the network `model` for `Method::Pargcn`.
pub fn run_with(cloud: &Cloud, options: &Options, model: Option<&Checkpoint>) -> Result<Outcome> {
    if let Some(spec) = &options.fit {
        spec.validate()?;
    }
    if let Some(c) = &options.correction {
        c.validate()?;
    }
    let start = Instant::now();
    /// The weight rule, with the network it needs resolved up front.
    enum Rule<'a> {
        Closed(WeightMethod),
        Network(&'a Checkpoint),
    }
    let rule = match (options.method, model) {
        (Method::Pargcn, None) => {
            return Err(Error::MethodUnavailable {
                method: "pargcn".into(),
                reason: "no model is loaded; pass a model directory or use lpsp, recd or uniform"
                    .into(),
            });
        }
        (Method::Pargcn, Some(m)) => Rule::Network(m),
        (Method::Closed(w), _) => Rule::Closed(w),
    };
    let mut timings = Timings::default();
    let t = Instant::now();
    let graph = RadiusGraph::build(cloud, options.radius)?;
    graph.check_reachability(cloud)?;
    let radius_graph = options.keep_graph.then(|| graph.undirected_pairs(cloud));
    timings.graph = ms(t);
    options.cancel.check()?;
    let _reserved = match &options.memory {
        Some(budget) => Some(reserve_memory(cloud, options, graph.edge_count(), budget)?),
        None => None,
    };

    let t = Instant::now();
    let stop = || options.cancel.is_cancelled();
    let network = |m| network_weights_until(m, cloud, &graph, &stop).ok_or(Error::Cancelled);
    let (weights, system) = match rule {
        Rule::Closed(w) => (Ok(Weights::compute(w, cloud, &graph)), None),
        Rule::Network(m) if graph.edge_count() > SINGLE_THREAD_EDGES => {
            // The network's weights fill the radius graph's whole pattern, which is known
            // before they are: its symbolic analysis (seconds on large clouds) runs beside the
            // network, and the solve below only factors numerically. `weights` time includes it.
            std::thread::scope(|scope| {
                let ahead = scope.spawn(|| {
                    let pattern = Weights::on_graph(&graph, vec![0.0; graph.edge_count()]);
                    let system = ParameterSystem::new(cloud, &pattern);
                    system.analyze(options.solver);
                    system
                });
                let weights = network(m);
                (weights, ahead.join().ok())
            })
        }
        Rule::Network(m) => (network(m), None),
    };
    let weights = weights?;
    timings.weights = ms(t);
    options.cancel.check()?;

    let t = Instant::now();
    let (mut params, ordering) = match &system {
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
    };
    if options.postprocess {
        let t = Instant::now();
        let post = postprocess(cloud, &mut params, options.solver, ordering)?;
        diagnostics.postprocess_fallbacks = post.fallbacks;
        timings.postprocess = ms(t);
        options.cancel.check()?;
    }

    let (mut surface, mut mse, mut max_error) = (None, None, None);
    let (mut closest_mse, mut closest_max_error, mut correction) = (None, None, None);
    let mut closest_distances = None;
    let mut refinement = None;
    if let Some(spec) = &options.fit {
        let freedom = || -> Vec<Freedom> {
            cloud
                .roles
                .iter()
                .map(|role| match role {
                    Role::Interior(_) => Freedom::Free,
                    Role::Boundary(b) if options.slide_boundary => {
                        edge_freedom(cloud.boundary_uv[*b as usize])
                    }
                    Role::Boundary(_) => Freedom::Fixed,
                })
                .collect()
        };
        let c = options.correction.unwrap_or(Correction {
            iterations: 0,
            tolerance: 0.0,
        });
        let corrected = match &options.tolerance {
            Some(tolerance) => {
                // Fitting and correcting alternate with refining; the time is the fit's.
                let t = Instant::now();
                let adaptive = fit_to_tolerance(
                    &cloud.points,
                    &params,
                    &freedom(),
                    spec.degree(),
                    spec.smoothing(),
                    tolerance,
                    &c,
                    &options.cancel,
                )?;
                timings.fit = ms(t);
                let within =
                    crate::fit::adaptive::closest_distances(&cloud.points, &adaptive.corrected)
                        .iter()
                        .filter(|&&d| d <= tolerance.distance)
                        .count() as f64
                        / cloud.len().max(1) as f64;
                refinement = Some(Refinement {
                    tolerance: *tolerance,
                    tolerance_met: adaptive.tolerance_met,
                    refinements: adaptive.refinements,
                    within,
                });
                Some(adaptive.corrected)
            }
            None => {
                let t = Instant::now();
                let s = fit(&cloud.points, &params, spec)?;
                timings.fit = ms(t);
                options.cancel.check()?;
                if options.closest || options.correction.is_some() {
                    let t = Instant::now();
                    let corrected = correct(
                        &cloud.points,
                        &params,
                        &freedom(),
                        spec,
                        s,
                        &c,
                        &options.cancel,
                    )?;
                    timings.correction = ms(t);
                    Some(corrected)
                } else {
                    let (e, m) = s.errors(&cloud.points, &params);
                    surface = Some(s);
                    mse = Some(e);
                    max_error = Some(m);
                    None
                }
            }
        };
        if let Some(corrected) = corrected {
            closest_mse = Some(corrected.closest_mse);
            closest_max_error = Some(corrected.closest_max_error);
            closest_distances = Some(
                corrected
                    .closest_params
                    .iter()
                    .zip(&cloud.points)
                    .map(|(&uv, &p)| corrected.surface.signed_distance(p, uv))
                    .collect(),
            );
            if options.correction.is_some() {
                correction = Some(corrected.history);
            }
            params = corrected.params;
            let (e, m) = corrected.surface.errors(&cloud.points, &params);
            surface = Some(corrected.surface);
            mse = Some(e);
            max_error = Some(m);
        }
    }
    timings.total = ms(start);
    Ok(Outcome {
        params,
        surface,
        mse,
        max_error,
        closest_mse,
        closest_max_error,
        closest_distances,
        correction,
        refinement,
        radius_graph,
        diagnostics,
        timings,
    })
}

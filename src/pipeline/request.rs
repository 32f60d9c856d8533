//! The request of DESIGN §5, as JSON (and later protobuf) carries it, and its translation into
//! a validated [`Cloud`] and [`Options`].
//!
//! Defaults where the request is silent: `method` "pargcn", `radius` 0.2, `postprocess` true,
//! `fit` a bicubic Bézier patch (`"fit": null` asks for parameters only), B-spline `levels` 4
//! and `smoothing` 1e-6. Unknown keys are ignored, so the test clouds' extra keys (`source`,
//! `description`) pass; `true_uv`, when present, must have one entry per point and is used to
//! report the parameter error. `correction`, when present, runs parameter correction with
//! 20 iterations, tolerance 1e-4 and fixed boundary parameters unless it says otherwise.

use super::run::{DEFAULT_RADIUS, Method, Options};
use crate::error::{Error, Result};
use crate::fit::least_squares::{DEFAULT_LEVELS, DEFAULT_SMOOTHING};
use crate::fit::{Correction, FitSpec};
use crate::geometry::{Cloud, Solver, WeightMethod};
use serde::{Deserialize, Deserializer, Serialize};

/// `POST /v1/parameterize` and `pargcn parameterize`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct Request {
    pub points: Vec<[f64; 3]>,
    pub boundary: Boundary,
    #[serde(default)]
    pub method: MethodName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub postprocess: Option<bool>,
    /// Absent: the default fit; `null`: no fit.
    #[serde(default = "default_fit", deserialize_with = "present_or_null")]
    pub fit: Option<FitRequest>,
    /// Parameter correction after the fit; absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correction: Option<CorrectionRequest>,
    /// The true parameters of every point, when known (test clouds carry them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_uv: Option<Vec<[f64; 2]>>,
}

/// The boundary points and their fixed parameters.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct Boundary {
    pub indices: Vec<usize>,
    pub uv: Vec<[f64; 2]>,
}

/// `correction` in a request: alternate projection and refitting.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CorrectionRequest {
    /// At most this many iterations (default 20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// Stop when the relative improvement falls below this (default 1e-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// "fixed" (default): boundary points keep their parameters; "slide": they move along
    /// their edge of [0, 1]².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boundary: Option<BoundaryMode>,
}

/// How boundary parameters move during correction.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum BoundaryMode {
    #[default]
    Fixed,
    Slide,
}

/// The default number of correction iterations.
pub const DEFAULT_CORRECTION_ITERATIONS: usize = 20;
/// The default relative-improvement tolerance of correction.
pub const DEFAULT_CORRECTION_TOLERANCE: f64 = 1e-4;

/// The weight method's name in a request.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum MethodName {
    #[default]
    Pargcn,
    Lpsp,
    Recd,
    Uniform,
}

impl MethodName {
    pub fn method(self) -> Method {
        match self {
            MethodName::Pargcn => Method::Pargcn,
            MethodName::Lpsp => Method::Closed(WeightMethod::Lpsp),
            MethodName::Recd => Method::Closed(WeightMethod::Recd),
            MethodName::Uniform => Method::Closed(WeightMethod::Uniform),
        }
    }
}

/// The fit in a request.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum FitRequest {
    Bezier {
        #[serde(default = "default_degree")]
        degree: [usize; 2],
    },
    Bspline {
        #[serde(default = "default_degree")]
        degree: [usize; 2],
        #[serde(default, skip_serializing_if = "Option::is_none")]
        levels: Option<u32>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        smoothing: Option<f64>,
    },
}

impl FitRequest {
    /// The fit with defaults filled in.
    pub fn spec(self) -> FitSpec {
        match self {
            FitRequest::Bezier { degree } => FitSpec::Bezier { degree },
            FitRequest::Bspline {
                degree,
                levels,
                smoothing,
            } => FitSpec::BSpline {
                degree,
                levels: levels.unwrap_or(DEFAULT_LEVELS),
                smoothing: smoothing.unwrap_or(DEFAULT_SMOOTHING),
            },
        }
    }
}

fn default_degree() -> [usize; 2] {
    [3, 3]
}

fn default_fit() -> Option<FitRequest> {
    Some(FitRequest::Bezier {
        degree: default_degree(),
    })
}

fn present_or_null<'de, D: Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<FitRequest>, D::Error> {
    Option::<FitRequest>::deserialize(d)
}

impl Request {
    /// The validated cloud and the options of this request.
    pub fn prepare(&self) -> Result<(Cloud, Options)> {
        let cloud = Cloud::new(&self.points, &self.boundary.indices, &self.boundary.uv)?;
        if let Some(t) = &self.true_uv {
            if t.len() != self.points.len() {
                return Err(Error::InvalidOption {
                    field: "true_uv",
                    reason: format!("has {} entries for {} points", t.len(), self.points.len()),
                });
            }
        }
        let options = Options {
            method: self.method.method(),
            radius: self.radius.unwrap_or(DEFAULT_RADIUS),
            postprocess: self.postprocess.unwrap_or(true),
            fit: self.fit.map(FitRequest::spec),
            solver: Solver::Auto,
            closest: true,
            correction: self.correction.map(|c| Correction {
                iterations: c.iterations.unwrap_or(DEFAULT_CORRECTION_ITERATIONS),
                tolerance: c.tolerance.unwrap_or(DEFAULT_CORRECTION_TOLERANCE),
            }),
            slide_boundary: self.correction.and_then(|c| c.boundary) == Some(BoundaryMode::Slide),
            cancel: Default::default(),
        };
        if let Some(c) = &options.correction {
            c.validate()?;
            if options.fit.is_none() {
                return Err(Error::InvalidOption {
                    field: "correction",
                    reason: "needs a fit; `fit` is null".into(),
                });
            }
        }
        if let Some(spec) = &options.fit {
            spec.validate()?;
        }
        Ok((cloud, options))
    }
}

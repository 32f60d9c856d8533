//! The request of DESIGN §5, as JSON (and later protobuf) carries it, and its translation into
//! a validated [`Cloud`] and [`Options`].
//!
//! Defaults where the request is silent: `method` "pargcn", `radius` 0.2·√(264/m)
//! ([`default_radius`]), the boundary detected, `postprocess` true,
//! `fit` a bicubic Bézier patch (`"fit": null` asks for parameters only), B-spline `levels` 4
//! and `smoothing` 1e-6. Keys are strict ([`Request::from_json`]): an unknown key is an
//! [`Error::UnknownKey`] naming it and the closest known key, since a misspelled option
//! (`corection`, `radious`) silently answered with defaults is a wrong answer. The metadata
//! keys the case files carry (`source`, `description`) are accepted and ignored. `boundary`,
//! `fit` and `correction` must be objects (or `null` where optional). `true_uv`, when present,
//! must have one entry per point and is used to report the parameter error. `correction`,
//! when present, runs parameter correction with 20 iterations, tolerance 1e-4 and fixed
//! boundary parameters unless it says otherwise; when the boundary's uv are ours (detected or
//! ordered), boundary points slide along their edges unless it says `"boundary": "fixed"`.

use super::run::{DEFAULT_RADIUS, Method, Options};
use crate::error::{Error, Result};
use crate::fit::adaptive::DEFAULT_MAX_POLES;
use crate::fit::least_squares::{DEFAULT_LEVELS, DEFAULT_SMOOTHING, MAX_CONTROL_POINTS};
use crate::fit::{Correction, FitSpec, Tolerance};
use crate::geometry::{Cloud, Solver, WeightMethod};
use serde::{Deserialize, Deserializer, Serialize};

/// `POST /v1/parameterize` and `pargcn parameterize`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct Request {
    pub points: Vec<[f64; 3]>,
    /// Absent (or without indices and uv): detected.
    #[serde(
        default,
        deserialize_with = "object",
        skip_serializing_if = "Boundary::is_detected"
    )]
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
    #[serde(default = "default_fit", deserialize_with = "object_or_null")]
    pub fit: Option<FitRequest>,
    /// Parameter correction after the fit; absent: none.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "object_or_null"
    )]
    pub correction: Option<CorrectionRequest>,
    /// The true parameters of every point, when known (test clouds carry them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_uv: Option<Vec<[f64; 2]>>,
    /// Per-point and per-edge extras the response leaves out unless asked for (they grow with
    /// the cloud): deviation maps, and what a viewer draws.
    #[serde(
        default,
        deserialize_with = "object",
        skip_serializing_if = "Report::is_none"
    )]
    pub report: Report,
}

impl Default for Request {
    /// [`Request::new`] without points.
    fn default() -> Request {
        Request::new(Vec::new())
    }
}

impl Request {
    /// A request for `points` with every other field at its JSON default (the defaults of
    /// DESIGN §5.1, from the same functions serde fills absent keys with): the boundary
    /// detected, `pargcn`, the radius by the point count ([`default_radius`]), post-processing
    /// on, a bicubic Bézier fit, no correction, nothing extra reported.
    pub fn new(points: Vec<[f64; 3]>) -> Request {
        Request {
            points,
            boundary: Boundary::default(),
            method: MethodName::default(),
            model: None,
            radius: None,
            postprocess: None,
            fit: default_fit(),
            correction: None,
            true_uv: None,
            report: Report::default(),
        }
    }

    /// With the caller's boundary (or one to detect among given indices or corners).
    pub fn with_boundary(self, boundary: Boundary) -> Request {
        Request { boundary, ..self }
    }

    /// With the weights of `method`.
    pub fn with_method(self, method: MethodName) -> Request {
        Request { method, ..self }
    }

    /// With the network `model` (`name` or `name@version`) for `pargcn`.
    pub fn with_model(self, model: impl Into<String>) -> Request {
        Request {
            model: Some(model.into()),
            ..self
        }
    }

    /// With radius `radius` (unit-cube frame) for the radius graph.
    pub fn with_radius(self, radius: f64) -> Request {
        Request {
            radius: Some(radius),
            ..self
        }
    }

    /// With post-processing on or off.
    pub fn with_postprocess(self, postprocess: bool) -> Request {
        Request {
            postprocess: Some(postprocess),
            ..self
        }
    }

    /// With `fit` (`None`: parameters only).
    pub fn with_fit(self, fit: Option<FitRequest>) -> Request {
        Request { fit, ..self }
    }

    /// With parameter correction after the fit.
    pub fn with_correction(self, correction: CorrectionRequest) -> Request {
        Request {
            correction: Some(correction),
            ..self
        }
    }

    /// With the true parameters of every point, for `param_error`.
    pub fn with_true_uv(self, true_uv: Vec<[f64; 2]>) -> Request {
        Request {
            true_uv: Some(true_uv),
            ..self
        }
    }

    /// With the extras `report` asks for.
    pub fn with_report(self, report: Report) -> Request {
        Request { report, ..self }
    }
}

/// `report`: the extras of the response, each off unless asked for.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
pub struct Report {
    /// Every point's signed closest-point distance to the surface, caller's units: positive on
    /// the side the normal Su × Sv points to (a deviation colour map's input).
    #[serde(default)]
    pub distances: bool,
    /// The radius graph's edges, each once, as index pairs.
    #[serde(default)]
    pub radius_graph: bool,
    /// The fitted surface sampled on a regular grid of its parameters.
    #[serde(default)]
    pub surface_grid: bool,
    /// The cloud as the server read it (from a point file, say), caller's frame.
    #[serde(default)]
    pub points: bool,
}

impl Report {
    /// Whether nothing is asked for.
    pub fn is_none(&self) -> bool {
        *self == Report::default()
    }
}

/// The boundary points and their fixed parameters, or what is known of them.
///
/// - `indices` and `uv`: the caller's boundary, used as given.
/// - `indices` only: the caller's boundary points, ordered into a loop here, with corners and
///   chord-length uv found as for a detected boundary.
/// - neither (or no `boundary` at all): the outer loop is detected
///   ([`crate::boundary`]).
///
/// `corners` names the four corner points (at uv (0, 0), (1, 0), (1, 1), (0, 1)) when the uv
/// are ours; with given uv it is refused, since the uv fix the corners already.
#[derive(Debug, Clone, Default, Deserialize, Serialize, PartialEq)]
pub struct Boundary {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub indices: Vec<usize>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub uv: Vec<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corners: Option<[usize; 4]>,
}

impl Boundary {
    /// The caller's boundary points with their parameters.
    pub fn fixed(indices: Vec<usize>, uv: Vec<[f64; 2]>) -> Boundary {
        Boundary {
            indices,
            uv,
            corners: None,
        }
    }

    /// Whether the boundary is to be detected (no points given).
    pub fn is_detected(&self) -> bool {
        self.indices.is_empty() && self.uv.is_empty()
    }
}

/// `correction` in a request: alternate projection and refitting.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq)]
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
/// The highest Bézier degree of a light request ([`Request::is_light`]): at most 36 control
/// points.
pub const LIGHT_DEGREE: usize = 5;
/// The default relative-improvement tolerance of correction.
pub const DEFAULT_CORRECTION_TOLERANCE: f64 = 1e-4;

/// The weight method's name in a request (and on the command line: `--method`).
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum MethodName {
    #[default]
    Pargcn,
    Lpsp,
    Recd,
    Uniform,
}

impl MethodName {
    /// Every method, in the order the docs list them.
    pub const ALL: [MethodName; 4] = [
        MethodName::Pargcn,
        MethodName::Lpsp,
        MethodName::Recd,
        MethodName::Uniform,
    ];

    /// The name in requests, answers, protobuf and tables (serde's, which a test holds equal).
    pub fn name(self) -> &'static str {
        self.method().name()
    }

    /// The method of `name`, if there is one.
    pub fn from_name(name: &str) -> Option<MethodName> {
        MethodName::ALL.into_iter().find(|m| m.name() == name)
    }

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
        /// Fit robustly, ignoring at most this share of the points ([`crate::fit::robust`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        outliers: Option<f64>,
    },
    Bspline {
        #[serde(default = "default_degree")]
        degree: [usize; 2],
        #[serde(default, skip_serializing_if = "Option::is_none")]
        levels: Option<u32>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        smoothing: Option<f64>,
        /// Fit to this largest closest-point distance, caller's units: the knots are
        /// refined from one interval per direction ([`crate::fit::adaptive`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tolerance: Option<f64>,
        /// With `tolerance`: the most control points (default
        /// [`crate::fit::adaptive::DEFAULT_MAX_POLES`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max_poles: Option<usize>,
        /// As for a Bézier fit.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        outliers: Option<f64>,
    },
}

impl FitRequest {
    /// The fit with defaults filled in.
    pub fn spec(self) -> FitSpec {
        match self {
            FitRequest::Bezier { degree, .. } => FitSpec::Bezier { degree },
            FitRequest::Bspline {
                degree,
                levels,
                smoothing,
                ..
            } => FitSpec::BSpline {
                degree,
                levels: levels.unwrap_or(DEFAULT_LEVELS),
                smoothing: smoothing.unwrap_or(DEFAULT_SMOOTHING),
            },
        }
    }
}

impl FitRequest {
    /// The tolerance fit asked for, in the unit-cube frame of `scale` (caller distance =
    /// unit distance · scale), checked: a positive tolerance, no levels beside it (the fit
    /// chooses its knots), `max_poles` only with a tolerance and within the fit's limits.
    pub fn tolerance(&self, scale: f64) -> Result<Option<Tolerance>> {
        let FitRequest::Bspline {
            degree,
            levels,
            tolerance,
            max_poles,
            ..
        } = *self
        else {
            return Ok(None);
        };
        let Some(t) = tolerance else {
            if max_poles.is_some() {
                return Err(Error::InvalidOption {
                    field: "fit.max_poles",
                    reason: "caps a tolerance fit; give fit.tolerance too".into(),
                });
            }
            return Ok(None);
        };
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::InvalidOption {
                field: "fit.tolerance",
                reason: format!("must be a finite distance > 0 in the points' units, got {t}"),
            });
        }
        if levels.is_some() {
            return Err(Error::InvalidOption {
                field: "fit.levels",
                reason:
                    "a tolerance fit chooses its own knots; leave out either levels or tolerance"
                        .into(),
            });
        }
        let least = (degree[0] + 1) * (degree[1] + 1);
        let max_poles = max_poles.unwrap_or(DEFAULT_MAX_POLES);
        if !(least..=MAX_CONTROL_POINTS).contains(&max_poles) {
            return Err(Error::InvalidOption {
                field: "fit.max_poles",
                reason: format!(
                    "must be in {least}..={MAX_CONTROL_POINTS} for degree {degree:?}, got {max_poles}"
                ),
            });
        }
        Ok(Some(Tolerance {
            distance: t / scale,
            max_poles,
        }))
    }
}

fn default_degree() -> [usize; 2] {
    [3, 3]
}

fn default_fit() -> Option<FitRequest> {
    Some(FitRequest::Bezier {
        degree: default_degree(),
        outliers: None,
    })
}

/// `T` from an object only: serde's derived structs (and internally tagged enums) also take a
/// sequence of their fields, which turns `"correction": []` into the defaults.
fn object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> std::result::Result<T, D::Error> {
    object_or_null(d)?.ok_or_else(|| serde::de::Error::custom("expected an object, found null"))
}

/// `T` from an object, `None` from `null` (an absent key is the field's `default`).
fn object_or_null<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> std::result::Result<Option<T>, D::Error> {
    struct Object<T>(std::marker::PhantomData<T>);
    impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Object<T> {
        type Value = Option<T>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            map: A,
        ) -> std::result::Result<Option<T>, A::Error> {
            T::deserialize(serde::de::value::MapAccessDeserializer::new(map)).map(Some)
        }
        fn visit_unit<E: serde::de::Error>(self) -> std::result::Result<Option<T>, E> {
            Ok(None)
        }
        fn visit_none<E: serde::de::Error>(self) -> std::result::Result<Option<T>, E> {
            Ok(None)
        }
    }
    d.deserialize_any(Object(std::marker::PhantomData))
}

/// The keys a request may carry at `parent` ("" for the top level), for suggestions: the
/// field names of the serde types themselves, so that no second list can drift from them.
/// `fit` has none here: its enum refuses an unknown key itself, and serde's message lists the
/// keys it expected.
fn known_keys(parent: &str) -> &'static [&'static str] {
    match parent {
        "" => serde_fields::<Request>(),
        "boundary" => serde_fields::<Boundary>(),
        "correction" => serde_fields::<CorrectionRequest>(),
        "report" => serde_fields::<Report>(),
        _ => &[],
    }
}

/// The field names a struct's derived `Deserialize` asks its deserializer for.
fn serde_fields<T: serde::de::DeserializeOwned>() -> &'static [&'static str] {
    use serde::de::{Error as _, Visitor, value::Error};
    struct Fields<'a>(&'a mut &'static [&'static str]);
    impl<'de> Deserializer<'de> for Fields<'_> {
        type Error = Error;
        fn deserialize_any<V: Visitor<'de>>(self, _: V) -> std::result::Result<V::Value, Error> {
            Err(Error::custom("not a struct"))
        }
        fn deserialize_struct<V: Visitor<'de>>(
            self,
            _: &'static str,
            fields: &'static [&'static str],
            _: V,
        ) -> std::result::Result<V::Value, Error> {
            *self.0 = fields;
            Err(Error::custom("only its fields were asked for"))
        }
        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes
            byte_buf option unit unit_struct newtype_struct seq tuple tuple_struct map enum
            identifier ignored_any
        }
    }
    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(Fields(&mut fields));
    fields
}

/// Top-level keys accepted and ignored: the case files' metadata.
pub const METADATA_KEYS: [&str; 2] = ["source", "description"];

/// Why a JSON body is not a request.
#[derive(Debug)]
pub enum JsonError {
    /// Not JSON, or not of the request's shape (serde's message, with line and column).
    Malformed(String),
    /// Parsed, but refused: a key the request does not have ([`Error::UnknownKey`]), or, for a
    /// point file, what its reader found ([`Error::PointFile`]).
    Invalid(Error),
}

impl Request {
    /// Parses a JSON request strictly: unknown keys are refused with the closest known one.
    pub fn from_json(bytes: &[u8]) -> std::result::Result<Request, JsonError> {
        let mut unknown: Option<String> = None;
        let mut de = serde_json::Deserializer::from_slice(bytes);
        let request: Request = serde_ignored::deserialize(&mut de, |path| {
            let path = path.to_string();
            if unknown.is_none() && !METADATA_KEYS.contains(&path.as_str()) {
                unknown = Some(path);
            }
        })
        .map_err(|e| JsonError::Malformed(e.to_string()))?;
        de.end().map_err(|e| JsonError::Malformed(e.to_string()))?;
        match unknown {
            Some(path) => Err(JsonError::Invalid(unknown_key(&path))),
            None => Ok(request),
        }
    }
}

/// [`Error::UnknownKey`] for `path` (`a.b`), with the known key at that level nearest by edit
/// distance, if any is within half the key's length.
fn unknown_key(path: &str) -> Error {
    let (parent, key) = path.rsplit_once('.').unwrap_or(("", path));
    let suggestion = known_keys(parent)
        .iter()
        .map(|k| (strsim::levenshtein(key, k), *k))
        .min()
        .filter(|&(d, _)| d <= key.chars().count().div_ceil(2).max(1))
        .map(|(_, k)| {
            if parent.is_empty() {
                k.to_string()
            } else {
                format!("{parent}.{k}")
            }
        });
    Error::UnknownKey {
        path: path.to_string(),
        suggestion,
    }
}

/// The radius when a request gives none: r = 0.2·√(264/m) in the unit-cube frame, the
/// paper's 0.2 at its 264 points, about 50 neighbours on surface-like clouds (DESIGN §5.1).
pub fn default_radius(points: usize) -> f64 {
    DEFAULT_RADIUS * (264.0 / points.max(1) as f64).sqrt()
}

/// A request made ready to run: the validated cloud, the options, and the boundary used.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub cloud: Cloud,
    pub options: Options,
    pub boundary: BoundaryUsed,
}

/// The boundary a run used, as the response reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoundaryUsed {
    pub indices: Vec<usize>,
    pub uv: Vec<[f64; 2]>,
    /// The corner points, when the uv are ours.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corners: Option<[usize; 4]>,
    /// Whether the uv are ours (the boundary detected, or the caller's points ordered).
    pub detected: bool,
    /// Inner holes of a detected boundary (they stay interior).
    #[serde(default)]
    pub holes: usize,
}

/// The most neighbours a point may have on average for a request to be light (the default
/// radius gives about 50).
const LIGHT_NEIGHBOURS: f64 = 256.0;

impl Request {
    /// Whether this request is light: the pipeline runs it on the calling thread alone,
    /// rayon untouched, and in milliseconds. That is a closed-form method on fewer points
    /// than any stage parallelizes from ([`crate::geometry::PARALLEL_ROWS`] rows,
    /// [`crate::fit::projection::PARALLEL_POINTS`] projections), with no fit or a plain
    /// Bézier fit of degree at most [`LIGHT_DEGREE`], and at most the default number of
    /// corrections. A B-spline fit (its levels or tolerance can ask for thousands of control
    /// points), a robust fit and a long correction can take minutes on few points. The
    /// server runs light requests inline (`service::state::WorkPool::run`).
    pub fn is_light(&self) -> bool {
        let parallel_from =
            crate::geometry::PARALLEL_ROWS.min(crate::fit::projection::PARALLEL_POINTS);
        let light_fit = match &self.fit {
            None => true,
            Some(FitRequest::Bezier { degree, outliers }) => {
                outliers.is_none() && degree.iter().all(|&d| d <= LIGHT_DEGREE)
            }
            Some(_) => false,
        };
        let light_correction = self.correction.as_ref().is_none_or(|c| {
            c.iterations.unwrap_or(DEFAULT_CORRECTION_ITERATIONS) <= DEFAULT_CORRECTION_ITERATIONS
        });
        // A radius that links most points to most others makes even a small cloud's graph
        // large (a complete graph at 2,047 points is 4M edges): about π·r²·m neighbours a point
        // in the unit-cube frame, light up to LIGHT_NEIGHBOURS.
        let m = self.points.len() as f64;
        let light_graph = self
            .radius
            .is_none_or(|r| std::f64::consts::PI * r * r * m <= LIGHT_NEIGHBOURS);
        self.method != MethodName::Pargcn
            && self.points.len() < parallel_from
            && light_fit
            && light_correction
            && light_graph
    }

    /// The radius this request runs at: its own, or [`default_radius`] of its points.
    pub fn radius(&self) -> f64 {
        match self.radius {
            Some(r) => r,
            None => default_radius(self.points.len()),
        }
    }

    /// The validated cloud and the options of this request: the boundary stage
    /// ([`super::boundary::find`]) and [`Request::options`] in one, for callers that do not
    /// time the stages.
    pub fn prepare(&self) -> Result<Prepared> {
        let (cloud, boundary) = super::boundary::find(&self.points, &self.boundary, self.radius())?;
        let options = self.options(&cloud, &boundary)?;
        Ok(Prepared {
            cloud,
            options,
            boundary,
        })
    }

    /// The pipeline's options for this request on `cloud`, whose boundary is `boundary`
    /// (the tolerance is scaled by the cloud's frame; a detected boundary slides during
    /// correction unless the request says otherwise).
    pub fn options(&self, cloud: &Cloud, boundary: &BoundaryUsed) -> Result<Options> {
        let radius = self.radius();
        if let Some(t) = &self.true_uv {
            if t.len() != self.points.len() {
                return Err(Error::InvalidOption {
                    field: "true_uv",
                    reason: format!("has {} entries for {} points", t.len(), self.points.len()),
                });
            }
            if let Some(i) = t.iter().position(|q| !q.iter().all(|x| x.is_finite())) {
                return Err(Error::InvalidOption {
                    field: "true_uv",
                    reason: format!("true_uv[{i}] is not a finite pair"),
                });
            }
        }
        let tolerance = match &self.fit {
            Some(f) => f.tolerance(cloud.frame.scale)?,
            None => None,
        };
        let options = Options {
            method: self.method.method(),
            radius,
            postprocess: self.postprocess.unwrap_or(true),
            fit: self.fit.map(FitRequest::spec),
            tolerance,
            outliers: match self.fit {
                Some(
                    FitRequest::Bspline { outliers, .. } | FitRequest::Bezier { outliers, .. },
                ) => {
                    if let Some(q) = outliers {
                        crate::fit::robust::validate_share(q)?;
                    }
                    outliers
                }
                None => None,
            },
            solver: Solver::Auto,
            closest: true,
            // A tolerance fit alternates fitting with correction: without a `correction` it
            // takes the default one.
            correction: match (self.correction, &tolerance) {
                (None, Some(_)) => Some(CorrectionRequest::default()),
                (c, _) => c,
            }
            .map(|c| Correction {
                iterations: c.iterations.unwrap_or(DEFAULT_CORRECTION_ITERATIONS),
                tolerance: c.tolerance.unwrap_or(DEFAULT_CORRECTION_TOLERANCE),
            }),
            slide_boundary: match self.correction.and_then(|c| c.boundary) {
                Some(mode) => mode == BoundaryMode::Slide,
                None => boundary.detected,
            },
            cancel: Default::default(),
            memory: None,
            max_work: None,
            keep_graph: self.report.radius_graph,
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
        Ok(options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One set of method names: serde's equal `MethodName::name`, which round-trips.
    #[test]
    fn method_names_are_one_set() {
        for m in MethodName::ALL {
            assert_eq!(serde_json::to_value(m).unwrap(), m.name());
            assert_eq!(MethodName::from_name(m.name()), Some(m));
        }
        assert_eq!(MethodName::from_name("lscm"), None);
    }

    /// The suggestions come from the serde types: every key a request parses is known, and a
    /// near miss at each level names the key it missed.
    #[test]
    fn unknown_keys_suggest_the_serde_fields_nearby() {
        assert_eq!(
            known_keys(""),
            [
                "points",
                "boundary",
                "method",
                "model",
                "radius",
                "postprocess",
                "fit",
                "correction",
                "true_uv",
                "report"
            ]
        );
        assert_eq!(known_keys("boundary"), ["indices", "uv", "corners"]);
        assert_eq!(
            known_keys("correction"),
            ["iterations", "tolerance", "boundary"]
        );
        assert_eq!(
            known_keys("report"),
            ["distances", "radius_graph", "surface_grid", "points"]
        );
        let suggested = |path: &str| match unknown_key(path) {
            Error::UnknownKey { suggestion, .. } => suggestion,
            e => panic!("{e:?}"),
        };
        assert_eq!(suggested("radus").as_deref(), Some("radius"));
        assert_eq!(
            suggested("boundary.corner").as_deref(),
            Some("boundary.corners")
        );
        assert_eq!(
            suggested("correction.iteratons").as_deref(),
            Some("correction.iterations")
        );
        assert_eq!(
            suggested("report.distance").as_deref(),
            Some("report.distances")
        );
        assert_eq!(suggested("colour"), None);
    }

    /// Only requests that stay on one thread and take milliseconds are light: the server
    /// runs those where neither a disconnect nor its timer can stop them.
    #[test]
    fn light_requests_are_small_closed_form_runs_with_a_small_fit() {
        let with = |extra: serde_json::Value, points: usize| -> Request {
            let cloud: Vec<[f64; 3]> = (0..points)
                .map(|k| [k as f64, (k * k % 7) as f64, 0.0])
                .collect();
            let mut v = serde_json::json!({"points": cloud, "method": "lpsp"});
            for (key, value) in extra.as_object().unwrap() {
                v[key] = value.clone();
            }
            serde_json::from_value(v).unwrap()
        };
        let none = serde_json::json!({});
        assert!(with(none.clone(), 264).is_light());
        assert!(with(none.clone(), 2047).is_light());
        assert!(!with(none.clone(), 2048).is_light());
        assert!(!with(serde_json::json!({"method": "pargcn"}), 264).is_light());
        assert!(with(serde_json::json!({"method": "uniform"}), 264).is_light());
        let fit = |f: serde_json::Value| with(serde_json::json!({ "fit": f }), 264);
        assert!(fit(serde_json::json!({"kind": "bezier", "degree": [5, 5]})).is_light());
        assert!(!fit(serde_json::json!({"kind": "bezier", "degree": [6, 3]})).is_light());
        assert!(!fit(serde_json::json!({"kind": "bezier", "outliers": 0.1})).is_light());
        assert!(!fit(serde_json::json!({"kind": "bspline", "degree": [3, 3]})).is_light());
        let corrections =
            |n: usize| with(serde_json::json!({"correction": {"iterations": n}}), 264).is_light();
        assert!(corrections(DEFAULT_CORRECTION_ITERATIONS));
        assert!(!corrections(DEFAULT_CORRECTION_ITERATIONS + 1));
        assert!(with(serde_json::json!({"correction": {}}), 264).is_light());
    }
}

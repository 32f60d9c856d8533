//! The response of DESIGN §5. Parameters in input order; control points row-major, u fastest,
//! in the caller's coordinates; errors in the unit-cube frame.

use super::run::{Diagnostics, Outcome, Timings};
use crate::fit::{FitSpec, Surface, SurfaceKind};
use crate::geometry::Frame;
use crate::shape::{Face, Shape};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Response {
    pub params: Vec<[f64; 2]>,
    pub surface: Option<SurfaceOut>,
    pub mse: Option<f64>,
    pub max_error: Option<f64>,
    /// Closest-point (orthogonal) errors, unit-cube frame.
    pub closest_mse: Option<f64>,
    pub closest_max_error: Option<f64>,
    /// Closest-point distances in the caller's units.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub distance: Option<Distance>,
    /// Present when correction was asked for.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub correction: Option<CorrectionOut>,
    pub method: String,
    pub model: Option<ModelRef>,
    pub radius: f64,
    pub postprocess: bool,
    /// The fit as run, defaults filled in (the smoothing used, for instance).
    pub fit: Option<FitOut>,
    /// RMS and largest distance between `params` and the request's `true_uv`, if given.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub param_error: Option<ParamError>,
    /// The boundary the run used: the caller's, or the one found (`detected: true`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub boundary: Option<super::BoundaryUsed>,
    pub diagnostics: Diagnostics,
    pub timings_ms: Timings,
    /// With `report.distances`: every point's signed closest-point distance to the surface
    /// (positive along Su × Sv), caller's units, input order.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub distances: Option<Vec<f64>>,
    /// With `report.radius_graph`: the radius graph's edges, each once, as index pairs.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub radius_graph: Option<Vec<[u32; 2]>>,
    /// With `report.surface_grid` and a fit: the surface on a grid, caller's frame.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub surface_grid: Option<SurfaceGrid>,
    /// With `report.points`: the points as read, caller's frame, input order.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub points: Option<Vec<[f64; 3]>>,
    /// With `fit.outliers`: the points the fit ignored.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub outliers: Option<OutliersOut>,
    /// The answer's faces ([`crate::shape::Shape`]): one for today's one-patch answer, equal
    /// to `surface` and the top-level errors; none without a fit.
    #[serde(default)]
    pub faces: Vec<FaceOut>,
}

/// One face of the answer: its surface and its own error figures (unit-cube frame, as the
/// top-level ones).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FaceOut {
    pub surface: SurfaceOut,
    /// The indices of the points the face covers, increasing; absent when it covers all.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub points: Option<Vec<usize>>,
    pub mse: Option<f64>,
    pub max_error: Option<f64>,
    pub closest_mse: Option<f64>,
    pub closest_max_error: Option<f64>,
}

impl FaceOut {
    pub fn new(face: &Face, m: usize) -> FaceOut {
        FaceOut {
            surface: SurfaceOut::new(&face.surface),
            points: (!face.covers_all(m)).then(|| face.points.clone()),
            mse: face.errors.mse,
            max_error: face.errors.max_error,
            closest_mse: face.errors.closest_mse,
            closest_max_error: face.errors.closest_max_error,
        }
    }
}

/// The fitted surface at the (resolution + 1)² parameters (i/r, j/r), u fastest: enough to
/// draw it without evaluating a B-spline.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SurfaceGrid {
    pub resolution: usize,
    pub points: Vec<[f64; 3]>,
}

impl SurfaceGrid {
    /// The grid resolution of `report.surface_grid`: 48 × 48 cells, smooth to the eye
    /// at a fraction of the mesh download's 64.
    pub const RESOLUTION: usize = 48;

    pub fn new(surface: &Surface, frame: &Frame) -> SurfaceGrid {
        SurfaceGrid {
            resolution: Self::RESOLUTION,
            points: surface
                .sample_grid(Self::RESOLUTION)
                .into_iter()
                .map(|(_, p)| frame.to_caller(p))
                .collect(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SurfaceOut {
    pub kind: String,
    pub degree: [usize; 2],
    pub knots_u: Vec<f64>,
    pub knots_v: Vec<f64>,
    /// nu × nv control points, index a + b·nu.
    pub control_points: Vec<[f64; 3]>,
    pub size: [usize; 2],
}

/// The iterations of correction that were kept, and the closest-point MSE after each.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CorrectionOut {
    pub iterations: usize,
    pub closest_mse: Vec<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ModelRef {
    pub name: String,
    pub version: String,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FitOut {
    pub kind: String,
    pub degree: [usize; 2],
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub levels: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub smoothing: Option<f64>,
    /// For a tolerance fit: the tolerance (caller's units) and cap as run, whether every point
    /// is within it, the knot insertions made and the control points used.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub tolerance: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max_poles: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub tolerance_met: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub refinements: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub poles: Option<usize>,
    /// The share of points a robust fit may ignore, as asked.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub outliers: Option<f64>,
}

/// The points a robust fit ignored (`fit.outliers`): left out of `mse`, `max_error`,
/// `closest_*`, `distance`, the correction history and the tolerance; `distances` and
/// `params` still have them (their parameters are their projections onto the surface).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct OutliersOut {
    /// The most that could be ignored, as a share of the points.
    pub share: f64,
    /// Their indices, increasing.
    pub indices: Vec<usize>,
}

/// Closest-point distances between the points and the surface, in the caller's units: what a
/// CAD tool's deviation report shows.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Distance {
    pub rms: f64,
    pub max: f64,
    /// The 95th percentile (nearest rank).
    pub p95: f64,
    /// For a tolerance fit: the share of points within the tolerance, in [0, 1].
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub within_tolerance: Option<f64>,
}

impl Distance {
    /// From unit-cube distances (signed or not) and the frame's scale.
    pub fn new(unit: &[f64], scale: f64) -> Option<Distance> {
        if unit.is_empty() {
            return None;
        }
        let mut sorted: Vec<f64> = unit.iter().map(|d| d.abs() * scale).collect();
        sorted.sort_unstable_by(f64::total_cmp);
        // Scaled by the largest, so that distances near 1e-158 do not square to zero.
        let largest = *sorted.last().expect("not empty");
        let rms = if largest > 0.0 && largest.is_finite() {
            largest
                * (sorted.iter().map(|d| (d / largest).powi(2)).sum::<f64>() / sorted.len() as f64)
                    .sqrt()
        } else {
            largest
        };
        let rank = ((0.95 * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
        Some(Distance {
            rms,
            max: *sorted.last().unwrap(),
            p95: sorted[rank - 1],
            within_tolerance: None,
        })
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ParamError {
    pub rms: f64,
    pub max: f64,
}

impl SurfaceOut {
    /// The wire form of `surface` (caller's coordinates, as a [`Shape`] holds it).
    pub fn new(s: &Surface) -> SurfaceOut {
        SurfaceOut {
            kind: match s.kind {
                SurfaceKind::Bezier => "bezier",
                SurfaceKind::BSpline => "bspline",
            }
            .into(),
            degree: [s.u.degree, s.v.degree],
            size: [s.u.len(), s.v.len()],
            knots_u: s.u.knots.clone(),
            knots_v: s.v.knots.clone(),
            control_points: s.control.clone(),
        }
    }
}

impl SurfaceOut {
    /// The first number of this surface that is not finite, as a field path within it.
    fn first_non_finite(&self) -> Option<String> {
        for (i, c) in self.control_points.iter().enumerate() {
            if let Some(a) = c.iter().position(|x| !x.is_finite()) {
                return Some(format!("control_points[{i}][{a}]"));
            }
        }
        for (name, knots) in [("knots_u", &self.knots_u), ("knots_v", &self.knots_v)] {
            if let Some(i) = knots.iter().position(|x| !x.is_finite()) {
                return Some(format!("{name}[{i}]"));
            }
        }
        None
    }

    /// The surface as the fit module holds it (caller's coordinates), for evaluation and the
    /// CAD writers.
    pub fn to_surface(&self) -> Surface {
        use crate::fit::KnotVector;
        Surface {
            kind: if self.kind == "bezier" {
                SurfaceKind::Bezier
            } else {
                SurfaceKind::BSpline
            },
            u: KnotVector {
                degree: self.degree[0],
                knots: self.knots_u.clone(),
            },
            v: KnotVector {
                degree: self.degree[1],
                knots: self.knots_v.clone(),
            },
            control: self.control_points.clone(),
        }
    }
}

impl FitOut {
    /// The fields of a tolerance fit, absent.
    fn uniform() -> FitOut {
        FitOut {
            kind: String::new(),
            degree: [0, 0],
            levels: None,
            smoothing: None,
            tolerance: None,
            max_poles: None,
            tolerance_met: None,
            refinements: None,
            poles: None,
            outliers: None,
        }
    }

    pub fn new(spec: &FitSpec) -> FitOut {
        match *spec {
            FitSpec::Bezier { degree } => FitOut {
                kind: "bezier".into(),
                degree,
                levels: None,
                smoothing: None,
                ..FitOut::uniform()
            },
            FitSpec::BSpline {
                degree,
                levels,
                smoothing,
            } => FitOut {
                kind: "bspline".into(),
                degree,
                levels: Some(levels),
                smoothing: Some(smoothing),
                ..FitOut::uniform()
            },
            FitSpec::Knots {
                ref u,
                ref v,
                smoothing,
            } => FitOut {
                kind: "bspline".into(),
                degree: [u.degree, v.degree],
                levels: None,
                smoothing: Some(smoothing),
                ..FitOut::uniform()
            },
        }
    }
}

impl ParamError {
    pub fn new(params: &[[f64; 2]], truth: &[[f64; 2]]) -> ParamError {
        let mut sum = 0.0;
        let mut max: f64 = 0.0;
        for (p, t) in params.iter().zip(truth) {
            let d2 = (p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2);
            sum += d2;
            max = max.max(d2.sqrt());
        }
        ParamError {
            rms: (sum / params.len().max(1) as f64).sqrt(),
            max,
        }
    }
}

impl Response {
    #[expect(
        clippy::too_many_arguments,
        reason = "each argument is one part of the answer, named at the one call site"
    )]
    pub(crate) fn new(
        outcome: Outcome,
        shape: &Shape,
        frame: &Frame,
        method: &str,
        radius: f64,
        postprocess: bool,
        fit: Option<&FitSpec>,
        outliers_share: Option<f64>,
        truth: Option<&[[f64; 2]]>,
    ) -> Response {
        Response {
            param_error: truth.map(|t| ParamError::new(&outcome.params, t)),
            surface: shape.faces.first().map(|f| SurfaceOut::new(&f.surface)),
            faces: shape
                .faces
                .iter()
                .map(|f| FaceOut::new(f, outcome.params.len()))
                .collect(),
            params: outcome.params,
            mse: outcome.mse,
            max_error: outcome.max_error,
            closest_mse: outcome.closest_mse,
            closest_max_error: outcome.closest_max_error,
            distance: outcome
                .closest_distances
                .as_deref()
                .and_then(|d| match &outcome.outliers {
                    Some(out) if !out.is_empty() => {
                        let kept: Vec<f64> = crate::fit::robust::complement(d.len(), out)
                            .into_iter()
                            .map(|k| d[k])
                            .collect();
                        Distance::new(&kept, frame.scale)
                    }
                    _ => Distance::new(d, frame.scale),
                })
                .map(|d| Distance {
                    within_tolerance: outcome.refinement.map(|r| r.within),
                    ..d
                }),
            correction: outcome.correction.map(|h| CorrectionOut {
                iterations: h.len(),
                closest_mse: h,
            }),
            method: method.into(),
            model: None,
            radius,
            postprocess,
            fit: fit.map(|spec| {
                let mut out = FitOut::new(spec);
                if let Some(r) = &outcome.refinement {
                    out.levels = None;
                    out.tolerance = Some(r.tolerance.distance * frame.scale);
                    out.max_poles = Some(r.tolerance.max_poles);
                    out.tolerance_met = Some(r.tolerance_met);
                    out.refinements = Some(r.refinements);
                    out.poles = outcome.surface.as_ref().map(|s| s.control.len());
                }
                out.outliers = outliers_share;
                out
            }),
            outliers: outcome.outliers.as_ref().and_then(|indices| {
                Some(OutliersOut {
                    share: outliers_share?,
                    indices: indices.clone(),
                })
            }),
            boundary: None,
            diagnostics: outcome.diagnostics,
            timings_ms: outcome.timings,
            distances: None,
            radius_graph: None,
            surface_grid: None,
            points: None,
        }
    }
}

impl Response {
    /// The first number of this answer that is not finite, as a field path, or `Ok`.
    ///
    /// JSON has no NaN or infinity (serde_json would write `null` where openapi.yaml promises
    /// a number), and a non-finite number is no answer: inputs near the range of f64 overflow
    /// on the way (a cloud spanning ±1.8e308, `true_uv` of 1e308).
    pub fn check_finite(&self) -> crate::Result<()> {
        let bad = |field: String| Err(crate::Error::NonFiniteOutput { field });
        for (i, p) in self.params.iter().enumerate() {
            if let Some(a) = p.iter().position(|x| !x.is_finite()) {
                return bad(format!("params[{i}][{a}]"));
            }
        }
        let surfaces = self.surface.iter().map(|s| ("surface".to_string(), s));
        let faces = (self.faces.iter().enumerate())
            .map(|(k, f)| (format!("faces[{k}].surface"), &f.surface));
        for (path, s) in surfaces.chain(faces) {
            if let Some(field) = s.first_non_finite() {
                return bad(format!("{path}.{field}"));
            }
        }
        let scalars = [
            ("mse", self.mse),
            ("max_error", self.max_error),
            ("closest_mse", self.closest_mse),
            ("closest_max_error", self.closest_max_error),
            ("distance.rms", self.distance.map(|d| d.rms)),
            ("distance.max", self.distance.map(|d| d.max)),
            ("param_error.rms", self.param_error.map(|e| e.rms)),
            ("param_error.max", self.param_error.map(|e| e.max)),
        ];
        for (name, value) in scalars {
            if value.is_some_and(|x| !x.is_finite()) {
                return bad(name.to_string());
            }
        }
        if let Some(c) = &self.correction
            && let Some(i) = c.closest_mse.iter().position(|x| !x.is_finite())
        {
            return bad(format!("correction.closest_mse[{i}]"));
        }
        if let Some(d) = &self.distances
            && let Some(i) = d.iter().position(|x| !x.is_finite())
        {
            return bad(format!("distances[{i}]"));
        }
        if let Some(g) = &self.surface_grid
            && let Some(i) = g
                .points
                .iter()
                .position(|p| !p.iter().all(|x| x.is_finite()))
        {
            return bad(format!("surface_grid.points[{i}]"));
        }
        Ok(())
    }
}

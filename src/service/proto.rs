//! The protobuf form of the v1 messages (`proto/pargcn/v1/pargcn.proto`, compiled by build.rs)
//! and its translation to and from the JSON-shaped [`Request`] and [`Response`], so that both
//! encodings run the same pipeline call.

use crate::pipeline::request::{BoundaryMode, CorrectionRequest, FitRequest, MethodName, Report};
use crate::pipeline::{Boundary, Request, Response};

#[allow(clippy::all, missing_docs)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/pargcn.v1.rs"));
}

fn triples(flat: &[f64], field: &str) -> Result<Vec<[f64; 3]>, String> {
    if !flat.len().is_multiple_of(3) {
        return Err(format!(
            "{field} has {} numbers; it must hold x, y, z for every point",
            flat.len()
        ));
    }
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn pairs(flat: &[f64], field: &str) -> Result<Vec<[f64; 2]>, String> {
    if !flat.len().is_multiple_of(2) {
        return Err(format!(
            "{field} has {} numbers; it must hold u, v pairs",
            flat.len()
        ));
    }
    Ok(flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
}

fn degree(d: &[u64]) -> Result<[usize; 2], String> {
    match d {
        [] => Ok([3, 3]),
        [a, b] => Ok([
            in_range(*a, "fit.degree[0]")?,
            in_range(*b, "fit.degree[1]")?,
        ]),
        _ => Err(format!("fit.degree has {} entries; give two", d.len())),
    }
}

/// A wire integer as the pipeline's type, or an error naming the field and the value.
fn in_range<T: TryFrom<u64>>(value: u64, field: &str) -> Result<T, String> {
    T::try_from(value).map_err(|_| format!("{field} = {value} is out of range"))
}

/// A protobuf request as the pipeline's request; errors are messages for a 400.
pub fn request_from_proto(r: v1::ParameterizeRequest) -> Result<Request, String> {
    let boundary = r.boundary.unwrap_or_default();
    let method = match r.method.as_str() {
        "" => MethodName::default(),
        name => MethodName::from_name(name).ok_or_else(|| {
            let names: Vec<&str> = MethodName::ALL.iter().map(|m| m.name()).collect();
            format!("method '{name}' is not one of {}", names.join(", "))
        })?,
    };
    let fit = if r.no_fit {
        None
    } else {
        match r.fit {
            None => Some(FitRequest::Bezier {
                degree: [3, 3],
                outliers: None,
            }),
            Some(f) => Some(match f.kind.as_str() {
                "" | "bezier" => FitRequest::Bezier {
                    degree: degree(&f.degree)?,
                    outliers: f.outliers,
                },
                "bspline" => FitRequest::Bspline {
                    degree: degree(&f.degree)?,
                    levels: f.levels.map(|l| in_range(l, "fit.levels")).transpose()?,
                    smoothing: f.smoothing,
                    tolerance: f.tolerance,
                    max_poles: f
                        .max_poles
                        .map(|l| in_range(l, "fit.max_poles"))
                        .transpose()?,
                    outliers: f.outliers,
                },
                other => return Err(format!("fit.kind '{other}' is not bezier or bspline")),
            }),
        }
    };
    let correction = match r.correction {
        None => None,
        Some(c) => Some(CorrectionRequest {
            iterations: c
                .iterations
                .map(|i| in_range(i, "correction.iterations"))
                .transpose()?,
            tolerance: c.tolerance,
            boundary: match c.boundary.as_deref() {
                None | Some("fixed") => Some(BoundaryMode::Fixed),
                Some("slide") => Some(BoundaryMode::Slide),
                Some(other) => {
                    return Err(format!(
                        "correction.boundary '{other}' is not fixed or slide"
                    ));
                }
            },
        }),
    };
    Ok(Request {
        points: triples(&r.points, "points")?,
        boundary: Boundary {
            indices: boundary
                .indices
                .iter()
                .enumerate()
                .map(|(k, &i)| in_range(i, &format!("boundary.indices[{k}]")))
                .collect::<Result<_, _>>()?,
            uv: pairs(&boundary.uv, "boundary.uv")?,
            corners: match boundary.corners.len() {
                0 => None,
                4 => {
                    let mut c = [0; 4];
                    for (k, &i) in boundary.corners.iter().enumerate() {
                        c[k] = in_range(i, &format!("boundary.corners[{k}]"))?;
                    }
                    Some(c)
                }
                n => return Err(format!("boundary.corners has {n} entries; give 4 or none")),
            },
        },
        method,
        model: r.model.filter(|m| !m.is_empty()),
        radius: r.radius,
        postprocess: r.postprocess,
        fit,
        correction,
        true_uv: if r.true_uv.is_empty() {
            None
        } else {
            Some(pairs(&r.true_uv, "true_uv")?)
        },
        report: r.report.map_or_else(Report::default, |p| Report {
            distances: p.distances,
            radius_graph: p.radius_graph,
            surface_grid: p.surface_grid,
            points: p.points,
        }),
    })
}

/// The points, boundary, method and true parameters of a request as protobuf (what a client
/// of the protobuf encoding sends; the benches and tests use it). Options stay at their
/// defaults.
pub fn request_to_proto(r: &Request) -> v1::ParameterizeRequest {
    let method = r.method.name();
    v1::ParameterizeRequest {
        points: r.points.iter().flatten().copied().collect(),
        boundary: Some(v1::Boundary {
            indices: r.boundary.indices.iter().map(|&i| i as u64).collect(),
            uv: r.boundary.uv.iter().flatten().copied().collect(),
            corners: r
                .boundary
                .corners
                .iter()
                .flatten()
                .map(|&i| i as u64)
                .collect(),
        }),
        method: method.into(),
        true_uv: r.true_uv.iter().flatten().flatten().copied().collect(),
        report: (!r.report.is_none()).then_some(v1::Report {
            distances: r.report.distances,
            radius_graph: r.report.radius_graph,
            surface_grid: r.report.surface_grid,
            points: r.report.points,
        }),
        ..Default::default()
    }
}

fn surface_to_proto(s: &crate::pipeline::response::SurfaceOut) -> v1::Surface {
    v1::Surface {
        kind: s.kind.clone(),
        degree: s.degree.iter().map(|&d| d as u32).collect(),
        knots_u: s.knots_u.clone(),
        knots_v: s.knots_v.clone(),
        control_points: s.control_points.iter().flatten().copied().collect(),
        size: s.size.iter().map(|&d| d as u32).collect(),
    }
}

/// The pipeline's response as protobuf.
pub fn response_to_proto(r: &Response) -> v1::ParameterizeResponse {
    v1::ParameterizeResponse {
        params: r.params.iter().flatten().copied().collect(),
        surface: r.surface.as_ref().map(surface_to_proto),
        faces: r
            .faces
            .iter()
            .map(|f| v1::Face {
                surface: Some(surface_to_proto(&f.surface)),
                points: f.points.iter().flatten().map(|&i| i as u64).collect(),
                mse: f.mse,
                max_error: f.max_error,
                closest_mse: f.closest_mse,
                closest_max_error: f.closest_max_error,
            })
            .collect(),
        mse: r.mse,
        max_error: r.max_error,
        closest_mse: r.closest_mse,
        closest_max_error: r.closest_max_error,
        correction: r.correction.as_ref().map(|c| v1::CorrectionResult {
            iterations: c.iterations as u32,
            closest_mse: c.closest_mse.clone(),
        }),
        method: r.method.clone(),
        model: r.model.as_ref().map(|m| v1::ModelRef {
            name: m.name.clone(),
            version: m.version.clone(),
        }),
        radius: r.radius,
        postprocess: r.postprocess,
        fit: r.fit.as_ref().map(|f| v1::Fit {
            kind: f.kind.clone(),
            degree: f.degree.iter().map(|&d| d as u64).collect(),
            levels: f.levels.map(u64::from),
            smoothing: f.smoothing,
            tolerance: f.tolerance,
            max_poles: f.max_poles.map(|p| p as u64),
            tolerance_met: f.tolerance_met,
            refinements: f.refinements.map(|r| r as u64),
            poles: f.poles.map(|p| p as u64),
            outliers: f.outliers,
        }),
        outliers: r.outliers.as_ref().map(|o| v1::Outliers {
            share: o.share,
            indices: o.indices.iter().map(|&i| i as u64).collect(),
        }),
        param_error: r.param_error.map(|p| v1::ParamError {
            rms: p.rms,
            max: p.max,
        }),
        diagnostics: Some(v1::Diagnostics {
            interior: r.diagnostics.interior as u64,
            boundary: r.diagnostics.boundary as u64,
            edges: r.diagnostics.edges as u64,
            fallbacks: r.diagnostics.fallbacks as u64,
            postprocess_fallbacks: r.diagnostics.postprocess_fallbacks as u64,
            holes: r.diagnostics.holes as u64,
        }),
        timings_ms: Some(v1::Timings {
            boundary: r.timings_ms.boundary,
            graph: r.timings_ms.graph,
            weights: r.timings_ms.weights,
            solve: r.timings_ms.solve,
            postprocess: r.timings_ms.postprocess,
            fit: r.timings_ms.fit,
            correction: r.timings_ms.correction,
            total: r.timings_ms.total,
        }),
        distance: r.distance.map(|d| v1::Distance {
            rms: d.rms,
            max: d.max,
            p95: d.p95,
            within_tolerance: d.within_tolerance,
        }),
        boundary: r.boundary.as_ref().map(|b| v1::BoundaryUsed {
            indices: b.indices.iter().map(|&i| i as u64).collect(),
            uv: b.uv.iter().flatten().copied().collect(),
            corners: b.corners.iter().flatten().map(|&i| i as u64).collect(),
            detected: b.detected,
            holes: b.holes as u64,
        }),
        distances: r.distances.clone().unwrap_or_default(),
        radius_graph: r.radius_graph.iter().flatten().flatten().copied().collect(),
        surface_grid: r.surface_grid.as_ref().map(|g| v1::SurfaceGrid {
            resolution: g.resolution as u32,
            points: g.points.iter().flatten().copied().collect(),
        }),
        points: r.points.iter().flatten().flatten().copied().collect(),
    }
}

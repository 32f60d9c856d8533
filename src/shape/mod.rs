//! The answer as a CAD kernel sees it: a [`Shape`] of [`Face`]s, each a fitted surface in the
//! caller's coordinates with its trim loops, the points it covers, their parameters and how
//! well it fits them.
//!
//! This is the seam between the pipeline and everything that turns its answer into bytes: the
//! JSON and protobuf responses are built from a shape in one place
//! ([`crate::pipeline::Response`]), and every writer (STEP, IGES, OBJ, STL) takes a shape, never
//! the wire type. Today the pipeline makes one untrimmed face per answer; trimmed faces (holes,
//! round outlines) and shells of many faces fill the same types.

use crate::fit::Surface;

/// Fitted faces, in the caller's coordinates. Without a fit (`fit: null`) a shape has no faces.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Shape {
    pub faces: Vec<Face>,
}

/// One fitted surface and what it was fitted to.
#[derive(Debug, Clone, PartialEq)]
pub struct Face {
    /// The tensor-product surface on [0, 1]², caller's coordinates.
    pub surface: Surface,
    /// Loops in the surface's parameter domain that bound the face. None: the face is the
    /// whole domain, bounded by the surface's four isoparametric edges (u = 0, u = 1, v = 0,
    /// v = 1), as every face is today.
    pub trims: Vec<TrimLoop>,
    /// The indices of the cloud's points this face covers, increasing.
    pub points: Vec<usize>,
    /// The parameters of those points, in the order of `points`.
    pub params: Vec<[f64; 2]>,
    pub errors: FaceErrors,
}

/// A closed polyline in a face's parameter domain: the outer boundary (counter-clockwise) or a
/// hole (clockwise). The last vertex joins the first.
#[derive(Debug, Clone, PartialEq)]
pub struct TrimLoop {
    pub outer: bool,
    pub uv: Vec<[f64; 2]>,
}

/// How well a face fits its points, in the unit-cube frame of DESIGN §1.6 like the answer's
/// top-level figures: MSE per coordinate and largest distance at the parameters, and the same
/// at the closest points when they were measured. Points a robust fit ignored are left out.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaceErrors {
    pub mse: Option<f64>,
    pub max_error: Option<f64>,
    pub closest_mse: Option<f64>,
    pub closest_max_error: Option<f64>,
}

impl Shape {
    /// The shape of a one-face answer: `surface` (caller's coordinates) over every point of a
    /// cloud whose parameters are `params`.
    pub fn single(surface: Surface, params: &[[f64; 2]], errors: FaceErrors) -> Shape {
        Shape {
            faces: vec![Face {
                surface,
                trims: Vec::new(),
                points: (0..params.len()).collect(),
                params: params.to_vec(),
                errors,
            }],
        }
    }

    /// The faces' surfaces, in order.
    pub fn surfaces(&self) -> impl Iterator<Item = &Surface> {
        self.faces.iter().map(|f| &f.surface)
    }
}

impl Face {
    /// Whether this face covers every point of a cloud of `m` points.
    pub fn covers_all(&self, m: usize) -> bool {
        self.points.len() == m && self.points.iter().enumerate().all(|(k, &i)| k == i)
    }
}

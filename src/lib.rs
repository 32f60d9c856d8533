//! pargcn: meshless parameterization of scattered point clouds and tensor-product surface
//! fitting, after Giannelli, Imperatore, Mantzaflaris & Scholz, "Learning meshless
//! parameterization with graph convolutional neural networks".
//!
//! `DESIGN §n` in the docs cites section n of `docs/design.md`: the conventions (frames, MSE,
//! data, the network, the registry, the HTTP contract) that every test and benchmark shares.
//!
//! The pipeline, one module per stage, top-down:
//!
//! 1. [`geometry::Cloud`] validates the caller's points and boundary parameters and
//!    normalizes them to the unit cube.
//! 2. [`geometry::RadiusGraph`] links each interior point to every point within radius r.
//! 3. [`geometry::Weights`] puts convex-combination weights on it (uniform, reciprocal
//!    distance, or local projection + Floater's shape-preserving weights).
//! 4. [`geometry::ParameterSystem`] solves (I − Λ_II) U_I = Λ_IB U_B.
//! 5. [`geometry::postprocess`] re-solves on a global Delaunay triangulation of the parameters.
//! 6. [`fit::fit`] fits a Bézier or B-spline surface by least squares, and the answer is a
//!    [`shape::Shape`] of faces, from which the response and every CAD file are made.
//!
//! Before them, [`boundary`] finds the boundary of a cloud that came without one.
//! [`answer`] runs all of it from a [`Request`] in a [`Context`] (the networks and the bounds
//! it may use; [`parameterize`] is the same without them):
//!
//! ```
//! use pargcn::pipeline::{Boundary, FitRequest, MethodName};
//! use pargcn::synth::{bezier_cloud, CloudSpec};
//! use pargcn::{answer, Context, Request};
//!
//! let cloud = bezier_cloud(&CloudSpec { degree: 2, interior: 200, noise: 0.0 }, 7);
//! let request = Request::new(cloud.points.clone())
//!     .with_boundary(Boundary::fixed(cloud.boundary.clone(), cloud.boundary_uv()))
//!     .with_method(MethodName::Lpsp)
//!     .with_fit(Some(FitRequest::Bezier { degree: [2, 2], outliers: None }));
//! let answer = answer(&request, &Context::default()).unwrap();
//! assert_eq!(answer.response.params.len(), 264);
//! assert!(answer.response.mse.unwrap() < 1e-4);
//! // The fitted shape: one face over every point, what the CAD writers take.
//! assert_eq!(answer.shape.faces[0].points.len(), 264);
//! ```

#![forbid(unsafe_code)]

#[cfg(feature = "allocator")]
pub mod allocator;
#[cfg(all(feature = "server", feature = "train"))]
pub mod bench;
pub mod boundary;
pub mod cancel;
pub mod error;
#[cfg(feature = "train")]
pub mod eval;
pub mod fit;
pub mod formats;
#[cfg(feature = "server")]
pub mod fuzz;
pub mod geometry;
#[cfg(feature = "network")]
pub mod model;
pub mod pipeline;
#[cfg(feature = "server")]
pub mod service;
pub mod shape;
pub mod synth;
#[cfg(feature = "train")]
pub mod train;

pub use error::{Error, Result};

/// How many threads faer's dense and sparse factorizations may use: 1 (the default the binary
/// sets, since the pipeline parallelizes over points itself and faer's threads only added
/// wake-up latency to its small solves) or more, on rayon's pool.
pub fn set_linear_algebra_threads(threads: usize) {
    faer::set_global_parallelism(if threads <= 1 {
        faer::Par::Seq
    } else {
        faer::Par::rayon(threads)
    });
}
#[cfg(feature = "network")]
pub use pipeline::parameterize_with;
pub use pipeline::{Answer, Bounds, Context, Request, Response, answer, parameterize};

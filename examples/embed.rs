//! pargcn embedded in a Rust program, through the library's one entry point and nothing of the
//! binary: `cargo run --example embed --no-default-features` builds it without the network,
//! the HTTP stack, the CLI or the LAS/E57 readers (CI runs it so).
//!
//! A cloud of 264 points on a random quadratic Bézier patch (the synthetic clouds of
//! DESIGN §3), with its boundary detected: parameterized with LPSP weights and fitted with a
//! biquadratic Bézier patch. It prints the fit's error and the fitted shape's face.

use pargcn::pipeline::{FitRequest, MethodName};
use pargcn::synth::{CloudSpec, bezier_cloud};
use pargcn::{Context, Request, answer};

fn main() -> Result<(), pargcn::Error> {
    // faer's factorizations on one thread, as the server runs them.
    pargcn::set_linear_algebra_threads(1);
    let cloud = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 200,
            noise: 0.0,
        },
        7,
    );
    let request = Request::new(cloud.points.clone())
        .with_method(MethodName::Lpsp)
        .with_fit(Some(FitRequest::Bezier {
            degree: [2, 2],
            outliers: None,
        }));
    let answer = answer(&request, &Context::default())?;
    let response = &answer.response;
    let face = &answer.shape.faces[0];
    println!(
        "{} points, boundary of {} detected; mse {:.3e}, closest-point mse {:.3e}",
        response.params.len(),
        response.diagnostics.boundary,
        response.mse.unwrap_or(f64::NAN),
        response.closest_mse.unwrap_or(f64::NAN),
    );
    println!(
        "one face: degree {}×{}, {} control points, over {} points; stages {:?} ms",
        face.surface.u.degree,
        face.surface.v.degree,
        face.surface.control.len(),
        face.points.len(),
        response.timings_ms,
    );
    // The patch is quadratic, so a good parameterization fits it closely.
    assert!(response.mse.is_some_and(|e| e < 1e-3), "{:?}", response.mse);
    Ok(())
}

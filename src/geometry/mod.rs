//! The geometry of the pipeline, from a validated cloud to its parameters (DESIGN §1.1–1.5):
//! normalization, the radius graph, closed-form weights, the sparse solve and the
//! post-processing. It knows nothing of networks, fits or HTTP.

pub mod amg;
pub mod boundary_polygon;
pub mod cloud;
pub mod delaunay;
pub mod dense_lu;
pub mod ilu;
pub mod krylov;
pub mod least_squares_plane;
pub mod mmatrix_lu;
pub mod postprocess;
pub mod radius_graph;
pub mod shape_preserving;
pub mod solve;
pub mod sparse;
mod trig;
pub mod weights;

pub use cloud::{Cloud, Frame, Role};
pub use postprocess::postprocess;
pub use radius_graph::RadiusGraph;
pub use solve::{ParameterSystem, Solver};
pub use weights::{WeightMethod, Weights};

use crate::error::Result;
use rayon::prelude::*;

/// Below this many rows the per-point stages run on the calling thread: waking rayon's
/// workers costs tens of microseconds, more than a 264-point cloud's whole stage.
pub const PARALLEL_ROWS: usize = 2048;

/// `(0..n).map(f)` with per-thread state from `init`, in parallel when n ≥ [`PARALLEL_ROWS`].
pub(crate) fn map_rows<T, S, I, F>(n: usize, init: I, f: F) -> Vec<T>
where
    T: Send,
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize) -> T + Sync + Send,
{
    if n < PARALLEL_ROWS {
        let mut state = init();
        (0..n).map(|k| f(&mut state, k)).collect()
    } else {
        (0..n)
            .into_par_iter()
            .with_min_len(256)
            .map_init(init, f)
            .collect()
    }
}

/// All m parameters: interior ones from `interior` (by slot), boundary ones as given.
pub fn assemble_params(cloud: &Cloud, interior: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut params = vec![[0.0; 2]; cloud.len()];
    for (k, &i) in cloud.interior.iter().enumerate() {
        params[i as usize] = interior[k];
    }
    for (b, &i) in cloud.boundary.iter().enumerate() {
        params[i as usize] = cloud.boundary_uv[b];
    }
    params
}

/// Solves the system of `weights` and returns all m parameters.
pub fn solve_params(cloud: &Cloud, weights: &Weights, solver: Solver) -> Result<Vec<[f64; 2]>> {
    Ok(solve_params_with_ordering(cloud, weights, solver)?.0)
}

/// All m parameters, and what the solve lends post-processing ([`solve::Reuse`]).
pub type Solved = (Vec<[f64; 2]>, solve::Reuse);

/// [`solve_params`], also returning what the solve lends [`postprocess`]: the elimination
/// order (if the M-matrix LU ran) or the multigrid's layout (if it did).
pub fn solve_params_with_ordering(
    cloud: &Cloud,
    weights: &Weights,
    solver: Solver,
) -> Result<Solved> {
    solve_params_on(
        &ParameterSystem::new(cloud, weights),
        cloud,
        weights,
        solver,
    )
}

/// [`solve_params_with_ordering`] on a system already made for `weights`' pattern (and maybe
/// analyzed ahead, see [`ParameterSystem::analyze`]).
pub fn solve_params_on(
    system: &ParameterSystem,
    cloud: &Cloud,
    weights: &Weights,
    solver: Solver,
) -> Result<Solved> {
    let interior = system.solve(cloud, weights, solver, None)?;
    Ok((assemble_params(cloud, &interior), system.reuse()))
}

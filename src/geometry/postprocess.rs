//! Post-processing of DESIGN §1.5 (paper §3.4): triangulate all m parameters with one global
//! planar Delaunay triangulation, put shape-preserving weights on each interior point's
//! planar 1-ring measured on the 3D points, and solve again.
//!
//! This replaces the (possibly poor) first weights by weights on a proper triangulation of
//! the cloud, which is why it flattens the differences between weight methods. Interior
//! points whose parameter landed on the hull of all parameters (open ring) follow the
//! open-ring rule of [`super::weights`]; an interior parameter that coincides with another
//! parameter (spade keeps one of them) is tied to that one with weight 1. Both are counted
//! in the returned weights' `fallbacks`.

use super::cloud::Cloud;
use super::delaunay::{Ring, Triangulation};
use super::solve::{ParameterSystem, Reuse, Solver};
use super::weights::{StarScratch, Weights, star_weights, weights_by_rows};
use crate::error::{Error, Result};

/// The post-processing weights for parameters `params` (all m points, input order).
pub fn postprocess_weights(cloud: &Cloud, params: &[[f64; 2]]) -> Result<Weights> {
    // A large cloud's slots follow space: spade's bulk load then reads its records in cache.
    let order: Option<Vec<u32>> = cloud.spatial_slots.then(|| {
        cloud
            .interior
            .iter()
            .chain(&cloud.boundary)
            .copied()
            .collect()
    });
    let tri = Triangulation::new_in_order(params.iter().copied(), order.as_deref());
    let tri = tri.map_err(|e| Error::SolveFailed {
        reason: format!(
            "the parameter of point {} is {:?}, which cannot be triangulated for post-processing",
            e.vertex, params[e.vertex]
        ),
    })?;
    weights_by_rows(
        cloud.interior.len(),
        || (StarScratch::default(), Ring::default()),
        |(scratch, ring), k, targets, values| {
            let i = cloud.interior[k] as usize;
            if tri.vertex_of(i).is_none() {
                return match tri.index_at(params[i]) {
                    Some(twin) if twin as usize != i => {
                        targets.push(twin);
                        values.push(1.0);
                        Ok(true)
                    }
                    _ => Err(Error::SolveFailed {
                        reason: format!(
                            "the parameter of point {i} was dropped from the post-processing triangulation without a twin"
                        ),
                    }),
                };
            }
            tri.ring_into(i, ring);
            let fell_back = star_weights(&cloud.points, cloud.points[i], ring, scratch, values);
            targets.extend_from_slice(&ring.neighbours);
            Ok(fell_back)
        },
    )
}

/// The most unknowns for which post-processing reuses the first system's ordering.
pub const REUSE_ORDERING_LIMIT: usize = 1_000;

/// The relative residual at which the post-processing solve stops when it iterates (from
/// 12k unknowns; below, an LU solves it to rounding). Its answer feeds only the fit, unlike
/// the first solve's, which must stay at [`super::solve::BICGSTAB_TOLERANCE`]: the first
/// parameters are triangulated, where points a few 1e-11 apart can change a ring. On the
/// bench's clouds, against 1e-13:
///
/// | interior points | BiCGSTAB iterations (u, v) | largest parameter change | fit MSE |
/// |---|---|---|---|
/// | 100k (3e-3 apart) | 15, 15 → 11, 10 | 5.5e-9 (median 2.6e-10) | 2.8255652e-6 → 2.8255651e-6 |
/// | 1M (1e-3 apart) | 18, 20 → 12, 13 | 5.4e-8 (median 7.6e-10) | 2.7124531e-6 → 2.7124529e-6 |
pub const POSTPROCESS_TOLERANCE: f64 = 1e-10;

/// Post-processes `params` (all m points) in place; returns the weights used.
///
/// `reuse`, from the first solve, spares the second one work (the two graphs triangulate the
/// same points): the first system's elimination order spares a small second solve its own
/// ordering step, ignored above [`REUSE_ORDERING_LIMIT`] unknowns, where the graphs differ
/// enough that a fresh ordering pays for itself (measured at 20k unknowns: the reused one made
/// the solve 6x slower; at 264 points reuse saves a third of it). The multigrid's numbering
/// and finest aggregates spare a large second solve their set-up (`pargcn bench --kernels`).
pub fn postprocess(
    cloud: &Cloud,
    params: &mut [[f64; 2]],
    solver: Solver,
    reuse: Option<Reuse>,
) -> Result<Weights> {
    let weights = postprocess_weights(cloud, params)?;
    let mut reuse = reuse.unwrap_or_default();
    if cloud.interior.len() > REUSE_ORDERING_LIMIT {
        reuse.ordering = None;
    }
    let system = ParameterSystem::new(cloud, &weights)
        .with_reuse(reuse)
        .with_tolerance(POSTPROCESS_TOLERANCE);
    let guess: Vec<[f64; 2]> = cloud.interior.iter().map(|&i| params[i as usize]).collect();
    let interior = system.solve(cloud, &weights, solver, Some(&guess))?;
    for (k, &i) in cloud.interior.iter().enumerate() {
        params[i as usize] = interior[k];
    }
    Ok(weights)
}

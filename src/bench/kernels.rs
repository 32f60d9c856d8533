//! `pargcn bench --kernels`: the measurements behind the code comments that justify a
//! hand-written kernel or a tuning choice, each timed against the alternative the comment
//! names, so that a comment's claim can be checked on any machine and after any change:
//!
//! - the SIMD line-graph kernels of `model/line_graph_ops.rs` against their one-lane loop;
//! - the network on both cores when it runs alone (`model/inference.rs`) against one thread;
//! - the frozen forward's output layer in partial sums (`model/frozen.rs`) against one
//!   running sum;
//! - faer on one thread (`main.rs`) against two, on the sparse LU;
//! - post-processing's reuse of the first ordering (`geometry/postprocess.rs`) against a
//!   fresh one, below and above the limit, and of the first multigrid's layout against a
//!   fresh aggregation;
//! - projection in parallel from `PARALLEL_POINTS` on (`fit/projection.rs`), and on the
//!   surface's ppform (`fit/ppform.rs`, conversion included) against its B-form;
//! - the interior slots in Z-order from `SPATIAL_SLOTS` interior points (`geometry/cloud.rs`)
//!   against the input order: the radius graph and the lpsp weights at 300k;
//! - the Delaunay ring by inversion and gift wrap (`geometry/delaunay.rs`) against spade's
//!   triangulation of the star, on stars of 27, 78 and 400 points;
//! - the M-matrix LU's AMD ordering against a geometric nested dissection
//!   (`geometry/mmatrix_lu.rs`), at 2k and 12k unknowns;
//! - the dense LU against the M-matrix LU (`geometry/solve.rs`, `AUTO_DENSE`) on the radius
//!   graph's whole pattern from 200 to 600 unknowns and on an lpsp system;
//! - the symbolic analysis run ahead of the solve on the radius graph's whole pattern
//!   (`geometry/solve.rs`): its share of faer's LU there;
//! - the radius graph from a grid of cells against the k-d tree (`geometry/radius_graph.rs`),
//!   on clouds either side of `GRID_POINTS`;
//! - the server's light requests inline against its work threads, and those long-lived work
//!   threads against tokio's `spawn_blocking`
//!   (`service/state.rs`), one and two m = 264 requests at once.
//!
//! Each row also says how far the two answers differ, so that a faster wrong kernel shows.
//! The M-matrix LU against faer's LU is `pargcn bench --lpsp-only`'s table. Nothing here
//! asserts a time. (A hand-written Householder QR for the Bézier fits was timed here against
//! faer's until faer's won, and replaced it.)

use super::median;
use super::network::network_cloud;
use crate::fit::ppform::Evaluator;
use crate::fit::projection::{PARALLEL_POINTS, project_free};
use crate::fit::{FitSpec, fit};
use crate::geometry::postprocess::{REUSE_ORDERING_LIMIT, postprocess_weights};
use crate::geometry::{
    Cloud, ParameterSystem, RadiusGraph, Solver, WeightMethod, Weights, solve::Reuse,
    solve_params_with_ordering,
};
use crate::synth::{CloudSpec, bezier_cloud};
use serde::{Deserialize, Serialize};
use std::time::Instant;

mod model;
mod ordering;

/// One claim: the chosen way and its alternative on one case, median ms of each.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct KernelRow {
    /// The file that makes the choice.
    pub code: String,
    pub case: String,
    pub chosen: String,
    pub chosen_ms: f64,
    pub alternative: String,
    pub alternative_ms: f64,
    /// The largest absolute difference between the two answers; `None` where they are not
    /// compared (timings of the same computation on other threads).
    pub difference: Option<f64>,
}

/// Median ms of `reps` runs each of `chosen` and `alternative`, after one warm-up each, the
/// two alternating run by run so that the machine's drift (2× between days here, and
/// tens of percent within a minute) falls on both alike; and each one's last value.
fn paired<A, B>(
    reps: usize,
    mut chosen: impl FnMut() -> A,
    mut alternative: impl FnMut() -> B,
) -> ((f64, A), (f64, B)) {
    let (mut a, mut b) = (chosen(), alternative());
    let (mut ta, mut tb) = (Vec::with_capacity(reps), Vec::with_capacity(reps));
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        a = chosen();
        ta.push(t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        b = alternative();
        tb.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ((median(ta), a), (median(tb), b))
}

/// `reps` up to 1,000 interior points, a quarter of them beyond.
fn reps_at(interior: usize, reps: usize) -> usize {
    if interior <= 1_000 {
        reps
    } else {
        reps.div_ceil(4)
    }
}

/// The (chosen, alternative) order of two measured ways, `(name, ms)` each: `first` when the
/// code takes `a` in this case, `b` otherwise.
fn as_chosen<'a>(first: bool, a: (&'a str, f64), b: (&'a str, f64)) -> [(&'a str, f64); 2] {
    if first { [a, b] } else { [b, a] }
}

/// [`max_difference`] of two parameter lists.
fn params_difference(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    max_difference(a.iter().flatten().copied(), b.iter().flatten().copied())
}

/// [`max_difference`] of two f32 outputs (the network's kernels).
fn f32_difference(a: &[f32], b: &[f32]) -> f64 {
    max_difference(
        a.iter().map(|&v| f64::from(v)),
        b.iter().map(|&v| f64::from(v)),
    )
}

fn max_difference(a: impl IntoIterator<Item = f64>, b: impl IntoIterator<Item = f64>) -> f64 {
    a.into_iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Runs every comparison with `reps` repetitions at the small sizes (fewer at the large).
pub fn run(reps: usize) -> Result<Vec<KernelRow>, String> {
    let mut rows = model::line_graph_kernels(reps)?;
    rows.extend(model::network_threads(reps)?);
    rows.extend(model::output_layer(reps)?);
    rows.extend(faer_threads(reps)?);
    rows.extend(ordering_reuse(reps)?);
    rows.extend(layout_reuse(reps)?);
    rows.extend(parallel_projection(reps)?);
    rows.extend(ppform_projection(reps)?);
    rows.extend(spatial_slots(reps)?);
    rows.extend(ring_by_inversion(reps));
    rows.extend(radius_grid(reps)?);
    rows.extend(dense_lu(reps)?);
    rows.extend(ordering::nested_dissection(reps)?);
    rows.extend(padded_rows(reps)?);
    rows.extend(symbolic_share(reps)?);
    rows.extend(work_threads(reps)?);
    Ok(rows)
}

/// The first lpsp system of the `pargcn bench` cloud with `interior` interior points.
fn lpsp_system(interior: usize) -> Result<(crate::geometry::Cloud, Weights), String> {
    let cloud = super::bench_cloud(3, interior)?;
    let graph = RadiusGraph::build(&cloud, crate::pipeline::scaled_radius(interior))
        .map_err(|e| e.to_string())?;
    let weights = Weights::compute(WeightMethod::Lpsp, &cloud, &graph);
    Ok((cloud, weights))
}

fn faer_threads(reps: usize) -> Result<Vec<KernelRow>, String> {
    let (cloud, weights) = lpsp_system(20_000)?;
    let solve = |par: faer::Par| {
        faer::set_global_parallelism(par);
        let x =
            ParameterSystem::new(&cloud, &weights).solve(&cloud, &weights, Solver::FaerLu, None);
        faer::set_global_parallelism(faer::Par::Seq);
        x.map_err(|e| e.to_string())
    };
    let ((chosen_ms, ours), (alternative_ms, theirs)) = paired(
        reps.div_ceil(4),
        || solve(faer::Par::Seq),
        || solve(faer::Par::rayon(2)),
    );
    let (ours, theirs) = (ours?, theirs?);
    Ok(vec![KernelRow {
        code: "main.rs".into(),
        case: format!("faer's sparse LU, lpsp, {} unknowns", ours.len()),
        chosen: "one thread".into(),
        chosen_ms,
        alternative: "two threads".into(),
        alternative_ms,
        difference: Some(params_difference(&ours, &theirs)),
    }])
}

fn ordering_reuse(reps: usize) -> Result<Vec<KernelRow>, String> {
    let mut rows = Vec::new();
    for interior in [200, 20_000] {
        let (cloud, weights) = lpsp_system(interior)?;
        let (params, reuse) =
            solve_params_with_ordering(&cloud, &weights, Solver::Lu).map_err(|e| e.to_string())?;
        let ordering = reuse.ordering;
        let post = postprocess_weights(&cloud, &params).map_err(|e| e.to_string())?;
        let reps = reps_at(interior, reps);
        // The whole second solve, its ordering step included.
        let solve = |ordering: Option<Vec<usize>>| {
            ParameterSystem::new(&cloud, &post)
                .with_ordering(ordering)
                .solve(&cloud, &post, Solver::Lu, None)
                .map_err(|e| e.to_string())
        };
        let ((reused_ms, reused), (fresh_ms, fresh)) =
            paired(reps, || solve(ordering.clone()), || solve(None));
        let (reused, fresh) = (reused?, fresh?);
        let [(chosen, chosen_ms), (alternative, alternative_ms)] = as_chosen(
            interior <= REUSE_ORDERING_LIMIT,
            ("first ordering", reused_ms),
            ("fresh AMD", fresh_ms),
        );
        rows.push(KernelRow {
            code: "geometry/postprocess.rs".into(),
            case: format!("post-processing solve (M-LU), {interior} unknowns"),
            chosen: chosen.into(),
            chosen_ms,
            alternative: alternative.into(),
            alternative_ms,
            difference: Some(params_difference(&reused, &fresh)),
        });
    }
    Ok(rows)
}

/// The post-processing solve on the multigrid, from the first solve's numbering and finest
/// aggregates or from its own (`geometry/postprocess.rs`).
fn layout_reuse(reps: usize) -> Result<Vec<KernelRow>, String> {
    let interior = 100_000;
    let (cloud, weights) = lpsp_system(interior)?;
    let (params, reuse) =
        solve_params_with_ordering(&cloud, &weights, Solver::Amg).map_err(|e| e.to_string())?;
    let post = postprocess_weights(&cloud, &params).map_err(|e| e.to_string())?;
    let guess: Vec<[f64; 2]> = cloud.interior.iter().map(|&i| params[i as usize]).collect();
    let solve = |reuse: Reuse| {
        ParameterSystem::new(&cloud, &post)
            .with_reuse(reuse)
            .solve(&cloud, &post, Solver::Amg, Some(&guess))
            .map_err(|e| e.to_string())
    };
    let layout_only = Reuse {
        ordering: None,
        layout: reuse.layout,
    };
    let ((reused_ms, reused), (fresh_ms, fresh)) = paired(
        reps_at(interior, reps),
        || solve(layout_only.clone()),
        || solve(Reuse::default()),
    );
    let (reused, fresh) = (reused?, fresh?);
    Ok(vec![KernelRow {
        code: "geometry/postprocess.rs".into(),
        case: format!("post-processing solve (multigrid), {interior} unknowns"),
        chosen: "first layout".into(),
        chosen_ms: reused_ms,
        alternative: "fresh aggregation".into(),
        alternative_ms: fresh_ms,
        difference: Some(params_difference(&reused, &fresh)),
    }])
}

/// The radius graph of the bench's clouds (bicubic Bézier, the scaled radius) from the grid
/// of cells and from the k-d tree, on either side of
/// [`GRID_POINTS`](crate::geometry::radius_graph::GRID_POINTS). Each timing covers eight
/// clouds of one size, as a server sees different clouds one after another: on one cloud
/// over and over the branch predictor learns the tree walk's every turn, and the tree
/// timed up to twice as fast as in a pipeline run. The difference is the number of rows
/// whose neighbour sets differ.
fn radius_grid(reps: usize) -> Result<Vec<KernelRow>, String> {
    use crate::geometry::radius_graph::{GRID_POINTS, neighbour_sets, rows_by_grid, rows_by_tree};
    let mut rows = Vec::new();
    for interior in [200, 1_900, 7_800, 16_000] {
        let clouds = (0..8)
            .map(|seed| {
                bezier_cloud(
                    &CloudSpec {
                        degree: 3,
                        interior,
                        noise: 0.0,
                    },
                    40 + seed,
                )
                .to_cloud()
                .map_err(|e| e.to_string())
            })
            .collect::<Result<Vec<_>, String>>()?;
        let radius = crate::pipeline::scaled_radius(interior);
        let ((grid_ms, grid), (tree_ms, tree)) = paired(
            reps_at(interior, reps * 10),
            || {
                clouds
                    .iter()
                    .map(|c| rows_by_grid(c, radius))
                    .collect::<Vec<_>>()
            },
            || {
                clouds
                    .iter()
                    .map(|c| rows_by_tree(c, radius))
                    .collect::<Result<Vec<_>, _>>()
            },
        );
        let tree = tree.map_err(|e| e.to_string())?;
        let differ: usize = grid
            .iter()
            .zip(&tree)
            .map(|((go, gt), (to, tt))| {
                let (a, b) = (neighbour_sets(go, gt), neighbour_sets(to, tt));
                a.iter().zip(&b).filter(|(x, y)| x != y).count()
            })
            .sum();
        let [(chosen, chosen_ms), (alternative, alternative_ms)] = as_chosen(
            clouds[0].len() <= GRID_POINTS,
            ("grid of cells", grid_ms),
            ("k-d tree", tree_ms),
        );
        rows.push(KernelRow {
            code: "geometry/radius_graph.rs".into(),
            case: format!("8 clouds of {} points, radius {radius:.3}", clouds[0].len()),
            chosen: chosen.into(),
            chosen_ms,
            alternative: alternative.into(),
            alternative_ms,
            difference: Some(differ as f64),
        });
    }
    Ok(rows)
}

fn parallel_projection(reps: usize) -> Result<Vec<KernelRow>, String> {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior: 4 * PARALLEL_POINTS,
            noise: 1e-3,
        },
        9,
    );
    let surface = fit(&s.points, &s.params, &FitSpec::Bezier { degree: [3, 3] })
        .map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    for m in [PARALLEL_POINTS / 4, PARALLEL_POINTS, 4 * PARALLEL_POINTS] {
        let (points, params) = (&s.points[..m], &s.params[..m]);
        let ((serial_ms, serial), (parallel_ms, parallel)) = paired(
            reps,
            || project_free(&Evaluator::new(&surface), points, params, false),
            || project_free(&Evaluator::new(&surface), points, params, true),
        );
        let [(chosen, chosen_ms), (alternative, alternative_ms)] = as_chosen(
            m < PARALLEL_POINTS,
            ("serial", serial_ms),
            ("parallel", parallel_ms),
        );
        rows.push(KernelRow {
            code: "fit/projection.rs".into(),
            case: format!(
                "{m} projections, bicubic ({:.1} µs each serially)",
                serial_ms * 1e3 / m as f64
            ),
            chosen: chosen.into(),
            chosen_ms,
            alternative: alternative.into(),
            alternative_ms,
            difference: Some(max_difference(
                serial.iter().flat_map(|q| q.uv),
                parallel.iter().flat_map(|q| q.uv),
            )),
        });
    }
    Ok(rows)
}

/// Closest-point projections of a noisy cloud from its true parameters, serially, on the
/// bicubic Bézier patch and the 19 × 19 bicubic B-spline fitted to it: through the ppform
/// (converted for each batch, as `closest_points` does) against the B-form's recurrence.
fn ppform_projection(reps: usize) -> Result<Vec<KernelRow>, String> {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior: 1_132,
            noise: 1e-3,
        },
        10,
    );
    let spline = FitSpec::BSpline {
        degree: [3, 3],
        levels: 4,
        smoothing: crate::fit::least_squares::DEFAULT_SMOOTHING,
    };
    let mut rows = Vec::new();
    for (label, spec) in [
        ("4 × 4", FitSpec::Bezier { degree: [3, 3] }),
        ("19 × 19", spline),
    ] {
        let surface = fit(&s.points, &s.params, &spec).map_err(|e| e.to_string())?;
        let ((pp_ms, pp), (b_ms, b)) = paired(
            reps,
            || project_free(&Evaluator::new(&surface), &s.points, &s.params, false),
            || project_free(&surface, &s.points, &s.params, false),
        );
        rows.push(KernelRow {
            code: "fit/ppform.rs".into(),
            case: format!("{} projections, bicubic {label}", s.points.len()),
            chosen: "ppform".into(),
            chosen_ms: pp_ms,
            alternative: "B-form".into(),
            alternative_ms: b_ms,
            difference: Some(max_difference(
                pp.iter().flat_map(|q| q.uv),
                b.iter().flat_map(|q| q.uv),
            )),
        });
    }
    Ok(rows)
}

/// The radius graph and the lpsp weights of a 300k-point cloud (above `SPATIAL_SLOTS`), its
/// interior slots in Z-order against the input order; the difference is 0 when the two give
/// every point the same row, bit for bit.
fn spatial_slots(reps: usize) -> Result<Vec<KernelRow>, String> {
    let interior = 300_000;
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior,
            noise: 0.0,
        },
        42,
    );
    let cloud = |from| {
        Cloud::new_in(&s.points, &s.boundary, &s.boundary_uv(), from).map_err(|e| e.to_string())
    };
    let (z, input) = (cloud(0)?, cloud(usize::MAX)?);
    let radius = crate::pipeline::scaled_radius(interior);
    let compute = |cloud: &Cloud| -> Result<(usize, Weights), String> {
        let graph = RadiusGraph::build(cloud, radius).map_err(|e| e.to_string())?;
        Ok((
            graph.edge_count(),
            Weights::compute(WeightMethod::Lpsp, cloud, &graph),
        ))
    };
    let ((z_ms, a), (input_ms, b)) =
        paired(reps_at(interior, reps), || compute(&z), || compute(&input));
    let ((edges, a), (_, b)) = (a?, b?);
    let same = a.by_point(&z) == b.by_point(&input);
    Ok(vec![KernelRow {
        code: "geometry/cloud.rs".into(),
        case: format!("radius graph + lpsp weights, {interior} interior points, {edges} edges"),
        chosen: "Z-order slots".into(),
        chosen_ms: z_ms,
        alternative: "input order".into(),
        alternative_ms: input_ms,
        difference: Some(if same { 0.0 } else { 1.0 }),
    }])
}

/// The Delaunay rings of 200 stars of `k` uniform points in the unit disk (LPSP's local
/// projection at m = 264 has stars of about 36 points on the bench's cloud and 78 on the ship
/// hull), by inversion and gift wrap and from spade's triangulation of the star; the
/// difference is the number of rings that differ (closed rings compared from their least
/// index).
fn ring_by_inversion(reps: usize) -> Vec<KernelRow> {
    use crate::geometry::delaunay::{InvertedPoints, Ring, origin_ring, triangulated_origin_ring};
    let mut rng = crate::synth::Rng::new(5);
    let mut rows = Vec::new();
    for k in [27, 78, 400] {
        let stars: Vec<Vec<[f64; 2]>> = (0..200)
            .map(|_| {
                let mut star = Vec::with_capacity(k);
                while star.len() < k {
                    let p = [rng.uniform() * 2.0 - 1.0, rng.uniform() * 2.0 - 1.0];
                    if p[0] * p[0] + p[1] * p[1] < 1.0 {
                        star.push(p);
                    }
                }
                star
            })
            .collect();
        let by_inversion = || {
            let mut scratch = InvertedPoints::default();
            stars
                .iter()
                .map(|star| {
                    let mut ring = Ring::default();
                    origin_ring(star, &mut ring, &mut scratch);
                    ring.canonical()
                })
                .collect::<Vec<_>>()
        };
        let by_spade = || {
            stars
                .iter()
                .map(|star| {
                    triangulated_origin_ring(star)
                        .expect("points in the unit disk")
                        .canonical()
                })
                .collect::<Vec<_>>()
        };
        let ((chosen_ms, ours), (alternative_ms, spade)) =
            paired(reps.max(5), by_inversion, by_spade);
        let differ = ours.iter().zip(&spade).filter(|(a, b)| a != b).count();
        rows.push(KernelRow {
            code: "geometry/delaunay.rs".into(),
            case: format!("200 stars of {k} points"),
            chosen: "inversion + gift wrap".into(),
            chosen_ms,
            alternative: "spade's triangulation".into(),
            alternative_ms,
            difference: Some(differ as f64),
        });
    }
    rows
}

/// The whole first solve with the dense LU and with the M-matrix LU: on the radius graph's
/// whole pattern (uniform weights, what the network's fill) of the bench's cloud at 200, 400
/// and 600 interior points, and on the lpsp system at 200, whose rows are sparse.
fn dense_lu(reps: usize) -> Result<Vec<KernelRow>, String> {
    use crate::geometry::solve::AUTO_DENSE;
    let mut rows = Vec::new();
    for (interior, method) in [
        (200, WeightMethod::Uniform),
        (400, WeightMethod::Uniform),
        (600, WeightMethod::Uniform),
        (200, WeightMethod::Lpsp),
    ] {
        let cloud = super::bench_cloud(3, interior)?;
        let graph = RadiusGraph::build(&cloud, crate::pipeline::scaled_radius(interior))
            .map_err(|e| e.to_string())?;
        let weights = Weights::compute(method, &cloud, &graph);
        let system = ParameterSystem::new(&cloud, &weights);
        let dense_chosen = system.auto_choice() == Solver::Dense;
        let solve = |solver| {
            ParameterSystem::new(&cloud, &weights)
                .solve(&cloud, &weights, solver, None)
                .map_err(|e| e.to_string())
        };
        let ((dense_ms, dense), (mlu_ms, mlu)) = paired(
            reps_at(interior, reps),
            || solve(Solver::Dense),
            || solve(Solver::Lu),
        );
        let (dense, mlu) = (dense?, mlu?);
        let [(chosen, chosen_ms), (alternative, alternative_ms)] = as_chosen(
            dense_chosen,
            ("dense LU", dense_ms),
            ("M-matrix LU", mlu_ms),
        );
        let per_row = weights.targets.len() as f64 / interior as f64;
        rows.push(KernelRow {
            code: "geometry/solve.rs".into(),
            case: format!(
                "{method:?} system, {interior} unknowns, {per_row:.0} a row (dense up to {AUTO_DENSE})"
            ),
            chosen: chosen.into(),
            chosen_ms,
            alternative: alternative.into(),
            alternative_ms,
            difference: Some(params_difference(&dense, &mlu)),
        });
    }
    Ok(rows)
}

/// The multigrid's sweeps and products on padded rows against compressed rows
/// (`geometry/sparse.rs`): ten symmetric Gauss–Seidel sweeps and ten products with M of the
/// lpsp system, numbered breadth-first as the multigrid numbers it. The two must agree bit
/// for bit.
fn padded_rows(reps: usize) -> Result<Vec<KernelRow>, String> {
    use crate::geometry::amg::gauss_seidel;
    use crate::geometry::sparse::{Csr, PaddedRows, breadth_first_order};
    let mut rows = Vec::new();
    for interior in [20_000, 100_000] {
        let (cloud, weights) = lpsp_system(interior)?;
        let slot = cloud.interior_slots();
        let n = cloud.interior.len();
        let m = Csr::from_weights(&weights, &slot, &breadth_first_order(&weights, &slot, n));
        let padded = PaddedRows::new(&m);
        let inverse_diagonal: Vec<f64> = m
            .diagonal_positions()
            .iter()
            .map(|&p| 1.0 / m.val[p])
            .collect();
        let b: Vec<f64> = (0..n)
            .map(|k| ((k * 37) % 101) as f64 / 50.0 - 1.0)
            .collect();
        // The sweeps and products a V-cycle and BiCGSTAB run, ten times over.
        let run_padded = || {
            let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
            for _ in 0..10 {
                gauss_seidel(&padded, &inverse_diagonal, &b, &mut x, false);
                gauss_seidel(&padded, &inverse_diagonal, &b, &mut x, true);
                padded.apply(&x, &mut y);
            }
            (x, y)
        };
        let run_compressed = || {
            let (mut x, mut y) = (vec![0.0; n], vec![0.0; n]);
            for _ in 0..10 {
                for backward in [false, true] {
                    let mut relax = |i: usize| {
                        let (c, v) = m.row(i);
                        let ax: f64 = c.iter().zip(v).map(|(&c, &v)| v * x[c as usize]).sum();
                        x[i] += (b[i] - ax) * inverse_diagonal[i];
                    };
                    if backward {
                        (0..n).rev().for_each(&mut relax);
                    } else {
                        (0..n).for_each(&mut relax);
                    }
                }
                m.apply(&x, &mut y);
            }
            (x, y)
        };
        let ((chosen_ms, ours), (alternative_ms, theirs)) =
            paired(reps_at(interior, reps), run_padded, run_compressed);
        rows.push(KernelRow {
            code: "geometry/sparse.rs".into(),
            case: format!(
                "10 sweeps and M x, lpsp, {n} unknowns, {:.1} a row (padded to {})",
                m.nnz() as f64 / n as f64,
                padded.width()
            ),
            chosen: "padded rows".into(),
            chosen_ms,
            alternative: "compressed rows".into(),
            alternative_ms,
            difference: Some(max_difference(
                ours.0.iter().chain(&ours.1).copied(),
                theirs.0.iter().chain(&theirs.1).copied(),
            )),
        });
    }
    Ok(rows)
}

/// faer's LU on the radius graph's whole pattern (what the network's weights fill) at 20k
/// unknowns: the numeric solve alone, as the pipeline runs it once the symbolic analysis has
/// run beside the network, against analysis and solve in turn.
fn symbolic_share(reps: usize) -> Result<Vec<KernelRow>, String> {
    let (cloud, graph, _) = network_cloud(20_000)?;
    let weights = Weights::compute(WeightMethod::Uniform, &cloud, &graph);
    let reps = reps.div_ceil(4);
    let solve = |system: &ParameterSystem| {
        system
            .solve(&cloud, &weights, Solver::FaerLu, None)
            .map_err(|e| e.to_string())
    };
    // The analysis-ahead runs are timed from the end of their analysis.
    let mut numeric = Vec::new();
    let ((_, ahead), (whole_ms, fresh)) = paired(
        reps,
        || {
            let system = ParameterSystem::new(&cloud, &weights);
            system.analyze(&weights, Solver::FaerLu);
            let t = Instant::now();
            let x = solve(&system);
            numeric.push(t.elapsed().as_secs_f64() * 1e3);
            x
        },
        || solve(&ParameterSystem::new(&cloud, &weights)),
    );
    let numeric_ms = median(numeric);
    let ahead = ahead?;
    let fresh = fresh?;
    Ok(vec![KernelRow {
        code: "geometry/solve.rs".into(),
        case: format!(
            "faer's LU, radius-graph pattern ({:.0}/row), {} unknowns",
            weights.values.len() as f64 / cloud.len() as f64,
            ahead.len()
        ),
        chosen: "analysed ahead".into(),
        chosen_ms: numeric_ms,
        alternative: "analysis in solve".into(),
        alternative_ms: whole_ms,
        difference: Some(params_difference(&ahead, &fresh)),
    }])
}

/// How a tokio task runs a request in [`work_threads`].
#[derive(Clone, Copy)]
enum WorkThread {
    /// On the task's own worker, inside `block_in_place` (the server's light requests).
    Inline,
    /// Handed to a long-lived rayon thread (the server's work pool).
    Pool,
    /// Handed to tokio's `spawn_blocking`.
    Blocking,
}

/// One m = 264 lpsp request after another, each run from a tokio task inline, on a
/// long-lived rayon thread (the server's [`crate::service`] work pool) or on tokio's
/// `spawn_blocking`.
fn work_threads(reps: usize) -> Result<Vec<KernelRow>, String> {
    let body = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/examples/shiphull-264.json"
    ))
    .map_err(|e| e.to_string())?;
    let mut body: serde_json::Value = serde_json::from_str(&body).map_err(|e| e.to_string())?;
    body["method"] = "lpsp".into();
    let request: crate::Request = serde_json::from_value(body).map_err(|e| e.to_string())?;
    let request = std::sync::Arc::new(request);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .map_err(|e| e.to_string())?;
    let pool = std::sync::Arc::new(pool);
    let run = |request: &crate::Request| crate::pipeline::parameterize(request).map(|r| r.params);
    // `concurrent` requests at once, each from a task of its own on a tokio worker, as the
    // server's handlers are; the answer of the first.
    let batch = |concurrent: usize, how: WorkThread| {
        let tasks: Vec<_> = (0..concurrent)
            .map(|_| {
                let (request, pool) = (request.clone(), pool.clone());
                runtime.spawn(async move {
                    match how {
                        WorkThread::Inline => Ok(tokio::task::block_in_place(|| run(&request))),
                        WorkThread::Pool => {
                            let (tx, rx) = tokio::sync::oneshot::channel();
                            pool.spawn(move || {
                                let _ = tx.send(run(&request));
                            });
                            rx.await.map_err(|e| e.to_string())
                        }
                        WorkThread::Blocking => tokio::task::spawn_blocking(move || run(&request))
                            .await
                            .map_err(|e| e.to_string()),
                    }
                })
            })
            .collect();
        runtime.block_on(async {
            let mut first = None;
            for task in tasks {
                let answer = task.await.map_err(|e| e.to_string());
                first.get_or_insert(answer);
            }
            first.expect("at least one request")
        })
    };
    let mut rows = Vec::new();
    let pairs = [
        (
            WorkThread::Inline,
            "inline",
            WorkThread::Pool,
            "rayon threads",
        ),
        (
            WorkThread::Pool,
            "rayon threads",
            WorkThread::Blocking,
            "spawn_blocking",
        ),
    ];
    for (chosen, chosen_name, alternative, alternative_name) in pairs {
        for concurrent in [1, 2] {
            let ((chosen_ms, ours), (alternative_ms, theirs)) = paired(
                reps * 10,
                || batch(concurrent, chosen),
                || batch(concurrent, alternative),
            );
            let ours = ours??.map_err(|e| e.to_string())?;
            let theirs = theirs??.map_err(|e| e.to_string())?;
            rows.push(KernelRow {
                code: "service/state.rs".into(),
                case: format!("{concurrent} lpsp request(s) at once, m = 264, from tokio tasks"),
                chosen: chosen_name.into(),
                chosen_ms,
                alternative: alternative_name.into(),
                alternative_ms,
                difference: Some(params_difference(&ours, &theirs)),
            });
        }
    }
    Ok(rows)
}

/// Prints the table: alternative / chosen > 1 where the choice wins.
pub fn print(rows: &[KernelRow]) {
    println!(
        "The choices the code comments justify, median ms (alternative / chosen > 1: the choice wins)"
    );
    println!(
        "{:<24} {:<52} {:<16} {:>10} {:<16} {:>10} {:>7} {:>9}",
        "code", "case", "chosen", "ms", "alternative", "ms", "ratio", "max diff"
    );
    for r in rows {
        println!(
            "{:<24} {:<52} {:<16} {:>10.3} {:<16} {:>10.3} {:>7.2} {:>9}",
            r.code,
            r.case,
            r.chosen,
            r.chosen_ms,
            r.alternative,
            r.alternative_ms,
            r.alternative_ms / r.chosen_ms,
            r.difference.map_or("–".to_string(), |d| format!("{d:.1e}"))
        );
    }
}

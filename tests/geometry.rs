//! Properties of the geometry core that a wrong implementation would break: linear precision
//! on planar clouds, the radius graph against brute force, the generator's contract, the
//! solvers' residuals.

use pargcn::geometry::radius_graph::cut_off_points;
use pargcn::geometry::solve::{ParameterSystem, Solver};
use pargcn::geometry::{Cloud, RadiusGraph, WeightMethod, Weights, postprocess, solve_params};
use pargcn::synth::{CloudSpec, Rng, bezier_cloud};

/// (points, boundary indices, boundary uv, true uv).
type PlanarCloud = (Vec<[f64; 3]>, Vec<usize>, Vec<[f64; 2]>, Vec<[f64; 2]>);

/// A planar cloud p = o + u·a + v·b over (u, v) ∈ [0, 1]² (a, b not orthogonal, the plane
/// tilted), with `per_edge` evenly spaced boundary points per edge and `n` random interior
/// points; returns (points, boundary indices, boundary uv, true uv).
fn planar_cloud(n: usize, per_edge: usize, seed: u64) -> PlanarCloud {
    let (o, a, b) = ([0.3, -0.2, 0.5], [0.9, 0.2, 0.4], [0.3, 0.8, -0.5]);
    let map =
        |uv: [f64; 2]| -> [f64; 3] { std::array::from_fn(|k| o[k] + uv[0] * a[k] + uv[1] * b[k]) };
    let mut rng = Rng::new(seed);
    let mut uv: Vec<[f64; 2]> = (0..n)
        .map(|_| [0.02 + 0.96 * rng.uniform(), 0.02 + 0.96 * rng.uniform()])
        .collect();
    let first = uv.len();
    for k in 0..per_edge {
        uv.push([k as f64 / per_edge as f64, 0.0]);
    }
    for k in 0..per_edge {
        uv.push([1.0, k as f64 / per_edge as f64]);
    }
    for k in 0..per_edge {
        uv.push([1.0 - k as f64 / per_edge as f64, 1.0]);
    }
    for k in 0..per_edge {
        uv.push([0.0, 1.0 - k as f64 / per_edge as f64]);
    }
    let points = uv.iter().map(|&q| map(q)).collect();
    let boundary: Vec<usize> = (first..uv.len()).collect();
    let buv = boundary.iter().map(|&i| uv[i]).collect();
    (points, boundary, buv, uv)
}

fn max_param_error(params: &[[f64; 2]], truth: &[[f64; 2]]) -> f64 {
    params
        .iter()
        .zip(truth)
        .map(|(p, t)| (p[0] - t[0]).abs().max((p[1] - t[1]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn lpsp_has_linear_precision_with_and_without_postprocessing() {
    for seed in 0..5 {
        let (points, boundary, buv, truth) = planar_cloud(400, 40, seed);
        let cloud = Cloud::new(&points, &boundary, &buv).unwrap();
        let graph = RadiusGraph::build(&cloud, 0.2).unwrap();
        graph.check_reachability(&cloud).unwrap();
        // Every star of a planar cloud flattens isometrically, so LPSP reproduces the
        // affine image exactly.
        let lpsp = Weights::compute(WeightMethod::Lpsp, &cloud, &graph);
        assert_eq!(
            lpsp.fallbacks, 0,
            "seed {seed}: a planar cloud with a dense boundary has closed rings"
        );
        let mut params = solve_params(&cloud, &lpsp, Solver::Lu).unwrap();
        let err = max_param_error(&params, &truth);
        assert!(err < 1e-9, "lpsp, seed {seed}: {err}");
        postprocess(&cloud, &mut params, Solver::Lu, None).unwrap();
        let err = max_param_error(&params, &truth);
        assert!(err < 1e-9, "lpsp + post, seed {seed}: {err}");
    }
}

/// Post-processing is exact from a first parameterization whose triangulation does not fold
/// over the planar cloud: here the true parameters moved by up to 1e-4 (small against the
/// triangles, large against 1e-9). From uniform and reciprocal-distance parameters, whose
/// triangulations do fold near the corners, the paper's single pass is not exact (measured
/// 3e-3 to 5e-2 off) but must still pull them several times closer to the truth.
#[test]
fn postprocessing_has_linear_precision_and_corrects_poor_parameters() {
    let (points, boundary, buv, truth) = planar_cloud(400, 40, 7);
    let cloud = Cloud::new(&points, &boundary, &buv).unwrap();
    let mut rng = Rng::new(1);
    let mut params = truth.clone();
    for &i in &cloud.interior {
        let q = &mut params[i as usize];
        q[0] += 1e-4 * (2.0 * rng.uniform() - 1.0);
        q[1] += 1e-4 * (2.0 * rng.uniform() - 1.0);
    }
    assert!(max_param_error(&params, &truth) > 5e-5);
    postprocess(&cloud, &mut params, Solver::Lu, None).unwrap();
    let err = max_param_error(&params, &truth);
    assert!(err < 1e-9, "perturbed truth + post: {err}");

    // A jittered 20 × 20 grid inside a tilted parallelogram.
    let (o, a, b) = ([0.3, -0.2, 0.5], [0.9, 0.2, 0.4], [0.3, 0.8, -0.5]);
    let map =
        |uv: [f64; 2]| -> [f64; 3] { std::array::from_fn(|k| o[k] + uv[0] * a[k] + uv[1] * b[k]) };
    let mut uv = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            uv.push([
                (i as f64 + 0.5 + 0.4 * (rng.uniform() - 0.5)) / 20.0,
                (j as f64 + 0.5 + 0.4 * (rng.uniform() - 0.5)) / 20.0,
            ]);
        }
    }
    let first = uv.len();
    // Along the boundary, counter-clockwise: the boundary uv must form a simple polygon.
    for side in 0..4 {
        for k in 0..40 {
            let t = k as f64 / 40.0;
            uv.push([[t, 0.0], [1.0, t], [1.0 - t, 1.0], [0.0, 1.0 - t]][side]);
        }
    }
    let points: Vec<[f64; 3]> = uv.iter().map(|&q| map(q)).collect();
    let boundary: Vec<usize> = (first..uv.len()).collect();
    let buv: Vec<[f64; 2]> = boundary.iter().map(|&i| uv[i]).collect();
    let cloud = Cloud::new(&points, &boundary, &buv).unwrap();
    let graph = RadiusGraph::build(&cloud, 0.2).unwrap();
    for method in WeightMethod::ALL {
        let weights = Weights::compute(method, &cloud, &graph);
        let mut params = solve_params(&cloud, &weights, Solver::Lu).unwrap();
        let before = max_param_error(&params, &uv);
        postprocess(&cloud, &mut params, Solver::Lu, None).unwrap();
        let after = max_param_error(&params, &uv);
        eprintln!(
            "{method:?}: max parameter error {before:.2e} before, {after:.2e} after post-processing"
        );
        if method == WeightMethod::Lpsp {
            assert!(before < 1e-9 && after < 1e-9);
        } else {
            assert!(
                after < before / 3.0,
                "{method:?}: post-processing must pull the parameters to the truth"
            );
        }
    }
}

#[test]
fn radius_graph_equals_brute_force() {
    for seed in 0..10 {
        let mut rng = Rng::new(100 + seed);
        let m = 50 + 40 * seed as usize;
        let points: Vec<[f64; 3]> = (0..m)
            .map(|_| [rng.uniform(), rng.uniform(), 0.3 * rng.uniform()])
            .collect();
        let boundary: Vec<usize> = (0..m).step_by(7).collect();
        // Any simple polygon will do: the graph does not look at the parameters.
        let uv: Vec<[f64; 2]> = (0..boundary.len())
            .map(|k| {
                let t = std::f64::consts::TAU * k as f64 / boundary.len() as f64;
                [0.5 + 0.5 * t.cos(), 0.5 + 0.5 * t.sin()]
            })
            .collect();
        let cloud = Cloud::new(&points, &boundary, &uv).unwrap();
        let r = 0.15 + 0.01 * seed as f64;
        let graph = RadiusGraph::build(&cloud, r).unwrap();
        assert_eq!(
            graph,
            RadiusGraph::build(&cloud, r).unwrap(),
            "the edge order is deterministic"
        );
        for (k, &i) in cloud.interior.iter().enumerate() {
            let p = cloud.points[i as usize];
            let expected: Vec<u32> = (0..m as u32)
                .filter(|&j| {
                    let q = cloud.points[j as usize];
                    let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                        .sqrt();
                    0.0 < d && d < r
                })
                .collect();
            let mut got = graph.neighbours(k).to_vec();
            got.sort_unstable();
            assert_eq!(got, expected, "seed {seed}, point {i}");
        }
    }
}

#[test]
fn cut_off_points_are_named() {
    // A chain of interior points far from the boundary, linked only to each other.
    let mut points = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.5, 0.05, 0.0],
    ];
    points.extend([[5.0, 5.0, 0.0], [5.1, 5.0, 0.0], [5.2, 5.0, 0.0]]);
    let cloud = Cloud::new(&points, &[0, 1, 2], &[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]).unwrap();
    let graph = RadiusGraph::build(&cloud, 0.6 / 5.2).unwrap();
    assert_eq!(
        cut_off_points(&cloud, &graph.offsets, &graph.targets),
        vec![4, 5, 6]
    );
    let err = graph.check_reachability(&cloud).unwrap_err();
    assert_eq!(err.kind(), "cut-off-points");
    assert_eq!(err.field(), "points[4]");
}

#[test]
fn generator_contract() {
    let spec = CloudSpec {
        degree: 3,
        interior: 200,
        noise: 0.0,
    };
    let a = bezier_cloud(&spec, 11);
    assert_eq!(a.points.len(), 264);
    assert_eq!(a.boundary.len(), 64);
    assert_eq!(a.boundary, (200..264).collect::<Vec<_>>());
    // Boundary parameters on the square's edges, counter-clockwise: the signed area of the
    // boundary polygon in parameter space is +1 (the whole square, positively oriented).
    let uv = a.boundary_uv();
    assert!(
        uv.iter()
            .all(|q| q[0] == 0.0 || q[0] == 1.0 || q[1] == 0.0 || q[1] == 1.0)
    );
    let area: f64 = (0..uv.len())
        .map(|k| {
            let (p, q) = (uv[k], uv[(k + 1) % uv.len()]);
            p[0] * q[1] - q[0] * p[1]
        })
        .sum::<f64>()
        / 2.0;
    assert!((area - 1.0).abs() < 1e-12, "{area}");
    assert_eq!(uv[0], [0.0, 0.0]);
    // Interior parameters strictly inside.
    assert!(
        a.params[..200]
            .iter()
            .all(|q| q[0] > 0.0 && q[0] < 1.0 && q[1] > 0.0 && q[1] < 1.0)
    );
    // Normalized to the unit cube: per-axis minimum 0, largest extent 1.
    for axis in 0..3 {
        let lo = a
            .points
            .iter()
            .map(|p| p[axis])
            .fold(f64::INFINITY, f64::min);
        assert!(lo.abs() < 1e-12);
    }
    let extent = (0..3)
        .map(|axis| {
            a.points
                .iter()
                .map(|p| p[axis])
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .fold(0.0, f64::max);
    assert!((extent - 1.0).abs() < 1e-12);
    // The points are samples of the returned surface.
    for (p, &q) in a.points.iter().zip(&a.params) {
        let s = a.surface.eval(q);
        assert!((0..3).all(|k| (s[k] - p[k]).abs() < 1e-12));
    }
    // Reproducible, and seeds matter.
    let b = bezier_cloud(&spec, 11);
    assert_eq!(a.points, b.points);
    assert_ne!(a.points, bezier_cloud(&spec, 12).points);
    // Noise is added on top of the same exact cloud.
    let noisy = bezier_cloud(
        &CloudSpec {
            noise: 1e-2,
            ..spec
        },
        11,
    );
    let rms = (a
        .points
        .iter()
        .zip(&noisy.points)
        .map(|(p, q)| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / (3.0 * 264.0))
        .sqrt();
    assert!((rms - 1e-2).abs() < 2e-3, "{rms}");
}

fn relative_residual(
    system: &ParameterSystem,
    cloud: &Cloud,
    weights: &Weights,
    x: &[[f64; 2]],
) -> f64 {
    let m = system.matrix(weights);
    let b = system.rhs(cloud, weights);
    let xm = faer::Mat::from_fn(x.len(), 2, |k, c| x[k][c]);
    let r = &b - &m * &xm;
    r.norm_l2() / b.norm_l2()
}

#[test]
fn solver_residual_is_at_rounding_level_at_100k_unknowns() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior: 100_000,
            noise: 0.0,
        },
        5,
    );
    let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv()).unwrap();
    let graph = RadiusGraph::build(&cloud, 0.2 * (200.0f64 / 100_000.0).sqrt()).unwrap();
    let weights = Weights::compute(WeightMethod::Lpsp, &cloud, &graph);
    let system = ParameterSystem::new(&cloud, &weights);
    assert_eq!(system.unknowns(), 100_000);
    let x = system.solve(&cloud, &weights, Solver::Auto, None).unwrap();
    let res = relative_residual(&system, &cloud, &weights, &x);
    assert!(res < 1e-13, "relative residual {res}");
}

/// The multigrid-preconditioned solve that Auto runs on large sparse systems gives the
/// M-matrix LU's parameters, on the lpsp system (6 a row) and on the post-processing one
/// started from the first solve's answer, at a size where its hierarchy has several levels.
#[test]
fn the_multigrid_solve_agrees_with_the_lu_on_lpsp_and_post_processing_systems() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 3,
            interior: 30_000,
            noise: 0.0,
        },
        11,
    );
    let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv()).unwrap();
    let graph = RadiusGraph::build(&cloud, 0.2 * (200.0f64 / 30_000.0).sqrt()).unwrap();
    let weights = Weights::compute(WeightMethod::Lpsp, &cloud, &graph);
    let system = ParameterSystem::new(&cloud, &weights);
    let lu = system.solve(&cloud, &weights, Solver::Lu, None).unwrap();
    let amg = system.solve(&cloud, &weights, Solver::Amg, None).unwrap();
    assert!(max_param_error(&lu, &amg) < 1e-10);
    assert!(relative_residual(&system, &cloud, &weights, &amg) < 1e-12);
    let first = pargcn::geometry::assemble_params(&cloud, &lu);
    let post = pargcn::geometry::postprocess::postprocess_weights(&cloud, &first).unwrap();
    let post_system = ParameterSystem::new(&cloud, &post);
    let guess: Vec<[f64; 2]> = cloud.interior.iter().map(|&i| first[i as usize]).collect();
    let post_lu = post_system.solve(&cloud, &post, Solver::Lu, None).unwrap();
    let post_amg = post_system
        .solve(&cloud, &post, Solver::Amg, Some(&guess))
        .unwrap();
    assert!(max_param_error(&post_lu, &post_amg) < 1e-10);
    // Post-processing itself stops at its own, looser tolerance: within it, and near the LU's
    // answer; a tolerance far looser still is honoured (the iteration stops early).
    use pargcn::geometry::postprocess::{POSTPROCESS_TOLERANCE, postprocess};
    for tolerance in [POSTPROCESS_TOLERANCE, 1e-4] {
        let loose = ParameterSystem::new(&cloud, &post).with_tolerance(tolerance);
        let x = loose
            .solve(&cloud, &post, Solver::Amg, Some(&guess))
            .unwrap();
        let res = relative_residual(&loose, &cloud, &post, &x);
        assert!(res <= tolerance && res > 1e-13, "{tolerance:e}: {res:e}");
    }
    let mut params = first.clone();
    postprocess(&cloud, &mut params, Solver::Auto, None).unwrap();
    let interior: Vec<[f64; 2]> = cloud.interior.iter().map(|&i| params[i as usize]).collect();
    assert!(max_param_error(&post_lu, &interior) < 1e-7);
}

#[test]
fn the_solvers_agree_and_the_adjoint_solves_the_transpose() {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 2_000,
            noise: 0.0,
        },
        9,
    );
    let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv()).unwrap();
    let graph = RadiusGraph::build(&cloud, 0.2 * (200.0f64 / 2_000.0).sqrt()).unwrap();
    let weights = Weights::compute(WeightMethod::Recd, &cloud, &graph);
    let system = ParameterSystem::new(&cloud, &weights);
    let lu = system.solve(&cloud, &weights, Solver::Lu, None).unwrap();
    let it = system
        .solve(&cloud, &weights, Solver::Bicgstab, None)
        .unwrap();
    assert!(max_param_error(&lu, &it) < 1e-10);
    assert!(relative_residual(&system, &cloud, &weights, &it) < 1e-12);
    // ILU(0)-BiCGSTAB, cold and from a guess near the answer (Auto takes it on this dense
    // radius-graph pattern from 50k unknowns).
    let near: Vec<[f64; 2]> = lu.iter().map(|u| [u[0] + 1e-3, u[1] - 1e-3]).collect();
    for guess in [None, Some(near.as_slice())] {
        for solver in [Solver::Ilu, Solver::Amg] {
            let x = system.solve(&cloud, &weights, solver, guess).unwrap();
            assert!(max_param_error(&lu, &x) < 1e-10, "{solver:?}");
            assert!(relative_residual(&system, &cloud, &weights, &x) < 1e-12);
        }
    }
    // Mᵀ w = g from the same factorization.
    let f = system.factor(&weights).unwrap();
    let g = faer::Mat::from_fn(system.unknowns(), 2, |k, c| {
        ((k * 7 + c * 3) % 11) as f64 - 5.0
    });
    let w = f.solve_transpose(&g);
    let m = system.matrix(&weights);
    let r = &g - m.transpose() * &w;
    assert!(r.norm_l2() < 1e-12 * g.norm_l2());
}

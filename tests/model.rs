//! The network's building blocks against independent dense computations: the implicit
//! line-graph Laplacian, one Chebyshev convolution, the segment softmax, the parameter count.

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use pargcn::geometry::{Cloud, RadiusGraph};
use pargcn::model::{ChebConvConfig, LineGraph, PargcnConfig, edge_features};
use pargcn::synth::{CloudSpec, Rng, bezier_cloud};

fn small_graph(seed: u64, interior: usize, radius: f64, device: &Device) -> (Cloud, LineGraph) {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior,
            noise: 0.0,
        },
        seed,
    );
    let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv()).unwrap();
    let graph = RadiusGraph::build(&cloud, radius).unwrap();
    let lg = LineGraph::of(&cloud, &graph, device);
    (cloud, lg)
}

fn to_vec(t: Tensor<2>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn random(rows: usize, cols: usize, rng: &mut Rng, device: &Device) -> Tensor<2> {
    let data: Vec<f32> = (0..rows * cols)
        .map(|_| (2.0 * rng.uniform() - 1.0) as f32)
        .collect();
    Tensor::from_data(TensorData::new(data, [rows, cols]), device)
}

/// L̂ = −D^-½ (A + Aᵀ) D^-½ of the explicit directed line graph, dense, in f64.
fn explicit_laplacian(edges: &[(u32, u32)]) -> Vec<Vec<f64>> {
    let e = edges.len();
    let mut w = vec![vec![0.0; e]; e];
    for (a, &(_, j)) in edges.iter().enumerate() {
        for (b, &(j2, _)) in edges.iter().enumerate() {
            if j2 == j {
                // arc (i, j) → (j, k)
                w[a][b] += 1.0;
                w[b][a] += 1.0;
            }
        }
    }
    let d: Vec<f64> = w.iter().map(|row| row.iter().sum::<f64>()).collect();
    let s: Vec<f64> = d
        .iter()
        .map(|&x| if x > 0.0 { 1.0 / x.sqrt() } else { 0.0 })
        .collect();
    (0..e)
        .map(|a| (0..e).map(|b| -s[a] * w[a][b] * s[b]).collect())
        .collect()
}

fn dense_apply(l: &[Vec<f64>], x: &[f64], cols: usize) -> Vec<f64> {
    let e = l.len();
    let mut y = vec![0.0; e * cols];
    for a in 0..e {
        for b in 0..e {
            if l[a][b] != 0.0 {
                for c in 0..cols {
                    y[a * cols + c] += l[a][b] * x[b * cols + c];
                }
            }
        }
    }
    y
}

#[test]
fn implicit_laplacian_equals_the_explicit_line_graph() {
    let device = Device::flex();
    let mut rng = Rng::new(1);
    for seed in 0..3 {
        let (_, lg) = small_graph(seed, 25, 0.3, &device);
        assert!(lg.len() > 100);
        let l = explicit_laplacian(&lg.edges);
        let x = random(lg.len(), 3, &mut rng, &device);
        let xs: Vec<f64> = to_vec(x.clone()).into_iter().map(f64::from).collect();
        let expected = dense_apply(&l, &xs, 3);
        let scale = expected.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // The native kernels (flex) and the composed burn ops (other backends) alike.
        for native in [true, false] {
            let lg = lg.clone().with_native(native);
            assert_eq!(lg.native, native);
            let got = to_vec(lg.laplacian(x.clone()));
            for (g, e) in got.iter().zip(&expected) {
                assert!(
                    (f64::from(*g) - e).abs() <= 1e-5 * scale,
                    "{native}: {g} vs {e}"
                );
            }
        }
    }
}

#[test]
fn native_line_graph_maps_equal_the_composed_ones() {
    let device = Device::flex();
    let mut rng = Rng::new(11);
    let (_, lg) = small_graph(5, 40, 0.3, &device);
    let composed = lg.clone().with_native(false);
    let close = |a: Vec<f32>, b: Vec<f32>| {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * scale, "{x} vs {y}");
        }
    };
    let x = random(lg.len(), 5, &mut rng, &device);
    let c = random(2 * lg.points, 5, &mut rng, &device);
    close(to_vec(lg.scatter(x.clone())), to_vec(composed.scatter(x)));
    close(
        to_vec(lg.gather(c.clone())),
        to_vec(composed.gather(c.clone())),
    );
    close(
        to_vec(lg.point_laplacian(c.clone())),
        to_vec(composed.point_laplacian(c.clone())),
    );
    // O = −S∘G, the Laplacian carried to point pairs: L̂ G C = G O C.
    close(
        to_vec(lg.laplacian(lg.gather(c.clone()))),
        to_vec(lg.gather(lg.point_laplacian(c))),
    );
}

/// The kernels' backward (their transposes) against autodiff through the composed ops, for
/// the input and every parameter of a convolution.
#[test]
fn native_chebconv_gradients_equal_the_composed_ones() {
    let device = Device::flex().autodiff();
    let mut rng = Rng::new(12);
    let (_, lg) = small_graph(6, 30, 0.3, &device);
    assert!(lg.native, "flex with autodiff runs the kernels");
    let conv = ChebConvConfig::new(3, 4, 5).init(&device);
    let x = random(lg.len(), 3, &mut rng, &device);
    let g = random(lg.len(), 4, &mut rng, &device);
    let grads = |native: bool| {
        let lg = lg.clone().with_native(native);
        let x = x.clone().require_grad();
        let loss = (conv.forward(&lg, x.clone()) * g.clone()).sum();
        let grads = loss.backward();
        let mut out = vec![x.grad(&grads).unwrap()];
        for t in &conv.terms {
            out.push(t.weight.val().grad(&grads).unwrap());
        }
        out.into_iter().map(to_vec).collect::<Vec<_>>()
    };
    let (native, composed) = (grads(true), grads(false));
    for (a, b) in native.into_iter().zip(composed) {
        let scale = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
        assert!(b.iter().any(|v| *v != 0.0));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * scale, "{x} vs {y}");
        }
    }
}

#[test]
fn one_chebconv_equals_the_dense_recursion() {
    let device = Device::flex();
    let mut rng = Rng::new(2);
    let (_, lg) = small_graph(4, 20, 0.3, &device);
    let (f_in, f_out, k) = (3, 4, 5);
    let conv = ChebConvConfig::new(f_in, f_out, k).init(&device);
    let x = random(lg.len(), f_in, &mut rng, &device);
    let got = to_vec(conv.forward(&lg, x.clone()));
    let composed = to_vec(conv.forward(&lg.clone().with_native(false), x.clone()));
    // Dense: T_0 = X, T_1 = L̂X, T_k = 2 L̂ T_{k−1} − T_{k−2}; Y = Σ T_k Θ_k + b (faer matrices).
    let e = lg.len();
    let l = explicit_laplacian(&lg.edges);
    let lm = faer::Mat::from_fn(e, e, |a, b| l[a][b]);
    let xs = to_vec(x);
    let xm = faer::Mat::from_fn(e, f_in, |a, c| f64::from(xs[a * f_in + c]));
    let theta: Vec<faer::Mat<f64>> = conv
        .terms
        .iter()
        .map(|t| {
            let w = to_vec(t.weight.val());
            faer::Mat::from_fn(f_in, f_out, |r, c| f64::from(w[r * f_out + c]))
        })
        .collect();
    let bias = conv
        .bias
        .val()
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap();
    let mut t_prev = xm.clone();
    let mut t_cur = &lm * &xm;
    let mut y = &t_prev * &theta[0] + &t_cur * &theta[1];
    for th in &theta[2..] {
        let t_next = (&lm * &t_cur) * faer::Scale(2.0) - &t_prev;
        y += &t_next * th;
        t_prev = t_cur;
        t_cur = t_next;
    }
    let scale = (0..e)
        .flat_map(|a| (0..f_out).map(move |c| (a, c)))
        .fold(0.0f64, |m, (a, c)| m.max(y[(a, c)].abs()));
    for a in 0..e {
        for c in 0..f_out {
            let expected = y[(a, c)] + f64::from(bias[c]);
            for got in [&got, &composed] {
                let g = f64::from(got[a * f_out + c]);
                assert!(
                    (g - expected).abs() <= 1e-5 * scale.max(1.0),
                    "{g} vs {expected}"
                );
            }
        }
    }
}

#[test]
fn weights_are_a_softmax_over_each_neighbourhood() {
    let device = Device::flex();
    let (cloud, lg) = small_graph(7, 60, 0.3, &device);
    let model = PargcnConfig::new().init(&device).valid();
    let features = edge_features(&cloud.points, &lg.edges, &device);
    let w = model
        .forward(&lg, features)
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .unwrap();
    assert_eq!(w.len(), lg.len());
    let mut sums = vec![0.0f64; cloud.len()];
    for (&(i, _), &x) in lg.edges.iter().zip(&w) {
        assert!(x > 0.0 && x.is_finite());
        sums[i as usize] += f64::from(x);
    }
    for &i in &cloud.interior {
        assert!(
            (sums[i as usize] - 1.0).abs() < 1e-5,
            "point {i}: {}",
            sums[i as usize]
        );
    }
}

#[test]
fn the_degree_2_network_has_the_papers_80641_parameters() {
    let device = Device::flex();
    let config = PargcnConfig::new();
    assert_eq!(config.cheb_k(), 5);
    assert_eq!(config.concat_width(), 262);
    let model = config.init(&device);
    assert_eq!(model.parameter_count(), 80_641);
    // burn's count adds the 2 × 64 BatchNorm running statistics.
    assert_eq!(model.num_params(), 80_641 + 128);
}

mod checkpoints {
    use super::*;
    use pargcn::model::checkpoint::{CheckpointError, ModelInfo, load, save};

    fn info() -> ModelInfo {
        ModelInfo {
            name: "test".into(),
            version: "1".into(),
            degree: 0,
            cheb_k: 0,
            radius: 0.2,
            features: String::new(),
            laplacian: String::new(),
            hidden: 0,
            layers: 0,
            parameter_count: 0,
            train: serde_json::Value::Null,
            metrics: serde_json::Value::Null,
            created: String::new(),
            sha256: String::new(),
            prior: Default::default(),
            prior_floor: pargcn::model::pargcn::PRIOR_FLOOR,
        }
    }

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("pargcn-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn save_then_load_gives_identical_outputs() {
        let device = Device::flex();
        let config = PargcnConfig::new();
        let model = config.init(&device).valid();
        let dir = scratch("roundtrip");
        let saved = save(&dir, &model, &config, info()).unwrap();
        assert_eq!(saved.parameter_count, 80_641);
        assert_eq!(saved.cheb_k, 5);
        assert_eq!(saved.sha256.len(), 64);
        let loaded = load(&dir, &device).unwrap();
        assert_eq!(loaded.info, saved);
        let (cloud, lg) = small_graph(3, 40, 0.3, &device);
        let f = edge_features(&cloud.points, &lg.edges, &device);
        let a = model
            .forward(&lg, f.clone())
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap();
        let b = loaded
            .model
            .forward(&lg, f)
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(a, b);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_corrupt_record_or_tampered_metadata_is_refused() {
        let device = Device::flex();
        let config = PargcnConfig::new();
        let model = config.init(&device);
        let dir = scratch("tamper");
        save(&dir, &model, &config, info()).unwrap();
        let mpk = dir.join("model.mpk");
        let json = dir.join("model.json");
        let (good_mpk, good_json) = (
            std::fs::read(&mpk).unwrap(),
            std::fs::read_to_string(&json).unwrap(),
        );

        let mut bad = good_mpk.clone();
        let mid = bad.len() / 2;
        bad[mid] ^= 0x40;
        std::fs::write(&mpk, &bad).unwrap();
        assert!(matches!(
            load(&dir, &device),
            Err(CheckpointError::Corrupt { .. })
        ));
        std::fs::write(&mpk, &good_mpk).unwrap();

        for (from, to, expect) in [
            ("\"degree\": 2", "\"degree\": 3", "cheb_k"),
            ("line-graph", "random-walk", "laplacian"),
            (
                "\"parameter_count\": 80641",
                "\"parameter_count\": 80000",
                "parameter_count",
            ),
        ] {
            assert!(good_json.contains(from), "{from}");
            std::fs::write(&json, good_json.replace(from, to)).unwrap();
            match load(&dir, &device) {
                Err(CheckpointError::Convention { field, .. }) => assert_eq!(field, expect),
                other => panic!("{from} -> {to}: {other:?}"),
            }
        }
        // A consistent but different degree: the record does not fit the network.
        std::fs::write(
            &json,
            good_json
                .replace("\"degree\": 2", "\"degree\": 3")
                .replace("\"cheb_k\": 5", "\"cheb_k\": 7"),
        )
        .unwrap();
        assert!(matches!(
            load(&dir, &device),
            Err(CheckpointError::Record { .. })
        ));
        std::fs::write(&json, "{ not json").unwrap();
        assert!(matches!(
            load(&dir, &device),
            Err(CheckpointError::Metadata { .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}

mod pipeline {
    use super::*;

    /// Above `SINGLE_THREAD_EDGES` the pipeline analyzes the system's pattern beside the
    /// network; the parameters are those of the plain network weights → solve, bit for bit.
    #[test]
    fn the_solve_analyzed_ahead_gives_the_plain_parameters() {
        use pargcn::geometry::{Solver, solve_params};
        use pargcn::model::inference::SINGLE_THREAD_EDGES;
        use pargcn::pipeline::{Method, Options, run_with};
        let interior = 6_000;
        let radius = pargcn::pipeline::scaled_radius(interior);
        let s = bezier_cloud(
            &CloudSpec {
                degree: 2,
                interior,
                noise: 0.0,
            },
            3,
        );
        let cloud = Cloud::new(&s.points, &s.boundary, &s.boundary_uv()).unwrap();
        let graph = RadiusGraph::build(&cloud, radius).unwrap();
        assert!(graph.edge_count() > SINGLE_THREAD_EDGES);
        let checkpoint = pargcn::model::registry::embedded(&Device::flex()).unwrap();
        let options = Options {
            method: Method::Pargcn,
            radius,
            postprocess: false,
            fit: None,
            closest: false,
            ..Options::default()
        };
        let outcome = run_with(&cloud, &options, Some(&checkpoint)).unwrap();
        let weights = pargcn::model::network_weights(&checkpoint, &cloud, &graph);
        let expected = solve_params(&cloud, &weights, Solver::Auto).unwrap();
        assert_eq!(outcome.params, expected);
    }

    use pargcn::model::Models;
    use pargcn::model::checkpoint::{ModelInfo, load, save};
    use pargcn::pipeline::{MethodName, Request, parameterize_with};

    fn models_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("pargcn-models-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let device = Device::flex();
        let config = PargcnConfig::new();
        let info = ModelInfo {
            name: "pargcn-d2".into(),
            version: "0".into(),
            degree: 2,
            cheb_k: 5,
            radius: 0.2,
            features: String::new(),
            laplacian: String::new(),
            hidden: 64,
            layers: 4,
            parameter_count: 0,
            train: serde_json::Value::Null,
            metrics: serde_json::Value::Null,
            created: String::new(),
            sha256: String::new(),
            prior: Default::default(),
            prior_floor: pargcn::model::pargcn::PRIOR_FLOOR,
        };
        save(
            &dir.join("pargcn-d2/0"),
            &config.init(&device),
            &config,
            info.clone(),
        )
        .unwrap();
        save(
            &dir.join("pargcn-d2/3"),
            &config.init(&device),
            &config,
            ModelInfo {
                version: "3".into(),
                ..info
            },
        )
        .unwrap();
        dir
    }

    #[test]
    fn pargcn_parameterizes_the_ship_hull_with_an_untrained_model() {
        let dir = models_dir("hull");
        let (models, broken) = Models::load_dir(&dir, &Device::flex());
        assert!(broken.is_empty());
        assert_eq!(models.names(), vec!["pargcn-d2@0", "pargcn-d2@3"]);
        let path = format!(
            "{}/../shared/cases/real/shiphull-264.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let mut request: Request =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        request.method = MethodName::Pargcn;
        let response = parameterize_with(&request, &models).unwrap();
        assert_eq!(response.params.len(), 264);
        assert!(
            response
                .params
                .iter()
                .all(|q| (0.0..=1.0).contains(&q[0]) && (0.0..=1.0).contains(&q[1]))
        );
        assert!(response.mse.unwrap().is_finite());
        // The highest version is the default; a version can be named.
        assert_eq!(response.model.as_ref().unwrap().version, "3");
        request.model = Some("pargcn-d2@0".into());
        assert_eq!(
            parameterize_with(&request, &models)
                .unwrap()
                .model
                .unwrap()
                .version,
            "0"
        );
        request.model = Some("pargcn-d9".into());
        let e = parameterize_with(&request, &models).unwrap_err();
        assert_eq!((e.kind(), e.field().as_str()), ("unknown-model", "model"));
        assert!(e.to_string().contains("pargcn-d2@3"), "{e}");
        // A broken checkpoint is reported and the others still load.
        std::fs::write(dir.join("pargcn-d2/0/model.mpk"), b"garbage").unwrap();
        let (models, broken) = Models::load_dir(&dir, &Device::flex());
        assert_eq!(
            (models.names(), broken.len()),
            (vec!["pargcn-d2@3".to_string()], 1)
        );
        assert!(load(&dir.join("pargcn-d2/3"), &Device::flex()).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn stacked_and_blockwise_logits_agree() {
    let device = Device::flex();
    let (cloud, lg) = small_graph(8, 50, 0.3, &device);
    let model = PargcnConfig::new().init(&device).valid();
    let features = edge_features(&cloud.points, &lg.edges, &device);
    let get = |t: Tensor<1>| t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
    let a = get(model.logits_stacked(&lg, features.clone()));
    let b = get(model.logits_blockwise(&lg, features));
    assert_eq!(a.len(), lg.len());
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-4 * (1.0 + x.abs()), "{x} vs {y}");
    }
}

//! The training job: the loss gradient against finite differences (through the fit and the
//! solve, and through the network by the surrogate), and a resumed run against an
//! uninterrupted one.

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};
use pargcn::geometry::{Cloud, RadiusGraph, WeightMethod, Weights};
use pargcn::model::inference::to_f64;
use pargcn::model::{LineGraph, Pargcn, PargcnConfig, edge_features};
use pargcn::synth::{CloudSpec, Rng, bezier_cloud};
use pargcn::train::loss::{loss, loss_and_gradient};
use pargcn::train::{TrainArgs, train};

/// burn's random initialization draws from one process-wide generator: the tests that seed it
/// and initialize take turns, or a concurrent one would move the other's draws.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn small_cloud(seed: u64) -> (Cloud, RadiusGraph) {
    let s = bezier_cloud(
        &CloudSpec {
            degree: 2,
            interior: 30,
            noise: 0.0,
        },
        seed,
    );
    let cloud = s.to_cloud().unwrap();
    let graph = RadiusGraph::build(&cloud, 0.35).unwrap();
    (cloud, graph)
}

#[test]
fn loss_gradient_matches_central_differences() {
    for seed in [3, 11] {
        let (cloud, graph) = small_cloud(seed);
        // Weights away from any special structure: recd, perturbed, not renormalized (the
        // gradient is with respect to every λ_e independently).
        let mut rng = Rng::new(seed);
        let lambda: Vec<f64> = Weights::compute(WeightMethod::Recd, &cloud, &graph)
            .values
            .iter()
            .map(|w| w * (0.8 + 0.4 * rng.uniform()))
            .collect();
        let exact = loss_and_gradient(&cloud, &graph, &lambda, 2).unwrap();
        assert!((exact.loss - loss(&cloud, &graph, &lambda, 2).unwrap()).abs() < 1e-15);
        let h = 1e-6;
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for e in 0..lambda.len() {
            let mut plus = lambda.clone();
            plus[e] += h;
            let mut minus = lambda.clone();
            minus[e] -= h;
            let fd = (loss(&cloud, &graph, &plus, 2).unwrap()
                - loss(&cloud, &graph, &minus, 2).unwrap())
                / (2.0 * h);
            diff += (fd - exact.gradient[e]).powi(2);
            norm += fd.powi(2);
        }
        let relative = (diff / norm).sqrt();
        assert!(
            relative <= 1e-4,
            "seed {seed}: relative error {relative:e} over {} edges",
            lambda.len()
        );
    }
}

/// The network's loss on `cloud` in training mode (batch statistics), in f64 after the
/// network's f32.
fn network_loss(model: &Pargcn, cloud: &Cloud, graph: &RadiusGraph, device: &Device) -> f64 {
    let lg = LineGraph::of(cloud, graph, device);
    let features = edge_features(&cloud.points, &lg.edges, device);
    let lambda = to_f64(model.forward(&lg, features));
    loss(cloud, graph, &lambda, 2).unwrap()
}

#[test]
fn surrogate_gives_the_network_gradient() {
    let _turn = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let device = Device::flex().autodiff();
    device.seed(5);
    let model = PargcnConfig::new().with_hidden(8).init(&device);
    let (cloud, graph) = small_cloud(4);
    let lg = LineGraph::of(&cloud, &graph, &device);
    let features = edge_features(&cloud.points, &lg.edges, &device);
    let lambda = model.forward(&lg, features);
    let values = to_f64(lambda.clone());
    let g = loss_and_gradient(&cloud, &graph, &values, 2)
        .unwrap()
        .gradient;
    let g: Vec<f32> = g.iter().map(|&x| x as f32).collect();
    let g = Tensor::<1>::from_data(TensorData::new(g, [lg.len()]), &device);
    let grads = (lambda * g).sum().backward();
    let weight = model.mlp_out.weight.val();
    let analytic: Vec<f32> = weight
        .grad(&grads)
        .unwrap()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    let plain: Vec<f32> = weight.clone().into_data().try_to_vec::<f32>().unwrap();
    // The three entries with the largest gradient, by central differences in f32.
    let mut order: Vec<usize> = (0..analytic.len()).collect();
    order.sort_by(|&a, &b| analytic[b].abs().total_cmp(&analytic[a].abs()));
    let h = 2e-2f32;
    for &i in &order[..3] {
        let perturbed = |delta: f32| {
            let mut w = plain.clone();
            w[i] += delta;
            let mut m = model.clone();
            m.mlp_out.weight = Param::from_tensor(Tensor::<2>::from_data(
                TensorData::new(w, weight.dims()),
                &device,
            ));
            network_loss(&m, &cloud, &graph, &device)
        };
        let fd = (perturbed(h) - perturbed(-h)) / (2.0 * h as f64);
        let a = analytic[i] as f64;
        assert!(
            (fd - a).abs() <= 2e-2 * a.abs(),
            "weight {i}: surrogate {a:e}, finite differences {fd:e}"
        );
    }
}

fn tiny_run(out: &std::path::Path, epochs: usize, resume: bool) -> TrainArgs {
    TrainArgs {
        run: pargcn::train::RunSettings {
            degree: 2,
            degrees: vec![],
            interior: 30,
            interior_max: None,
            radius: 0.35,
            radius_scaled: false,
            noise: 0.0,
            noise_max: None,
            exact_share: 0.0,
            sampling: vec![pargcn::train::SamplingArg::Uniform],
            edge_spread: 1.0,
            holes: 0,
            valid_cases: vec![],
            valid_case_degree: 3,
            train: 8,
            valid: 4,
            batch: 4,
            lr: 1e-3,
            seed: 9,
            hidden: 8,
            prior: pargcn::train::PriorArg::None,
            prior_floor: pargcn::model::pargcn::PRIOR_FLOOR,
        },
        valid_cases: vec![],
        epochs,
        out: out.to_path_buf(),
        init: None,
        name: Some("tiny".into()),
        resume,
        quiet: true,
        publish: None,
        against: None,
        promote: false,
    }
}

#[test]
fn a_run_is_published_only_when_it_beats_the_model_it_replaces() {
    let _turn = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let root = std::env::temp_dir().join(format!("pargcn-publish-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let models = root.join("models");
    // The baseline: an untrained network of the run's shape, without the prior.
    let device = pargcn::model::inference_device();
    let config = PargcnConfig::new().with_degree(2).with_hidden(8);
    let base = models.join("tiny/0");
    let info = pargcn::model::checkpoint::ModelInfo::for_directory(
        &base,
        None,
        None,
        &config,
        0.35,
        pargcn::model::Prior::None,
        pargcn::model::pargcn::PRIOR_FLOOR,
    );
    pargcn::model::checkpoint::save(&base, &config.init(&device), &config, info).unwrap();
    // A run with the LPSP prior starts at LPSP's weights: it beats the untrained network.
    let run = |out: &str, target: &str, against: &str| {
        let tiny = tiny_run(&root.join(out), 1, false);
        TrainArgs {
            run: pargcn::train::RunSettings {
                prior: pargcn::train::PriorArg::Lpsp,
                ..tiny.run.clone()
            },
            epochs: 1,
            publish: Some(models.join(target)),
            against: Some(against.into()),
            promote: true,
            ..tiny
        }
    };
    let won = train(&run(".runs/a/tiny/1", "tiny/1", "tiny@0")).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(models.join("tiny/1/model.json")).unwrap())
            .unwrap();
    assert_eq!(
        (json["name"].as_str(), json["version"].as_str()),
        (Some("tiny"), Some("1"))
    );
    let published = &json["train"]["published"];
    assert_eq!(published["beat"], "tiny@0");
    assert_eq!(
        published["validation_loss"].as_f64(),
        Some(won.best_validation)
    );
    assert!(won.best_validation < published["its_validation_loss"].as_f64().unwrap());
    assert_eq!(
        std::fs::read_to_string(models.join("DEFAULT"))
            .unwrap()
            .trim(),
        "tiny@1"
    );
    let (loaded, broken) = pargcn::model::Models::with_embedded(Some(&models), &device);
    assert!(broken.is_empty(), "{broken:?}");
    assert_eq!(loaded.select(None).unwrap().info.version, "1");
    // The same run again (bit for bit the same loss) does not beat tiny@1: nothing written.
    train(&run(".runs/b/tiny/2", "tiny/2", "tiny@1")).unwrap();
    assert!(!models.join("tiny/2").exists());
    assert_eq!(
        std::fs::read_to_string(models.join("DEFAULT"))
            .unwrap()
            .trim(),
        "tiny@1"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn resumed_training_equals_an_uninterrupted_run() {
    let _turn = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let root = std::env::temp_dir().join(format!("pargcn-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let straight = root.join("straight/tiny/1");
    let resumed = root.join("resumed/tiny/1");
    let a = train(&tiny_run(&straight, 3, false)).unwrap();
    train(&tiny_run(&resumed, 1, false)).unwrap();
    let b = train(&tiny_run(&resumed, 3, true)).unwrap();
    assert_eq!(a.epochs_done, 3);
    assert_eq!(b.epochs_done, 3);
    assert_eq!(a.curve.len(), 3);
    assert_eq!(b.curve.len(), 3);
    for (x, y) in a.curve.iter().zip(&b.curve) {
        assert_eq!(x.train_loss, y.train_loss, "epoch {}", x.epoch);
        assert_eq!(x.validation_loss, y.validation_loss, "epoch {}", x.epoch);
    }
    // The final networks agree to the bit on a cloud (their records differ only in the
    // parameter ids, which each run draws afresh).
    let (cloud, graph) = small_cloud(21);
    let outputs = |dir: &std::path::Path| {
        let c = pargcn::model::checkpoint::load(&dir.join("epochs/0003"), &Device::flex()).unwrap();
        pargcn::model::network_weights(&c, &cloud, &graph).values
    };
    let (x, y) = (outputs(&straight), outputs(&resumed));
    assert!(x == y, "final weights differ");
    // The best checkpoint loads through the registry's own loader, and the curve exists.
    let checkpoint = pargcn::model::checkpoint::load(&straight, &Device::flex()).unwrap();
    assert_eq!(checkpoint.info.name, "tiny");
    assert_eq!(checkpoint.info.train["epoch"], a.best_epoch);
    let csv = std::fs::read_to_string(straight.join("learning_curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4);
    let png = std::fs::read(straight.join("learning_curve.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // A resume with other settings is refused.
    let mut other = tiny_run(&resumed, 4, true);
    other.run.lr = 1e-2;
    assert!(train(&other).unwrap_err().contains("other settings"));
    let _ = std::fs::remove_dir_all(&root);
}

/// A run on the wide distribution with a case file: it resumes onto the same path, scores the
/// file every epoch (the selection score is the geometric mean of the two PARGCN/LPSP ratios,
/// and picks the best epoch), and records its mixture in model.json and the case in the curve.
#[test]
fn a_mixed_run_scores_its_case_file_and_records_its_mixture() {
    use pargcn::train::SamplingArg::*;
    let _turn = RNG.lock().unwrap_or_else(|e| e.into_inner());
    let root = std::env::temp_dir().join(format!("pargcn-mixed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let case = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/cases/real/shiphull-264.json");
    let mixed = |out: &std::path::Path, epochs: usize, resume: bool| {
        let tiny = tiny_run(out, epochs, resume);
        TrainArgs {
            run: pargcn::train::RunSettings {
                degrees: vec![2, 3],
                interior_max: Some(60),
                radius: 0.3,
                radius_scaled: true,
                noise_max: Some(1e-3),
                exact_share: 0.5,
                sampling: vec![Uniform, Clusters, Stripes, Gradient],
                edge_spread: 1.5,
                holes: 1,
                prior: pargcn::train::PriorArg::Lpsp,
                ..tiny.run.clone()
            },
            valid_cases: vec![case.clone()],
            ..tiny
        }
    };
    let straight = root.join("straight/tiny/1");
    let resumed = root.join("resumed/tiny/1");
    let a = train(&mixed(&straight, 2, false)).unwrap();
    train(&mixed(&resumed, 1, false)).unwrap();
    let b = train(&mixed(&resumed, 2, true)).unwrap();
    assert_eq!(a.run.valid_cases, ["shiphull-264.json"]);
    assert_eq!(a.lpsp_cases.len(), 1);
    for (x, y) in a.curve.iter().zip(&b.curve) {
        assert_eq!(x.train_loss, y.train_loss, "epoch {}", x.epoch);
        assert_eq!(x.valid_cases, y.valid_cases, "epoch {}", x.epoch);
    }
    for r in &a.curve {
        let expected = ((r.validation_loss / a.lpsp_validation[0])
            * (r.valid_cases[0] / a.lpsp_cases[0]))
            .sqrt();
        assert!((r.score - expected).abs() <= 1e-12 * expected, "{r:?}");
    }
    let best = a
        .curve
        .iter()
        .min_by(|x, y| x.score.total_cmp(&y.score))
        .unwrap();
    assert_eq!(a.best_epoch, best.epoch);
    assert_eq!(a.best_score, best.score);
    let csv = std::fs::read_to_string(straight.join("learning_curve.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with(",case:shiphull-264.json,lpsp:shiphull-264.json,score"),
        "{header}"
    );
    assert_eq!(csv.lines().count(), 3);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(straight.join("model.json")).unwrap())
            .unwrap();
    let data = &json["train"]["data"];
    assert_eq!(data["interior_max"], 60);
    assert_eq!(data["radius_rule"], "radius·sqrt(264/m)");
    assert_eq!(
        data["sampling"],
        serde_json::json!(["uniform", "clusters", "stripes", "gradient"])
    );
    assert!(data["mixture"].as_str().unwrap().contains("degrees [2, 3]"));
    assert_eq!(
        data["valid_cases"],
        serde_json::json!(["shiphull-264.json"])
    );
    assert!(
        !std::fs::read_to_string(straight.join("model.json"))
            .unwrap()
            .contains(env!("CARGO_MANIFEST_DIR")),
        "model.json names a path of this machine"
    );
    let _ = std::fs::remove_dir_all(&root);
}

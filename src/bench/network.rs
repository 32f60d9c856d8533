//! `pargcn bench --network`: the PARGCN network's forward pass (inference), forward + backward
//! (what one training step costs, through the surrogate Σ λ·g), and the whole `pargcn`
//! pipeline with an untrained model, with the peak memory of each size.

use super::{median_ms, peak_mib};
use crate::geometry::{Cloud, RadiusGraph};
use crate::model::checkpoint::{Checkpoint, ModelInfo};
use crate::model::{LineGraph, PargcnConfig, edge_features, on_network_threads};
use crate::pipeline::{Method, Options, run_with};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One size's network measurements, milliseconds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NetworkRow {
    pub interior: usize,
    pub edges: usize,
    pub reps: usize,
    /// The frozen CPU forward ([`crate::model::frozen`]): the logits, what `pargcn` runs.
    #[serde(default)]
    pub frozen: f64,
    /// burn's forward (inference device); absent above 20k points.
    pub forward: Option<f64>,
    /// Forward + backward on the autodiff device; absent above 20k points.
    pub forward_backward: Option<f64>,
    /// `pargcn` + post-processing + bicubic Bézier, end to end.
    pub pipeline: f64,
    /// That pipeline's stages (the median run's): network weights, solve, post-processing.
    pub stage_weights: f64,
    pub stage_solve: f64,
    pub stage_post: f64,
    /// Peak resident memory after the frozen forward and the pipeline, before burn's forward.
    pub peak_mib: f64,
}

/// An untrained PARGCN network of `config` on the flex device, as a checkpoint for `pargcn`.
pub(crate) fn untrained(config: &PargcnConfig, radius: f64) -> Checkpoint {
    let device = Device::flex();
    let model = config.init(&device).valid();
    Checkpoint {
        info: ModelInfo {
            parameter_count: model.parameter_count(),
            ..ModelInfo::for_directory(
                std::path::Path::new("bench/0"),
                None,
                None,
                config,
                radius,
                Default::default(),
                crate::model::pargcn::PRIOR_FLOOR,
            )
        },
        model,
        device,
        source: None,
        frozen: Default::default(),
    }
}

fn sync(t: Tensor<1>) -> f32 {
    t.sum().into_scalar::<f32>()
}

/// The `--network` cloud with `interior` interior points, its radius graph and radius.
pub(crate) fn network_cloud(interior: usize) -> Result<(Cloud, RadiusGraph, f64), String> {
    let radius = crate::pipeline::scaled_radius(interior);
    let cloud = super::bench_cloud(2, interior)?;
    let graph = RadiusGraph::build(&cloud, radius).map_err(|e| e.to_string())?;
    Ok((cloud, graph, radius))
}

/// Measures one size in this process: `reps` repetitions up to 1,000 interior points, a
/// quarter of them (at least 2) up to 5,000, one beyond.
pub fn measure_network(interior: usize, reps: usize) -> Result<NetworkRow, String> {
    let (cloud, graph, radius) = network_cloud(interior)?;
    let reps = if interior <= 1_000 {
        reps.max(1)
    } else if interior <= 5_000 {
        (reps / 4).max(2)
    } else {
        1
    };
    let config = PargcnConfig::new();
    let checkpoint = untrained(&config, radius);
    let options = Options {
        method: Method::Pargcn,
        radius,
        closest: false,
        ..Options::default()
    };
    let mut runs: Vec<(f64, [f64; 3])> = (0..reps.min(5))
        .map(|_| {
            let t = Instant::now();
            let stages = run_with(&cloud, &options, Some(&checkpoint))
                .map(|o| [o.timings.weights, o.timings.solve, o.timings.postprocess])
                .unwrap_or([f64::NAN; 3]);
            (t.elapsed().as_secs_f64() * 1e3, stages)
        })
        .collect();
    runs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (pipeline, [stage_weights, stage_solve, stage_post]) = runs[runs.len() / 2];
    let frozen = frozen_ms(&cloud, &graph, &checkpoint, reps, Threads::Network);
    // burn's forward and backward after the peak is read: above 20k points they would set it.
    let peak = peak_mib();
    let forward = (interior <= 20_000)
        .then(|| burn_forward_ms(&cloud, &graph, &checkpoint, reps, Threads::Network));
    let forward_backward = (interior <= 20_000)
        .then(|| forward_backward_ms(&cloud, &graph, &config, reps, Threads::Network));

    Ok(NetworkRow {
        interior,
        edges: graph.edge_count(),
        reps,
        frozen,
        forward,
        forward_backward,
        pipeline,
        stage_weights,
        stage_solve,
        stage_post,
        peak_mib: peak,
    })
}

/// Where the network's work runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Threads {
    /// [`on_network_threads`], as the pipeline runs it.
    Network,
    /// A one-thread pool.
    One,
    /// rayon's global pool, every op split across the cores.
    Global,
}

impl Threads {
    pub(crate) fn run<T: Send>(self, edges: usize, f: impl FnOnce() -> T + Send) -> T {
        match self {
            Threads::Network => on_network_threads(edges, f),
            Threads::One => {
                static ONE: std::sync::OnceLock<Option<rayon::ThreadPool>> =
                    std::sync::OnceLock::new();
                match ONE
                    .get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok())
                {
                    Some(pool) => pool.install(f),
                    None => f(),
                }
            }
            Threads::Global => f(),
        }
    }
}

/// The frozen forward alone, median ms (the edge features and the incidence built once).
pub(crate) fn frozen_ms(
    cloud: &Cloud,
    graph: &RadiusGraph,
    checkpoint: &Checkpoint,
    reps: usize,
    threads: Threads,
) -> f64 {
    let edges = LineGraph::edges_of(cloud, graph);
    let (incidence, _) = crate::model::line_graph::incidence(cloud.len(), &edges);
    let features = crate::model::pargcn::edge_feature_rows(&cloud.points, &edges);
    let model = checkpoint.frozen();
    median_ms(reps, || {
        threads.run(edges.len(), || {
            model.logits(&incidence, features.clone(), &|| false)
        });
    })
}

/// burn's forward on the inference device, median ms.
pub(crate) fn burn_forward_ms(
    cloud: &Cloud,
    graph: &RadiusGraph,
    checkpoint: &Checkpoint,
    reps: usize,
    threads: Threads,
) -> f64 {
    let (model, device) = (&checkpoint.model, &checkpoint.device);
    let lg = LineGraph::of(cloud, graph, device);
    let features = edge_features(&cloud.points, &lg.edges, device);
    median_ms(reps, || {
        threads.run(lg.len(), || sync(model.forward(&lg, features.clone())));
    })
}

/// One training step's forward + backward (through the surrogate Σ λ·g) on a fresh network of
/// `config` on the autodiff device, median ms.
pub(crate) fn forward_backward_ms(
    cloud: &Cloud,
    graph: &RadiusGraph,
    config: &PargcnConfig,
    reps: usize,
    threads: Threads,
) -> f64 {
    let ad = Device::flex().autodiff();
    let trainable = config.init(&ad);
    let lg = LineGraph::of(cloud, graph, &ad);
    let features = edge_features(&cloud.points, &lg.edges, &ad);
    let g: Vec<f32> = (0..lg.len())
        .map(|e| ((e * 7919) % 13) as f32 / 13.0 - 0.5)
        .collect();
    let g = Tensor::<1>::from_data(TensorData::new(g, [lg.len()]), &ad);
    median_ms(reps, || {
        threads.run(lg.len(), || {
            let lambda = trainable.forward(&lg, features.clone());
            let grads = (lambda * g.clone()).sum().backward();
            let w = trainable.mlp_out.weight.val();
            let _ = w.grad(&grads).map(|t| t.sum().into_scalar::<f32>());
        });
    })
}

/// Prints the network table.
pub fn print(rows: &[NetworkRow]) {
    println!(
        "PARGCN network (d = 2, untrained), median ms (synthetic d = 2 cloud, r = 0.2·√(200/n))"
    );
    println!(
        "{:>8} {:>9} {:>6} {:>9} {:>11} {:>15} {:>14} {:>10} {:>10} {:>10} {:>9}",
        "n",
        "edges",
        "reps",
        "frozen",
        "burn fwd",
        "fwd+backward",
        "pargcn e2e",
        "⤷ weights",
        "⤷ solve",
        "⤷ post",
        "peak MiB"
    );
    for r in rows {
        let fb = r
            .forward_backward
            .map_or("-".to_string(), |x| format!("{x:.1}"));
        println!(
            "{:>8} {:>9} {:>6} {:>9.1} {:>11} {:>15} {:>14.1} {:>10.1} {:>10.1} {:>10.1} {:>9.1}",
            r.interior,
            r.edges,
            r.reps,
            r.frozen,
            r.forward.map_or("-".to_string(), |x| format!("{x:.1}")),
            fb,
            r.pipeline,
            r.stage_weights,
            r.stage_solve,
            r.stage_post,
            r.peak_mib
        );
    }
}

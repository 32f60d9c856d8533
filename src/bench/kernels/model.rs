//! `pargcn bench --kernels`' rows for the network's stage (`model/`): the SIMD line-graph
//! kernels against one lane, the frozen forward on both cores against one thread, and its
//! output layer in partial sums against one running sum.

use super::{KernelRow, f32_difference, paired, reps_at};
use crate::bench::median;
use crate::bench::network::{
    Threads, burn_forward_ms, forward_backward_ms, frozen_ms, network_cloud, untrained,
};
use crate::model::line_graph::incidence;
use crate::model::line_graph_ops::LineGraphMap;
use crate::model::{LineGraph, PargcnConfig};

pub(super) fn line_graph_kernels(reps: usize) -> Result<Vec<KernelRow>, String> {
    const WIDTH: usize = 64;
    #[cfg(target_arch = "x86_64")]
    let simd = if pulp::x86::V3::try_new().is_some() {
        "SIMD (AVX2)"
    } else {
        "SIMD (SSE2)"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let simd = "SIMD";
    let mut rows = Vec::new();
    for interior in [200, 2_000] {
        let (cloud, graph, _) = network_cloud(interior)?;
        let edges = LineGraph::edges_of(&cloud, &graph);
        let (incidence, _) = incidence(cloud.len(), &edges);
        let reps = reps_at(interior, reps);
        for map in [
            LineGraphMap::Scatter,
            LineGraphMap::Gather,
            LineGraphMap::PointLaplacian,
        ] {
            let x: Vec<f32> = (0..map.input_rows(&incidence) * WIDTH)
                .map(|i| ((i * 7919) % 251) as f32 / 251.0 - 0.5)
                .collect();
            // Both on one thread: the kernels alone, not the threading.
            let ((chosen_ms, ours), (alternative_ms, theirs)) = paired(
                reps,
                || Threads::One.run(0, || incidence.apply(map, &x, WIDTH, false)),
                || incidence.apply_scalar(map, &x, WIDTH, false),
            );
            rows.push(KernelRow {
                code: "model/line_graph_ops.rs".into(),
                case: format!("{map:?}, {} edges × {WIDTH}, one thread", incidence.edges()),
                chosen: simd.into(),
                chosen_ms,
                alternative: "one lane".into(),
                alternative_ms,
                difference: Some(f32_difference(&ours, &theirs)),
            });
        }
    }
    Ok(rows)
}

pub(super) fn network_threads(reps: usize) -> Result<Vec<KernelRow>, String> {
    let config = PargcnConfig::new();
    let mut rows = Vec::new();
    for interior in [200, 2_000] {
        let (cloud, graph, radius) = network_cloud(interior)?;
        let checkpoint = untrained(&config, radius);
        let reps = reps_at(interior, reps);
        let edges = graph.edge_count();
        // Three alternating rounds, each a median of its own: each timing function sets
        // up its case once, so the alternation is by round rather than by run.
        let per_round = reps.div_ceil(3);
        let row = |what: &str, ms: &dyn Fn(Threads, usize) -> f64| {
            let (mut both, mut one) = (Vec::new(), Vec::new());
            for _ in 0..3 {
                both.push(ms(Threads::Global, per_round));
                one.push(ms(Threads::One, per_round));
            }
            KernelRow {
                code: "model/inference.rs".into(),
                case: format!("{what}, {edges} edges"),
                chosen: "both cores".into(),
                chosen_ms: median(both),
                alternative: "one thread".into(),
                alternative_ms: median(one),
                difference: None,
            }
        };
        rows.push(row("frozen forward", &|t, reps| {
            frozen_ms(&cloud, &graph, &checkpoint, reps, t)
        }));
        rows.push(row("burn forward", &|t, reps| {
            burn_forward_ms(&cloud, &graph, &checkpoint, reps, t)
        }));
        rows.push(row("forward + backward", &|t, reps| {
            forward_backward_ms(&cloud, &graph, &config, reps, t)
        }));
    }
    Ok(rows)
}

/// The output layer of the frozen forward, Σ_j max(z_j + b_j, 0)·w_j an edge, on the hidden
/// layer of the ship hull's size (15.6k edges × 64) and of 2,000 interior points: in
/// [`crate::model::frozen::relu_dot`]'s partial sums against one running sum, the loop it
/// replaced. The answers differ by f32 rounding.
pub(super) fn output_layer(reps: usize) -> Result<Vec<KernelRow>, String> {
    use crate::model::frozen::relu_dot;
    const HIDDEN: usize = 64;
    let bias: Vec<f32> = (0..HIDDEN).map(|j| j as f32 * 0.01 - 0.3).collect();
    let weight: Vec<f32> = (0..HIDDEN).map(|j| (j as f32 * 0.37).sin()).collect();
    let mut rows = Vec::new();
    for edges in [15_571, 82_000] {
        let z: Vec<f32> = (0..edges * HIDDEN)
            .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
            .collect();
        let ((chosen_ms, ours), (alternative_ms, theirs)) = paired(
            reps.max(5),
            || {
                z.chunks(HIDDEN)
                    .map(|row| relu_dot(row, &bias, &weight))
                    .collect::<Vec<f32>>()
            },
            || {
                z.chunks(HIDDEN)
                    .map(|row| {
                        let mut acc = 0f32;
                        for ((&zj, &bj), &wj) in row.iter().zip(&bias).zip(&weight) {
                            acc += (zj + bj).max(0.0) * wj;
                        }
                        acc
                    })
                    .collect::<Vec<f32>>()
            },
        );
        rows.push(KernelRow {
            code: "model/frozen.rs".into(),
            case: format!("output layer, {edges} edges × {HIDDEN}, one thread"),
            chosen: "8 partial sums".into(),
            chosen_ms,
            alternative: "one running sum".into(),
            alternative_ms,
            difference: Some(f32_difference(&ours, &theirs)),
        });
    }
    Ok(rows)
}

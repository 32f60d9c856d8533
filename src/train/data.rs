//! Training data made on the fly (DESIGN §3): each cloud is a pure function of its seed, so a
//! training set is a list of seeds, an epoch is a permutation of it, and nothing is stored.
//! Clouds and their radius graphs are generated on a worker thread while the network trains
//! on the previous batch.
//!
//! Seeds: training cloud t of a run with seed s is `s·2³² + t`, validation cloud v is
//! `s·2³² + 2³¹ + v`, so the two sets never share a cloud (for fewer than 2³¹ clouds each)
//! and the validation set is the same at every epoch.

use crate::error::Result;
use crate::geometry::{Cloud, RadiusGraph};
use crate::model::{LineGraph, Prior, edge_features};
use crate::synth::{Mixture, Rng};
use burn::tensor::{Device, Tensor, TensorData};
use std::ops::Range;

/// The seed of training cloud `t`.
pub fn train_seed(seed: u64, t: usize) -> u64 {
    (seed << 32) + t as u64
}

/// The seed of validation cloud `v`.
pub fn validation_seed(seed: u64, v: usize) -> u64 {
    (seed << 32) + (1 << 31) + v as u64
}

/// The radius of a cloud's radius graph: `base`, or with `scaled` the density-scaled
/// `base·√(264/m)` that the server uses by default (so r = 0.2 at the paper's m = 264).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusRule {
    pub base: f64,
    pub scaled: bool,
}

impl RadiusRule {
    pub fn for_points(&self, m: usize) -> f64 {
        if self.scaled {
            self.base * (264.0 / m.max(1) as f64).sqrt()
        } else {
            self.base
        }
    }
}

/// One cloud with its radius graph.
#[derive(Debug, Clone)]
pub struct Sample {
    pub cloud: Cloud,
    pub graph: RadiusGraph,
    /// The prior's logits on the graph's edges, if the network has one.
    pub prior: Option<Vec<f32>>,
    /// The degree (d, d) of the Bézier fit its loss is measured with: the degree of its
    /// surface for a synthetic cloud.
    pub degree: usize,
}

impl Sample {
    /// Cloud `seed` of `mixture`, its radius graph and the logits of `prior` (with its floor).
    pub fn generate(
        mixture: &Mixture,
        radius: RadiusRule,
        prior: (Prior, f64),
        seed: u64,
    ) -> Result<Sample> {
        let (spec, synthetic) = mixture.cloud(seed);
        Sample::on_cloud(synthetic.to_cloud()?, radius, prior, spec.degree)
    }

    /// `cloud` (a case file's, for one) with its radius graph and prior, scored at `degree`.
    pub fn on_cloud(
        cloud: Cloud,
        radius: RadiusRule,
        prior: (Prior, f64),
        degree: usize,
    ) -> Result<Sample> {
        let graph = RadiusGraph::build(&cloud, radius.for_points(cloud.len()))?;
        graph.check_reachability(&cloud)?;
        let prior = prior.0.logits(&cloud, &graph, prior.1);
        Ok(Sample {
            cloud,
            graph,
            prior,
            degree,
        })
    }
}

/// Several clouds as one disjoint graph: the points of sample s are numbered after those of
/// samples 0..s, and its edges (in its graph's order) occupy `ranges[s]` of the batch's edges.
pub struct Batch {
    pub samples: Vec<Sample>,
    pub points: Vec<[f64; 3]>,
    pub edges: Vec<(u32, u32)>,
    pub ranges: Vec<Range<usize>>,
}

impl Batch {
    pub fn new(samples: Vec<Sample>) -> Batch {
        let mut points = Vec::new();
        let mut edges = Vec::new();
        let mut ranges = Vec::with_capacity(samples.len());
        for s in &samples {
            let offset = points.len() as u32;
            let start = edges.len();
            for (k, &i) in s.cloud.interior.iter().enumerate() {
                edges.extend(
                    s.graph
                        .neighbours(k)
                        .iter()
                        .map(|&j| (i + offset, j + offset)),
                );
            }
            ranges.push(start..edges.len());
            points.extend_from_slice(&s.cloud.points);
        }
        Batch {
            samples,
            points,
            edges,
            ranges,
        }
    }

    /// The batch's line graph, edge features and prior logits on `device`.
    pub fn tensors(&self, device: &Device) -> (LineGraph, Tensor<2>, Option<Tensor<1>>) {
        let features = edge_features(&self.points, &self.edges, device);
        let prior = self
            .samples
            .iter()
            .map(|s| s.prior.as_deref())
            .collect::<Option<Vec<&[f32]>>>()
            .filter(|_| !self.samples.is_empty())
            .map(|parts| {
                let all = parts.concat();
                let e = all.len();
                Tensor::<1>::from_data(TensorData::new(all, [e]), device)
            });
        (
            LineGraph::new(self.points.len(), self.edges.clone(), device),
            features,
            prior,
        )
    }
}

/// A permutation of 0..n for `epoch` (Fisher–Yates on the run's seed and the epoch).
pub fn epoch_order(n: usize, seed: u64, epoch: usize) -> Vec<usize> {
    let mut rng = Rng::new(seed ^ (0x9e37_79b9_7f4a_7c15u64.wrapping_mul(epoch as u64 + 1)));
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    order
}

/// Generates the batches of `seeds` (in order, `batch` clouds each) on a worker thread and
/// hands each to `consume` as soon as it is ready; at most two batches wait in the queue.
/// A cloud that cannot be generated (it never happens with the paper's distribution,
/// but a tiny radius can cut points off) is skipped and counted in the return value.
pub fn for_each_batch<E>(
    mixture: &Mixture,
    radius: RadiusRule,
    prior: (Prior, f64),
    seeds: &[u64],
    batch: usize,
    mut consume: impl FnMut(Batch) -> std::result::Result<(), E>,
) -> std::result::Result<usize, E> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<(Batch, usize)>(2);
    std::thread::scope(|scope| {
        scope.spawn(move || {
            for chunk in seeds.chunks(batch.max(1)) {
                let mut skipped = 0;
                let samples: Vec<Sample> = chunk
                    .iter()
                    .filter_map(|&s| {
                        let r = Sample::generate(mixture, radius, prior, s).ok();
                        skipped += r.is_none() as usize;
                        r
                    })
                    .collect();
                if tx.send((Batch::new(samples), skipped)).is_err() {
                    return;
                }
            }
        });
        let mut skipped = 0;
        for (b, s) in rx {
            skipped += s;
            if !b.samples.is_empty() {
                consume(b)?;
            }
        }
        Ok(skipped)
    })
}

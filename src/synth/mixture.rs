//! A training distribution wider than the paper's (DESIGN §3 draws one degree, one n, one σ,
//! uniform parameters): each cloud's degree, size, noise and [`Layout`] drawn from its seed,
//! so that a network can be trained on clouds like those users send: denser, noisier,
//! unevenly sampled, with holes. A mixture with every range collapsed draws exactly the
//! cloud [`bezier_cloud`] draws for the same seed.
//!
//! The draws of the mixture use their own generator (seeded from the cloud's seed and a
//! constant), so the cloud's own stream, and with it the surface of a seed, is the one the
//! paper's layout would use.

use super::bezier_cloud::{CloudSpec, Density, Layout, SyntheticCloud, bezier_cloud_with};
use super::rng::Rng;

/// The kinds of [`Density`] a mixture draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DensityKind {
    Uniform,
    Clusters,
    Stripes,
    Gradient,
}

impl DensityKind {
    pub const ALL: [DensityKind; 4] = [
        DensityKind::Uniform,
        DensityKind::Clusters,
        DensityKind::Stripes,
        DensityKind::Gradient,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DensityKind::Uniform => "uniform",
            DensityKind::Clusters => "clusters",
            DensityKind::Stripes => "stripes",
            DensityKind::Gradient => "gradient",
        }
    }
}

/// The distribution of training clouds.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixture {
    /// Degrees, drawn uniformly.
    pub degrees: Vec<usize>,
    /// Interior points n, log-uniform in [lo, hi].
    pub interior: [usize; 2],
    /// Noise σ: 0 with probability `exact_share`, else in [lo, hi] (log-uniform when lo > 0,
    /// uniform when lo = 0).
    pub noise: [f64; 2],
    pub exact_share: f64,
    /// Densities, drawn uniformly.
    pub densities: Vec<DensityKind>,
    /// Each edge's point count is ⌈√n⌉·f, f log-uniform in [1/spread, spread] (at least 2).
    pub edge_spread: f64,
    /// Holes per cloud, uniform in 0..=holes: discs centred in [0.2, 0.8]², radius 0.04–0.1.
    pub holes: usize,
}

impl Mixture {
    /// The paper's distribution for one spec: every cloud is `bezier_cloud(spec, seed)`.
    pub fn single(spec: &CloudSpec) -> Mixture {
        Mixture {
            degrees: vec![spec.degree],
            interior: [spec.interior; 2],
            noise: [spec.noise; 2],
            exact_share: 0.0,
            densities: vec![DensityKind::Uniform],
            edge_spread: 1.0,
            holes: 0,
        }
    }

    /// The wide distribution that `pargcn-d2@2` was trained on and that `pargcn eval --wide`
    /// scores, over `degrees`: n log-uniform in [100, 2000], half the clouds exact and half
    /// with σ log-uniform in [1e-4, 1e-2], every density, edge counts ×½..×2, up to 2 holes.
    pub fn wide(degrees: Vec<usize>) -> Mixture {
        Mixture {
            degrees,
            interior: [100, 2000],
            noise: [1e-4, 1e-2],
            exact_share: 0.5,
            densities: DensityKind::ALL.to_vec(),
            edge_spread: 2.0,
            holes: 2,
        }
    }

    /// The spec and layout of cloud `seed`.
    pub fn draw(&self, seed: u64) -> (CloudSpec, Layout) {
        let mut rng = Rng::new(seed ^ 0xa076_1d64_78bd_642f);
        let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
        let log_uniform = |rng: &mut Rng, lo: f64, hi: f64| {
            if hi <= lo {
                lo
            } else {
                (lo.ln() + (hi.ln() - lo.ln()) * rng.uniform()).exp()
            }
        };
        let degree = self.degrees[pick(&mut rng, self.degrees.len())];
        let [n_lo, n_hi] = self.interior;
        let interior = log_uniform(&mut rng, n_lo as f64, n_hi as f64).round() as usize;
        let [s_lo, s_hi] = self.noise;
        let noise = if self.exact_share > 0.0 && rng.uniform() < self.exact_share {
            0.0
        } else if s_lo > 0.0 {
            log_uniform(&mut rng, s_lo, s_hi)
        } else {
            s_lo + (s_hi - s_lo) * rng.uniform()
        };
        let density = match self.densities[pick(&mut rng, self.densities.len())] {
            DensityKind::Uniform => Density::Uniform,
            DensityKind::Clusters => {
                let count = 2 + pick(&mut rng, 5);
                Density::Clusters {
                    centres: (0..count).map(|_| [rng.uniform(), rng.uniform()]).collect(),
                    spread: 0.05 + 0.1 * rng.uniform(),
                }
            }
            DensityKind::Stripes => Density::Stripes {
                angle: std::f64::consts::PI * rng.uniform(),
                count: 6 + pick(&mut rng, 20),
                width: 0.2 + 0.3 * rng.uniform(),
            },
            DensityKind::Gradient => Density::Gradient {
                angle: std::f64::consts::TAU * rng.uniform(),
                ratio: 2.0 + 8.0 * rng.uniform(),
            },
        };
        let edges = (self.edge_spread > 1.0).then(|| {
            let base = (interior as f64).sqrt().ceil();
            let spread = self.edge_spread;
            std::array::from_fn(|_| {
                let f = log_uniform(&mut rng, 1.0 / spread, spread);
                ((base * f).round() as usize).max(2)
            })
        });
        let holes = (0..pick(&mut rng, self.holes + 1))
            .map(|_| {
                let centre = [0.2 + 0.6 * rng.uniform(), 0.2 + 0.6 * rng.uniform()];
                (centre, 0.04 + 0.06 * rng.uniform())
            })
            .collect();
        (
            CloudSpec {
                degree,
                interior,
                noise,
            },
            Layout {
                density,
                edges,
                holes,
            },
        )
    }

    /// Cloud `seed` of the mixture, with its spec.
    pub fn cloud(&self, seed: u64) -> (CloudSpec, SyntheticCloud) {
        let (spec, layout) = self.draw(seed);
        (spec, bezier_cloud_with(&spec, &layout, seed))
    }

    /// One line saying what the mixture draws, for model.json and logs.
    pub fn describe(&self) -> String {
        let kinds: Vec<&str> = self.densities.iter().map(|k| k.name()).collect();
        format!(
            "degrees {:?} uniform; n log-uniform in [{}, {}]; sigma 0 with probability {}, else in [{:e}, {:e}]; densities {} uniform; edge counts ceil(sqrt n)·f, f log-uniform in [1/{s}, {s}]; 0..={} holes",
            self.degrees,
            self.interior[0],
            self.interior[1],
            self.exact_share,
            self.noise[0],
            self.noise[1],
            kinds.join("/"),
            self.holes,
            s = self.edge_spread,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::bezier_cloud;

    fn wide() -> Mixture {
        Mixture::wide(vec![2, 3, 4, 5])
    }

    #[test]
    fn a_collapsed_mixture_draws_the_papers_cloud() {
        let spec = CloudSpec {
            degree: 3,
            interior: 200,
            noise: 1e-3,
        };
        for seed in [1, 7, 99] {
            let (drawn, cloud) = Mixture::single(&spec).cloud(seed);
            assert_eq!(drawn, spec);
            let paper = bezier_cloud(&spec, seed);
            assert_eq!(cloud.points, paper.points);
            assert_eq!(cloud.boundary, paper.boundary);
        }
    }

    #[test]
    fn the_wide_mixture_covers_its_ranges() {
        let m = wide();
        let draws: Vec<(CloudSpec, Layout)> = (0..400).map(|s| m.draw(s)).collect();
        for d in [2, 3, 4, 5] {
            assert!(draws.iter().any(|(s, _)| s.degree == d), "degree {d}");
        }
        assert!(
            draws
                .iter()
                .all(|(s, _)| (100..=2000).contains(&s.interior))
        );
        assert!(draws.iter().any(|(s, _)| s.interior < 200));
        assert!(draws.iter().any(|(s, _)| s.interior > 1000));
        let exact = draws.iter().filter(|(s, _)| s.noise == 0.0).count();
        assert!((140..260).contains(&exact), "{exact} exact of 400");
        assert!(draws.iter().all(|(s, _)| s.noise <= 1e-2));
        for kind in [
            |d: &Density| matches!(d, Density::Uniform),
            |d: &Density| matches!(d, Density::Clusters { .. }),
            |d: &Density| matches!(d, Density::Stripes { .. }),
            |d: &Density| matches!(d, Density::Gradient { .. }),
        ] {
            assert!(draws.iter().any(|(_, l)| kind(&l.density)));
        }
        assert!(draws.iter().any(|(_, l)| l.holes.len() == 2));
        let counts: Vec<usize> = draws
            .iter()
            .flat_map(|(_, l)| l.edges.expect("spread > 1 sets the counts"))
            .collect();
        assert!(counts.iter().min() < counts.iter().max());
    }

    /// The layout is what the cloud gets: no interior parameter in a hole, the boundary
    /// counts as drawn, and a stripe density puts most points in the stripes.
    #[test]
    fn clouds_follow_their_layout() {
        let m = wide();
        for seed in 0..40 {
            let (spec, layout) = m.draw(seed);
            let (_, cloud) = m.cloud(seed);
            let n = spec.interior;
            assert_eq!(cloud.points.len() - cloud.boundary.len(), n);
            let edges: usize = layout.edges.unwrap().iter().sum();
            assert_eq!(cloud.boundary.len(), edges + 4);
            for uv in &cloud.params[..n] {
                for (c, r) in &layout.holes {
                    assert!((uv[0] - c[0]).powi(2) + (uv[1] - c[1]).powi(2) >= r * r);
                }
            }
        }
        let stripes = Density::Stripes {
            angle: 0.3,
            count: 10,
            width: 0.3,
        };
        let layout = Layout {
            density: stripes.clone(),
            edges: None,
            holes: vec![],
        };
        let spec = CloudSpec {
            degree: 2,
            interior: 2000,
            noise: 0.0,
        };
        let cloud = bezier_cloud_with(&spec, &layout, 5);
        let inside = cloud.params[..2000]
            .iter()
            .filter(|&&uv| stripes.at(uv) == 1.0)
            .count();
        // Stripes cover 30 % of the square at ten times the density: 0.3·10 / (0.3·10 + 0.7)
        // = 81 % of the points.
        assert!(
            (1500..1750).contains(&inside),
            "{inside} of 2000 in the stripes"
        );
    }
}

//! The synthetic clouds of DESIGN §3 (paper §3.5): samples of a random Bézier surface with
//! boundary points on the four edges of the parameter square.
//!
//! Control points b_ij = (i/d, j/d, z_ij) (Greville abscissae of the Bézier basis in x and y,
//! z ~ U[0, 1]), a random rotation (axis uniform on the sphere, angle uniform in [0, π]);
//! n interior parameters uniform in (0, 1)²; ⌈√n⌉ sorted uniform parameters on each edge plus
//! the four corners, counter-clockwise from (0, 0): 4⌈√n⌉ + 4 boundary points, 64 for
//! n = 200 (the paper's formula prints 68, which contradicts its own m = 264). The cloud is
//! normalized to the unit cube; optional Gaussian noise N(0, σ²) is then added to every
//! coordinate of every point. Interior points come first, boundary points last.
//!
//! [`bezier_cloud_with`] lays the parameters out otherwise (a [`Layout`]: clusters, scan
//! stripes, a density gradient, other boundary counts, holes), for training on clouds like
//! the ones scanners produce; [`super::mixture`] draws layouts at random.

use super::rng::Rng;
use crate::fit::{KnotVector, Surface, SurfaceKind};
use crate::geometry::{Cloud, Frame};

/// How to draw a cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudSpec {
    /// Bidegree (d, d) of the random surface.
    pub degree: usize,
    /// Number of interior points n.
    pub interior: usize,
    /// Standard deviation σ of the noise added after normalizing (0 for exact clouds).
    pub noise: f64,
}

/// A synthetic cloud with its ground truth.
#[derive(Debug, Clone)]
pub struct SyntheticCloud {
    /// All m points, unit-cube frame (noise included).
    pub points: Vec<[f64; 3]>,
    /// Indices of the boundary points (the last 4⌈√n⌉ + 4 in the paper's layout),
    /// counter-clockwise.
    pub boundary: Vec<usize>,
    /// The true parameters of every point.
    pub params: Vec<[f64; 2]>,
    /// The surface sampled, in the unit-cube frame of the exact points.
    pub surface: Surface,
}

impl SyntheticCloud {
    /// The validated cloud the pipeline runs on (the points are already in the unit cube, so
    /// its frame is the identity up to rounding).
    pub fn to_cloud(&self) -> crate::error::Result<Cloud> {
        Cloud::new(&self.points, &self.boundary, &self.boundary_uv())
    }

    /// The boundary parameters, parallel to `boundary`.
    pub fn boundary_uv(&self) -> Vec<[f64; 2]> {
        self.boundary.iter().map(|&i| self.params[i]).collect()
    }
}

/// Where the parameters of a cloud fall, beyond the paper's uniform draw: a density over the
/// parameter square, the number of boundary points per edge, and holes. The default is the
/// paper's layout, and draws exactly what [`bezier_cloud`] always drew.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Layout {
    pub density: Density,
    /// Points strictly inside each edge (bottom, right, top, left); `None`: ⌈√n⌉ each.
    pub edges: Option<[usize; 4]>,
    /// Discs (centre, radius) of the parameter square where no interior point falls.
    pub holes: Vec<([f64; 2], f64)>,
}

/// A density of interior parameters over (0, 1)², relative to its maximum 1 (the acceptance
/// probability of rejection sampling). Every non-uniform density stays at or above 0.1, so
/// the sampler needs at most about ten draws per point and no region is left empty by it.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Density {
    /// The paper's: uniform.
    #[default]
    Uniform,
    /// Gaussian clusters of standard deviation `spread` around `centres`, over a uniform floor
    /// of 0.15 (hand-held scans dwell on some regions).
    Clusters { centres: Vec<[f64; 2]>, spread: f64 },
    /// `count` stripes across the square at `angle` (radians), each `width` (a share of the
    /// spacing) wide, ten times denser than between them (a line scanner's passes).
    Stripes {
        angle: f64,
        count: usize,
        width: f64,
    },
    /// Density rising linearly from 1 to `ratio` along `angle` (a scanner's falloff with
    /// distance).
    Gradient { angle: f64, ratio: f64 },
}

impl Density {
    /// The relative density at `x` in (0, 1)², in (0, 1].
    pub fn at(&self, x: [f64; 2]) -> f64 {
        match self {
            Density::Uniform => 1.0,
            Density::Clusters { centres, spread } => {
                let near = centres
                    .iter()
                    .map(|c| {
                        let d2 = (x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2);
                        (-d2 / (2.0 * spread * spread)).exp()
                    })
                    .fold(0.0, f64::max);
                0.15 + 0.85 * near
            }
            Density::Stripes {
                angle,
                count,
                width,
            } => {
                // Position across the stripes, scaled so that [0, 1) spans the square's
                // projection on the stripes' normal.
                let (s, c) = angle.sin_cos();
                let across = x[0] * c + x[1] * s;
                let (lo, hi) = (c.min(0.0) + s.min(0.0), c.max(0.0) + s.max(0.0));
                let t = (across - lo) / (hi - lo) * *count as f64;
                if (t.fract() - 0.5).abs() < 0.5 * width {
                    1.0
                } else {
                    0.1
                }
            }
            Density::Gradient { angle, ratio } => {
                let (s, c) = angle.sin_cos();
                let along = x[0] * c + x[1] * s;
                let (lo, hi) = (c.min(0.0) + s.min(0.0), c.max(0.0) + s.max(0.0));
                let t = ((along - lo) / (hi - lo)).clamp(0.0, 1.0);
                (1.0 + (ratio - 1.0) * t) / ratio
            }
        }
    }
}

/// Draws the cloud of `spec` for `seed`, with the paper's layout.
pub fn bezier_cloud(spec: &CloudSpec, seed: u64) -> SyntheticCloud {
    bezier_cloud_with(spec, &Layout::default(), seed)
}

/// Draws the cloud of `spec` for `seed` with its parameters laid out as `layout` says.
pub fn bezier_cloud_with(spec: &CloudSpec, layout: &Layout, seed: u64) -> SyntheticCloud {
    let mut rng = Rng::new(seed);
    let d = spec.degree;
    let mut control = Vec::with_capacity((d + 1) * (d + 1));
    for j in 0..=d {
        for i in 0..=d {
            control.push([i as f64 / d as f64, j as f64 / d as f64, rng.uniform()]);
        }
    }
    let rotation = random_rotation(&mut rng);
    let control: Vec<[f64; 3]> = control.iter().map(|&c| apply(&rotation, c)).collect();
    let surface = Surface {
        kind: SurfaceKind::Bezier,
        u: KnotVector::bezier(d),
        v: KnotVector::bezier(d),
        control,
    };

    let mut params: Vec<[f64; 2]> = (0..spec.interior)
        .map(|_| interior_parameter(layout, &mut rng))
        .collect();
    let per_edge = (spec.interior as f64).sqrt().ceil() as usize;
    let counts = layout.edges.unwrap_or([per_edge; 4]);
    let edge = |rng: &mut Rng, count: usize| {
        let mut t: Vec<f64> = (0..count).map(|_| rng.uniform_open()).collect();
        t.sort_by(f64::total_cmp);
        t
    };
    let (bottom, right, top, left) = (
        edge(&mut rng, counts[0]),
        edge(&mut rng, counts[1]),
        edge(&mut rng, counts[2]),
        edge(&mut rng, counts[3]),
    );
    let first_boundary = params.len();
    params.push([0.0, 0.0]);
    params.extend(bottom.iter().map(|&t| [t, 0.0]));
    params.push([1.0, 0.0]);
    params.extend(right.iter().map(|&t| [1.0, t]));
    params.push([1.0, 1.0]);
    params.extend(top.iter().rev().map(|&t| [t, 1.0]));
    params.push([0.0, 1.0]);
    params.extend(left.iter().rev().map(|&t| [0.0, t]));

    let raw: Vec<[f64; 3]> = params.iter().map(|&uv| surface.eval(uv)).collect();
    let frame = Frame::of(&raw);
    let mut points: Vec<[f64; 3]> = raw.iter().map(|&p| frame.to_unit(p)).collect();
    let surface = surface.map_control(|c| frame.to_unit(c));
    if spec.noise > 0.0 {
        for p in points.iter_mut() {
            for c in p.iter_mut() {
                *c += spec.noise * rng.normal();
            }
        }
    }
    SyntheticCloud {
        points,
        boundary: (first_boundary..params.len()).collect(),
        params,
        surface,
    }
}

/// One interior parameter by rejection from `layout`'s density outside its holes. The
/// paper's layout takes exactly two draws, as it always has (the seeds name the same clouds).
/// After 10,000 rejections in a row (a layout whose holes cover the square) the point is
/// taken uniformly, so that drawing always ends.
fn interior_parameter(layout: &Layout, rng: &mut Rng) -> [f64; 2] {
    if layout.density == Density::Uniform && layout.holes.is_empty() {
        return [rng.uniform_open(), rng.uniform_open()];
    }
    for _ in 0..10_000 {
        let x = [rng.uniform_open(), rng.uniform_open()];
        let in_hole = layout
            .holes
            .iter()
            .any(|(c, r)| (x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) < r * r);
        if in_hole {
            continue;
        }
        if layout.density == Density::Uniform || rng.uniform() < layout.density.at(x) {
            return x;
        }
    }
    [rng.uniform_open(), rng.uniform_open()]
}

/// A rotation matrix about an axis uniform on the sphere by an angle uniform in [0, π].
fn random_rotation(rng: &mut Rng) -> [[f64; 3]; 3] {
    let z = 2.0 * rng.uniform() - 1.0;
    let phi = std::f64::consts::TAU * rng.uniform();
    let r = (1.0 - z * z).max(0.0).sqrt();
    let axis = [r * phi.cos(), r * phi.sin(), z];
    let angle = std::f64::consts::PI * rng.uniform();
    let (s, c) = angle.sin_cos();
    let [x, y, z] = axis;
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

fn apply(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2])
}

#[cfg(test)]
mod tests {
    use super::{CloudSpec, bezier_cloud};

    /// FNV-1a over the bits of every coordinate, parameter and boundary index.
    fn digest(cloud: &super::SyntheticCloud) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |x: u64| {
            for b in x.to_le_bytes() {
                h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        cloud.points.iter().flatten().for_each(|x| eat(x.to_bits()));
        cloud.params.iter().flatten().for_each(|x| eat(x.to_bits()));
        cloud.boundary.iter().for_each(|&i| eat(i as u64));
        h
    }

    /// A seed names the same cloud forever: the exact and the noisy cloud of seed 7 (the
    /// README's example and many tests), bit for bit. A change here is a change of every
    /// synthetic data set and of every figure measured on one.
    #[test]
    fn seed_seven_names_the_same_clouds() {
        let exact = bezier_cloud(
            &CloudSpec {
                degree: 2,
                interior: 200,
                noise: 0.0,
            },
            7,
        );
        let noisy = bezier_cloud(
            &CloudSpec {
                degree: 5,
                interior: 200,
                noise: 1e-2,
            },
            7,
        );
        assert_eq!((exact.points.len(), noisy.points.len()), (264, 264));
        assert_eq!(
            [digest(&exact), digest(&noisy)],
            [6_684_999_205_221_085_606, 10_105_525_816_999_687_041]
        );
    }
}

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
    /// Indices of the boundary points (the last 4⌈√n⌉ + 4), counter-clockwise.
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

/// Draws the cloud of `spec` for `seed`.
pub fn bezier_cloud(spec: &CloudSpec, seed: u64) -> SyntheticCloud {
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
        .map(|_| [rng.uniform_open(), rng.uniform_open()])
        .collect();
    let per_edge = (spec.interior as f64).sqrt().ceil() as usize;
    let edge = |rng: &mut Rng| {
        let mut t: Vec<f64> = (0..per_edge).map(|_| rng.uniform_open()).collect();
        t.sort_by(f64::total_cmp);
        t
    };
    let (bottom, right, top, left) = (
        edge(&mut rng),
        edge(&mut rng),
        edge(&mut rng),
        edge(&mut rng),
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

//! The least-squares plane of a small point set, for the local projection of LPSP
//! (Floater & Reimers 2001, §4): the plane through the centroid whose normal is the
//! eigenvector of the smallest eigenvalue of the 3×3 covariance matrix.

/// An orthonormal frame (e1, e2, normal) with the plane through `origin`.
#[derive(Debug, Clone, Copy)]
pub struct Plane {
    pub origin: [f64; 3],
    pub e1: [f64; 3],
    pub e2: [f64; 3],
    pub normal: [f64; 3],
}

impl Plane {
    /// The least-squares plane of `points` (at least one point; with fewer than three, or
    /// collinear points, some plane through them).
    pub fn fit(points: impl Iterator<Item = [f64; 3]> + Clone) -> Plane {
        // One pass over the points, relative to the first (so that the sums do not cancel
        // for a small neighbourhood far from the origin): their sum and the six distinct
        // sums of products, the covariance then Σ d dᵀ − n d̄ d̄ᵀ. Two passes (centroid, then
        // covariance) read the neighbourhood twice, for 3 % of the m = 264 call.
        let mut points = points.peekable();
        let first = points.peek().copied().unwrap_or([0.0; 3]);
        let (mut sum, mut products, mut count) = ([0.0; 3], [0.0; 6], 0.0f64);
        for p in points {
            let d = [p[0] - first[0], p[1] - first[1], p[2] - first[2]];
            for a in 0..3 {
                sum[a] += d[a];
            }
            products[0] += d[0] * d[0];
            products[1] += d[0] * d[1];
            products[2] += d[0] * d[2];
            products[3] += d[1] * d[1];
            products[4] += d[1] * d[2];
            products[5] += d[2] * d[2];
            count += 1.0;
        }
        let mean = sum.map(|x| x / count.max(1.0));
        let c = [first[0] + mean[0], first[1] + mean[1], first[2] + mean[2]];
        let entry = |k: usize, a: usize, b: usize| products[k] - sum[a] * mean[b];
        let (xy, xz, yz) = (entry(1, 0, 1), entry(2, 0, 2), entry(4, 1, 2));
        let cov = [
            [entry(0, 0, 0), xy, xz],
            [xy, entry(3, 1, 1), yz],
            [xz, yz, entry(5, 2, 2)],
        ];
        let normal = smallest_eigenvector(cov);
        let (e1, e2) = complete_basis(normal);
        Plane {
            origin: c,
            e1,
            e2,
            normal,
        }
    }

    /// Coordinates of `p` in the plane's (e1, e2) frame, relative to `origin`.
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        let d = [
            p[0] - self.origin[0],
            p[1] - self.origin[1],
            p[2] - self.origin[2],
        ];
        [dot(d, self.e1), dot(d, self.e2)]
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Two unit vectors completing the unit vector `n` to a right-handed orthonormal frame.
fn complete_basis(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    // Cross with the axis least aligned with n, so the result is well conditioned.
    let axis = if n[0].abs() <= n[1].abs() && n[0].abs() <= n[2].abs() {
        [1.0, 0.0, 0.0]
    } else if n[1].abs() <= n[2].abs() {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    };
    let e1 = normalize(cross(n, axis));
    let e2 = cross(n, e1);
    (e1, e2)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        a.map(|x| x / l)
    } else {
        [1.0, 0.0, 0.0]
    }
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix: the eigenvalue
/// in closed form (Smith 1961), the vector as the best-conditioned cross product of two rows
/// of A − λI. Where that is ill-conditioned (a repeated smallest eigenvalue: collinear or
/// coincident points), cyclic Jacobi decides.
fn smallest_eigenvector(a: [[f64; 3]; 3]) -> [f64; 3] {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p > 0.0 {
        let b = |i: usize, j: usize| (a[i][j] - if i == j { q } else { 0.0 }) / p;
        let det = b(0, 0) * (b(1, 1) * b(2, 2) - b(1, 2) * b(2, 1))
            - b(0, 1) * (b(1, 0) * b(2, 2) - b(1, 2) * b(2, 0))
            + b(0, 2) * (b(1, 0) * b(2, 1) - b(1, 1) * b(2, 0));
        let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
        let smallest = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let largest = q + 2.0 * p * phi.cos();
        let r: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| a[i][j] - if i == j { smallest } else { 0.0 })
        });
        let candidates = [cross(r[0], r[1]), cross(r[0], r[2]), cross(r[1], r[2])];
        let best = candidates
            .iter()
            .copied()
            .max_by(|x, y| dot(*x, *x).total_cmp(&dot(*y, *y)))
            .unwrap_or([0.0; 3]);
        let scale = (largest - smallest).abs();
        // A well-separated smallest eigenvalue gives a cross product of size ~ (λ1 − λ3)².
        if dot(best, best).sqrt() > 1e-6 * scale * scale && scale > 0.0 {
            return normalize(best);
        }
    }
    let (values, vectors) = symmetric_eigen3(a);
    let k = (0..3)
        .min_by(|&x, &y| values[x].total_cmp(&values[y]))
        .unwrap_or(2);
    [vectors[0][k], vectors[1][k], vectors[2][k]]
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations: eigenvalues,
/// and eigenvectors as the columns of the returned matrix. Converges quadratically; ten
/// sweeps reach rounding level for any input.
fn symmetric_eigen3(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..10 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        let diag = a[0][0] * a[0][0] + a[1][1] * a[1][1] + a[2][2] * a[2][2];
        if off <= 1e-30 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2]], v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_agrees_with_jacobi() {
        let mut rng = crate::synth::Rng::new(5);
        for _ in 0..200 {
            let pts: Vec<[f64; 3]> = (0..12)
                .map(|_| [rng.uniform(), rng.uniform(), 0.2 * rng.uniform()])
                .collect();
            let mut cov = [[0.0; 3]; 3];
            for p in &pts {
                for a in 0..3 {
                    for b in 0..3 {
                        cov[a][b] += (p[a] - 0.5) * (p[b] - 0.5);
                    }
                }
            }
            let n = smallest_eigenvector(cov);
            let (values, vectors) = symmetric_eigen3(cov);
            let k = (0..3)
                .min_by(|&x, &y| values[x].total_cmp(&values[y]))
                .unwrap();
            let j = [vectors[0][k], vectors[1][k], vectors[2][k]];
            assert!((dot(n, j).abs() - 1.0).abs() < 1e-9, "{n:?} {j:?}");
        }
    }

    /// A tilted planar set, near the origin and as a millimetre patch a kilometre away (a
    /// scan in site coordinates), whose sums of products must not cancel: the normal, the
    /// frame and the centroid.
    #[test]
    fn normal_of_a_tilted_planar_set_is_found() {
        let n = normalize([1.0, 2.0, 3.0]);
        let (e1, e2) = complete_basis(n);
        for (offset, size, tolerance) in [(0.5, 1.0, 1e-12), (1.0e3, 1.0e-3, 1e-9)] {
            let pts: Vec<[f64; 3]> = (0..20)
                .map(|k| {
                    let (s, t) = ((k as f64 * 0.37).sin(), (k as f64 * 0.91).cos());
                    std::array::from_fn(|a| offset + size * (s * e1[a] + t * e2[a]))
                })
                .collect();
            let plane = Plane::fit(pts.iter().copied());
            assert!(
                (dot(plane.normal, n).abs() - 1.0).abs() < tolerance,
                "{offset}"
            );
            assert!(dot(plane.e1, plane.normal).abs() < 1e-12);
            assert!(dot(plane.e2, plane.normal).abs() < 1e-12);
            for a in 0..3 {
                let mean = pts.iter().map(|p| p[a]).sum::<f64>() / pts.len() as f64;
                assert!(
                    (plane.origin[a] - mean).abs() < 1e-12 * offset.max(1.0),
                    "{offset}"
                );
            }
        }
    }
}

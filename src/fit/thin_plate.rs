//! The thin-plate energy E(S) = ∫∫_{[0,1]²} S_uu² + 2 S_uv² + S_vv² du dv of a tensor-product
//! B-spline as a quadratic form cᵀ E c in its control points (DESIGN §1.6).
//!
//! With 1D Gram matrices G_k[a, a'] = ∫ N_a^(k) N_a'^(k) (k-th derivatives),
//! E = G2_u ⊗ G0_v + 2 G1_u ⊗ G1_v + G0_u ⊗ G2_v; each G_k is integrated exactly by
//! Gauss–Legendre quadrature with degree + 1 nodes per knot interval.

use super::basis::{KnotVector, MAX_DERIVATIVE};
use faer::Mat;

/// [G0, G1, G2] for one direction, each len × len.
fn gram_matrices(kv: &KnotVector) -> [Mat<f64>; 3] {
    let n = kv.len();
    let p = kv.degree;
    let (nodes, weights) = gauss_legendre(p + 1);
    let mut g = [
        Mat::<f64>::zeros(n, n),
        Mat::<f64>::zeros(n, n),
        Mat::<f64>::zeros(n, n),
    ];
    let mut d = [[0.0; 16]; MAX_DERIVATIVE + 1];
    for s in p..n {
        let (a, b) = (kv.knots[s], kv.knots[s + 1]);
        if b <= a {
            continue;
        }
        for (x, w) in nodes.iter().zip(&weights) {
            let t = a + (b - a) * (x + 1.0) / 2.0;
            let w = w * (b - a) / 2.0;
            let first = kv.derivatives(t, 2, &mut d);
            for (k, gk) in g.iter_mut().enumerate() {
                for r in 0..=p {
                    for q in 0..=p {
                        gk[(first + r, first + q)] += w * d[k][r] * d[k][q];
                    }
                }
            }
        }
    }
    g
}

/// λE: the fit's smoothing term, as the least-squares fit and the Gauss–Newton step of
/// correction both add it to their normal matrices.
pub fn smoothing_matrix(u: &KnotVector, v: &KnotVector, smoothing: f64) -> Mat<f64> {
    let e = thin_plate_matrix(u, v);
    Mat::from_fn(e.nrows(), e.ncols(), |i, j| smoothing * e[(i, j)])
}

/// The K × K matrix E (K = nu · nv, index a + b · nu).
pub fn thin_plate_matrix(u: &KnotVector, v: &KnotVector) -> Mat<f64> {
    let [u0, u1, u2] = gram_matrices(u);
    let [v0, v1, v2] = gram_matrices(v);
    let (nu, nv) = (u.len(), v.len());
    Mat::from_fn(nu * nv, nu * nv, |i, j| {
        let (a, b) = (i % nu, i / nu);
        let (a2, b2) = (j % nu, j / nu);
        u2[(a, a2)] * v0[(b, b2)] + 2.0 * u1[(a, a2)] * v1[(b, b2)] + u0[(a, a2)] * v2[(b, b2)]
    })
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut nodes = vec![0.0; n];
    let mut weights = vec![0.0; n];
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            // Legendre recurrence: after the loop p1 = P_n(x), p0 = P_{n-1}(x).
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        nodes[i] = x;
        weights[i] = 2.0 / ((1.0 - x * x) * dp * dp);
    }
    (nodes, weights)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quadrature_integrates_polynomials_exactly() {
        let (x, w) = gauss_legendre(4);
        let integral: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(6)).sum();
        assert!((integral - 2.0 / 7.0).abs() < 1e-14);
    }

    #[test]
    fn energy_of_known_functions() {
        // Control points from Greville abscissae (linear precision) and blossoms (quadratic
        // precision) represent z = f(u, v) exactly; E(u + 2v) = 0, E(uv) = 2·∫∫1 = 2.
        let (u, v) = (KnotVector::uniform(3, 2), KnotVector::uniform(3, 2));
        let e = thin_plate_matrix(&u, &v);
        let (nu, nv) = (u.len(), v.len());
        let greville = |kv: &KnotVector, a: usize| {
            (1..=kv.degree).map(|k| kv.knots[a + k]).sum::<f64>() / kv.degree as f64
        };
        let quadratic_form = |c: &[f64]| {
            let mut energy = 0.0;
            for i in 0..nu * nv {
                for j in 0..nu * nv {
                    energy += c[i] * e[(i, j)] * c[j];
                }
            }
            energy
        };
        let affine: Vec<f64> = (0..nu * nv)
            .map(|i| greville(&u, i % nu) + 2.0 * greville(&v, i / nu))
            .collect();
        assert!(quadratic_form(&affine).abs() < 1e-12);
        let twist: Vec<f64> = (0..nu * nv)
            .map(|i| greville(&u, i % nu) * greville(&v, i / nu))
            .collect();
        assert!((quadratic_form(&twist) - 2.0).abs() < 1e-12);
        // u²: control points are the blossom values g_a^(2) = mean of knot pairs; S_uu = 2,
        // energy = ∫∫ 4 = 4.
        let blossom = |a: usize| {
            let t = &u.knots[a + 1..a + 4];
            (t[0] * t[1] + t[0] * t[2] + t[1] * t[2]) / 3.0
        };
        let c: Vec<f64> = (0..nu * nv).map(|i| blossom(i % nu)).collect();
        let energy = quadratic_form(&c);
        assert!((energy - 4.0).abs() < 1e-10, "{energy}");
    }
}

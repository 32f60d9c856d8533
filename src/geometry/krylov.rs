//! The Krylov iteration of the solves that do not factor ([`super::solve`]): BiCGSTAB, plain
//! or right-preconditioned by ILU(0) ([`super::ilu`]) or the multigrid ([`super::amg`]), and
//! what it needs of a preconditioner.

use crate::error::{Error, Result};

/// What a preconditioned Krylov solve needs of its preconditioner: its numbering of the
/// unknowns, M in that numbering, and z ≈ M⁻¹ r.
pub(super) trait Preconditioner {
    /// The interior slot of each of the preconditioner's rows.
    fn order(&self) -> &[u32];
    fn apply(&self, x: &[f64], y: &mut [f64]);
    fn precondition(&self, r: &[f64], z: &mut [f64]);
}

macro_rules! preconditioner {
    ($t:ty) => {
        impl Preconditioner for $t {
            fn order(&self) -> &[u32] {
                <$t>::order(self)
            }
            fn apply(&self, x: &[f64], y: &mut [f64]) {
                <$t>::apply(self, x, y)
            }
            fn precondition(&self, r: &[f64], z: &mut [f64]) {
                <$t>::precondition(self, r, z)
            }
        }
    };
}
preconditioner!(super::ilu::Ilu0);
preconditioner!(super::amg::Amg);

/// BiCGSTAB for A x = b with A given as `apply(x, y)`: y = A x, right-preconditioned by
/// `precondition(r, z)`: z ≈ A⁻¹ r (a copy for none). Stops at ‖r‖ ≤ tol·‖b‖; restarts from
/// the current iterate on breakdown, at most five times.
pub(super) fn bicgstab(
    apply: &dyn Fn(&[f64], &mut [f64]),
    precondition: &dyn Fn(&[f64], &mut [f64]),
    b: &[f64],
    mut x: Vec<f64>,
    tol: f64,
    max_iters: usize,
) -> Result<Vec<f64>> {
    let n = b.len();
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(p, q)| p * q).sum::<f64>();
    let bnorm = dot(b, b).sqrt();
    if bnorm == 0.0 {
        return Ok(vec![0.0; n]);
    }
    let mut r = vec![0.0; n];
    let mut v = vec![0.0; n];
    let mut p = vec![0.0; n];
    let mut s = vec![0.0; n];
    let mut t = vec![0.0; n];
    let mut p_hat = vec![0.0; n];
    let mut s_hat = vec![0.0; n];
    let mut iters = 0;
    let mut restarts = 0;

    'restart: loop {
        apply(&x, &mut r);
        for k in 0..n {
            r[k] = b[k] - r[k];
        }
        let r_hat = r.clone();
        let (mut rho, mut alpha, mut omega) = (1.0, 1.0, 1.0);
        v.iter_mut().for_each(|e| *e = 0.0);
        p.iter_mut().for_each(|e| *e = 0.0);
        loop {
            if dot(&r, &r).sqrt() <= tol * bnorm {
                return Ok(x);
            }
            if iters >= max_iters {
                return Err(Error::SolveFailed {
                    reason: format!("BiCGSTAB did not converge in {max_iters} iterations"),
                });
            }
            iters += 1;
            let rho_new = dot(&r_hat, &r);
            if rho_new.abs() < 1e-300 || omega == 0.0 {
                restarts += 1;
                if restarts > 5 {
                    return Err(Error::SolveFailed {
                        reason: "BiCGSTAB broke down".into(),
                    });
                }
                continue 'restart;
            }
            let beta = (rho_new / rho) * (alpha / omega);
            rho = rho_new;
            for k in 0..n {
                p[k] = r[k] + beta * (p[k] - omega * v[k]);
            }
            precondition(&p, &mut p_hat);
            apply(&p_hat, &mut v);
            alpha = rho / dot(&r_hat, &v);
            for k in 0..n {
                s[k] = r[k] - alpha * v[k];
            }
            if dot(&s, &s).sqrt() <= tol * bnorm {
                for k in 0..n {
                    x[k] += alpha * p_hat[k];
                }
                return Ok(x);
            }
            precondition(&s, &mut s_hat);
            apply(&s_hat, &mut t);
            let tt = dot(&t, &t);
            omega = if tt > 0.0 { dot(&t, &s) / tt } else { 0.0 };
            for k in 0..n {
                x[k] += alpha * p_hat[k] + omega * s_hat[k];
                r[k] = s[k] - omega * t[k];
            }
        }
    }
}

//! The training loss (DESIGN §3) and its exact gradient with respect to the weights λ, in f64
//! and outside burn: the Bézier least-squares MSE at the parameters that λ gives.
//!
//! With U the parameters from (I − Λ_II) U_I = Λ_IB U_B and L(U) = (1/3m) Σ_k ‖S(u_k) − p_k‖²
//! for the least-squares surface S of the fixed bidegree:
//!
//! - through the fit: at the optimum the control points' own derivative vanishes (the
//!   residual is orthogonal to the basis columns), so ∂L/∂u_k = (2/3m) r_kᵀ ∂S/∂u (u_k) with the
//!   control points held fixed — the Bernstein derivatives at u_k times the residual;
//! - through the solve (adjoint method): with M = I − Λ_II and w = M⁻ᵀ ∂L/∂U_I from the same
//!   LU that gave U_I, ∂L/∂λ_ij = w_i · u_j, for interior and boundary j alike.
//!
//! One linear solve and one transposed solve per cloud; a test checks it against central
//! finite differences.

use crate::error::Result;
use crate::fit::{FitSpec, fit};
use crate::geometry::{Cloud, ParameterSystem, RadiusGraph, Weights, assemble_params};
use faer::Mat;

/// The loss at λ and its gradient.
#[derive(Debug, Clone)]
pub struct LossGradient {
    /// L = (1/3m) Σ_k ‖S(u_k) − p_k‖².
    pub loss: f64,
    /// ∂L/∂λ_e for every edge e of the graph, in the graph's edge order.
    pub gradient: Vec<f64>,
}

/// The loss of the parameters that `lambda` (one weight per edge of `graph`) gives, fitted by
/// a Bézier surface of bidegree (`degree`, `degree`).
pub fn loss(cloud: &Cloud, graph: &RadiusGraph, lambda: &[f64], degree: usize) -> Result<f64> {
    let weights = Weights::on_graph(graph, lambda.to_vec());
    let params = crate::geometry::solve_params(cloud, &weights, crate::geometry::Solver::Lu)?;
    let surface = fit(&cloud.points, &params, &bezier(degree))?;
    Ok(surface.errors(&cloud.points, &params).0)
}

/// [`loss`] with its gradient with respect to every λ_e (module docs).
pub fn loss_and_gradient(
    cloud: &Cloud,
    graph: &RadiusGraph,
    lambda: &[f64],
    degree: usize,
) -> Result<LossGradient> {
    let weights = Weights::on_graph(graph, lambda.to_vec());
    let system = ParameterSystem::new(cloud, &weights);
    let lu = system.factor(&weights)?;
    let x = lu.solve(&system.rhs(cloud, &weights));
    let interior: Vec<[f64; 2]> = (0..system.unknowns())
        .map(|k| [x[(k, 0)], x[(k, 1)]])
        .collect();
    let params = assemble_params(cloud, &interior);
    let surface = fit(&cloud.points, &params, &bezier(degree))?;

    let m = cloud.len();
    let scale = 2.0 / (3.0 * m as f64);
    let mut sum = 0.0;
    for (p, &uv) in cloud.points.iter().zip(&params) {
        let s = surface.eval(uv);
        sum += (0..3).map(|c| (s[c] - p[c]).powi(2)).sum::<f64>();
    }
    let loss = sum / (3.0 * m as f64);

    let dl_du = Mat::<f64>::from_fn(system.unknowns(), 2, |k, c| {
        let i = cloud.interior[k] as usize;
        let jet = surface.jet(params[i]);
        let d = if c == 0 { jet.su } else { jet.sv };
        let p = cloud.points[i];
        scale * (0..3).map(|x| (jet.s[x] - p[x]) * d[x]).sum::<f64>()
    });
    let w = lu.solve_transpose(&dl_du);
    let mut gradient = Vec::with_capacity(graph.edge_count());
    for k in 0..system.unknowns() {
        let (wu, wv) = (w[(k, 0)], w[(k, 1)]);
        gradient.extend(graph.neighbours(k).iter().map(|&j| {
            let u = params[j as usize];
            wu * u[0] + wv * u[1]
        }));
    }
    Ok(LossGradient { loss, gradient })
}

fn bezier(degree: usize) -> FitSpec {
    FitSpec::Bezier {
        degree: [degree, degree],
    }
}

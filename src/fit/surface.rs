//! A tensor-product B-spline surface S(u, v) = Σ_a Σ_b c_ab N_a(u) M_b(v) on [0, 1]², of which a
//! Bézier surface is the one-interval case, and the error measures of DESIGN §1.6.

use super::basis::{KnotVector, MAX_DERIVATIVE};

/// Whether the surface was fitted as a Bézier patch or a B-spline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceKind {
    Bezier,
    BSpline,
}

/// A tensor-product surface; `control[a + b * nu]` is c_ab (row-major, u fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    pub kind: SurfaceKind,
    pub u: KnotVector,
    pub v: KnotVector,
    pub control: Vec<[f64; 3]>,
}

/// S and its partial derivatives at one parameter (for projection and penalties).
#[derive(Debug, Clone, Copy, Default)]
pub struct SurfaceJet {
    pub s: [f64; 3],
    pub su: [f64; 3],
    pub sv: [f64; 3],
    pub suu: [f64; 3],
    pub suv: [f64; 3],
    pub svv: [f64; 3],
}

impl SurfaceJet {
    /// The normal Su × Sv, not normalized (zero where the surface is degenerate).
    pub fn normal(&self) -> [f64; 3] {
        let (su, sv) = (self.su, self.sv);
        [
            su[1] * sv[2] - su[2] * sv[1],
            su[2] * sv[0] - su[0] * sv[2],
            su[0] * sv[1] - su[1] * sv[0],
        ]
    }
}

/// What projection needs of a surface: S and its jet. [`Surface`] evaluates its B-form,
/// [`super::ppform::PpForm`] the same surface as polynomials per knot span.
pub trait Evaluate: Sync {
    fn eval(&self, uv: [f64; 2]) -> [f64; 3];
    fn jet(&self, uv: [f64; 2]) -> SurfaceJet;
}

impl Evaluate for Surface {
    fn eval(&self, uv: [f64; 2]) -> [f64; 3] {
        Surface::eval(self, uv)
    }

    fn jet(&self, uv: [f64; 2]) -> SurfaceJet {
        Surface::jet(self, uv)
    }
}

impl Surface {
    /// The surface on the (resolution + 1)² grid of parameters (i/r, j/r), u fastest, each
    /// point with its parameters: what meshes and viewers draw.
    pub fn sample_grid(&self, resolution: usize) -> Vec<([f64; 2], [f64; 3])> {
        let r = resolution.max(1);
        let mut out = Vec::with_capacity((r + 1) * (r + 1));
        for j in 0..=r {
            for i in 0..=r {
                let uv = [i as f64 / r as f64, j as f64 / r as f64];
                out.push((uv, self.eval(uv)));
            }
        }
        out
    }

    /// The distance from `p` to S(uv), signed: positive when p lies on the side the normal
    /// Su × Sv points to. Where the normal vanishes (a degenerate corner) the sign is +.
    pub fn signed_distance(&self, p: [f64; 3], uv: [f64; 2]) -> f64 {
        let j = self.jet(uv);
        let d = [p[0] - j.s[0], p[1] - j.s[1], p[2] - j.s[2]];
        let n = j.normal();
        let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if d[0] * n[0] + d[1] * n[1] + d[2] * n[2] < 0.0 {
            -length
        } else {
            length
        }
    }

    /// S(u, v).
    pub fn eval(&self, uv: [f64; 2]) -> [f64; 3] {
        // The bicubic with its degrees constant, so the sums unroll (same arithmetic).
        if (self.u.degree, self.v.degree) == (3, 3) {
            self.eval_of(3, 3, uv)
        } else {
            self.eval_of(self.u.degree, self.v.degree, uv)
        }
    }

    /// [`Surface::eval`] for degrees (pu, pv) = the knots' degrees.
    #[inline(always)]
    fn eval_of(&self, pu: usize, pv: usize, uv: [f64; 2]) -> [f64; 3] {
        let (mut bu, mut bv) = ([0.0; 16], [0.0; 16]);
        let fu = self.u.values(uv[0], &mut bu);
        let fv = self.v.values(uv[1], &mut bv);
        let nu = self.u.len();
        let mut s = [0.0; 3];
        for (b, &wv) in bv[..=pv].iter().enumerate() {
            for (a, &wu) in bu[..=pu].iter().enumerate() {
                let c = self.control[(fu + a) + (fv + b) * nu];
                let w = wu * wv;
                s[0] += w * c[0];
                s[1] += w * c[1];
                s[2] += w * c[2];
            }
        }
        s
    }

    /// S with its first and second partial derivatives at (u, v).
    pub fn jet(&self, uv: [f64; 2]) -> SurfaceJet {
        if (self.u.degree, self.v.degree) == (3, 3) {
            self.jet_of(3, 3, uv)
        } else {
            self.jet_of(self.u.degree, self.v.degree, uv)
        }
    }

    /// [`Surface::jet`] for degrees (pu, pv) = the knots' degrees.
    #[inline(always)]
    fn jet_of(&self, pu: usize, pv: usize, uv: [f64; 2]) -> SurfaceJet {
        let mut du = [[0.0; 16]; MAX_DERIVATIVE + 1];
        let mut dv = [[0.0; 16]; MAX_DERIVATIVE + 1];
        let fu = self.u.derivatives(uv[0], 2, &mut du);
        let fv = self.v.derivatives(uv[1], 2, &mut dv);
        let nu = self.u.len();
        let mut j = SurfaceJet::default();
        // Contracted over u first (row[k] = Σ_a N_a^(k) c_ab, k = 0..2), then over v: 9 + 18
        // products per control point row instead of 18 per control point. Projection calls
        // this at every Newton step.
        for b in 0..=pv {
            let mut row = [[0.0; 3]; 3];
            for a in 0..=pu {
                let c = self.control[(fu + a) + (fv + b) * nu];
                for (k, r) in row.iter_mut().enumerate() {
                    for x in 0..3 {
                        r[x] += du[k][a] * c[x];
                    }
                }
            }
            for x in 0..3 {
                j.s[x] += dv[0][b] * row[0][x];
                j.su[x] += dv[0][b] * row[1][x];
                j.suu[x] += dv[0][b] * row[2][x];
                j.sv[x] += dv[1][b] * row[0][x];
                j.suv[x] += dv[1][b] * row[1][x];
                j.svv[x] += dv[2][b] * row[0][x];
            }
        }
        j
    }

    /// The fitting error at given parameters: (MSE per coordinate, largest distance),
    /// DESIGN §1.6: MSE = (1/3m) Σ_k ‖S(u_k) − p_k‖².
    pub fn errors(&self, points: &[[f64; 3]], params: &[[f64; 2]]) -> (f64, f64) {
        let mut sum = 0.0;
        let mut max: f64 = 0.0;
        for (p, &uv) in points.iter().zip(params) {
            let s = self.eval(uv);
            let d2 = (s[0] - p[0]).powi(2) + (s[1] - p[1]).powi(2) + (s[2] - p[2]).powi(2);
            sum += d2;
            max = max.max(d2.sqrt());
        }
        (sum / (3.0 * points.len().max(1) as f64), max)
    }

    /// The same surface with every control point mapped by `f` (e.g. back to the caller's
    /// frame; an affine map of the control points maps the surface, by partition of unity).
    pub fn map_control(&self, f: impl Fn([f64; 3]) -> [f64; 3]) -> Surface {
        Surface {
            control: self.control.iter().map(|&c| f(c)).collect(),
            ..self.clone()
        }
    }
}

//! A surface in de Boor's ppform: on each pair of knot spans, the polynomial
//! Σ_ij a_ij x^i y^j in local coordinates x = u − c_s, y = v − c_t about the spans' middles
//! ([`super::KnotVector::span_polynomials`]), evaluated with its
//! derivatives by Horner's rule (what Open CASCADE's `BSplSLib_Cache` does for the span it
//! is in, here for every span at once, so that parallel projections can share it).
//!
//! Projection evaluates a surface's jet at every Newton step of every point, many thousand
//! times between two refits: the B-form's recurrence (divisions, a span search, 16 control
//! points weighted by 27 basis products) cost most of parameter correction. The conversion
//! costs one recurrence per span and direction and two small products per patch; afterwards a
//! bicubic jet is about 160 multiply-adds and no division. It is used up to degree
//! [`MAX_DEGREE`], where the centred power basis stays well conditioned.

use super::surface::{Evaluate, Surface, SurfaceJet};

/// The highest degree converted, and tested: about the spans' middles the power form's
/// rounding stays within a few units in the last place of the B-form's up to here (5.7e-15
/// at degree 10 × 10 on random control points in the unit cube, 5.6e-16 bicubic); above, the
/// B-form is kept.
pub const MAX_DEGREE: usize = 10;

/// A surface as one polynomial per pair of knot spans.
#[derive(Debug, Clone)]
pub struct PpForm<'a> {
    surface: &'a Surface,
    /// Knot-index spans along u (empty ones included, never looked up): patch (s, t) is at
    /// `(s − p) + (t − q) · spans_u`.
    spans_u: usize,
    /// Per patch, (p + 1)(q + 1) coefficient vectors a_ij at `i + (p + 1) · j`.
    coefficients: Vec<[f64; 3]>,
}

impl<'a> PpForm<'a> {
    /// The ppform of `surface`, or `None` above [`MAX_DEGREE`].
    pub fn new(surface: &'a Surface) -> Option<PpForm<'a>> {
        let (ku, kv) = (&surface.u, &surface.v);
        let (p, q) = (ku.degree, kv.degree);
        if p > MAX_DEGREE || q > MAX_DEGREE {
            return None;
        }
        let (spans_u, spans_v) = (ku.len() - p, kv.len() - q);
        let nonempty = |k: &super::KnotVector, s: usize| k.knots[s] < k.knots[s + 1];
        let basis_u: Vec<Option<[[f64; 16]; 16]>> = (p..p + spans_u)
            .map(|s| nonempty(ku, s).then(|| ku.span_polynomials(s)))
            .collect();
        let basis_v: Vec<Option<[[f64; 16]; 16]>> = (q..q + spans_v)
            .map(|t| nonempty(kv, t).then(|| kv.span_polynomials(t)))
            .collect();
        let size = (p + 1) * (q + 1);
        let mut coefficients = vec![[0.0; 3]; spans_u * spans_v * size];
        let nu = ku.len();
        let mut half = vec![[0.0; 3]; size];
        for (t, bv) in basis_v.iter().enumerate() {
            let Some(bv) = bv else { continue };
            for (s, bu) in basis_u.iter().enumerate() {
                let Some(bu) = bu else { continue };
                // Over v first: half[a + (p+1)·j] = Σ_b c_{s+a, t+b} β_bj; then over u.
                for a in 0..=p {
                    for j in 0..=q {
                        let mut sum = [0.0; 3];
                        for (b, row) in bv.iter().enumerate().take(q + 1) {
                            let c = surface.control[(s + a) + (t + b) * nu];
                            for x in 0..3 {
                                sum[x] += row[j] * c[x];
                            }
                        }
                        half[a + (p + 1) * j] = sum;
                    }
                }
                let patch = &mut coefficients[(s + t * spans_u) * size..][..size];
                for j in 0..=q {
                    for i in 0..=p {
                        let mut sum = [0.0; 3];
                        for (a, row) in bu.iter().enumerate().take(p + 1) {
                            let h = half[a + (p + 1) * j];
                            for x in 0..3 {
                                sum[x] += row[i] * h[x];
                            }
                        }
                        patch[i + (p + 1) * j] = sum;
                    }
                }
            }
        }
        Some(PpForm {
            surface,
            spans_u,
            coefficients,
        })
    }

    /// The patch holding `uv`: its coefficients and the local coordinates.
    #[inline(always)]
    fn patch(&self, p: usize, q: usize, uv: [f64; 2]) -> (&[[f64; 3]], f64, f64) {
        let (ku, kv) = (&self.surface.u, &self.surface.v);
        let (s, t) = (ku.span(uv[0]), kv.span(uv[1]));
        let size = (p + 1) * (q + 1);
        let at = ((s - p) + (t - q) * self.spans_u) * size;
        (
            &self.coefficients[at..at + size],
            uv[0] - ku.span_center(s),
            uv[1] - kv.span_center(t),
        )
    }

    /// S, for degrees (p, q) = the surface's, inlined so that constants unroll.
    #[inline(always)]
    fn eval_of(&self, p: usize, q: usize, uv: [f64; 2]) -> [f64; 3] {
        let (a, x, y) = self.patch(p, q, uv);
        let mut s = [0.0; 3];
        for i in (0..=p).rev() {
            let mut r = [0.0; 3];
            for j in (0..=q).rev() {
                let c = a[i + (p + 1) * j];
                for k in 0..3 {
                    r[k] = r[k] * y + c[k];
                }
            }
            for k in 0..3 {
                s[k] = s[k] * x + r[k];
            }
        }
        s
    }

    /// The jet, for degrees (p, q) = the surface's.
    #[inline(always)]
    fn jet_of(&self, p: usize, q: usize, uv: [f64; 2]) -> SurfaceJet {
        let (a, x, y) = self.patch(p, q, uv);
        // Horner's rule with derivatives (Numerical Recipes' ddpoly): over v for each power of
        // x (R_i, R_i', R_i''/2), then over u, the second derivatives doubled at the end.
        let mut j = SurfaceJet::default();
        let mut su2 = [0.0; 3];
        for i in (0..=p).rev() {
            let (mut r, mut r1, mut r2) = ([0.0; 3], [0.0; 3], [0.0; 3]);
            for jj in (0..=q).rev() {
                let c = a[i + (p + 1) * jj];
                for k in 0..3 {
                    r2[k] = r2[k] * y + r1[k];
                    r1[k] = r1[k] * y + r[k];
                    r[k] = r[k] * y + c[k];
                }
            }
            for k in 0..3 {
                su2[k] = su2[k] * x + j.su[k];
                j.su[k] = j.su[k] * x + j.s[k];
                j.s[k] = j.s[k] * x + r[k];
                j.suv[k] = j.suv[k] * x + j.sv[k];
                j.sv[k] = j.sv[k] * x + r1[k];
                j.svv[k] = j.svv[k] * x + r2[k];
            }
        }
        for k in 0..3 {
            j.suu[k] = 2.0 * su2[k];
            j.svv[k] *= 2.0;
        }
        j
    }
}

impl Evaluate for PpForm<'_> {
    fn eval(&self, uv: [f64; 2]) -> [f64; 3] {
        let (p, q) = (self.surface.u.degree, self.surface.v.degree);
        if (p, q) == (3, 3) {
            self.eval_of(3, 3, uv)
        } else {
            self.eval_of(p, q, uv)
        }
    }

    fn jet(&self, uv: [f64; 2]) -> SurfaceJet {
        let (p, q) = (self.surface.u.degree, self.surface.v.degree);
        if (p, q) == (3, 3) {
            self.jet_of(3, 3, uv)
        } else {
            self.jet_of(p, q, uv)
        }
    }
}

/// A surface's fastest evaluation: its ppform up to [`MAX_DEGREE`], its B-form above.
#[derive(Debug, Clone)]
pub enum Evaluator<'a> {
    PpForm(PpForm<'a>),
    BForm(&'a Surface),
}

impl<'a> Evaluator<'a> {
    pub fn new(surface: &'a Surface) -> Evaluator<'a> {
        match PpForm::new(surface) {
            Some(pp) => Evaluator::PpForm(pp),
            None => Evaluator::BForm(surface),
        }
    }
}

impl Evaluate for Evaluator<'_> {
    #[inline]
    fn eval(&self, uv: [f64; 2]) -> [f64; 3] {
        match self {
            Evaluator::PpForm(pp) => pp.eval(uv),
            Evaluator::BForm(s) => Surface::eval(s, uv),
        }
    }

    #[inline]
    fn jet(&self, uv: [f64; 2]) -> SurfaceJet {
        match self {
            Evaluator::PpForm(pp) => pp.jet(uv),
            Evaluator::BForm(s) => Surface::jet(s, uv),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::{KnotVector, SurfaceKind};

    fn surface(u: KnotVector, v: KnotVector, seed: u64) -> Surface {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let n = u.len() * v.len();
        Surface {
            kind: SurfaceKind::BSpline,
            control: (0..n).map(|_| [next(), next(), next()]).collect(),
            u,
            v,
        }
    }

    /// The ppform's S and jet equal the B-form's at points across every span, both ends
    /// included, on Bézier patches of degrees 1 to 10 and on B-splines with uneven and
    /// repeated inner knots.
    #[test]
    fn the_ppform_agrees_with_the_b_form() {
        let uneven = |p: usize| KnotVector {
            degree: p,
            knots: [
                vec![0.0; p + 1],
                vec![0.1, 0.35, 0.35, 0.8],
                vec![1.0; p + 1],
            ]
            .concat(),
        };
        let mut cases = Vec::new();
        for p in 1..=10 {
            for q in [1, 3, 10] {
                cases.push((KnotVector::bezier(p), KnotVector::bezier(q)));
            }
            cases.push((uneven(p.max(2)), KnotVector::uniform(3, 5)));
        }
        cases.push((KnotVector::uniform(3, 16), KnotVector::uniform(3, 16)));
        for (seed, (u, v)) in cases.into_iter().enumerate() {
            let label = format!("{}x{} {}", u.degree, v.degree, u.len());
            let s = surface(u, v, seed as u64);
            let pp = PpForm::new(&s).unwrap();
            for a in 0..=40 {
                for b in 0..=40 {
                    let uv = [a as f64 / 40.0, (b as f64 / 40.0).powf(1.3)];
                    let (e, f) = (s.jet(uv), pp.jet(uv));
                    let pairs = [
                        (e.s, f.s, 1.0f64),
                        (e.su, f.su, 10.0),
                        (e.sv, f.sv, 10.0),
                        (e.suu, f.suu, 1e3),
                        (e.suv, f.suv, 1e3),
                        (e.svv, f.svv, 1e3),
                    ];
                    for (want, got, scale) in pairs {
                        for k in 0..3 {
                            assert!(
                                (want[k] - got[k]).abs() < 1e-12 * scale.max(want[k].abs()),
                                "{label} at {uv:?}: {want:?} vs {got:?}"
                            );
                        }
                    }
                    let (e, f) = (Surface::eval(&s, uv), Evaluate::eval(&pp, uv));
                    for k in 0..3 {
                        assert!(
                            (e[k] - f[k]).abs() < 1e-14,
                            "{label} at {uv:?}: {e:?} vs {f:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn degrees_above_the_limit_keep_the_b_form() {
        let s = surface(KnotVector::bezier(MAX_DEGREE + 1), KnotVector::bezier(3), 1);
        assert!(PpForm::new(&s).is_none());
    }
}

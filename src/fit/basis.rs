//! B-spline basis functions on a clamped knot vector, with derivatives (Piegl & Tiller, The
//! NURBS Book, algorithms A2.1 and A2.3).
//!
//! A Bézier basis of degree d is the B-spline basis on the knots [0]*(d+1) ++ [1]*(d+1), so
//! this one implementation evaluates both kinds of surface.

/// A clamped knot vector of one direction.
#[derive(Debug, Clone, PartialEq)]
pub struct KnotVector {
    pub degree: usize,
    /// Non-decreasing, the first and last value repeated degree + 1 times.
    pub knots: Vec<f64>,
}

/// The most derivatives [`KnotVector::derivatives`] returns (values, first, second).
pub const MAX_DERIVATIVE: usize = 2;

impl KnotVector {
    /// The Bézier knots on [0, 1]: one interval.
    pub fn bezier(degree: usize) -> KnotVector {
        KnotVector::uniform(degree, 1)
    }

    /// Clamped uniform knots on [0, 1] with `intervals` equal intervals.
    pub fn uniform(degree: usize, intervals: usize) -> KnotVector {
        let mut knots = vec![0.0; degree];
        knots.extend((0..=intervals).map(|k| k as f64 / intervals as f64));
        knots.extend(std::iter::repeat_n(1.0, degree));
        KnotVector { degree, knots }
    }

    /// Whether this is a clamped knot vector on [0, 1] of a degree the basis evaluates:
    /// non-decreasing, finite, the ends repeated degree + 1 times and no inner knot repeated
    /// more than degree times (so the surface stays continuous). The reason when not.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let p = self.degree;
        if p == 0 || p >= 16 {
            return Err(format!("degree {p} is not in 1..=15"));
        }
        let k = &self.knots;
        if k.len() < 2 * (p + 1) {
            return Err(format!("{} knots are fewer than 2·(degree + 1)", k.len()));
        }
        if let Some(i) = k.windows(2).position(|w| !(w[0] <= w[1])) {
            return Err(format!(
                "knot {} is below knot {i} (or not a number)",
                i + 1
            ));
        }
        let (first, last) = (k[0], k[k.len() - 1]);
        if first != 0.0 || last != 1.0 || k[p] != 0.0 || k[k.len() - 1 - p] != 1.0 {
            return Err(
                "the knots must start with degree + 1 zeros and end with degree + 1 ones".into(),
            );
        }
        let inner = &k[p + 1..k.len() - p - 1];
        let mut run = 0;
        for (i, w) in inner.iter().enumerate() {
            run = if i > 0 && inner[i - 1] == *w {
                run + 1
            } else {
                1
            };
            if run > p || *w == 0.0 || *w == 1.0 {
                return Err(format!("inner knot {w} is repeated more than degree times"));
            }
        }
        Ok(())
    }

    /// The middle of the knot span [knots[s], knots[s + 1]): where [`KnotVector::span_polynomials`]
    /// expands the basis.
    pub fn span_center(&self, s: usize) -> f64 {
        0.5 * (self.knots[s] + self.knots[s + 1])
    }

    /// The degree + 1 basis functions that are non-zero on the knot span [knots[s],
    /// knots[s + 1]) (which must not be empty) as polynomials in x = t − c, c its
    /// [`KnotVector::span_center`]: `coefficients[r][k]` multiplies x^k in function
    /// s − degree + r. They are the Taylor coefficients N^(k)(c) / k!, from the same recurrence
    /// as [`KnotVector::derivatives`]: de Boor's ppform of the basis, which
    /// [`super::ppform::PpForm`] evaluates by Horner's rule. About the middle rather than the
    /// start, the power basis is better conditioned (the cubic Bernstein's coefficients sum
    /// to 3.4 instead of 8 in absolute value), so rounding is smaller.
    pub fn span_polynomials(&self, s: usize) -> [[f64; 16]; 16] {
        let p = self.degree;
        debug_assert!(self.knots[s] < self.knots[s + 1], "empty span {s}");
        let mut ders = [[0.0; 16]; 16];
        let first = self.derivatives_in::<16>(p, self.span_center(s), p, &mut ders);
        debug_assert_eq!(first + p, s);
        let mut coefficients = [[0.0; 16]; 16];
        let mut factorial = 1.0;
        for (k, row) in ders.iter().enumerate().take(p + 1) {
            if k > 0 {
                factorial *= k as f64;
            }
            for r in 0..=p {
                coefficients[r][k] = row[r] / factorial;
            }
        }
        coefficients
    }

    /// The distinct knot values: the breakpoints 0 = t_0 < … < t_s = 1 of the intervals.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut b = self.knots[self.degree..self.knots.len() - self.degree].to_vec();
        b.dedup();
        b
    }

    /// The same knots with `inserted` added (each once, in order): knot insertion keeps the
    /// space and adds one basis function per new knot.
    pub fn with_knots(&self, inserted: &[f64]) -> KnotVector {
        let mut knots = self.knots.clone();
        knots.extend_from_slice(inserted);
        knots.sort_unstable_by(f64::total_cmp);
        KnotVector {
            degree: self.degree,
            knots,
        }
    }

    /// The number of basis functions (control points in this direction).
    pub fn len(&self) -> usize {
        self.knots.len() - self.degree - 1
    }

    /// Whether the basis is empty (never, for a valid knot vector).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The knot span index s with knots[s] ≤ t < knots[s+1], clamped to the valid range so
    /// that t = 1 (and anything outside [0, 1]) uses the end spans.
    pub fn span(&self, t: f64) -> usize {
        let p = self.degree;
        let n = self.len();
        if t >= self.knots[n] {
            return n - 1;
        }
        if t <= self.knots[p] {
            return p;
        }
        // knots[p..=n] is sorted; find the last index with knots[s] <= t.
        let slice = &self.knots[p..=n];
        p + slice.partition_point(|&k| k <= t) - 1
    }

    /// The degree + 1 non-zero basis values at t: (first function index, values).
    pub fn values(&self, t: f64, out: &mut [f64]) -> usize {
        // The cubic with its degree a constant: the recurrence unrolls, same arithmetic.
        if self.degree == 3 {
            self.values_of(3, t, out)
        } else {
            self.values_of(self.degree, t, out)
        }
    }

    /// [`KnotVector::values`] for degree `p` (= self.degree), inlined so that a constant p
    /// unrolls its loops.
    #[inline(always)]
    fn values_of(&self, p: usize, t: f64, out: &mut [f64]) -> usize {
        if self.knots.len() == 2 * p + 2 {
            // One interval [a, b] (a Bézier fit): the Bernstein polynomials of
            // u = (t − a)/(b − a), the same recurrence with every denominator b − a
            // divided out once. Cox–de Boor's six divisions a cubic were most of the
            // Bézier fit's basis time.
            let (a, b) = (self.knots[0], self.knots[2 * p + 1]);
            let (u, v) = ((t - a) / (b - a), (b - t) / (b - a));
            out[0] = 1.0;
            for j in 1..=p {
                let mut saved = 0.0;
                for r in 0..j {
                    let temp = out[r];
                    out[r] = saved + v * temp;
                    saved = u * temp;
                }
                out[j] = saved;
            }
            return 0;
        }
        let s = self.span(t);
        let mut left = [0.0; 16];
        let mut right = [0.0; 16];
        out[0] = 1.0;
        for j in 1..=p {
            left[j] = t - self.knots[s + 1 - j];
            right[j] = self.knots[s + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                let temp = out[r] / (right[r + 1] + left[j - r]);
                out[r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            out[j] = saved;
        }
        s - p
    }

    /// Values and derivatives up to order `nd` (≤ [`MAX_DERIVATIVE`]) of the degree + 1
    /// non-zero basis functions at t: `ders[k][r]` is the k-th derivative of function
    /// first + r. Returns first.
    pub fn derivatives(
        &self,
        t: f64,
        nd: usize,
        ders: &mut [[f64; 16]; MAX_DERIVATIVE + 1],
    ) -> usize {
        // The triangle table sized for the degree: for the usual cubics, zeroing a 16 × 16
        // table (2 KiB) at every call showed in the profile of parameter correction, which
        // calls this at every Newton step of every projection.
        // The cubic's jet (nd = 2, what the B-form's jet asks) with both constant, so that
        // the recurrences unroll: the same arithmetic, bit for bit. (Projection now runs on
        // the ppform, `super::ppform`; before it did, this took car-1132's 4 × 4 correction
        // from 82 to 73 ms.)
        match (self.degree, nd) {
            (3, 2) => self.derivatives_in::<4>(3, t, 2, ders),
            (p, _) if p < 4 => self.derivatives_in::<4>(p, t, nd, ders),
            (p, _) => self.derivatives_in::<16>(p, t, nd, ders),
        }
    }

    /// [`KnotVector::derivatives`] for degree `p` (= self.degree) with tables of N ≥ p + 1
    /// entries a side.
    #[inline(always)]
    fn derivatives_in<const N: usize>(
        &self,
        p: usize,
        t: f64,
        nd: usize,
        ders: &mut [[f64; 16]],
    ) -> usize {
        let s = self.span(t);
        let mut ndu = [[0.0f64; N]; N];
        let mut left = [0.0; N];
        let mut right = [0.0; N];
        ndu[0][0] = 1.0;
        for j in 1..=p {
            left[j] = t - self.knots[s + 1 - j];
            right[j] = self.knots[s + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                ndu[j][r] = right[r + 1] + left[j - r];
                let temp = ndu[r][j - 1] / ndu[j][r];
                ndu[r][j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j][j] = saved;
        }
        for j in 0..=p {
            ders[0][j] = ndu[j][p];
        }
        for row in ders.iter_mut().skip(1) {
            row.iter_mut().for_each(|x| *x = 0.0);
        }
        let mut a = [[0.0f64; N]; 2];
        for r in 0..=p {
            let (mut s1, mut s2) = (0usize, 1usize);
            a[0][0] = 1.0;
            for k in 1..=nd.min(p) {
                let mut d = 0.0;
                let rk = r as isize - k as isize;
                let pk = p - k;
                if r >= k {
                    a[s2][0] = a[s1][0] / ndu[pk + 1][rk as usize];
                    d = a[s2][0] * ndu[rk as usize][pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if r as isize - 1 <= pk as isize {
                    k - 1
                } else {
                    p - r
                };
                for j in j1..=j2 {
                    let idx = (rk + j as isize) as usize;
                    a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][idx];
                    d += a[s2][j] * ndu[idx][pk];
                }
                if r <= pk {
                    a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
                    d += a[s2][k] * ndu[r][pk];
                }
                ders[k][r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        let mut factor = p as f64;
        for k in 1..=nd.min(p) {
            for j in 0..=p {
                ders[k][j] *= factor;
            }
            factor *= (p - k) as f64;
        }
        s - p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binomial(n: usize, k: usize) -> f64 {
        (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
    }

    #[test]
    fn bezier_basis_is_bernstein() {
        for d in 1..=5 {
            let kv = KnotVector::bezier(d);
            for &t in &[0.0, 0.13, 0.5, 0.77, 1.0] {
                let mut out = [0.0; 16];
                assert_eq!(kv.values(t, &mut out), 0);
                for i in 0..=d {
                    let b = binomial(d, i) * t.powi(i as i32) * (1.0 - t).powi((d - i) as i32);
                    assert!((out[i] - b).abs() < 1e-14, "d={d} t={t} i={i}");
                }
            }
        }
    }

    /// The one-interval shortcut of `values` against Cox–de Boor's recurrence (what
    /// `derivatives` runs) on an interval other than [0, 1].
    #[test]
    fn one_interval_values_are_cox_de_boor() {
        for d in 1..=5 {
            let kv = KnotVector {
                degree: d,
                knots: [vec![2.0; d + 1], vec![5.0; d + 1]].concat(),
            };
            for &t in &[2.0, 2.3, 3.5, 4.9, 5.0] {
                let (mut out, mut ders) = ([0.0; 16], [[0.0; 16]; MAX_DERIVATIVE + 1]);
                assert_eq!(kv.values(t, &mut out), kv.derivatives(t, 0, &mut ders));
                for i in 0..=d {
                    assert!((out[i] - ders[0][i]).abs() < 1e-15, "d={d} t={t} i={i}");
                }
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        // Degree 3 takes the small table, degree 5 the large one.
        for kv in [KnotVector::uniform(3, 4), KnotVector::uniform(5, 3)] {
            derivatives_match_finite_differences_of(&kv);
        }
    }

    fn derivatives_match_finite_differences_of(kv: &KnotVector) {
        let h = 1e-5;
        let p = kv.degree;
        for &t in &[0.1, 0.3, 0.62, 0.9] {
            let mut d = [[0.0; 16]; 3];
            let first = kv.derivatives(t, 2, &mut d);
            let (mut lo, mut mid, mut hi) = ([0.0; 16], [0.0; 16], [0.0; 16]);
            assert_eq!(kv.values(t - h, &mut lo), first);
            kv.values(t, &mut mid);
            kv.values(t + h, &mut hi);
            for r in 0..=p {
                assert!((d[0][r] - mid[r]).abs() < 1e-14);
                assert!((d[1][r] - (hi[r] - lo[r]) / (2.0 * h)).abs() < 1e-6);
                assert!((d[2][r] - (hi[r] - 2.0 * mid[r] + lo[r]) / (h * h)).abs() < 2e-3);
            }
        }
    }
}

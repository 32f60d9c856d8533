//! The two trigonometric functions of the geodesic polar map (`shape_preserving.rs`), in
//! branch-free forms that the compiler vectorizes over a whole star: the angle between two
//! neighbours (atan2 on a half-turn) and the direction of a flattened neighbour (cos and sin
//! on one turn).
//!
//! libm's `atan2` and `sincos` are calls of 20–30 ns each that no loop can vectorize, and
//! every star of the m = 264 pipeline makes a dozen of them: they were 9 % of the call's
//! samples. Here each is a rational or polynomial approximation after a range reduction
//! done with selects, from Cephes (Moshier 1989, `atan.c`, `sin.c`), accurate to a few
//! units in the last place on the ranges used; a test compares both with libm.

// The coefficients as Cephes prints them, with more digits than a double holds.
#![allow(clippy::excessive_precision)]

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Cephes `atan.c`: atan(x) = x + x·z·P(z)/Q(z), z = x², for |x| ≤ 0.66.
const ATAN_P: [f64; 5] = [
    -8.750608600031904122785E-1,
    -1.615753718733365076637E1,
    -7.500855792314704667340E1,
    -1.228866684490136173410E2,
    -6.485021904942025371773E1,
];
const ATAN_Q: [f64; 5] = [
    2.485846490142306297962E1,
    1.650270098316988542046E2,
    4.328810604912902668951E2,
    4.853903996359136964868E2,
    1.945506571482613964425E2,
];
/// Half of Cephes' `MOREBITS`: π/4 − fl(π/4).
const PIO4_TAIL: f64 = 0.5 * 6.123233995736765886130E-17;

/// Cephes `sin.c`, for |x| ≤ π/4: sin x = x + x·z·S(z), cos x = 1 − z/2 + z²·C(z), z = x².
const SIN: [f64; 6] = [
    1.58962301576546568060E-10,
    -2.50507477628578072866E-8,
    2.75573136213857245213E-6,
    -1.98412698295895385996E-4,
    8.33333333332211858878E-3,
    -1.66666666666666307295E-1,
];
const COS: [f64; 6] = [
    -1.13585365213876817300E-11,
    2.08757008419747316778E-9,
    -2.75573141792967388112E-7,
    2.48015872888517045348E-5,
    -1.38888888888730564116E-3,
    4.16666666666665929218E-2,
];
/// π/2 in two parts (fdlibm's `pio2_1`, 33 bits, so that j·`PIO2_HI` is exact for the
/// quadrants j ≤ 8 of one turn, and `pio2_1t`, the rest).
const PIO2_HI: f64 = 1.57079632673412561417e+00;
const PIO2_LO: f64 = 6.07710050650619224932e-11;

/// The angle atan2(y, x) in [0, π] of a point (x, y) with y ≥ 0, as between two vectors
/// (y the norm of their cross product, x their dot product). 0 at the origin.
#[inline(always)]
pub fn half_turn_angle(y: f64, x: f64) -> f64 {
    let ax = x.abs();
    let (low, high) = (y.min(ax), y.max(ax));
    // The tangent of the angle folded into [0, π/4], t = low / high, and past 0.66 (where
    // the rational function would lose accuracy) r = (t − 1) / (t + 1), each one division.
    let upper = low > 0.66 * high;
    let (num, den) = if upper {
        (low - high, low + high)
    } else {
        (low, high)
    };
    let r = if high > 0.0 { num / den } else { 0.0 };
    let z = r * r;
    let p = (((ATAN_P[0] * z + ATAN_P[1]) * z + ATAN_P[2]) * z + ATAN_P[3]) * z + ATAN_P[4];
    let q = ((((z + ATAN_Q[0]) * z + ATAN_Q[1]) * z + ATAN_Q[2]) * z + ATAN_Q[3]) * z + ATAN_Q[4];
    let a = r + r * (z * p / q);
    let folded = if upper {
        FRAC_PI_4 + (a + PIO4_TAIL)
    } else {
        a
    };
    let quarter = if y > ax { FRAC_PI_2 - folded } else { folded };
    if x < 0.0 { PI - quarter } else { quarter }
}

/// (cos φ, sin φ) for φ in [0, 2π] (and a little beyond either end).
#[inline(always)]
pub fn cos_sin_in_turn(phi: f64) -> (f64, f64) {
    let j = (phi * (2.0 / PI)).round();
    let r = (phi - j * PIO2_HI) - j * PIO2_LO;
    let z = r * r;
    let s = r + r
        * z
        * (((((SIN[0] * z + SIN[1]) * z + SIN[2]) * z + SIN[3]) * z + SIN[4]) * z + SIN[5]);
    let c = 1.0 - 0.5 * z
        + z * z * (((((COS[0] * z + COS[1]) * z + COS[2]) * z + COS[3]) * z + COS[4]) * z + COS[5]);
    // The quadrant j mod 4: 1 and 3 swap the two, 1 and 2 negate the cosine, 2 and 3 the sine.
    let quadrant = j - 4.0 * (j * 0.25).floor();
    let odd = quadrant == 1.0 || quadrant == 3.0;
    let (cos, sin) = if odd { (s, c) } else { (c, s) };
    let cos = if quadrant == 1.0 || quadrant == 2.0 {
        -cos
    } else {
        cos
    };
    let sin = if quadrant >= 2.0 { -sin } else { sin };
    (cos, sin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::Rng;

    /// Both against libm, over their whole ranges and at the edges of each reduction: an
    /// absolute error of at most 2 ulp of the largest value of the range.
    #[test]
    fn agree_with_libm() {
        let mut rng = Rng::new(17);
        let mut worst: f64 = 0.0;
        let mut angles = vec![(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (0.0, 0.0), (1.0, 1.0)];
        for t in [0.66, 0.66 + 1e-16, 0.66 - 1e-16, 1.0 - 1e-16] {
            angles.extend([(t, 1.0), (1.0, t), (t, -1.0), (1.0, -t)]);
        }
        angles.extend((0..200_000).map(|_| {
            let a = rng.uniform() * PI;
            let r = 10f64.powf(rng.uniform() * 12.0 - 6.0);
            (r * a.sin().abs(), r * a.cos())
        }));
        for (y, x) in angles {
            let (got, want) = (
                half_turn_angle(y, x),
                if y == 0.0 && x == 0.0 {
                    0.0
                } else {
                    y.atan2(x)
                },
            );
            worst = worst.max((got - want).abs());
            assert!(
                (got - want).abs() <= 2.0 * 4.5e-16,
                "atan2({y}, {x}): {got} against {want}"
            );
        }
        let mut phis: Vec<f64> = (0..=16).map(|k| k as f64 * FRAC_PI_4).collect();
        phis.extend(phis.clone().iter().flat_map(|&p| [p - 1e-15, p + 1e-15]));
        phis.extend((0..200_000).map(|_| rng.uniform() * 2.0 * PI));
        for phi in phis {
            let (c, s) = cos_sin_in_turn(phi);
            assert!(
                (c - phi.cos()).abs() <= 2.0 * 1.2e-16,
                "cos {phi}: {c} against {}",
                phi.cos()
            );
            assert!(
                (s - phi.sin()).abs() <= 2.0 * 1.2e-16,
                "sin {phi}: {s} against {}",
                phi.sin()
            );
        }
        assert!(
            worst > 0.0,
            "the two should differ somewhere in the last place"
        );
    }
}

//! Floater's shape-preserving weights (Floater 1997, "Parameterization and smooth
//! approximation of surface triangulations", §6) for one star: a centre p and its ring
//! q_1..q_d in counter-clockwise order.
//!
//! The star is flattened by the geodesic polar map: ‖ũ_k‖ = ‖q_k − p‖ (3D lengths) and the
//! angle between ũ_k and ũ_{k+1} is the 3D angle ∠(q_k − p, q_{k+1} − p) scaled so that the
//! angles sum to 2π. For each k the ray from ũ_k through the origin leaves the flattened ring
//! through a segment [ũ_l, ũ_{l+1}]; the barycentric coordinates of the origin in the triangle
//! (ũ_k, ũ_l, ũ_{l+1}) give one convex combination, and λ is the mean of the d of them.
//!
//! A planar star flattens isometrically, so the weights then reproduce p exactly:
//! Σ λ_k q_k = p (linear precision).

use super::trig::{cos_sin_in_turn, half_turn_angle};

/// Why a star has no shape-preserving weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StarFailure {
    /// Fewer than three ring vertices.
    TooSmall,
    /// No triangle of the flattened ring contains the origin (a scaled angle ≥ π, or a
    /// degenerate ring with a zero length).
    OriginOutside,
}

/// Buffers reused between stars, so that the per-point loop does not allocate.
#[derive(Debug, Clone, Default)]
pub struct StarBuffers {
    rel: Vec<[f64; 3]>,
    lengths: Vec<f64>,
    angles: Vec<f64>,
    flat: Vec<[f64; 2]>,
    edges: Vec<f64>,
    sines: Vec<f64>,
}

/// Writes the shape-preserving weights of the closed star (`centre`, `ring`) into `weights`
/// (one per ring vertex, same order, positive, summing to 1).
pub fn shape_preserving_weights(
    centre: [f64; 3],
    ring: &[[f64; 3]],
    weights: &mut Vec<f64>,
    buffers: &mut StarBuffers,
) -> Result<(), StarFailure> {
    let d = ring.len();
    weights.clear();
    weights.resize(d, 0.0);
    if d < 3 {
        return Err(StarFailure::TooSmall);
    }
    let StarBuffers {
        rel,
        lengths,
        angles,
        flat: scratch,
        edges,
        sines,
    } = buffers;
    rel.clear();
    rel.extend(ring.iter().map(|q| sub(*q, centre)));
    lengths.clear();
    lengths.extend(rel.iter().map(|v| norm(*v)));
    if lengths.iter().any(|&l| l <= 0.0) {
        return Err(StarFailure::OriginOutside);
    }
    // The angles between consecutive neighbours, and the flattened ring's directions, in
    // passes the compiler vectorizes (`trig.rs`).
    let next = |l: usize| if l + 1 == d { 0 } else { l + 1 };
    angles.clear();
    sines.clear();
    for k in 0..d {
        let (a, b) = (rel[k], rel[next(k)]);
        // atan2's arguments, |a × b| ≥ 0 and a · b, the second in place for now.
        sines.push(norm(cross(a, b)));
        angles.push(dot(a, b));
    }
    for (angle, &sine) in angles.iter_mut().zip(sines.iter()) {
        *angle = half_turn_angle(sine, *angle);
    }
    let total: f64 = angles.iter().sum();
    if total <= 0.0 {
        return Err(StarFailure::OriginOutside);
    }
    let scale = std::f64::consts::TAU / total;
    // φ_k, the scaled angles' partial sums, in place of the angles.
    let mut phi = 0.0f64;
    for angle in angles.iter_mut() {
        let next = phi + *angle * scale;
        *angle = phi;
        phi = next;
    }
    scratch.clear();
    scratch.extend(angles.iter().zip(lengths.iter()).map(|(&phi, &length)| {
        let (cos, sin) = cos_sin_in_turn(phi);
        [length * cos, length * sin]
    }));
    let u = &scratch[..];
    // Twice the area of the triangle (origin, ũ_l, ũ_{l+1}), once per segment: with the
    // cross products of ũ_k against the ring it gives every barycentric coordinate of the
    // search below without a division, which is left for the one triangle found.
    edges.clear();
    edges.extend((0..d).map(|l| cross2(u[l], u[next(l)])));

    let mut used = 0usize;
    for k in 0..d {
        // The segment [ũ_l, ũ_{l+1}] crossed by the ray from ũ_k through the origin is the
        // one whose endpoints lie on opposite sides of the line through ũ_k and the origin.
        // In the triangle (ũ_k, ũ_l, ũ_{l+1}) of doubled area A the origin's barycentric
        // coordinates are (e_l, −s_{l+1}, s_l) / A, with s_j = ũ_k × ũ_j and A = e_l + s_l −
        // s_{l+1}.
        let a = u[k];
        let mut l = next(k);
        let mut s_l = cross2(a, u[l]);
        let mut found = false;
        for _ in 1..d - 1 {
            let l1 = next(l);
            let s_l1 = cross2(a, u[l1]);
            let (e, area) = (edges[l], edges[l] + s_l - s_l1);
            // A barycentric coordinate down to −10⁻¹² counts as 0: the ray through a vertex.
            let slack = -1e-12 * area;
            if area > 0.0 && e > 0.0 && -s_l1 >= slack && s_l >= slack {
                let (tb, tc) = ((-s_l1).max(0.0), s_l.max(0.0));
                let inv = 1.0 / (e + tb + tc);
                weights[k] += e * inv;
                weights[l] += tb * inv;
                weights[l1] += tc * inv;
                found = true;
                break;
            }
            (l, s_l) = (l1, s_l1);
        }
        used += found as usize;
    }
    if used == 0 {
        weights.iter_mut().for_each(|w| *w = 0.0);
        return Err(StarFailure::OriginOutside);
    }
    let inv = 1.0 / used as f64;
    weights.iter_mut().for_each(|w| *w *= inv);
    Ok(())
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn cross2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reproduce(centre: [f64; 3], ring: &[[f64; 3]]) -> [f64; 3] {
        let (mut w, mut s) = (Vec::new(), StarBuffers::default());
        shape_preserving_weights(centre, ring, &mut w, &mut s).unwrap();
        assert!(w.iter().all(|&x| x >= 0.0));
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        let mut p = [0.0; 3];
        for (q, x) in ring.iter().zip(&w) {
            for a in 0..3 {
                p[a] += x * q[a];
            }
        }
        p
    }

    #[test]
    fn planar_star_reproduces_its_centre() {
        // An irregular star in a tilted plane.
        let (e1, e2) = ([0.6, 0.0, 0.8], [0.0, 1.0, 0.0]);
        let centre = [0.3, 0.2, 0.1];
        let polar: [(f64, f64); 7] = [
            (0.1, 0.3),
            (0.9, 0.25),
            (1.7, 0.4),
            (2.6, 0.2),
            (3.5, 0.33),
            (4.4, 0.15),
            (5.5, 0.28),
        ];
        let ring: Vec<[f64; 3]> = polar
            .iter()
            .map(|&(t, r)| {
                std::array::from_fn(|a| centre[a] + r * (t.cos() * e1[a] + t.sin() * e2[a]))
            })
            .collect();
        let p = reproduce(centre, &ring);
        for a in 0..3 {
            assert!((p[a] - centre[a]).abs() < 1e-14, "{p:?} vs {centre:?}");
        }
    }

    #[test]
    fn triangle_star_gives_barycentric_coordinates() {
        let ring = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let centre = [0.2, 0.3, 0.0];
        let (mut w, mut s) = (Vec::new(), StarBuffers::default());
        shape_preserving_weights(centre, &ring, &mut w, &mut s).unwrap();
        for (x, y) in w.iter().zip([0.5, 0.2, 0.3]) {
            assert!((x - y).abs() < 1e-14);
        }
    }
}

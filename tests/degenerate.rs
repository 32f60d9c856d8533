//! Degenerate planar clouds, as real data brings them: regular square grids (cocircular
//! neighbourhoods, every Delaunay triangulation ambiguous), hexagonal lattices, grids with
//! 1e-12 jitter and with holes punched in, all tilted into 3D. Every method with linear
//! precision must reproduce the affine map to rounding, and no method may panic.

use pargcn::geometry::{Cloud, WeightMethod};
use pargcn::model::Checkpoint;
use pargcn::pipeline::{Method, Options, run_with};
use pargcn::synth::Rng;
use proptest::prelude::*;

/// A planar cloud given by its parameters: `uv` in [0, 1]², the boundary (indices in loop
/// order) carrying its own uv, mapped affinely into a tilted plane of 3D.
struct Planar {
    points: Vec<[f64; 3]>,
    boundary: Vec<usize>,
    uv: Vec<[f64; 2]>,
}

/// An orthonormal pair (a, b) spanning a plane of 3D, and an offset: the embedding
/// q ↦ o + s·(q₀a + q₁b).
#[derive(Debug, Clone, Copy)]
struct Embedding {
    o: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    s: f64,
}

impl Embedding {
    const FLAT: Embedding = Embedding {
        o: [0.0; 3],
        a: [1.0, 0.0, 0.0],
        b: [0.0, 1.0, 0.0],
        s: 1.0,
    };
    const TILTED: Embedding = Embedding {
        o: [0.3, -0.2, 0.5],
        a: [0.6, 0.0, 0.8],
        b: [0.0, 1.0, 0.0],
        s: 1.0,
    };

    /// The plane with unit normal from the angles (θ, φ), turned by ψ within itself, scaled
    /// by `s` and moved to `o`.
    fn from_angles(theta: f64, phi: f64, psi: f64, s: f64, o: [f64; 3]) -> Embedding {
        let n = [
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        ];
        let t = if n[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let e1 = normalize(cross(n, t));
        let e2 = cross(n, e1);
        let (c, si) = (psi.cos(), psi.sin());
        Embedding {
            o,
            a: std::array::from_fn(|k| c * e1[k] + si * e2[k]),
            b: std::array::from_fn(|k| -si * e1[k] + c * e2[k]),
            s,
        }
    }

    fn map(&self, q: [f64; 2]) -> [f64; 3] {
        std::array::from_fn(|k| self.o[k] + self.s * (q[0] * self.a[k] + q[1] * self.b[k]))
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let l = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    a.map(|x| x / l)
}

/// The boundary positions of `uv` (points on the square's edges) in counter-clockwise loop
/// order from (0, 0).
fn loop_order(uv: &[[f64; 2]]) -> Vec<usize> {
    let key = |q: [f64; 2]| -> f64 {
        let [x, y] = q;
        if y == 0.0 {
            x
        } else if x == 1.0 {
            1.0 + y
        } else if y == 1.0 {
            3.0 - x
        } else {
            4.0 - y
        }
    };
    let on_edge = |q: [f64; 2]| q[0] == 0.0 || q[0] == 1.0 || q[1] == 0.0 || q[1] == 1.0;
    let mut b: Vec<usize> = (0..uv.len()).filter(|&i| on_edge(uv[i])).collect();
    b.sort_by(|&i, &j| key(uv[i]).total_cmp(&key(uv[j])));
    b
}

fn planar(uv: Vec<[f64; 2]>, embedding: Embedding) -> Planar {
    Planar {
        points: uv.iter().map(|&q| embedding.map(q)).collect(),
        boundary: loop_order(&uv),
        uv,
    }
}

/// The n×n grid of [0, 1]², with `jitter` added to interior parameters, and the interior
/// points within `hole` of the centre left out.
fn grid(n: usize, jitter: f64, hole: f64, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = Rng::new(seed);
    let h = 1.0 / (n - 1) as f64;
    let mut uv = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let mut q = [i as f64 * h, j as f64 * h];
            if i == n - 1 {
                q[0] = 1.0;
            }
            if j == n - 1 {
                q[1] = 1.0;
            }
            let interior = i > 0 && j > 0 && i < n - 1 && j < n - 1;
            if interior {
                if ((q[0] - 0.5).powi(2) + (q[1] - 0.5).powi(2)).sqrt() < hole {
                    continue;
                }
                q[0] += jitter * (2.0 * rng.uniform() - 1.0);
                q[1] += jitter * (2.0 * rng.uniform() - 1.0);
            }
            uv.push(q);
        }
    }
    uv
}

/// A hexagonal lattice clipped to the open square, with an n-per-edge boundary.
fn hexagonal(n: usize) -> Vec<[f64; 2]> {
    let h = 1.0 / n as f64;
    let mut uv = Vec::new();
    for k in 0..n {
        let t = k as f64 * h;
        uv.extend([[t, 0.0], [1.0, t], [1.0 - t, 1.0], [0.0, 1.0 - t]]);
    }
    let dy = h * 3f64.sqrt() / 2.0;
    let mut row = 1;
    while row as f64 * dy < 1.0 - 0.4 * h {
        let shift = if row % 2 == 0 { 0.0 } else { h / 2.0 };
        let mut x = shift + h;
        while x < 1.0 - 0.4 * h {
            uv.push([x, row as f64 * dy]);
            x += h;
        }
        row += 1;
    }
    uv
}

fn max_error(params: &[[f64; 2]], truth: &[[f64; 2]]) -> f64 {
    params
        .iter()
        .zip(truth)
        .map(|(p, t)| (p[0] - t[0]).abs().max((p[1] - t[1]).abs()))
        .fold(0.0, f64::max)
}

/// The radius that the grid of spacing h needs for a ring: 2.5 spacings, at least the
/// paper's 0.2.
fn radius_for(uv: &[[f64; 2]]) -> f64 {
    let h = 1.0 / (uv.len() as f64).sqrt();
    (2.5 * h).max(0.2)
}

fn run_method(c: &Planar, method: Method, postprocess: bool, radius: f64) -> Vec<[f64; 2]> {
    try_method(c, method, postprocess, radius, None).unwrap()
}

fn try_method(
    c: &Planar,
    method: Method,
    postprocess: bool,
    radius: f64,
    model: Option<&Checkpoint>,
) -> pargcn::Result<Vec<[f64; 2]>> {
    let buv: Vec<[f64; 2]> = c.boundary.iter().map(|&i| c.uv[i]).collect();
    let cloud = Cloud::new(&c.points, &c.boundary, &buv)?;
    let options = Options {
        method,
        radius,
        postprocess,
        fit: None,
        ..Options::default()
    };
    Ok(run_with(&cloud, &options, model)?.params)
}

#[test]
fn lpsp_is_exact_on_square_grids_of_every_size() {
    let mut failures = Vec::new();
    for n in 3..=60 {
        for (tilted, embedding) in [(false, Embedding::FLAT), (true, Embedding::TILTED)] {
            let c = planar(grid(n, 0.0, 0.0, 0), embedding);
            for post in [false, true] {
                let params = run_method(
                    &c,
                    Method::Closed(WeightMethod::Lpsp),
                    post,
                    radius_for(&c.uv),
                );
                let e = max_error(&params, &c.uv);
                if e > 1e-12 {
                    failures.push(format!("n {n} tilted {tilted} post {post}: {e:.3e}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// A grid past the M-matrix LU's range (22,500 points, 21,904 interior: Auto runs the
/// multigrid-preconditioned BiCGSTAB, first solve and post-processing) keeps linear
/// precision to what BiCGSTAB's tolerance allows (relative residual 1e-13; measured 9e-13
/// off on the flat grid) instead of rounding.
#[test]
fn lpsp_is_exact_on_a_grid_large_enough_for_the_multigrid() {
    for embedding in [Embedding::FLAT, Embedding::TILTED] {
        let c = planar(grid(150, 0.0, 0.0, 0), embedding);
        for post in [false, true] {
            // 2.5 grid spacings (radius_for's floor of 0.2 would link 50M pairs here).
            let params = run_method(&c, Method::Closed(WeightMethod::Lpsp), post, 2.5 / 149.0);
            let e = max_error(&params, &c.uv);
            assert!(e < 1e-10, "post {post}: {e:.3e}");
        }
    }
}

/// The embedded network, loaded once for every case.
fn model() -> &'static Checkpoint {
    static MODEL: std::sync::OnceLock<Checkpoint> = std::sync::OnceLock::new();
    MODEL.get_or_init(|| pargcn::model::registry::embedded(&burn::tensor::Device::flex()).unwrap())
}

/// One random degenerate planar cloud: a square grid, a hexagonal lattice or a grid turned
/// within the square (its boundary sampled apart), with jitter, a hole, and a random plane.
#[derive(Debug, Clone)]
enum Lattice {
    Square {
        n: usize,
        jitter: f64,
        hole: f64,
    },
    Hexagonal {
        n: usize,
    },
    /// The square grid of spacing 1/n turned by `angle` about the centre, clipped to the open
    /// square, beside an n-per-edge boundary.
    Turned {
        n: usize,
        angle: f64,
    },
}

fn turned(n: usize, angle: f64) -> Vec<[f64; 2]> {
    let h = 1.0 / n as f64;
    let mut uv = Vec::new();
    for k in 0..n {
        let t = k as f64 * h;
        uv.extend([[t, 0.0], [1.0, t], [1.0 - t, 1.0], [0.0, 1.0 - t]]);
    }
    let (c, s) = (angle.cos(), angle.sin());
    let r = n as i64;
    for j in -r..=r {
        for i in -r..=r {
            let (x, y) = (i as f64 * h, j as f64 * h);
            let q = [0.5 + c * x - s * y, 0.5 + s * x + c * y];
            if q.iter().all(|&t| t > 0.3 * h && t < 1.0 - 0.3 * h) {
                uv.push(q);
            }
        }
    }
    uv
}

fn lattice() -> impl Strategy<Value = Lattice> {
    prop_oneof![
        (
            3usize..=60,
            prop_oneof![Just(0.0), Just(1e-12)],
            prop_oneof![Just(0.0), 0.1f64..0.3]
        )
            .prop_map(|(n, jitter, hole)| Lattice::Square { n, jitter, hole }),
        (4usize..=30).prop_map(|n| Lattice::Hexagonal { n }),
        (4usize..=30, 0.0f64..std::f64::consts::FRAC_PI_2)
            .prop_map(|(n, angle)| Lattice::Turned { n, angle }),
    ]
}

fn embedding() -> impl Strategy<Value = Embedding> {
    (
        0.0f64..std::f64::consts::PI,
        0.0f64..std::f64::consts::TAU,
        0.0f64..std::f64::consts::TAU,
        prop_oneof![Just(1.0), 1e-3f64..1e3],
        prop::array::uniform3(-1e3f64..1e3),
    )
        .prop_map(|(t, p, s, scale, o)| Embedding::from_angles(t, p, s, scale, o))
}

fn lattice_uv(l: &Lattice, seed: u64) -> Vec<[f64; 2]> {
    match *l {
        Lattice::Square { n, jitter, hole } => grid(n, jitter, hole, seed),
        Lattice::Hexagonal { n } => hexagonal(n),
        Lattice::Turned { n, angle } => turned(n, angle),
    }
}

proptest! {
    // A fixed seed, so that CI sees the same 32 clouds every run; `PROPTEST_RNG_SEED=N`
    // explores others.
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(
            std::env::var("PROPTEST_RNG_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(11),
        ),
        ..ProptestConfig::default()
    })]

    /// LPSP with and without post-processing, and the network followed by post-processing
    /// (whose first parameters do not fold on these clouds), reproduce the affine map;
    /// uniform and reciprocal distance answer with parameters or a typed error, never a panic.
    #[test]
    fn planar_lattices_keep_linear_precision(l in lattice(), e in embedding(), seed in 0u64..1000) {
        let c = planar(lattice_uv(&l, seed), e);
        let radius = radius_for(&c.uv);
        for (method, post, exact) in [
            (Method::Closed(WeightMethod::Lpsp), false, true),
            (Method::Closed(WeightMethod::Lpsp), true, true),
            (Method::Pargcn, true, true),
            (Method::Closed(WeightMethod::Uniform), true, false),
            (Method::Closed(WeightMethod::Recd), false, false),
            (Method::Pargcn, false, false),
        ] {
            let params = try_method(&c, method, post, radius, Some(model()));
            if exact {
                let params = params.map_err(|e| TestCaseError::fail(format!("{}: {e}", method.name())))?;
                let err = max_error(&params, &c.uv);
                prop_assert!(err < 1e-12, "{} post {post}: {err:.3e}", method.name());
            } else if let Ok(params) = params {
                prop_assert!(params.iter().flatten().all(|x| x.is_finite()));
            }
        }
    }
}

/// A boundary parameter at a denormal distance from the domain's edge (below what the
/// triangulation can hold) is the edge itself: the post-processing runs for every method.
#[test]
fn boundary_uv_at_denormal_distance_is_parameterized() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/cases/real/shiphull-264.json"),
    )
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["boundary"]["uv"][0][0] = 1e-100.into();
    v.as_object_mut().unwrap().remove("correction");
    let (models, broken) =
        pargcn::model::Models::with_embedded(None, &burn::tensor::Device::flex());
    assert!(broken.is_empty());
    for method in ["lpsp", "recd", "uniform", "pargcn"] {
        v["method"] = method.into();
        let request: pargcn::pipeline::Request = serde_json::from_value(v.clone()).unwrap();
        let response = pargcn::pipeline::parameterize_with(&request, &models)
            .unwrap_or_else(|e| panic!("{method}: {e}"));
        assert!(
            response.mse.is_some_and(|m| m.is_finite() && m < 1e-3),
            "{method}"
        );
    }
}

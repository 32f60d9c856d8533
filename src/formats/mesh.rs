//! Triangulations of a fitted shape for viewers and mesh tools: Wavefront OBJ (with the uv
//! of every vertex) and binary STL, the faces one after another.
//!
//! Each face's surface is sampled on a (resolution + 1)² grid of parameters, uniform in [0, 1]², and
//! each grid cell split into two triangles, so a mesh has 2·resolution² triangles. Triangles
//! are counter-clockwise in (u, v), so their normals follow Su × Sv.

use crate::shape::Shape;
use std::fmt::Write;

/// The default grid resolution: 64 × 64 cells, 8192 triangles.
pub const DEFAULT_RESOLUTION: usize = 64;
/// The largest resolution a request may ask for (2 million triangles).
pub const MAX_RESOLUTION: usize = 1024;

/// The triangles of the grid, as vertex indices.
pub fn triangles(resolution: usize) -> impl Iterator<Item = [usize; 3]> {
    let r = resolution.max(1);
    (0..r).flat_map(move |j| {
        (0..r).flat_map(move |i| {
            let a = i + j * (r + 1);
            let (b, c, d) = (a + 1, a + r + 2, a + r + 1);
            [[a, b, c], [a, c, d]]
        })
    })
}

/// The sampled grid of every face, `(uv, point)` per vertex, face after face.
fn face_grids(shape: &Shape, resolution: usize) -> Vec<Vec<([f64; 2], [f64; 3])>> {
    shape
        .surfaces()
        .map(|s| s.sample_grid(resolution))
        .collect()
}

/// Wavefront OBJ: `v`, `vt` (the parameters) and `f v/vt` lines.
pub fn write_obj(shape: &Shape, resolution: usize) -> String {
    let grids = face_grids(shape, resolution);
    let vertices = || grids.iter().flatten();
    let per_face = 2 * resolution.max(1).pow(2);
    let mut out = format!(
        "# {}: fitted surface, {} vertices, {} triangles\n",
        super::GENERATOR,
        vertices().count(),
        per_face * grids.len()
    );
    for (_, p) in vertices() {
        let _ = writeln!(out, "v {:?} {:?} {:?}", p[0], p[1], p[2]);
    }
    for (uv, _) in vertices() {
        let _ = writeln!(out, "vt {:?} {:?}", uv[0], uv[1]);
    }
    let mut offset = 1;
    for grid in &grids {
        for t in triangles(resolution) {
            let _ = writeln!(
                out,
                "f {0}/{0} {1}/{1} {2}/{2}",
                t[0] + offset,
                t[1] + offset,
                t[2] + offset
            );
        }
        offset += grid.len();
    }
    out
}

/// Binary STL: an 80-byte header naming pargcn, the triangle count, then per triangle its
/// unit normal and three vertices as little-endian f32.
pub fn write_stl(shape: &Shape, resolution: usize) -> Vec<u8> {
    let grids = face_grids(shape, resolution);
    let count = 2 * resolution.max(1).pow(2) * grids.len();
    let mut out = Vec::with_capacity(84 + 50 * count);
    let mut header = format!("{} fitted surface", super::GENERATOR).into_bytes();
    header.resize(80, b' ');
    out.extend_from_slice(&header);
    out.extend_from_slice(&(count as u32).to_le_bytes());
    for (vertices, t) in grids
        .iter()
        .flat_map(|g| triangles(resolution).map(move |t| (g, t)))
    {
        let [a, b, c] = t.map(|k| vertices[k].1);
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = if len > 0.0 {
            n.map(|x| x / len)
        } else {
            [0.0; 3]
        };
        for v in [n, a, b, c] {
            for x in v {
                out.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}

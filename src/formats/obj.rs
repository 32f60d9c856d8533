//! Wavefront OBJ as a point file: its `v x y z [w]` lines, in order; faces, normals, texture
//! coordinates and every other statement are ignored.

use super::{PointFormat, ReadError, coordinate, fields, push_point};

const FORMAT: PointFormat = PointFormat::Obj;

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| ReadError::at_byte(FORMAT, e.valid_up_to() as u64, "not UTF-8 text"))?;
    let mut points = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let mut f = fields(line);
        if f.next() != Some("v") {
            continue;
        }
        let mut p = [0.0; 3];
        for (axis, c) in p.iter_mut().enumerate() {
            *c = coordinate(f.next(), axis).map_err(|m| ReadError::at_line(FORMAT, k + 1, m))?;
        }
        push_point(&mut points, p, max_points, FORMAT)?;
    }
    Ok(points)
}

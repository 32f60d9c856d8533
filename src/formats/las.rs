//! LAS and LAZ point files (ASPRS), read with the `las` crate (LAZ through its pure-Rust `laz`).
//!
//! Coordinates come out with the header's scale and offset applied, in the file's units. The
//! points are read in chunks, so that a header claiming more points than the file holds costs
//! an error, not an allocation of the claimed size.

use super::{PointFormat, ReadError, non_finite};
use std::io::Cursor;

const FORMAT: PointFormat = PointFormat::Las;
const CHUNK: u64 = 1 << 16;

pub fn read(bytes: &[u8]) -> Result<Vec<[f64; 3]>, ReadError> {
    let mut reader = las::Reader::new(Cursor::new(bytes.to_vec()))
        .map_err(|e| ReadError::whole(FORMAT, format!("not a readable LAS/LAZ header: {e}")))?;
    let declared = reader.header().number_of_points();
    let mut points = Vec::new();
    let mut chunk = las::PointDataBuilder::new()
        .for_header(reader.header())
        .build();
    while (points.len() as u64) < declared {
        let want = CHUNK.min(declared - points.len() as u64);
        let got = reader.fill_points(want, &mut chunk).map_err(|e| {
            ReadError::whole(
                FORMAT,
                format!(
                    "the header declares {declared} points; reading point {} failed: {e}",
                    points.len()
                ),
            )
        })?;
        if got == 0 {
            return Err(ReadError::whole(
                FORMAT,
                format!(
                    "the header declares {declared} points, the file holds {}",
                    points.len()
                ),
            ));
        }
        for (x, (y, z)) in chunk.x().zip(chunk.y().zip(chunk.z())) {
            let p = [x, y, z];
            if let Some(m) = non_finite(p) {
                return Err(ReadError::whole(
                    FORMAT,
                    format!("point {}: {m}", points.len()),
                ));
            }
            points.push(p);
        }
    }
    Ok(points)
}

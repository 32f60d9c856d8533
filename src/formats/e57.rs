//! E57 point files (ASTM E2807), read with the `e57` crate: the Cartesian points of the first
//! scan, with its pose applied. Spherical scans are converted to Cartesian by the crate;
//! points the file marks invalid are skipped, as every E57 reader does, since scanners
//! write them for missing returns.

use super::{PointFormat, ReadError, non_finite};
use e57::{CartesianCoordinate, E57Reader};
use std::io::Cursor;

const FORMAT: PointFormat = PointFormat::E57;

pub fn read(bytes: &[u8]) -> Result<Vec<[f64; 3]>, ReadError> {
    let mut reader = E57Reader::new(Cursor::new(bytes))
        .map_err(|e| ReadError::whole(FORMAT, format!("not a readable E57 file: {e}")))?;
    let clouds = reader.pointclouds();
    let Some(first) = clouds.first() else {
        return Err(ReadError::whole(FORMAT, "the file holds no scan"));
    };
    let scan = reader
        .pointcloud_simple(first)
        .map_err(|e| ReadError::whole(FORMAT, format!("scan 0 cannot be read: {e}")))?;
    let mut points = Vec::with_capacity((first.records as usize).min(1 << 24));
    for (k, point) in scan.enumerate() {
        let point =
            point.map_err(|e| ReadError::whole(FORMAT, format!("scan 0, point {k}: {e}")))?;
        if let CartesianCoordinate::Valid { x, y, z } = point.cartesian {
            let p = [x, y, z];
            if let Some(m) = non_finite(p) {
                return Err(ReadError::whole(FORMAT, format!("scan 0, point {k}: {m}")));
            }
            points.push(p);
        }
    }
    Ok(points)
}

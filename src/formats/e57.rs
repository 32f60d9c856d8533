//! E57 point files (ASTM E2807), read with the `e57` crate: the Cartesian points of the first
//! scan, with its pose applied. Spherical scans are converted to Cartesian by the crate;
//! points the file marks invalid are skipped, as every E57 reader does, since scanners
//! write them for missing returns.
//!
//! Two promises of the file are checked before the crate acts on them: the scan's record
//! count against the caller's limit, and that at least one field of the scan takes bits in the
//! data. A scan whose every field is a constant integer (min = max, stored in zero bits) gives
//! the crate no way to tell how many records a packet holds, and it then generates values
//! without end; such a file is refused. The crate reads through a [`Counting`] reader, so that
//! its errors name the byte where it stopped.

use super::{Counting, PointFormat, ReadError, capacity, non_finite};
use e57::{CartesianCoordinate, E57Reader, RecordDataType};

const FORMAT: PointFormat = PointFormat::E57;
/// The bytes a record is taken to need for the first allocation: three 24-bit coordinates. A
/// denser scan grows the vector as its points decode.
const MIN_RECORD_BYTES: usize = 9;

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let (counting, furthest) = Counting::new(bytes);
    let mut reader = E57Reader::new(counting).map_err(|e| {
        ReadError::at_byte(
            FORMAT,
            furthest.get(),
            format!("not a readable E57 file: {e}"),
        )
    })?;
    let clouds = reader.pointclouds();
    let Some(first) = clouds.first() else {
        return Err(ReadError::whole(FORMAT, "the file holds no scan"));
    };
    if first.records > max_points as u64 {
        return Err(ReadError::too_many(FORMAT, first.records, max_points));
    }
    if first.records > 0 && first.prototype.iter().all(|r| zero_bits(&r.data_type)) {
        return Err(ReadError::whole(
            FORMAT,
            format!(
                "scan 0 declares {} records, but every field of its prototype is a constant \
                 integer stored in zero bits, so its data cannot say how many records it holds",
                first.records
            ),
        ));
    }
    let scan = reader.pointcloud_simple(first).map_err(|e| {
        ReadError::at_byte(
            FORMAT,
            furthest.get(),
            format!("scan 0 cannot be read: {e}"),
        )
    })?;
    let mut points = Vec::with_capacity(capacity(first.records, bytes.len(), MIN_RECORD_BYTES));
    for (k, point) in scan.enumerate() {
        let point = point.map_err(|e| {
            ReadError::at_byte(FORMAT, furthest.get(), format!("scan 0, point {k}: {e}"))
        })?;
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

/// Whether a prototype field is stored in no bits at all (an integer whose min equals its max).
fn zero_bits(data_type: &RecordDataType) -> bool {
    match *data_type {
        RecordDataType::Integer { min, max } | RecordDataType::ScaledInteger { min, max, .. } => {
            min >= max
        }
        RecordDataType::Single { .. } | RecordDataType::Double { .. } => false,
    }
}

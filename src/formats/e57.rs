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
//!
//! The crate reads as many records as the XML's `recordCount` says and no more, so a count
//! below the data was once its first N points, silently. [`records_held`] counts the records
//! the scan's data packets hold (its widest bytestream's bits over the field's width), and a
//! count that disagrees is the one error of every reader ([`ReadError::count_mismatch`]).

use super::{Counting, Location, PointFormat, ReadError, capacity, non_finite};
use e57::{CartesianCoordinate, E57Reader, RecordDataType};

const FORMAT: PointFormat = PointFormat::E57;
/// The bytes a record is taken to need for the first allocation: three 24-bit coordinates. A
/// denser scan grows the vector as its points decode.
const MIN_RECORD_BYTES: usize = 9;

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    check_header(bytes)?;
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
    // Integer bytestreams may be flushed in whole 64-bit words (libE57Format's writer), so
    // their padding can look like a few more records of a narrow field; floats end on their
    // last record.
    if let Some((held, slack)) = records_held(bytes, first)
        && !(first.records..=first.records + slack).contains(&held)
    {
        return Err(ReadError::count_mismatch(
            FORMAT,
            Some(Location::Byte(first.file_offset)),
            first.records,
            held,
            "scan 0's recordCount against its data packets",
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

/// The file header's XML section checked against the file: the crate allocates the length it
/// states (up to 50 MiB) before reading a byte of it, so a 2 KiB file could cost 50 MiB
/// (found by fuzz/readers.sh's allocation bound).
fn check_header(bytes: &[u8]) -> Result<(), ReadError> {
    let u64_at = |at: usize| {
        bytes
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    };
    let (Some(offset), Some(length)) = (u64_at(24), u64_at(32)) else {
        return Err(ReadError::whole(
            FORMAT,
            format!(
                "{} bytes: shorter than an E57 file header (48 bytes)",
                bytes.len()
            ),
        ));
    };
    let len = bytes.len() as u64;
    if offset.checked_add(length).is_none_or(|end| end > len) {
        return Err(ReadError::at_byte(
            FORMAT,
            32,
            format!(
                "the XML section is said to be {length} bytes at byte {offset}, past the file's {len} bytes"
            ),
        ));
    }
    Ok(())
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

/// The bits one record of a prototype field takes in its bytestream.
fn bits(data_type: &RecordDataType) -> u64 {
    match *data_type {
        RecordDataType::Single { .. } => 32,
        RecordDataType::Double { .. } => 64,
        RecordDataType::Integer { min, max } | RecordDataType::ScaledInteger { min, max, .. } => {
            let range = max as i128 - min as i128;
            if range > 0 {
                u64::from(range.ilog2()) + 1
            } else {
                0
            }
        }
    }
}

/// The records scan `pc`'s data packets hold, and how many more its padding may look like,
/// from its widest field of at least a byte
/// (whose stream ends in less than one record of padding, so the count is exact); `None`
/// where the file cannot say (no such field, or packets the walk cannot follow: the crate's
/// own reading then reports what is wrong).
///
/// E57 files are paged: every page of `page_size` bytes ends in a 4-byte checksum, and the
/// section and packet lengths count logical bytes (the pages without their checksums). The
/// compressed-vector section (ASTM E2807 §9.3) starts with its id, its logical length and the
/// physical offset of its first data packet; a data packet is its type (1), flags, length − 1,
/// the bytestream count and each bytestream's byte count in this packet, then the bytes.
fn records_held(bytes: &[u8], pc: &e57::PointCloud) -> Option<(u64, u64)> {
    let (widest, width) = pc
        .prototype
        .iter()
        .enumerate()
        .map(|(k, r)| (k, bits(&r.data_type)))
        .filter(|&(_, b)| b >= 8)
        .max_by_key(|&(_, b)| b)?;
    let page = u64::from_le_bytes(bytes.get(40..48)?.try_into().ok()?);
    if !(8..=1 << 24).contains(&page) {
        return None;
    }
    let payload = page - 4;
    // Offsets come from the file: every step is checked, and one past the file is `None`.
    let len = bytes.len() as u64;
    let logical =
        |physical: u64| (physical < len).then(|| (physical / page) * payload + physical % page);
    let byte = |l: u64| -> Option<u64> {
        let physical = (l / payload).checked_mul(page)?.checked_add(l % payload)?;
        bytes
            .get(usize::try_from(physical).ok()?)
            .map(|&b| u64::from(b))
    };
    let u16_at = |l: u64| Some(byte(l)? | byte(l.checked_add(1)?)? << 8);
    let u64_at = |l: u64| -> Option<u64> {
        (0..8).try_fold(0u64, |acc, k| {
            Some(acc | byte(l.checked_add(k)?)? << (8 * k))
        })
    };
    let section = logical(pc.file_offset)?;
    if byte(section)? != 1 {
        return None;
    }
    let end = section.checked_add(u64_at(section.checked_add(8)?)?)?;
    let mut at = logical(u64_at(section.checked_add(16)?)?)?;
    let streams = pc.prototype.len() as u64;
    let mut stream_bytes = 0u64;
    // Every packet is at least 4 bytes, so the walk ends within the section.
    while at.checked_add(4)? <= end {
        let kind = byte(at)?;
        let length = u16_at(at + 2)? + 1;
        if kind == 1 {
            if u16_at(at.saturating_add(4))? != streams {
                return None;
            }
            stream_bytes += u16_at(at.saturating_add(6 + 2 * widest as u64))?;
        } else if kind > 2 {
            return None;
        }
        at = at.checked_add(length)?;
    }
    let slack = match pc.prototype[widest].data_type {
        RecordDataType::Single { .. } | RecordDataType::Double { .. } => 0,
        _ => 63 / width,
    };
    Some((stream_bytes.checked_mul(8)? / width, slack))
}

/// An E57 file of one scan of `points` as Cartesian doubles, its XML passed through `edit` (the
/// identity for a file as written; tests give a broken writer's XML), the way tests and fuzz
/// seeds hand a cloud to [`read`].
pub fn write(points: &[[f64; 3]], edit: &dyn Fn(String) -> String) -> Vec<u8> {
    use e57::{E57Writer, Record, RecordValue};
    let mut bytes = std::io::Cursor::new(Vec::new());
    let mut writer = E57Writer::new(&mut bytes, "pargcn-file").expect("an E57 writer");
    let prototype = vec![
        Record::CARTESIAN_X_F64,
        Record::CARTESIAN_Y_F64,
        Record::CARTESIAN_Z_F64,
    ];
    let mut scan = writer
        .add_pointcloud("pargcn-scan", prototype)
        .expect("a scan");
    for p in points {
        let values = p.iter().map(|&c| RecordValue::Double(c)).collect();
        scan.add_point(values).expect("a point");
    }
    scan.finalize().expect("a finished scan");
    writer
        .finalize_customized_xml(|xml| Ok(edit(xml)))
        .expect("a finished E57 file");
    drop(writer);
    bytes.into_inner()
}

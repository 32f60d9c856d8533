//! LAS and LAZ point files (ASPRS), read with the `las` crate (LAZ through its pure-Rust `laz`).
//!
//! Coordinates come out with the header's scale and offset applied, in the file's units.
//!
//! The crate believes the header: asked for n points it sizes a buffer of n records before it
//! reads one, and `laz` sizes its chunk table by the count the file states. So the header is
//! checked against the bytes behind it first ([`check_header`]), and what the crate is asked for
//! comes in chunks of at most [`CHUNK_BYTES`]: a 227-byte header claiming 4 GiB of records
//! costs an error, not the allocation. For uncompressed data the header's count must equal the
//! records the point data holds (up to the first EVLR or waveform packet, or the end of the
//! file), the one rule of every reader ([`ReadError::count_mismatch`]). The crates read through a
//! [`Counting`] reader, so that their errors name the byte where they stopped.

use super::{Counting, Location, PointFormat, ReadError, non_finite};

const FORMAT: PointFormat = PointFormat::Las;
/// The most bytes of records the crate is asked to buffer at once.
const CHUNK_BYTES: u64 = 4 << 20;
/// Where the legacy point count sits in every LAS header.
const COUNT_OFFSET: u64 = 107;

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let raw = las::raw::Header::read_from(bytes)
        .map_err(|e| ReadError::whole(FORMAT, format!("not a readable LAS/LAZ header: {e}")))?;
    let declared = check_header(bytes, &raw, max_points)?;
    let (counting, furthest) = Counting::new(bytes.to_vec());
    let at = || furthest.get();
    let mut reader = las::Reader::new(counting).map_err(|e| {
        ReadError::at_byte(FORMAT, at(), format!("not a readable LAS/LAZ header: {e}"))
    })?;
    let record = u64::from(reader.header().point_format().len()).max(1);
    let chunk = (CHUNK_BYTES / record).max(1);
    // Uncompressed, the count was checked against the records there; compressed, the vector
    // grows with what decompresses.
    let compressed = raw.point_data_record_format & 0xC0 != 0;
    let mut points = Vec::with_capacity(if compressed { 0 } else { declared as usize });
    let mut data = las::PointDataBuilder::new()
        .for_header(reader.header())
        .build();
    while (points.len() as u64) < declared {
        let want = chunk.min(declared - points.len() as u64);
        let got = reader.fill_points(want, &mut data).map_err(|e| {
            ReadError::at_byte(
                FORMAT,
                at(),
                format!(
                    "the header declares {declared} points; reading point {} failed: {e}",
                    points.len()
                ),
            )
        })?;
        if got == 0 {
            return Err(ReadError::count_mismatch(
                FORMAT,
                Some(Location::Byte(COUNT_OFFSET)),
                declared,
                points.len() as u64,
                "the point data ends early",
            ));
        }
        for (x, (y, z)) in data.x().zip(data.y().zip(data.z())) {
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

/// The header's point count, once it is known to be what the file can hold and the caller
/// takes. Uncompressed: the records between the point data's start and its end (the first
/// EVLR, the waveform packets, or the end of the file) must number exactly the count. LAZ: the
/// chunk table the point data starts by pointing at must lie inside the file and list no more
/// chunks than there are points, since `laz` allocates the table by that number.
fn check_header(bytes: &[u8], raw: &las::raw::Header, max_points: usize) -> Result<u64, ReadError> {
    let declared = raw
        .large_file
        .map(|l| l.number_of_point_records)
        .filter(|_| raw.number_of_point_records == 0)
        .unwrap_or(u64::from(raw.number_of_point_records));
    if declared > max_points as u64 {
        return Err(ReadError::too_many(FORMAT, declared, max_points));
    }
    let start = u64::from(raw.offset_to_point_data);
    let len = bytes.len() as u64;
    if start > len {
        return Err(ReadError::at_byte(
            FORMAT,
            96,
            format!("the point data is said to start at byte {start}, the file has {len} bytes"),
        ));
    }
    let compressed = raw.point_data_record_format & 0xC0 != 0;
    if compressed {
        // LAZ: an i64 offset to the chunk table, then the chunks; the table is a u32 version
        // and a u32 number of chunks.
        let Some(offset) = bytes
            .get(start as usize..start as usize + 8)
            .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
        else {
            return Err(ReadError::at_byte(
                FORMAT,
                start,
                "the LAZ point data ends before its chunk table offset",
            ));
        };
        // -1: a writer that could not seek back; laz then reads without the table.
        if offset != -1 {
            let table = u64::try_from(offset)
                .ok()
                .filter(|&o| o >= start + 8 && o + 8 <= len);
            let Some(table) = table else {
                return Err(ReadError::at_byte(
                    FORMAT,
                    start,
                    format!(
                        "the LAZ chunk table is said to be at byte {offset}, outside the file's {len} bytes"
                    ),
                ));
            };
            let at = table as usize + 4;
            let chunks = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
            if u64::from(chunks) > declared.max(1) {
                return Err(ReadError::at_byte(
                    FORMAT,
                    at as u64,
                    format!(
                        "the LAZ chunk table lists {chunks} chunks for the {declared} points the header declares"
                    ),
                ));
            }
        }
        return Ok(declared);
    }
    let record = u64::from(raw.point_data_record_length);
    if record == 0 {
        return Err(ReadError::at_byte(
            FORMAT,
            105,
            "the point data record length is 0",
        ));
    }
    let end = [
        raw.evlr.map(|e| e.start_of_first_evlr),
        raw.start_of_waveform_data_packet_record,
    ]
    .into_iter()
    .flatten()
    .filter(|&e| e >= start && e <= len)
    .fold(len, u64::min);
    let held = (end - start) / record;
    if held != declared {
        return Err(ReadError::count_mismatch(
            FORMAT,
            Some(Location::Byte(COUNT_OFFSET)),
            declared,
            held,
            "",
        ));
    }
    Ok(declared)
}

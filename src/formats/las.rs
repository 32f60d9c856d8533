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

/// Whether `bytes` begin as a LAS file whose point data is compressed (LAZ): the point data
/// record format's two high bits (byte 104).
pub fn is_compressed(bytes: &[u8]) -> bool {
    bytes.starts_with(b"LASF") && bytes.get(104).is_some_and(|f| f & 0xC0 != 0)
}

/// The points of a LAS or LAZ file; LAZ is decompressed in a child process once
/// [`super::laz_child::isolate`] was called, in this one otherwise.
pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let declared = checked_count(bytes, max_points)?;
    if is_compressed(bytes)
        && let Some(points) = super::laz_child::decompress(bytes, max_points)
    {
        return points;
    }
    read_caught(bytes, declared)
}

/// [`read`] in this process, whatever [`super::laz_child::isolate`] said: what the child runs.
pub(super) fn read_in_process(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    read_caught(bytes, checked_count(bytes, max_points)?)
}

/// The header's point count, once [`check_header`] found it what the file holds.
fn checked_count(bytes: &[u8], max_points: usize) -> Result<u64, ReadError> {
    let raw = las::raw::Header::read_from(bytes)
        .map_err(|e| ReadError::whole(FORMAT, format!("not a readable LAS/LAZ header: {e}")))?;
    check_header(bytes, &raw, max_points)
}

/// [`read_checked`] with `laz`'s panics answered as a malformed file.
fn read_caught(bytes: &[u8], declared: u64) -> Result<Vec<[f64; 3]>, ReadError> {
    // laz indexes and slices by what the compressed stream says; a file the checks above
    // do not foresee can still make it panic. That is a malformed file, not a failure of the
    // server: caught and answered as one (under cargo-fuzz a panic still aborts, so fuzzing
    // keeps finding them).
    let compressed = is_compressed(bytes);
    std::panic::catch_unwind(|| read_checked(bytes, declared, compressed)).unwrap_or_else(|_| {
        Err(ReadError::whole(
            FORMAT,
            "the compressed point data is malformed (the LAZ decompressor could not read it)",
        ))
    })
}

/// The points of a file whose header [`check_header`] passed.
fn read_checked(bytes: &[u8], declared: u64, compressed: bool) -> Result<Vec<[f64; 3]>, ReadError> {
    let (counting, furthest) = Counting::new(bytes.to_vec());
    let at = || furthest.get();
    let mut reader = las::Reader::new(counting).map_err(|e| {
        ReadError::at_byte(FORMAT, at(), format!("not a readable LAS/LAZ header: {e}"))
    })?;
    let record = u64::from(reader.header().point_format().len()).max(1);
    let chunk = (CHUNK_BYTES / record).max(1);
    // Uncompressed, the count was checked against the records there; compressed, the vector
    // grows with what decompresses.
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
    // The crate reads the first EVLR whole, sizing its data by the u64 length it states.
    if let Some(evlr) = raw.evlr {
        let at = evlr.start_of_first_evlr;
        let fits = at
            .checked_add(60)
            .filter(|&data| data <= len)
            .and_then(|data| {
                let field = usize::try_from(at + 20).ok()?;
                let length = u64::from_le_bytes(bytes.get(field..field + 8)?.try_into().ok()?);
                (length <= len - data).then_some(())
            });
        if fits.is_none() {
            return Err(ReadError::at_byte(
                FORMAT,
                at,
                format!(
                    "the first EVLR, said to start at byte {at}, runs past the file's {len} bytes"
                ),
            ));
        }
    }
    let compressed = is_compressed(bytes);
    if compressed {
        check_laz(bytes, raw, start, declared)?;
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

/// The LAZ point data checked against what `laz` believes of it. `laz` reads the chunk table
/// that the i64 at the point data's start points at (or, where that offset is not past the
/// start, the one the file's last 8 bytes point at), sizes it by the number of chunks it
/// states, and with variable-size chunks indexes it by chunk as the points decompress. So the
/// table must lie inside the file, list no more chunks than there are points, and, for
/// variable-size chunks, be there and hold at least the header's points: a 535-byte file
/// whose table listed no chunk made `laz` index an empty table (found by fuzz/readers.sh).
fn check_laz(
    bytes: &[u8],
    raw: &las::raw::Header,
    start: u64,
    declared: u64,
) -> Result<(), ReadError> {
    let len = bytes.len() as u64;
    let i64_at = |at: u64| {
        let at = usize::try_from(at).ok()?;
        Some(i64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
    };
    let Some(first) = i64_at(start) else {
        return Err(ReadError::at_byte(
            FORMAT,
            start,
            "the LAZ point data ends before its chunk table offset",
        ));
    };
    let table = if first > start as i64 {
        Some((first, start))
    } else {
        // laz's fallback: a writer that could not seek back put the offset at the end.
        len.checked_sub(8)
            .and_then(|end| Some((i64_at(end)?, end)))
            .filter(|&(offset, _)| offset > start as i64)
    };
    if let Some((offset, named_at)) = table {
        let inside = u64::try_from(offset).ok().filter(|&o| o + 8 <= len);
        let Some(table) = inside else {
            return Err(ReadError::at_byte(
                FORMAT,
                named_at,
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
    let Some(vlr) = laz_vlr(bytes, raw) else {
        return Err(ReadError::whole(
            FORMAT,
            "the point data is compressed (LAZ) but the file has no readable laszip VLR",
        ));
    };
    // laz cuts each decompressed record into its items' sizes: they must make up the record.
    let record = u64::from(raw.point_data_record_length);
    if vlr.items_size() != record {
        return Err(ReadError::at_byte(
            FORMAT,
            105,
            format!(
                "the laszip VLR's items take {} bytes a point, the header's point records {record}",
                vlr.items_size()
            ),
        ));
    }
    if !vlr.uses_variable_size_chunks() || declared == 0 {
        return Ok(());
    }
    let mut cursor = std::io::Cursor::new(bytes);
    cursor.set_position(start);
    // The table is arithmetic-coded: laz's decoder asserts on a corrupt one (see `read`).
    let table = std::panic::catch_unwind(move || {
        laz::laszip::ChunkTable::read_from(&mut cursor, &vlr).map_err(|e| e.to_string())
    })
    .unwrap_or_else(|_| Err("the table's coding is corrupt".into()));
    let held: u64 = match table {
        Ok(table) => table
            .as_ref()
            .iter()
            .fold(0u64, |sum, e| sum.saturating_add(e.point_count)),
        Err(e) => {
            return Err(ReadError::at_byte(
                FORMAT,
                start,
                format!(
                    "the LAZ chunks are of variable size, and their chunk table cannot be read: {e}"
                ),
            ));
        }
    };
    if held < declared {
        return Err(ReadError::count_mismatch(
            FORMAT,
            Some(Location::Byte(COUNT_OFFSET)),
            declared,
            held,
            "the points the LAZ chunk table lists",
        ));
    }
    Ok(())
}

/// The laszip VLR (user "laszip encoded", record 22204) among the header's VLRs, parsed by
/// `laz`; `None` where the VLRs cannot be read or none is the laszip one.
fn laz_vlr(bytes: &[u8], raw: &las::raw::Header) -> Option<laz::LazVlr> {
    let mut cursor = std::io::Cursor::new(bytes);
    cursor.set_position(u64::from(raw.header_size));
    // Each VLR's header alone is 54 bytes: a count beyond what the file could hold is false.
    let count = u64::from(raw.number_of_variable_length_records).min(bytes.len() as u64 / 54);
    for _ in 0..count {
        let vlr = las::raw::Vlr::read_from(&mut cursor, false).ok()?;
        let user = vlr.user_id.split(|&b| b == 0).next().unwrap_or(&[]);
        if user == b"laszip encoded" && vlr.record_id == 22204 {
            return laz::LazVlr::from_buffer(&vlr.data).ok();
        }
    }
    None
}

/// A LAS file of `points` (LAZ when `compressed`), of LAS `version`, point format 0 at the
/// crate's default scale of 0.001, the way tests and fuzz seeds hand a cloud to [`read`], as
/// `ply::write_binary` does for PLY.
pub fn write(points: &[[f64; 3]], version: (u8, u8), compressed: bool) -> Vec<u8> {
    let mut builder = las::Builder::from(version);
    builder.point_format.is_compressed = compressed;
    let header = builder.into_header().expect("a default LAS header");
    let mut writer = las::Writer::new(std::io::Cursor::new(Vec::new()), header)
        .expect("an in-memory LAS writer");
    for p in points {
        let point = las::Point {
            x: p[0],
            y: p[1],
            z: p[2],
            ..Default::default()
        };
        writer.write_point(point).expect("an in-memory write");
    }
    writer
        .into_inner()
        .expect("a finished LAS file")
        .into_inner()
}

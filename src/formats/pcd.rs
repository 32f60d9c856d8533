//! PCD point files (the Point Cloud Library's format), `DATA ascii` and `DATA binary`.
//!
//! The `x`, `y` and `z` fields are read, whatever their `SIZE` and `TYPE`; other fields
//! (rgb, normals, intensity) are skipped. `DATA binary_compressed` (LZF) is refused with a
//! message saying how to convert it (`pcl_convert_pcd_ascii_binary`). An invalid point stored
//! as NaN (organized clouds do this) is an error naming it: the caller decides whether to drop
//! such points, not the reader.

use super::{Location, PointFormat, ReadError, capacity, non_finite, truncate};

const FORMAT: PointFormat = PointFormat::Pcd;

struct Field {
    name: String,
    size: usize,
    kind: u8,
    count: usize,
}

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let mut offset = 0;
    let mut line_no = 0;
    let mut names: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut kinds: Vec<u8> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut points_n: Option<usize> = None;
    let mut wh = (None, None);
    // The header line that states the count (POINTS, else WIDTH and HEIGHT).
    let mut count_line = 0;
    let data;
    loop {
        let Some(end) = bytes[offset..].iter().position(|&b| b == b'\n') else {
            return Err(ReadError::at_line(
                FORMAT,
                line_no + 1,
                "the header ends without a `DATA` line",
            ));
        };
        let raw = &bytes[offset..offset + end];
        offset += end + 1;
        line_no += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| ReadError::at_line(FORMAT, line_no, "the header is not ASCII text"))?
            .trim();
        let at = |m: String| ReadError::at_line(FORMAT, line_no, m);
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut words = line.split_ascii_whitespace();
        let key = words.next().unwrap_or("").to_ascii_uppercase();
        let rest: Vec<&str> = words.collect();
        let numbers = |rest: &[&str]| -> Result<Vec<usize>, ReadError> {
            rest.iter()
                .map(|w| {
                    w.parse().map_err(|_| {
                        at(format!(
                            "{key}: expected an integer, found {:?}",
                            truncate(w)
                        ))
                    })
                })
                .collect()
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = rest.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = numbers(&rest)?,
            "TYPE" => {
                kinds = rest
                    .iter()
                    .map(|s| s.bytes().next().unwrap_or(b'?').to_ascii_uppercase())
                    .collect();
                if let Some(k) = kinds.iter().find(|k| !matches!(k, b'I' | b'U' | b'F')) {
                    return Err(at(format!(
                        "TYPE: expected I, U or F, found {:?}",
                        *k as char
                    )));
                }
            }
            "COUNT" => counts = numbers(&rest)?,
            "WIDTH" => wh.0 = numbers(&rest)?.first().copied(),
            "HEIGHT" => wh.1 = numbers(&rest)?.first().copied(),
            "POINTS" => {
                points_n = numbers(&rest)?.first().copied();
                count_line = line_no;
            }
            "DATA" => {
                data = match rest.first().copied() {
                    Some("ascii") => false,
                    Some("binary") => true,
                    Some("binary_compressed") => {
                        return Err(at("DATA binary_compressed is not supported; convert the file to ascii or binary (pcl_convert_pcd_ascii_binary)".into()));
                    }
                    other => {
                        return Err(at(format!(
                            "DATA: expected ascii or binary, found {:?}",
                            other.unwrap_or("")
                        )));
                    }
                };
                break;
            }
            other => return Err(at(format!("unknown header keyword {:?}", truncate(other)))),
        }
    }
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err(ReadError::whole(
            FORMAT,
            format!(
                "FIELDS names {} fields, SIZE {}, TYPE {}, COUNT {}: they must agree",
                names.len(),
                sizes.len(),
                kinds.len(),
                counts.len()
            ),
        ));
    }
    let fields: Vec<Field> = (0..names.len())
        .map(|k| Field {
            name: names[k].clone(),
            size: sizes[k],
            kind: kinds[k],
            count: counts[k],
        })
        .collect();
    if let Some(f) = fields.iter().find(|f| {
        !matches!(
            (f.kind, f.size),
            (b'F', 4 | 8) | (b'I' | b'U', 1 | 2 | 4 | 8)
        )
    }) {
        return Err(ReadError::whole(
            FORMAT,
            format!(
                "field `{}`: TYPE {} with SIZE {} is not a PCD type",
                f.name, f.kind as char, f.size
            ),
        ));
    }
    let n = match (points_n, wh) {
        (Some(n), _) => n,
        (None, (Some(w), Some(h))) => w.checked_mul(h).ok_or_else(|| {
            ReadError::whole(FORMAT, format!("WIDTH {w} times HEIGHT {h} overflows"))
        })?,
        _ => {
            return Err(ReadError::whole(
                FORMAT,
                "the header gives neither POINTS nor WIDTH and HEIGHT",
            ));
        }
    };
    if n > max_points {
        return Err(ReadError::too_many(FORMAT, n as u64, max_points));
    }
    let count_at = Some(Location::Line(count_line.max(1)));
    // The bytes and values of one point, which the header states field by field.
    let mut stride = 0usize;
    let mut per_point = 0usize;
    for f in &fields {
        let bytes = f.count.checked_mul(f.size);
        match bytes.and_then(|b| stride.checked_add(b)) {
            Some(s) => stride = s,
            None => {
                return Err(ReadError::whole(
                    FORMAT,
                    format!(
                        "field `{}`: COUNT {} of SIZE {} overflows",
                        f.name, f.count, f.size
                    ),
                ));
            }
        }
        per_point = per_point.saturating_add(f.count);
    }
    // Value position (in values per point) and byte position of x, y, z.
    let mut axes = [(0usize, 0usize); 3];
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        let Some(k) = fields.iter().position(|f| f.name == *name) else {
            return Err(ReadError::whole(FORMAT, format!("FIELDS has no `{name}`")));
        };
        if fields[k].count == 0 {
            return Err(ReadError::whole(
                FORMAT,
                format!("field `{name}` has COUNT 0: a point needs its {name}"),
            ));
        }
        axes[a] = (
            fields[..k].iter().map(|f| f.count).sum(),
            fields[..k].iter().map(|f| f.count * f.size).sum(),
        );
    }
    let kind_of = |a: usize| {
        &fields[fields
            .iter()
            .position(|f| f.name == ["x", "y", "z"][a])
            .unwrap()]
    };
    if data {
        let available = bytes.len() - offset;
        let held = available / stride;
        if held < n {
            let start = offset + held * stride;
            return Err(ReadError {
                location: Some(Location::Byte(start as u64)),
                ..ReadError::count_mismatch(
                    FORMAT,
                    count_at,
                    n as u64,
                    held as u64,
                    &format!(
                        "truncated: point {held} of {n} needs {stride} bytes, the file has {}",
                        bytes.len() - start
                    ),
                )
            });
        }
        let mut points = Vec::with_capacity(n);
        for i in 0..n {
            let start = offset + i * stride;
            let p: [f64; 3] =
                std::array::from_fn(|a| decode(kind_of(a), &bytes[start + axes[a].1..]));
            if let Some(m) = non_finite(p) {
                return Err(ReadError::at_byte(
                    FORMAT,
                    start as u64,
                    format!("point {i}: {m}"),
                ));
            }
            points.push(p);
        }
        let end = offset + n * stride;
        if end != bytes.len() {
            return Err(ReadError {
                location: Some(Location::Byte(end as u64)),
                ..ReadError::count_mismatch(
                    FORMAT,
                    count_at,
                    n as u64,
                    held as u64,
                    &format!("{} bytes after the last point", bytes.len() - end),
                )
            });
        }
        Ok(points)
    } else {
        let text = std::str::from_utf8(&bytes[offset..]).map_err(|e| {
            ReadError::at_byte(
                FORMAT,
                (offset + e.valid_up_to()) as u64,
                "not ASCII text after DATA ascii",
            )
        })?;
        // The shortest point line is one-digit values, each with a separator.
        let mut points =
            Vec::with_capacity(capacity(n as u64, text.len(), per_point.saturating_mul(2)));
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(k, l)| (line_no + 1 + k, l.trim()))
            .filter(|(_, l)| !l.is_empty());
        for i in 0..n {
            let Some((line, t)) = lines.next() else {
                return Err(ReadError::count_mismatch(
                    FORMAT,
                    count_at,
                    n as u64,
                    i as u64,
                    "the file ends",
                ));
            };
            let values: Vec<&str> = t.split_ascii_whitespace().collect();
            if values.len() != per_point {
                return Err(ReadError::at_line(
                    FORMAT,
                    line,
                    format!(
                        "point {i}: expected {per_point} values, found {}",
                        values.len()
                    ),
                ));
            }
            let mut p = [0.0; 3];
            for a in 0..3 {
                let v = values[axes[a].0];
                p[a] = v.parse().map_err(|_| {
                    ReadError::at_line(
                        FORMAT,
                        line,
                        format!(
                            "point {i}: expected a number for {}, found {:?}",
                            ["x", "y", "z"][a],
                            truncate(v)
                        ),
                    )
                })?;
            }
            if let Some(m) = non_finite(p) {
                return Err(ReadError::at_line(FORMAT, line, format!("point {i}: {m}")));
            }
            points.push(p);
        }
        if let Some((line, _)) = lines.next() {
            return Err(ReadError::count_mismatch(
                FORMAT,
                count_at,
                n as u64,
                (n + 1 + lines.count()) as u64,
                &format!("the lines from {line} on are points too"),
            ));
        }
        Ok(points)
    }
}

fn decode(field: &Field, b: &[u8]) -> f64 {
    let le = |n: usize| -> u64 {
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(&b[..n]);
        u64::from_le_bytes(a)
    };
    match (field.kind, field.size) {
        (b'F', 4) => f32::from_bits(le(4) as u32) as f64,
        (b'F', _) => f64::from_bits(le(8)),
        (b'U', n) => le(n) as f64,
        (_, 1) => le(1) as u8 as i8 as f64,
        (_, 2) => le(2) as u16 as i16 as f64,
        (_, 4) => le(4) as u32 as i32 as f64,
        (_, _) => le(8) as i64 as f64,
    }
}

//! XYZ, PTS, TXT and CSV point files: one point per line, x y z first, any further columns
//! (intensity, colour, normals) ignored.
//!
//! Fields are split on whitespace, commas or semicolons. Empty lines and lines starting with
//! `#` or `//` are comments anywhere. Before the first point, a line that is not three numbers
//! is a header (a CSV's column names), and a line holding one integer is a PTS point count,
//! which the file must then match. After the first point, every line must be a point.

use super::{PointFormat, ReadError, coordinate, fields, truncate};

const FORMAT: PointFormat = PointFormat::Text;

pub fn read(bytes: &[u8]) -> Result<Vec<[f64; 3]>, ReadError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        ReadError::at_byte(
            FORMAT,
            e.valid_up_to() as u64,
            "not UTF-8 text (a binary file with a text extension?)",
        )
    })?;
    let mut points = Vec::new();
    let mut count: Option<(usize, usize)> = None;
    let mut header_lines = 0;
    for (k, line) in text.lines().enumerate() {
        let number = k + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        if points.is_empty() {
            let f: Vec<&str> = fields(line).collect();
            if f.len() == 1
                && count.is_none()
                && header_lines == 0
                && let Ok(n) = f[0].parse::<usize>()
            {
                count = Some((n, number));
                continue;
            }
            if f.len() < 3 || f[..3].iter().any(|x| x.parse::<f64>().is_err()) {
                header_lines += 1;
                if header_lines > 1 {
                    return Err(ReadError::at_line(
                        FORMAT,
                        number,
                        format!(
                            "expected a point (x y z), found {:?}; only one header line may precede the points",
                            truncate(line)
                        ),
                    ));
                }
                continue;
            }
        }
        let mut f = fields(line);
        let mut p = [0.0; 3];
        for (axis, c) in p.iter_mut().enumerate() {
            *c = coordinate(f.next(), axis).map_err(|m| ReadError::at_line(FORMAT, number, m))?;
        }
        points.push(p);
    }
    if let Some((n, line)) = count
        && n != points.len()
    {
        return Err(ReadError::at_line(
            FORMAT,
            line,
            format!(
                "the point count says {n}, the file holds {} points",
                points.len()
            ),
        ));
    }
    Ok(points)
}

/// The parameters as CSV: a comment naming pargcn, a header row, then `index,x,y,z,u,v` per
/// point in input order (the point in the caller's coordinates beside its parameters).
pub fn write_params(points: &[[f64; 3]], params: &[[f64; 2]]) -> String {
    use std::fmt::Write;
    let mut out = format!(
        "# {}: parameters of {} points\nindex,x,y,z,u,v\n",
        super::GENERATOR,
        points.len()
    );
    for (k, (p, uv)) in points.iter().zip(params).enumerate() {
        let _ = writeln!(
            out,
            "{k},{:?},{:?},{:?},{:?},{:?}",
            p[0], p[1], p[2], uv[0], uv[1]
        );
    }
    out
}

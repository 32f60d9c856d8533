//! XYZ, PTS, TXT and CSV point files: one point per line, x y z first, any further columns
//! (intensity, colour, normals) ignored.
//!
//! Empty lines and lines starting with `#` or `//` are comments anywhere. Before the first
//! point, a line that is not three numbers is a header (a CSV's column names), and a line
//! holding one integer is a PTS point count, which the file must then match. After the first
//! point, every line must be a point.
//!
//! The file's [`Dialect`] (what separates fields, and whether the decimal mark is a point or a
//! comma) is read from its first point line and then holds for every line: a European export
//! writes `5,6064;9,5542;0,4374` (semicolons between fields, decimal commas), which split on
//! every comma would be six numbers and a wrong point. A line that the dialect cannot read
//! unambiguously (`1,5 2,5 3,5`: commas inside whitespace-separated fields, or a field with both
//! marks) is an error naming it, never a guess.

use super::{Location, PointFormat, ReadError, coordinate, push_point, truncate};

const FORMAT: PointFormat = PointFormat::Text;

/// How a text point file writes its numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// Whitespace between fields, decimal points.
    Whitespace,
    /// Commas (and any whitespace) between fields, decimal points: the ordinary CSV.
    Comma,
    /// Semicolons (and any whitespace) between fields, decimal points or commas.
    Semicolon,
}

impl Dialect {
    /// The dialect of a line, or why it has none that reads it unambiguously.
    fn of(line: &str) -> Result<Dialect, String> {
        if line.contains(';') {
            return Ok(Dialect::Semicolon);
        }
        if !line.contains(',') {
            return Ok(Dialect::Whitespace);
        }
        // Whitespace-separated coordinates that each hold one comma between digits
        // (`1,5 2,5 3,5`) may be decimal commas or separators.
        let decimal_comma = |t: &str| {
            let t = t.trim_start_matches(['-', '+']);
            t.split_once(',').is_some_and(|(a, b)| {
                !a.is_empty()
                    && !b.is_empty()
                    && a.bytes().all(|c| c.is_ascii_digit())
                    && b.bytes().all(|c| c.is_ascii_digit())
            })
        };
        let tokens: Vec<&str> = line.split_whitespace().take(3).collect();
        if tokens.len() >= 2 && tokens.iter().filter(|t| decimal_comma(t)).count() >= 2 {
            return Err(format!(
                "{:?} has commas inside whitespace-separated fields: decimal commas or field \
                 separators? Write decimal points, or semicolons between fields",
                truncate(line)
            ));
        }
        Ok(Dialect::Comma)
    }

    /// The fields of a line, the first three (the coordinates) with a decimal comma turned into
    /// a point; an error for a coordinate this dialect cannot read as one number. Columns after
    /// the coordinates are ignored, so they are not checked.
    fn fields(self, line: &str) -> Result<Vec<std::borrow::Cow<'_, str>>, String> {
        use std::borrow::Cow;
        if self == Dialect::Comma && line.contains(';') && line.contains(',') {
            return Err(format!(
                "{:?} has semicolons and commas, and the first point line separates its fields by commas: decimal commas or separators?",
                truncate(line)
            ));
        }
        let separator = |c: char| {
            c.is_whitespace()
                || match self {
                    Dialect::Whitespace => false,
                    Dialect::Comma => c == ',' || c == ';',
                    Dialect::Semicolon => c == ';',
                }
        };
        line.split(separator)
            .filter(|f| !f.is_empty())
            .enumerate()
            .map(|(k, f)| match self {
                _ if k >= 3 => Ok(Cow::Borrowed(f)),
                Dialect::Semicolon if f.contains(',') => {
                    if f.contains('.') || f.matches(',').count() > 1 {
                        Err(format!(
                            "{:?} has both decimal marks, or several commas, in one coordinate",
                            truncate(f)
                        ))
                    } else {
                        Ok(Cow::Owned(f.replace(',', ".")))
                    }
                }
                Dialect::Whitespace if f.contains(',') || f.contains(';') => Err(format!(
                    "{:?}: a separator the first point line did not use",
                    truncate(f)
                )),
                _ => Ok(Cow::Borrowed(f)),
            })
            .collect()
    }
}

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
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
    let mut dialect: Option<Dialect> = None;
    for (k, line) in text.lines().enumerate() {
        let number = k + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let at = |m: String| ReadError::at_line(FORMAT, number, m);
        let this = match dialect {
            Some(d) => d,
            None => {
                let f: Vec<&str> = line
                    .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
                    .filter(|f| !f.is_empty())
                    .collect();
                if f.len() == 1
                    && count.is_none()
                    && header_lines == 0
                    && let Ok(n) = f[0].parse::<usize>()
                {
                    if n > max_points {
                        return Err(ReadError::too_many(FORMAT, n as u64, max_points));
                    }
                    count = Some((n, number));
                    continue;
                }
                let numeric = |d: Dialect| {
                    d.fields(line).is_ok_and(|f| {
                        f.len() >= 3 && f[..3].iter().all(|x| x.parse::<f64>().is_ok())
                    })
                };
                match Dialect::of(line) {
                    Ok(d) if numeric(d) => {
                        dialect = Some(d);
                        d
                    }
                    Err(m) if header_lines > 0 || f.iter().all(|x| x.parse::<f64>().is_ok()) => {
                        return Err(at(m));
                    }
                    _ => {
                        header_lines += 1;
                        if header_lines > 1 {
                            return Err(at(format!(
                                "expected a point (x y z), found {:?}; only one header line may precede the points",
                                truncate(line)
                            )));
                        }
                        continue;
                    }
                }
            }
        };
        let f = this.fields(line).map_err(at)?;
        let mut f = f.iter().map(|c| c.as_ref());
        let mut p = [0.0; 3];
        for (axis, c) in p.iter_mut().enumerate() {
            *c = coordinate(f.next(), axis).map_err(at)?;
        }
        push_point(&mut points, p, max_points, FORMAT)?;
    }
    if let Some((n, line)) = count
        && n != points.len()
    {
        return Err(ReadError::count_mismatch(
            FORMAT,
            Some(Location::Line(line)),
            n as u64,
            points.len() as u64,
            "the PTS count line",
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

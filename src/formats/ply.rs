//! PLY point files (Turk's polygon format): ascii, binary little endian and binary big endian.
//!
//! The `vertex` element's `x`, `y` and `z` are read, as whatever scalar type the header gives
//! them; every other vertex property and every other element (faces, edges, materials) is
//! parsed past and ignored. The file must hold exactly the elements its header counts:
//! truncated data and data after the last element are both errors, since either means the
//! header's counts are wrong and the coordinates cannot be trusted.

use super::{Location, PointFormat, ReadError, capacity, non_finite, truncate};

const FORMAT: PointFormat = PointFormat::Ply;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Debug, Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Scalar> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn decode(self, b: &[u8], encoding: Encoding) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().unwrap();
                (if encoding == Encoding::Big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug)]
enum Property {
    Scalar { name: String, kind: Scalar },
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
    /// The header line that declares it.
    line: usize,
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the data, and the line it starts on.
    data: usize,
    data_line: usize,
}

pub fn read(bytes: &[u8], max_points: usize) -> Result<Vec<[f64; 3]>, ReadError> {
    let header = header(bytes)?;
    let Some(vertex) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(ReadError::whole(
            FORMAT,
            "the header declares no `vertex` element",
        ));
    };
    let axes = {
        let props = &header.elements[vertex].properties;
        let find = |axis: &str| {
            props
                .iter()
                .position(|p| matches!(p, Property::Scalar { name, .. } if name == axis))
        };
        let mut axes = [0; 3];
        for (a, name) in ["x", "y", "z"].iter().enumerate() {
            axes[a] = find(name).ok_or_else(|| {
                ReadError::whole(
                    FORMAT,
                    format!("the `vertex` element has no scalar property `{name}`"),
                )
            })?;
        }
        axes
    };
    let declared = header.elements[vertex].count;
    if declared > max_points {
        return Err(ReadError::too_many(FORMAT, declared as u64, max_points));
    }
    match header.encoding {
        Encoding::Ascii => ascii(bytes, &header, vertex, axes),
        _ => binary(bytes, &header, vertex, axes),
    }
}

/// The error of a vertex count that the data does not match: `held` vertices are there.
fn vertex_mismatch(header: &Header, vertex: usize, held: usize, detail: &str) -> ReadError {
    let element = &header.elements[vertex];
    ReadError::count_mismatch(
        FORMAT,
        Some(Location::Line(element.line)),
        element.count as u64,
        held as u64,
        detail,
    )
}

fn header(bytes: &[u8]) -> Result<Header, ReadError> {
    let mut offset = 0;
    let mut line_no = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some(end) = bytes[offset..].iter().position(|&b| b == b'\n') else {
            return Err(ReadError::at_line(
                FORMAT,
                line_no + 1,
                if line_no == 0 {
                    "expected `ply` on the first line".to_string()
                } else {
                    "the header ends without `end_header`".to_string()
                },
            ));
        };
        let raw = &bytes[offset..offset + end];
        offset += end + 1;
        line_no += 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| ReadError::at_line(FORMAT, line_no, "the header is not ASCII text"))?
            .trim_end_matches('\r')
            .trim();
        let at = |m: String| ReadError::at_line(FORMAT, line_no, m);
        let mut words = line.split_ascii_whitespace();
        let keyword = words.next().unwrap_or("");
        if line_no == 1 {
            if line != "ply" {
                return Err(at(format!(
                    "expected `ply`, found {:?}: not a PLY file",
                    truncate(line)
                )));
            }
            continue;
        }
        match keyword {
            "format" => {
                encoding = Some(match words.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Little,
                    Some("binary_big_endian") => Encoding::Big,
                    other => {
                        return Err(at(format!(
                            "expected ascii, binary_little_endian or binary_big_endian, found {:?}",
                            other.unwrap_or("")
                        )));
                    }
                });
            }
            "comment" | "obj_info" | "" => {}
            "element" => {
                let (Some(name), Some(count)) = (words.next(), words.next()) else {
                    return Err(at("expected `element NAME COUNT`".into()));
                };
                let count = count.parse().map_err(|_| {
                    at(format!(
                        "expected a count for element `{name}`, found {count:?}"
                    ))
                })?;
                elements.push(Element {
                    name: name.into(),
                    count,
                    properties: Vec::new(),
                    line: line_no,
                });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(at("a property before any element".into()));
                };
                let ty = |w: Option<&str>| {
                    let w = w.unwrap_or("");
                    Scalar::parse(w).ok_or_else(|| at(format!("unknown property type {w:?}")))
                };
                let first = words.next();
                let property = if first == Some("list") {
                    let count = ty(words.next())?;
                    let item = ty(words.next())?;
                    Property::List { count, item }
                } else {
                    let kind = ty(first)?;
                    let Some(name) = words.next() else {
                        return Err(at("expected `property TYPE NAME`".into()));
                    };
                    Property::Scalar {
                        name: name.into(),
                        kind,
                    }
                };
                element.properties.push(property);
            }
            "end_header" => break,
            other => return Err(at(format!("unknown header keyword {:?}", truncate(other)))),
        }
    }
    let encoding =
        encoding.ok_or_else(|| ReadError::whole(FORMAT, "the header has no `format` line"))?;
    Ok(Header {
        encoding,
        elements,
        data: offset,
        data_line: line_no + 1,
    })
}

fn ascii(
    bytes: &[u8],
    header: &Header,
    vertex: usize,
    axes: [usize; 3],
) -> Result<Vec<[f64; 3]>, ReadError> {
    let text = std::str::from_utf8(&bytes[header.data..]).map_err(|e| {
        ReadError::at_byte(
            FORMAT,
            (header.data + e.valid_up_to()) as u64,
            "not ASCII text in an ascii PLY",
        )
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(k, l)| (header.data_line + k, l.trim()))
        .filter(|(_, l)| !l.is_empty());
    // The shortest vertex line is three one-digit numbers and a newline.
    let mut points = Vec::with_capacity(capacity(
        header.elements[vertex].count as u64,
        bytes.len() - header.data,
        6,
    ));
    for (e, element) in header.elements.iter().enumerate() {
        for instance in 0..element.count {
            let Some((line, text)) = lines.next() else {
                if e == vertex {
                    return Err(vertex_mismatch(header, vertex, instance, "the file ends"));
                }
                return Err(ReadError::whole(
                    FORMAT,
                    format!(
                        "the file ends after {instance} of the {} `{}` entries its header declares (are the element counts right?)",
                        element.count, element.name
                    ),
                ));
            };
            if e != vertex {
                continue;
            }
            let values: Vec<&str> = text.split_ascii_whitespace().collect();
            let mut p = [0.0; 3];
            for (a, &column) in axes.iter().enumerate() {
                let name = ["x", "y", "z"][a];
                let field = values.get(column).ok_or_else(|| {
                    ReadError::at_line(FORMAT, line, format!("vertex {instance}: expected {name} in column {}, the line has {} values", column + 1, values.len()))
                })?;
                p[a] = field.parse().map_err(|_| {
                    ReadError::at_line(
                        FORMAT,
                        line,
                        format!(
                            "vertex {instance}: expected a number for {name}, found {:?}",
                            truncate(field)
                        ),
                    )
                })?;
            }
            if let Some(m) = non_finite(p) {
                return Err(ReadError::at_line(
                    FORMAT,
                    line,
                    format!("vertex {instance}: {m}"),
                ));
            }
            points.push(p);
        }
    }
    if let Some((line, _)) = lines.next() {
        if vertex + 1 == header.elements.len() {
            let held = points.len() + 1 + lines.count();
            return Err(vertex_mismatch(
                header,
                vertex,
                held,
                &format!("the lines from {line} on are vertices too"),
            ));
        }
        return Err(ReadError::at_line(
            FORMAT,
            line,
            "data after the last element the header declares (is the vertex count wrong?)",
        ));
    }
    Ok(points)
}

fn binary(
    bytes: &[u8],
    header: &Header,
    vertex: usize,
    axes: [usize; 3],
) -> Result<Vec<[f64; 3]>, ReadError> {
    let mut offset = header.data;
    let record: usize = header.elements[vertex]
        .properties
        .iter()
        .map(|p| match p {
            Property::Scalar { kind, .. } => kind.size(),
            Property::List { count, .. } => count.size(),
        })
        .sum();
    let mut points = Vec::with_capacity(capacity(
        header.elements[vertex].count as u64,
        bytes.len() - header.data,
        record,
    ));
    let need = |offset: usize, size: usize, what: &dyn Fn() -> String| {
        if bytes.len() < offset + size {
            Err(ReadError::at_byte(
                FORMAT,
                offset as u64,
                format!(
                    "truncated: {} needs {size} more bytes, the file has {}",
                    what(),
                    bytes.len() - offset.min(bytes.len())
                ),
            ))
        } else {
            Ok(())
        }
    };
    for (e, element) in header.elements.iter().enumerate() {
        // An element without properties takes no bytes, however many it counts.
        if element.properties.is_empty() {
            continue;
        }
        // Data that ends inside the vertex element: the count disagrees with the data.
        let short = |err: ReadError, instance: usize| {
            if e != vertex {
                return err;
            }
            ReadError {
                location: err.location,
                ..vertex_mismatch(header, vertex, instance, &err.message)
            }
        };
        for instance in 0..element.count {
            let start = offset;
            let mut p = [0.0; 3];
            for (k, property) in element.properties.iter().enumerate() {
                let what = || format!("{} {instance} of {}", element.name, element.count);
                match property {
                    Property::Scalar { kind, .. } => {
                        need(offset, kind.size(), &what).map_err(|err| short(err, instance))?;
                        if e == vertex
                            && let Some(a) = axes.iter().position(|&c| c == k)
                        {
                            p[a] = kind.decode(&bytes[offset..], header.encoding);
                        }
                        offset += kind.size();
                    }
                    Property::List { count, item, .. } => {
                        need(offset, count.size(), &what).map_err(|err| short(err, instance))?;
                        let n = count.decode(&bytes[offset..], header.encoding);
                        if !(0.0..=u32::MAX as f64).contains(&n) {
                            return Err(ReadError::at_byte(
                                FORMAT,
                                offset as u64,
                                format!("{}: a list length of {n}", what()),
                            ));
                        }
                        offset += count.size();
                        let size = n as usize * item.size();
                        need(offset, size, &what).map_err(|err| short(err, instance))?;
                        offset += size;
                    }
                }
            }
            if e == vertex {
                if let Some(m) = non_finite(p) {
                    return Err(ReadError::at_byte(
                        FORMAT,
                        start as u64,
                        format!("vertex {instance}: {m}"),
                    ));
                }
                points.push(p);
            }
        }
    }
    let lists = header.elements[vertex]
        .properties
        .iter()
        .any(|p| matches!(p, Property::List { .. }));
    if offset != bytes.len() && vertex + 1 == header.elements.len() && !lists {
        let held = points.len() + (bytes.len() - offset) / record.max(1);
        return Err(ReadError {
            location: Some(Location::Byte(offset as u64)),
            ..vertex_mismatch(
                header,
                vertex,
                held,
                &format!("{} bytes after the last vertex", bytes.len() - offset),
            )
        });
    }
    if offset != bytes.len() {
        return Err(ReadError::at_byte(
            FORMAT,
            offset as u64,
            format!(
                "{} bytes after the last element the header declares (is the vertex count wrong?)",
                bytes.len() - offset
            ),
        ));
    }
    Ok(points)
}

/// A binary little-endian PLY of `points` with double coordinates and no other property,
/// the way tests and examples hand a cloud to [`read`].
pub fn write_binary(points: &[[f64; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment {}\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nend_header\n",
        crate::formats::GENERATOR,
        points.len()
    )
    .into_bytes();
    for p in points {
        for c in p {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    out
}

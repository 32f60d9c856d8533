//! The pipeline's edge: point files in, CAD files out.
//!
//! Readers turn a scan (PLY, XYZ/PTS/TXT/CSV, OBJ, PCD, LAS/LAZ, E57) into the caller's points;
//! writers turn a fitted surface into STEP, IGES, OBJ, STL or a CSV of the parameters. The
//! geometry never imports this module: the pipeline's request holds plain points, and its
//! response a plain surface.
//!
//! The text formats and PLY and PCD are read by hand: each needs only its vertex coordinates,
//! and a malformed file must be answered with the line or byte offset where it goes wrong and
//! what was expected there, which the general-purpose crates do not report. LAS/LAZ (`las`,
//! with its pure-Rust `laz`) and E57 (`e57`) are read with their crates: their containers are
//! far larger than the coordinates we take from them.

#[cfg(any(feature = "las", feature = "e57"))]
mod counting;
#[cfg(feature = "e57")]
pub mod e57;
pub mod iges;
#[cfg(feature = "las")]
pub mod las;
#[cfg(feature = "las")]
pub mod laz_child;
pub mod mesh;
pub mod obj;
pub mod pcd;
pub mod ply;
pub mod step;
pub mod text;

use std::fmt;

/// A point-file format, named by a file extension or a content type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointFormat {
    Ply,
    /// XYZ, PTS, TXT and CSV: one point per line.
    Text,
    Obj,
    Pcd,
    Las,
    E57,
}

/// The extensions [`PointFormat::from_name`] knows, for error messages.
pub const POINT_EXTENSIONS: &str = ".ply, .xyz, .pts, .txt, .csv, .obj, .pcd, .las, .laz, .e57";

impl PointFormat {
    /// The format a file name's extension names (case-insensitive), if any.
    pub fn from_name(name: &str) -> Option<PointFormat> {
        let ext = name.rsplit_once('.')?.1.to_ascii_lowercase();
        Some(match ext.as_str() {
            "ply" => PointFormat::Ply,
            "xyz" | "pts" | "txt" | "csv" | "asc" => PointFormat::Text,
            "obj" => PointFormat::Obj,
            "pcd" => PointFormat::Pcd,
            "las" | "laz" => PointFormat::Las,
            "e57" => PointFormat::E57,
            _ => return None,
        })
    }

    /// The format a content type names, if any (`text/csv`, `model/obj`, `application/vnd.las`, ...).
    pub fn from_content_type(content_type: &str) -> Option<PointFormat> {
        let essence = content_type.split(';').next()?.trim().to_ascii_lowercase();
        Some(match essence.as_str() {
            "application/ply" | "model/ply" | "application/x-ply" => PointFormat::Ply,
            "text/csv" | "text/plain" | "chemical/x-xyz" => PointFormat::Text,
            "model/obj" | "text/x-obj" => PointFormat::Obj,
            "application/pcd" | "application/x-pcd" => PointFormat::Pcd,
            "application/vnd.las" | "application/vnd.laszip" => PointFormat::Las,
            "model/e57" | "application/e57" => PointFormat::E57,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            PointFormat::Ply => "PLY",
            PointFormat::Text => "XYZ",
            PointFormat::Obj => "OBJ",
            PointFormat::Pcd => "PCD",
            PointFormat::Las => "LAS",
            PointFormat::E57 => "E57",
        }
    }
}

/// Where in a file a reader stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a text file or header.
    Line(usize),
    /// Byte offset from the start of the file.
    Byte(u64),
}

/// Why a point file could not be read: the format, where, and what was expected there.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub format: &'static str,
    pub location: Option<Location>,
    pub message: String,
    /// Set when the file declares (or holds) more points than the reader was allowed to
    /// take: (points, the limit). The service answers this with a 413, not a 422.
    pub exceeds: Option<(u64, usize)>,
}

impl ReadError {
    pub fn at_line(format: PointFormat, line: usize, message: impl Into<String>) -> ReadError {
        ReadError {
            format: format.name(),
            location: Some(Location::Line(line)),
            message: message.into(),
            exceeds: None,
        }
    }

    pub fn at_byte(format: PointFormat, offset: u64, message: impl Into<String>) -> ReadError {
        ReadError {
            format: format.name(),
            location: Some(Location::Byte(offset)),
            message: message.into(),
            exceeds: None,
        }
    }

    pub fn whole(format: PointFormat, message: impl Into<String>) -> ReadError {
        ReadError {
            format: format.name(),
            location: None,
            message: message.into(),
            exceeds: None,
        }
    }

    /// The one error of every reader whose header count disagrees with its data: both numbers,
    /// at `location` (the header's count, or where the data runs short), and what was found
    /// there (`detail`, may be empty). `held` is the points the data holds.
    pub fn count_mismatch(
        format: PointFormat,
        location: Option<Location>,
        declared: u64,
        held: u64,
        detail: &str,
    ) -> ReadError {
        let detail = if detail.is_empty() {
            String::new()
        } else {
            format!(" ({detail})")
        };
        ReadError {
            format: format.name(),
            location,
            message: format!(
                "the header declares {declared} points, the data holds {held}{detail}; the header's count and the data must agree"
            ),
            exceeds: None,
        }
    }

    /// A file with more points than the reader may take (`limit`), refused before any point is
    /// read: `points` is the header's count or, for a file without one, the points so far.
    pub fn too_many(format: PointFormat, points: u64, limit: usize) -> ReadError {
        ReadError {
            format: format.name(),
            location: None,
            message: format!("the file has {points} points, more than the {limit} allowed"),
            exceeds: Some((points, limit)),
        }
    }
}

/// What a reader may allocate for `declared` points of at least `record` bytes each, with
/// `available` bytes left in the file: never more than the data could hold, so that a header's
/// promise costs nothing until the bytes behind it are there.
pub(crate) fn capacity(declared: u64, available: usize, record: usize) -> usize {
    declared.min((available / record.max(1)) as u64) as usize
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self.location {
            Some(Location::Line(l)) => {
                write!(f, "{} file, line {l}: {}", self.format, self.message)
            }
            Some(Location::Byte(b)) => {
                write!(f, "{} file, byte {b}: {}", self.format, self.message)
            }
            None => write!(f, "{} file: {}", self.format, self.message),
        }
    }
}

impl std::error::Error for ReadError {}

impl From<ReadError> for crate::Error {
    fn from(e: ReadError) -> crate::Error {
        match e.exceeds {
            Some((points, limit)) => crate::Error::TooManyPoints { points, limit },
            None => crate::Error::PointFile {
                message: e.to_string(),
            },
        }
    }
}

#[cfg(any(feature = "las", feature = "e57"))]
pub(crate) use counting::Counting;

/// The error for a format this build cannot read (its cargo feature is off).
#[cfg(not(all(feature = "las", feature = "e57")))]
fn without_feature(format: PointFormat, feature: &str) -> ReadError {
    ReadError::whole(
        format,
        format!("this build of pargcn reads no such files (built without the `{feature}` feature)"),
    )
}

/// The points of a file in `format`, in file order, with no limit but the file's own size.
pub fn read_points(bytes: &[u8], format: PointFormat) -> Result<Vec<[f64; 3]>, ReadError> {
    read_points_at_most(bytes, format, usize::MAX)
}

/// The points of a file in `format`, in file order, at most `max_points` of them.
///
/// Every coordinate is finite and the file has at least one point, or the error says which
/// point (by line or byte offset) is not. A reader allocates for no more points than its
/// bytes can hold, however many its header declares, and a header count above `max_points`
/// is refused before any point is read ([`ReadError::exceeds`]), so that a file's memory is
/// bounded by its size and by the caller's budget, never by what its header says.
pub fn read_points_at_most(
    bytes: &[u8],
    format: PointFormat,
    max_points: usize,
) -> Result<Vec<[f64; 3]>, ReadError> {
    let points = match format {
        PointFormat::Ply => ply::read(bytes, max_points)?,
        PointFormat::Text => text::read(bytes, max_points)?,
        PointFormat::Obj => obj::read(bytes, max_points)?,
        PointFormat::Pcd => pcd::read(bytes, max_points)?,
        #[cfg(feature = "las")]
        PointFormat::Las => las::read(bytes, max_points)?,
        #[cfg(feature = "e57")]
        PointFormat::E57 => e57::read(bytes, max_points)?,
        #[cfg(not(feature = "las"))]
        PointFormat::Las => return Err(without_feature(format, "las")),
        #[cfg(not(feature = "e57"))]
        PointFormat::E57 => return Err(without_feature(format, "e57")),
    };
    if points.is_empty() {
        return Err(ReadError::whole(format, "the file holds no points"));
    }
    Ok(points)
}

/// Appends `p`, unless the file already gave the `max_points` it may: then the error of
/// [`ReadError::too_many`], for the formats whose files state no count to check up front.
pub(crate) fn push_point(
    points: &mut Vec<[f64; 3]>,
    p: [f64; 3],
    max_points: usize,
    format: PointFormat,
) -> Result<(), ReadError> {
    if points.len() >= max_points {
        return Err(ReadError::too_many(
            format,
            points.len() as u64 + 1,
            max_points,
        ));
    }
    points.push(p);
    Ok(())
}

/// A text line's fields, split on whitespace, commas and semicolons.
pub(crate) fn fields(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_whitespace() || c == ',' || c == ';')
        .filter(|f| !f.is_empty())
}

/// A coordinate of a text format: a finite number, or a message saying what was found.
pub(crate) fn coordinate(field: Option<&str>, axis: usize) -> Result<f64, String> {
    let name = ["x", "y", "z"][axis];
    let field =
        field.ok_or_else(|| format!("expected 3 coordinates, found {axis} ({name} missing)"))?;
    let value: f64 = field
        .parse()
        .map_err(|_| format!("expected a number for {name}, found {:?}", truncate(field)))?;
    if !value.is_finite() {
        return Err(format!("{name} is {field}, not a finite number"));
    }
    Ok(value)
}

/// `s` cut to 32 characters, for quoting a file's content in a message.
pub(crate) fn truncate(s: &str) -> String {
    match s.char_indices().nth(32) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// The non-finite axis of a point, as a message, if any.
pub(crate) fn non_finite(p: [f64; 3]) -> Option<String> {
    let axis = p.iter().position(|c| !c.is_finite())?;
    Some(format!(
        "{} is {}, not a finite number",
        ["x", "y", "z"][axis],
        p[axis]
    ))
}

/// What the written files name as their generator.
pub const GENERATOR: &str = concat!("pargcn ", env!("CARGO_PKG_VERSION"));

/// The current UTC time as `YYYY-MM-DDTHH:MM:SS`, for file headers.
pub(crate) fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// A file format of the answer: the fitted surface for CAD (STEP, IGES), a triangulation of
/// it (OBJ, STL), or the parameters (CSV).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnswerFormat {
    Step,
    Iges,
    Obj,
    Stl,
    Csv,
}

/// The extensions [`AnswerFormat::from_name`] knows, for error messages.
pub const ANSWER_EXTENSIONS: &str = ".step, .stp, .igs, .iges, .obj, .stl, .csv";

impl AnswerFormat {
    pub const ALL: [AnswerFormat; 5] = [
        AnswerFormat::Step,
        AnswerFormat::Iges,
        AnswerFormat::Obj,
        AnswerFormat::Stl,
        AnswerFormat::Csv,
    ];

    /// The format an output file name's extension names.
    pub fn from_name(name: &str) -> Option<AnswerFormat> {
        let ext = name.rsplit_once('.')?.1.to_ascii_lowercase();
        Some(match ext.as_str() {
            "step" | "stp" => AnswerFormat::Step,
            "igs" | "iges" => AnswerFormat::Iges,
            "obj" => AnswerFormat::Obj,
            "stl" => AnswerFormat::Stl,
            "csv" => AnswerFormat::Csv,
            _ => return None,
        })
    }

    /// The format a media type names (`model/step`, ...), with the older `application/`
    /// spellings CAD tools also send.
    pub fn from_media_type(media: &str) -> Option<AnswerFormat> {
        Some(match media {
            "model/step" | "application/step" | "model/step+zip" => AnswerFormat::Step,
            "model/iges" | "application/iges" => AnswerFormat::Iges,
            "model/obj" => AnswerFormat::Obj,
            "model/stl" | "application/sla" | "model/x.stl-binary" => AnswerFormat::Stl,
            "text/csv" => AnswerFormat::Csv,
            _ => return None,
        })
    }

    pub fn media_type(self) -> &'static str {
        match self {
            AnswerFormat::Step => "model/step",
            AnswerFormat::Iges => "model/iges",
            AnswerFormat::Obj => "model/obj",
            AnswerFormat::Stl => "model/stl",
            AnswerFormat::Csv => "text/csv",
        }
    }

    /// The format's name with its article, for messages ("an IGES answer").
    pub fn article_name(self) -> &'static str {
        match self {
            AnswerFormat::Step => "a STEP",
            AnswerFormat::Iges => "an IGES",
            AnswerFormat::Obj => "an OBJ",
            AnswerFormat::Stl => "an STL",
            AnswerFormat::Csv => "a CSV",
        }
    }

    pub fn extension(self) -> &'static str {
        match self {
            AnswerFormat::Step => "step",
            AnswerFormat::Iges => "igs",
            AnswerFormat::Obj => "obj",
            AnswerFormat::Stl => "stl",
            AnswerFormat::Csv => "csv",
        }
    }
}

/// The answer as a file of `format`: `points` are the request's (for the CSV), `resolution`
/// the mesh grid of OBJ and STL ([`mesh::DEFAULT_RESOLUTION`] when `None`).
pub fn write_answer(
    format: AnswerFormat,
    shape: &crate::shape::Shape,
    params: &[[f64; 2]],
    points: &[[f64; 3]],
    resolution: Option<usize>,
) -> crate::Result<Vec<u8>> {
    if format == AnswerFormat::Csv {
        return Ok(text::write_params(points, params).into_bytes());
    }
    if shape.faces.is_empty() {
        return Err(crate::Error::InvalidOption {
            field: "fit",
            reason: format!(
                "{} answer needs a surface, and `fit` is null; ask for a fit, or for JSON or CSV",
                format.article_name()
            ),
        });
    }
    let resolution = resolution.unwrap_or(mesh::DEFAULT_RESOLUTION);
    if !(1..=mesh::MAX_RESOLUTION).contains(&resolution) {
        return Err(crate::Error::InvalidOption {
            field: "resolution",
            reason: format!("must be in 1..={}, got {resolution}", mesh::MAX_RESOLUTION),
        });
    }
    Ok(match format {
        AnswerFormat::Step => step::write(shape, "pargcn surface").into_bytes(),
        AnswerFormat::Iges => iges::write(shape, "pargcn surface").into_bytes(),
        AnswerFormat::Obj => mesh::write_obj(shape, resolution).into_bytes(),
        AnswerFormat::Stl => mesh::write_stl(shape, resolution),
        AnswerFormat::Csv => unreachable!("answered above"),
    })
}

/// The request of a point file: its points, with every other field from `options` (a JSON
/// object of the request's keys without `points`; empty for all defaults). A request JSON
/// in place of the point file keeps its own fields, `options` overriding them. A point file
/// with more than `max_points` points is refused before its points are read.
pub fn request_from_file(
    bytes: &[u8],
    format: Option<PointFormat>,
    options: &[u8],
    max_points: usize,
) -> Result<crate::pipeline::Request, crate::pipeline::request::JsonError> {
    use crate::pipeline::request::JsonError;
    let options = if options.iter().all(u8::is_ascii_whitespace) {
        serde_json::Map::new()
    } else {
        match serde_json::from_slice::<serde_json::Value>(options) {
            Ok(serde_json::Value::Object(map)) => map,
            Ok(_) => {
                return Err(JsonError::Malformed(
                    "the options are not a JSON object".into(),
                ));
            }
            Err(e) => {
                return Err(JsonError::Malformed(format!(
                    "the options are not JSON: {e}"
                )));
            }
        }
    };
    // A point file: the options are parsed as a request of no points (strictly, as any
    // request), and the file's points go into it as read, never through JSON.
    let (map, points) = match format {
        Some(format) => {
            if options.contains_key("points") {
                return Err(JsonError::Invalid(crate::Error::InvalidOption {
                    field: "points",
                    reason:
                        "the points come from the cloud file; leave `points` out of the options"
                            .into(),
                }));
            }
            let points = read_points_at_most(bytes, format, max_points)
                .map_err(|e| JsonError::Invalid(e.into()))?;
            let mut map = options;
            map.insert("points".into(), serde_json::Value::Array(Vec::new()));
            (map, Some(points))
        }
        None => match serde_json::from_slice::<serde_json::Value>(bytes) {
            Ok(serde_json::Value::Object(mut map)) => {
                map.extend(options);
                (map, None)
            }
            Ok(_) => {
                return Err(JsonError::Malformed(
                    "the request is not a JSON object".into(),
                ));
            }
            Err(e) => return Err(JsonError::Malformed(e.to_string())),
        },
    };
    let body = serde_json::to_vec(&serde_json::Value::Object(map))
        .map_err(|e| JsonError::Malformed(e.to_string()))?;
    let mut request = crate::pipeline::Request::from_json(&body)?;
    if let Some(points) = points {
        request.points = points;
    }
    Ok(request)
}

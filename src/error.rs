//! Why a cloud could not be parameterized, said so that a person can act on it.
//!
//! Every failure of the pipeline is one variant of [`Error`], carrying the offending point,
//! boundary position or field. [`Error::kind`] is a stable machine-readable name (the HTTP
//! service turns it into a problem+json `type`), [`Error::field`] a JSON-pointer-like path into
//! the request, and `Display` the sentence for a log or a terminal.

use std::fmt;

/// A failure of the pipeline, caused by its input.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// The request has no points at all.
    EmptyCloud,
    /// `points[point][axis]` is NaN or infinite.
    NonFiniteCoordinate { point: usize, axis: usize },
    /// Two points have identical coordinates (`first < second`).
    DuplicatePoints { first: usize, second: usize },
    /// The boundary has `count` points, fewer than the `needed` (three to span a domain; four
    /// when its corners are to be found, as a detected or ordered boundary's are).
    TooFewBoundaryPoints { count: usize, needed: usize },
    /// `boundary.indices` and `boundary.uv` differ in length.
    BoundaryLengthMismatch { indices: usize, uv: usize },
    /// `boundary.indices[position]` names no point.
    BoundaryIndexOutOfRange {
        position: usize,
        index: usize,
        points: usize,
    },
    /// `boundary.indices[position]` repeats `boundary.indices[first_position]`.
    BoundaryIndexRepeated {
        position: usize,
        index: usize,
        first_position: usize,
    },
    /// `boundary.uv[position]` is not a finite pair in [0, 1]².
    UvOutOfRange { position: usize, uv: [f64; 2] },
    /// Interior points with no path to a boundary point in the neighbourhood graph
    /// (their linear system is singular). `points` is sorted; at most the first 20 are kept,
    /// `count` is the full number.
    CutOffPoints {
        points: Vec<usize>,
        count: usize,
        radius: f64,
    },
    /// A request option is out of its range.
    InvalidOption { field: &'static str, reason: String },
    /// A least-squares fit without smoothing has more unknowns than points.
    UnderdeterminedFit { unknowns: usize, points: usize },
    /// The fit's normal equations are singular (for example, all parameters on one line).
    SingularFit { unknowns: usize },
    /// The requested weight method is not available in this build or with these models.
    MethodUnavailable { method: String, reason: String },
    /// The request names a model that is not loaded.
    UnknownModel {
        requested: String,
        available: Vec<String>,
    },
    /// The sparse solve failed numerically (a singular system that the reachability
    /// check did not predict).
    SolveFailed { reason: String },
    /// The work was cancelled (a timeout, the client's disconnect, or shutdown) before it
    /// finished.
    Cancelled,
    /// A number of the answer is not finite (inputs near the range of f64 overflow on the
    /// way); `field` names the first one.
    NonFiniteOutput { field: String },
    /// A key the request format does not have, with the known key closest to it.
    UnknownKey {
        path: String,
        suggestion: Option<String>,
    },
    /// The boundary parameters, joined in their given order, cross themselves: edges
    /// `first` (uv[first] → uv[first + 1]) and `second`.
    BoundaryNotSimple { first: usize, second: usize },
    /// The cloud's extent overflows f64 (coordinates of opposite sign near ±1.8e308).
    ExtentOverflow { axis: usize },
    /// The request would need more memory than the limit allows (both in bytes); `advice`
    /// says what would fit.
    MemoryLimit {
        estimate: u64,
        limit: u64,
        advice: String,
    },
    /// The request would need more work than the limit allows (both in seconds of one core);
    /// `advice` says what would fit.
    WorkLimit {
        estimate: f64,
        limit: f64,
        advice: String,
    },
    /// The cloud has no single outer boundary to detect: closed, folded over its best-fit
    /// plane, or not a surface at all; `reason` says which and how much.
    NotADisk { reason: String },
    /// The cloud falls apart into `pieces` parts that the radius does not bridge; `sizes`
    /// holds the largest parts' point counts.
    SeveralPieces {
        pieces: usize,
        sizes: Vec<usize>,
        radius: f64,
    },
    /// `boundary.corners[position]` (point `index`) cannot be a corner, for `reason`.
    BoundaryCorner {
        position: usize,
        index: usize,
        reason: String,
    },
    /// A point file could not be read; `message` names the format, the line or byte offset
    /// and what was expected there.
    PointFile { message: String },
    /// A point file's format is not known from its name or content type.
    /// `known`: the file extensions that are (the formats' list, given where it is raised).
    UnknownFormat { name: String, known: &'static str },
    /// The cloud has `points` points (a point file's header count, or the points sent), more
    /// than the `limit` this caller takes.
    TooManyPoints { points: u64, limit: usize },
}

impl Error {
    /// A stable, machine-readable name of the kind of failure.
    pub fn kind(&self) -> &'static str {
        match self {
            Error::EmptyCloud => "empty-cloud",
            Error::NonFiniteCoordinate { .. } => "non-finite-coordinate",
            Error::DuplicatePoints { .. } => "duplicate-points",
            Error::TooFewBoundaryPoints { .. } => "too-few-boundary-points",
            Error::BoundaryLengthMismatch { .. } => "boundary-length-mismatch",
            Error::BoundaryIndexOutOfRange { .. } => "boundary-index-out-of-range",
            Error::BoundaryIndexRepeated { .. } => "boundary-index-repeated",
            Error::UvOutOfRange { .. } => "uv-out-of-range",
            Error::CutOffPoints { .. } => "cut-off-points",
            Error::InvalidOption { .. } => "invalid-option",
            Error::UnderdeterminedFit { .. } => "underdetermined-fit",
            Error::SingularFit { .. } => "singular-fit",
            Error::MethodUnavailable { .. } => "method-unavailable",
            Error::SolveFailed { .. } => "solve-failed",
            Error::UnknownModel { .. } => "unknown-model",
            Error::Cancelled => "cancelled",
            Error::NonFiniteOutput { .. } => "non-finite-output",
            Error::UnknownKey { .. } => "unknown-key",
            Error::BoundaryNotSimple { .. } => "boundary-not-simple",
            Error::ExtentOverflow { .. } => "extent-overflow",
            Error::MemoryLimit { .. } => "memory-limit",
            Error::WorkLimit { .. } => "work-limit",
            Error::NotADisk { .. } => "not-a-disk",
            Error::SeveralPieces { .. } => "several-pieces",
            Error::BoundaryCorner { .. } => "boundary-corner",
            Error::PointFile { .. } => "point-file",
            Error::UnknownFormat { .. } => "unknown-format",
            Error::TooManyPoints { .. } => "too-many-points",
        }
    }

    /// Where in the request the problem is, as a path such as `points[12][1]`.
    pub fn field(&self) -> String {
        match self {
            Error::EmptyCloud => "points".into(),
            Error::NonFiniteCoordinate { point, axis } => format!("points[{point}][{axis}]"),
            Error::DuplicatePoints { second, .. } => format!("points[{second}]"),
            Error::TooFewBoundaryPoints { .. } => "boundary.indices".into(),
            Error::BoundaryLengthMismatch { .. } => "boundary.uv".into(),
            Error::BoundaryIndexOutOfRange { position, .. }
            | Error::BoundaryIndexRepeated { position, .. } => {
                format!("boundary.indices[{position}]")
            }
            Error::UvOutOfRange { position, .. } => format!("boundary.uv[{position}]"),
            Error::CutOffPoints { points, .. } => match points.first() {
                Some(p) => format!("points[{p}]"),
                None => "points".into(),
            },
            Error::InvalidOption { field, .. } => (*field).into(),
            Error::UnderdeterminedFit { .. } | Error::SingularFit { .. } => "fit".into(),
            Error::MethodUnavailable { .. } => "method".into(),
            Error::SolveFailed { .. } => "points".into(),
            Error::UnknownModel { .. } => "model".into(),
            Error::Cancelled => "".into(),
            Error::NonFiniteOutput { field } => field.clone(),
            Error::UnknownKey { path, .. } => path.clone(),
            Error::BoundaryNotSimple { second, .. } => format!("boundary.uv[{second}]"),
            Error::ExtentOverflow { axis } => format!("points[*][{axis}]"),
            Error::MemoryLimit { .. } | Error::WorkLimit { .. } => "points".into(),
            Error::NotADisk { .. } | Error::SeveralPieces { .. } => "points".into(),
            Error::BoundaryCorner { position, .. } => format!("boundary.corners[{position}]"),
            Error::PointFile { .. } | Error::UnknownFormat { .. } => "cloud".into(),
            Error::TooManyPoints { .. } => "points".into(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::EmptyCloud => write!(f, "the cloud has no points"),
            Error::NonFiniteCoordinate { point, axis } => write!(
                f,
                "point {point} has a non-finite {} coordinate",
                ["x", "y", "z"].get(*axis).unwrap_or(&"?")
            ),
            Error::DuplicatePoints { first, second } => write!(
                f,
                "points {first} and {second} have identical coordinates; remove one of them"
            ),
            Error::TooFewBoundaryPoints { count, needed } => write!(
                f,
                "the boundary has {count} point(s); at least {needed} are needed {}",
                if *needed > 3 {
                    "to place its four corners on the square's"
                } else {
                    "to span a parameter domain"
                }
            ),
            Error::BoundaryLengthMismatch { indices, uv } => write!(
                f,
                "boundary.indices has {indices} entries but boundary.uv has {uv}; give one uv per index"
            ),
            Error::BoundaryIndexOutOfRange {
                position,
                index,
                points,
            } => write!(
                f,
                "boundary.indices[{position}] = {index} is out of range: the cloud has {points} points (indices 0..{})",
                points.saturating_sub(1)
            ),
            Error::BoundaryIndexRepeated {
                position,
                index,
                first_position,
            } => write!(
                f,
                "boundary.indices[{position}] = {index} repeats boundary.indices[{first_position}]"
            ),
            Error::UvOutOfRange { position, uv } => write!(
                f,
                "boundary.uv[{position}] = [{}, {}] is not a finite pair in [0, 1]x[0, 1]",
                uv[0], uv[1]
            ),
            Error::CutOffPoints {
                points,
                count,
                radius,
            } => {
                let list: Vec<String> = points.iter().map(|p| p.to_string()).collect();
                write!(
                    f,
                    "{count} interior point(s) have no path to a boundary point within radius {radius}: {}{}; increase the radius or add boundary points near them",
                    list.join(", "),
                    if *count > points.len() { ", ..." } else { "" }
                )
            }
            Error::InvalidOption { field, reason } => write!(f, "{field}: {reason}"),
            Error::UnderdeterminedFit { unknowns, points } => write!(
                f,
                "the fit has {unknowns} unknown control points but only {points} points; lower the degree or levels, or set a positive smoothing"
            ),
            Error::SingularFit { unknowns } => write!(
                f,
                "the least-squares fit with {unknowns} control points is singular for these parameters; lower the degree or set a positive smoothing"
            ),
            Error::MethodUnavailable { method, reason } => {
                write!(f, "method '{method}' is not available: {reason}")
            }
            Error::SolveFailed { reason } => {
                write!(f, "the parameter system could not be solved: {reason}")
            }
            Error::UnknownModel {
                requested,
                available,
            } => write!(
                f,
                "model '{}' is not loaded; available: {}",
                truncated(requested),
                if available.is_empty() {
                    "none".to_string()
                } else {
                    available.join(", ")
                }
            ),
            Error::Cancelled => write!(
                f,
                "the work was cancelled before it finished (time limit, disconnect or shutdown)"
            ),
            Error::NonFiniteOutput { field } => write!(
                f,
                "{field} of the answer is not a finite number: the input is too close to the range of f64; rescale the coordinates"
            ),
            Error::UnknownKey { path, suggestion } => match suggestion {
                Some(s) => write!(f, "unknown key `{}`; did you mean `{s}`?", truncated(path)),
                None => write!(f, "unknown key `{}`", truncated(path)),
            },
            Error::BoundaryNotSimple { first, second } => write!(
                f,
                "the boundary polygon crosses itself: its edge from boundary.uv[{first}] and its edge from boundary.uv[{second}] meet; give the boundary points in their order along the boundary"
            ),
            Error::ExtentOverflow { axis } => write!(
                f,
                "the cloud's extent along {} overflows f64; rescale the coordinates",
                ["x", "y", "z"].get(*axis).unwrap_or(&"?")
            ),
            Error::MemoryLimit {
                estimate,
                limit,
                advice,
            } => write!(
                f,
                "this request needs about {} of memory, over this server's limit of {} (--max-memory); send {advice}",
                human(*estimate),
                human(*limit)
            ),
            Error::WorkLimit {
                estimate,
                limit,
                advice,
            } => write!(
                f,
                "this request needs about {estimate:.1} s of work, over this server's limit of {limit:.1} s (--max-work); send {advice}"
            ),
            Error::NotADisk { reason } => write!(
                f,
                "no boundary can be detected: {reason}; give the boundary (indices and uv)"
            ),
            Error::SeveralPieces {
                pieces,
                sizes,
                radius,
            } => write!(
                f,
                "the cloud is in {pieces} pieces that radius {radius:.4} does not connect (largest: {} points), so it has no single outer boundary; send one piece per request, or a larger radius",
                sizes
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Error::BoundaryCorner {
                position,
                index,
                reason,
            } => write!(f, "boundary.corners[{position}] = {index} {reason}"),
            Error::PointFile { message } => write!(f, "{message}"),
            Error::UnknownFormat { name, known } => write!(
                f,
                "the point file's format is not known from {}; use one of {known}",
                truncated(name),
            ),
            Error::TooManyPoints { points, limit } => write!(
                f,
                "the cloud has {points} points; at most {limit} are accepted here (the server's --max-points and --max-memory)"
            ),
        }
    }
}

/// At most [`ECHO_LIMIT`] characters of a caller's value, for echoing it in a message.
pub fn truncated(s: &str) -> String {
    if s.chars().count() <= ECHO_LIMIT {
        s.to_string()
    } else {
        let head: String = s.chars().take(ECHO_LIMIT).collect();
        format!("{head}… ({} bytes)", s.len())
    }
}

/// The most characters of a caller's value that a message repeats.
pub const ECHO_LIMIT: usize = 64;

impl std::error::Error for Error {}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A byte count as people read it: MiB below a GiB, GiB with one decimal above.
pub fn human(bytes: u64) -> String {
    const MIB: f64 = 1024.0 * 1024.0;
    let b = bytes as f64;
    if b >= 1024.0 * MIB {
        format!("{:.1} GiB", b / (1024.0 * MIB))
    } else {
        format!("{:.0} MiB", b / MIB)
    }
}

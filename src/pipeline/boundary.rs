//! The boundary stage: the cloud validated and normalized with its boundary, given by the
//! caller (indices and their parameters) or found ([`crate::boundary`]:
//! the boundary loop, its corners and its holes, mapped onto the unit square's edges). It is
//! the pipeline's first timed stage (`timings_ms.boundary`), run by [`super::answer`].

use super::request::{Boundary, BoundaryUsed};
use crate::error::{Error, Result};
use crate::geometry::Cloud;

/// The cloud of `points` with its boundary: `boundary.uv` given, as the caller fixed it;
/// otherwise detected at `radius` (among `boundary.indices` when given, with
/// `boundary.corners` when given).
pub fn find(points: &[[f64; 3]], b: &Boundary, radius: f64) -> Result<(Cloud, BoundaryUsed)> {
    let found = if !b.uv.is_empty() {
        if b.corners.is_some() {
            return Err(Error::InvalidOption {
                field: "boundary.corners",
                reason: "given uv fix the corners already; leave out either corners or uv".into(),
            });
        }
        let cloud = Cloud::new(points, &b.indices, &b.uv)?;
        let used = BoundaryUsed {
            indices: b.indices.clone(),
            uv: b.uv.clone(),
            corners: None,
            detected: false,
            holes: 0,
        };
        (cloud, used)
    } else {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::InvalidOption {
                field: "radius",
                reason: format!("must be a positive number, got {radius}"),
            });
        }
        let frame = Cloud::validate_points(points)?;
        let unit: Vec<[f64; 3]> = points.iter().map(|&p| frame.to_unit(p)).collect();
        let given = (!b.indices.is_empty()).then_some(&b.indices[..]);
        let d = crate::boundary::detect(&unit, radius, given, b.corners)?;
        let cloud = Cloud::new(points, &d.indices, &d.uv)?;
        let used = BoundaryUsed {
            indices: d.indices,
            uv: d.uv,
            corners: Some(d.corners),
            detected: true,
            holes: d.holes,
        };
        (cloud, used)
    };
    Ok(found)
}

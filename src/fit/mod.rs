//! Tensor-product surface fitting (DESIGN §1.6): the basis, the surface and its error
//! measures, the thin-plate penalty and the least-squares fits. It knows nothing of how the
//! parameters were found.

pub mod basis;
pub mod least_squares;
pub mod surface;
pub mod thin_plate;

pub use basis::KnotVector;
pub use least_squares::{FitSpec, fit};
pub use surface::{Surface, SurfaceKind};

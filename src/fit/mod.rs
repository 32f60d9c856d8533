//! Tensor-product surface fitting (DESIGN §1.6): the basis, the surface and its error
//! measures, the surface's ppform for fast evaluation, the thin-plate penalty, the least-squares fits, orthogonal projection and
//! parameter correction, and fitting to a tolerance by knot insertion. It knows nothing of how the parameters were found.

pub mod adaptive;
pub mod basis;
pub mod correction;
pub mod gauss_newton;
pub mod least_squares;
pub mod ppform;
pub mod projection;
pub mod robust;
pub mod surface;
pub mod thin_plate;

pub use adaptive::{Adaptive, Tolerance, fit_to_tolerance};
pub use basis::KnotVector;
pub use correction::{Corrected, Correction, correct, edge_freedom};
pub use least_squares::{FitSpec, fit};
pub use projection::{Freedom, Projection, closest_points, project};
pub use surface::{Evaluate, Surface, SurfaceKind};

//! The boundary of a cloud that came without one, above the geometry it uses (the
//! least-squares plane, the Delaunay triangulation, the radius): the outer loop found as a
//! χ-shape and refined, its four corners, its inner holes, and the chord-length parameters
//! of the loop on the edges of [0, 1]² ([`detect`]). The pipeline's boundary stage
//! (`pipeline::boundary`) calls it; a future segmentation stage will too.

pub mod detect;

pub use detect::{DetectedBoundary, detect};

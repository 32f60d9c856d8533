//! Synthetic training and evaluation data (DESIGN §3), made on the fly from seeds.

pub mod bezier_cloud;
pub mod rng;

pub use bezier_cloud::{CloudSpec, SyntheticCloud, bezier_cloud};
pub use rng::Rng;

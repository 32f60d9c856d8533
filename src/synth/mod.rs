//! Synthetic training and evaluation data (DESIGN §3), made on the fly from seeds.

pub mod bezier_cloud;
pub mod mixture;
pub mod rng;

pub use bezier_cloud::{
    CloudSpec, Density, Layout, SyntheticCloud, bezier_cloud, bezier_cloud_with,
};
pub use mixture::{DensityKind, Mixture};
pub use rng::Rng;

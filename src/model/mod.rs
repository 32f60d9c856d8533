//! The PARGCN network (DESIGN §2, paper §3.2): Chebyshev graph convolutions on the line graph
//! of the radius graph, predicting one weight per directed edge. Written once in burn, for
//! inference here and for training later; it knows the geometry only through the radius
//! graph's edge list and the unit-cube points.

pub mod cheb_conv;
pub mod checkpoint;
pub mod frozen;
pub mod inference;
pub mod line_graph;
pub mod line_graph_ops;
pub mod pargcn;
pub mod registry;

pub use cheb_conv::{ChebConv, ChebConvConfig};
pub use checkpoint::Checkpoint;
pub use inference::{network_weights, on_network_threads};
pub use line_graph::LineGraph;
pub use pargcn::{Pargcn, PargcnConfig, Prior, edge_features};
pub use registry::Models;

/// The device the network runs on: burn's CPU `flex` backend, or with the `wgpu` cargo
/// feature the GPU burn selects (its `BURN_DEVICE` variable overrides).
pub fn inference_device() -> burn::tensor::Device {
    #[cfg(feature = "wgpu")]
    {
        burn::tensor::Device::default()
    }
    #[cfg(not(feature = "wgpu"))]
    {
        burn::tensor::Device::flex()
    }
}

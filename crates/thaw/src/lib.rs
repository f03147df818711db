//! # thaw
//!
//! A particle-based simulator of ice and snow melting into water (see `docs/model.md` and
//! the scene format in `docs/scene-format.md`).
//!
//! Data flows one way: a [`scene`] file is validated, its objects are voxelised into
//! [`particles`] by [`geometry`], and a [`simulation::Simulation`] advances them through the
//! stages of a step — [`neighbors`], densities ([`kernels`]), heat and phase change
//! ([`thermal`], [`materials`]) and rigid [`bodies`] — while [`run`] writes frames through [`output`] and
//! [`render`] draws pictures of them. Physics modules do no I/O; I/O modules do no physics.
//! [`surface`] wraps the water and the ice of each frame in triangle meshes.
//!
//! All quantities are SI: m, kg, s, K, J, W.

pub mod bodies;
pub mod coupling;
pub mod domain;
pub mod error;
pub mod fluid;
pub mod geometry;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod kernels;
pub mod materials;
pub mod neighbors;
pub mod output;
pub mod particles;
pub mod render;
pub mod run;
pub mod scene;
pub mod simd;
pub mod simulation;
pub mod stats;
pub(crate) mod sum;
pub mod surface;
pub mod thermal;

pub use error::{OutputError, SceneError, SimError};
pub use simulation::{SetupOptions, Simulation};

/// Version of this library, written into every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

//! The library's integration tests, one binary with a module per subsystem.

mod bodies;
mod checkpoint;
mod docs;
mod domain;
mod equivalence;
mod fluid;
mod freezing;
mod fuzz;
mod geometry;
#[cfg(feature = "gpu")]
mod gpu;
mod instability;
mod meltwater;
mod neighbors;
mod output;
mod radiation;
mod render;
mod scenes;
mod simd;
mod surface;
mod thermal;

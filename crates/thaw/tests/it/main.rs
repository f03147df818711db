//! The library's integration tests, one binary with a module per subsystem.

mod bodies;
mod checkpoint;
mod equivalence;
mod fluid;
mod fuzz;
mod geometry;
mod instability;
mod neighbors;
mod output;
mod render;
mod surface;
mod thermal;

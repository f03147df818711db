//! Pictures of runs: a parallel CPU renderer that draws particles as shaded spheres, and
//! the files made of its pictures (`thaw render`, and the preview `thaw run` leaves).
//!
//! - [`input`]: the frames and `scene.toml` of a run directory, and the `--size` and
//!   `--frames` values;
//! - [`camera`]: the camera and its automatic framing;
//! - [`raster`]: the [`Renderer`], ray-cast sphere impostors with a depth buffer, ground
//!   plane and contact shadow, rendered in parallel bands;
//! - [`colormap`]: phase colours and the temperature map;
//! - [`overlay`] and [`font`]: the legend, key and caption, in a small bitmap font;
//! - [`animation`]: PNG, GIF and MP4 (through `ffmpeg`) files;
//! - [`sequence`]: a whole directory ([`render_dir`]) and the preview ([`write_preview`]).
//!
//! Output of `thaw render DIR`: `DIR/render/frame_NNNNN.png`, where `NNNNN` is the number
//! of the frame `DIR/frames/particles_NNNNN.ply` drawn. Lengths are in m, temperatures in K
//! (labels in °C), picture sizes in pixels.

pub mod animation;
pub mod camera;
pub mod colormap;
pub mod font;
pub mod input;
pub mod overlay;
pub mod raster;
pub mod sequence;

pub use camera::{Camera, DEFAULT_FIELD_OF_VIEW};
pub use colormap::{ColorMode, TemperatureScale};
pub use input::{FrameFile, FrameRange, ParticleFrame, RunInfo, list_frames, parse_size};
pub use raster::{Coloring, Renderer};
pub use sequence::{
    Preview, PreviewOptions, RenderOptions, RenderSummary, Survey, render_dir, write_preview,
};

use crate::error::OutputError;

/// Errors of rendering.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Bad input: a missing run directory, no frames, a bad size or range. The user's to
    /// fix; the CLI exits with code 2.
    #[error("{0}")]
    Input(String),
    /// A frame file could not be read or decoded.
    #[error(transparent)]
    Frame(OutputError),
    /// A tool the request needs (`ffmpeg`) is missing; the message says how to get it.
    #[error("{0}")]
    MissingTool(String),
    /// A picture or video could not be encoded.
    #[error("{0}")]
    Encode(String),
    /// An output file could not be written.
    #[error(transparent)]
    Output(OutputError),
}

impl RenderError {
    /// Whether the error is the user's to fix (bad input, missing tool) rather than a
    /// failure of the program or the file system.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            RenderError::Input(_) | RenderError::Frame(_) | RenderError::MissingTool(_)
        )
    }
}

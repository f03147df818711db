//! Everything thaw writes: particle frames (PLY, VTK), `stats.csv`, the resolved scene and
//! `run.json`. All files are written atomically ([`atomic`]).
//!
//! Output layout of `thaw run SCENE -o DIR`:
//! - `DIR/frames/particles_NNNNN.ply` (and `.vtp` with `--vtk`), frame 0 the initial state;
//! - `DIR/particles.pvd` (with `--vtk`): the frame series with simulated times;
//! - `DIR/stats.csv`: one row per frame ([`crate::stats::STATS_COLUMNS`]);
//! - `DIR/scene.toml`: the scene as run, defaults written out;
//! - `DIR/run.json`: thaw version, threads, wall time, counts.

pub mod atomic;
pub mod ply;
pub mod vtk;

use crate::error::OutputError;
use crate::simulation::Simulation;
use crate::stats::{FrameStats, STATS_COLUMNS};
use atomic::{create_dir, write_atomic};
use std::path::{Path, PathBuf};

/// Options of a run's output.
#[derive(Clone, Debug, Default)]
pub struct OutputOptions {
    /// Also write VTK XML frames and `particles.pvd`.
    pub vtk: bool,
}

/// File name of frame `n` with the given extension.
pub fn frame_file_name(n: u64, ext: &str) -> String {
    format!("particles_{n:05}.{ext}")
}

/// Writes a run's output directory frame by frame.
pub struct RunWriter {
    dir: PathBuf,
    options: OutputOptions,
    csv: String,
    pvd: Vec<(f64, String)>,
    frames: u64,
}

impl RunWriter {
    /// Create `dir` and `dir/frames`, and write `scene.toml`.
    pub fn create(
        dir: &Path,
        sim: &Simulation,
        options: OutputOptions,
    ) -> Result<RunWriter, OutputError> {
        create_dir(&dir.join("frames"))?;
        let mut scene = String::new();
        scene.push_str(&format!(
            "# scene as run by thaw {} from {}, every default written out\n",
            crate::VERSION,
            sim.scene.origin
        ));
        scene.push_str(&sim.scene.to_toml());
        write_atomic(&dir.join("scene.toml"), scene.as_bytes())?;
        let mut csv = STATS_COLUMNS.join(",");
        csv.push('\n');
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            options,
            csv,
            pvd: Vec::new(),
            frames: 0,
        })
    }

    /// Output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Write frame `n`: particle files, then the updated `stats.csv` (and `.pvd`).
    pub fn write_frame(&mut self, sim: &Simulation, stats: &FrameStats) -> Result<(), OutputError> {
        let n = stats.frame;
        let frames = self.dir.join("frames");
        let comment = format!(
            "thaw {} frame {n} time {:e} s thermal_time {:e} s",
            crate::VERSION,
            stats.time,
            stats.thermal_time
        );
        write_atomic(
            &frames.join(frame_file_name(n, "ply")),
            &ply::encode_particles(&sim.particles, &comment),
        )?;
        if self.options.vtk {
            let name = frame_file_name(n, "vtp");
            write_atomic(
                &frames.join(&name),
                &vtk::encode_vtp(&sim.particles, stats.time),
            )?;
            self.pvd.push((stats.time, format!("frames/{name}")));
            write_atomic(&self.dir.join("particles.pvd"), &vtk::encode_pvd(&self.pvd))?;
        }
        self.csv.push_str(&stats.values().join(","));
        self.csv.push('\n');
        write_atomic(&self.dir.join("stats.csv"), self.csv.as_bytes())?;
        self.frames += 1;
        Ok(())
    }

    /// Write `run.json`.
    pub fn finish(&self, info: &serde_json::Value) -> Result<(), OutputError> {
        let text = serde_json::to_string_pretty(info).unwrap_or_default();
        write_atomic(&self.dir.join("run.json"), text.as_bytes())
    }
}

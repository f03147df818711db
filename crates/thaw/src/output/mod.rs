//! Everything thaw writes: particle frames (PLY, VTK), `stats.csv`, the resolved scene and
//! `run.json`. All files are written atomically ([`atomic`]).
//!
//! Output layout of `thaw run SCENE -o DIR`:
//! - `DIR/frames/particles_NNNNN.ply` (and `.vtp` with `--vtk`), frame 0 the initial state;
//! - `DIR/particles.pvd` (with `--vtk`): the frame series with simulated times;
//! - `DIR/stats.csv`: one row per frame ([`crate::stats::STATS_COLUMNS`]);
//! - `DIR/scene.toml`: the scene as run, defaults written out;
//! - `DIR/run.json`: thaw version, threads, wall time, counts;
//! - `DIR/checkpoint.bin`: the state at the latest checkpoint ([`checkpoint`]).

pub mod atomic;
pub mod checkpoint;
pub mod ply;
pub mod vtk;

use crate::error::OutputError;
use crate::simulation::Simulation;
use crate::stats::{FrameStats, STATS_COLUMNS};
use atomic::{DiskSpace, create_dir, remove_stale_temps, write_atomic_in};
use checkpoint::{CHECKPOINT_FILE, WriterState};
use std::path::{Path, PathBuf};

/// Options of a run's output.
#[derive(Clone, Debug, Default)]
pub struct OutputOptions {
    /// Also write VTK XML frames and `particles.pvd`.
    pub vtk: bool,
    /// The space the writer may use: unlimited (the default), or a budget that makes
    /// writes fail as on a full disk, for testing ([`DiskSpace`]).
    pub space: DiskSpace,
}

/// File name of frame `n` with the given extension.
pub fn frame_file_name(n: u64, ext: &str) -> String {
    format!("particles_{n:05}.{ext}")
}

/// Start of the `scene.toml` comment line naming the run ([`checkpoint::scene_hash`]).
const RUN_ID_PREFIX: &str = "# run id ";

/// Check that `dir` holds no run of a scene other than `scene`: its `scene.toml`, if any,
/// must carry the same run id. `Ok` for a missing or empty directory.
pub fn check_output_dir(dir: &Path, scene: &crate::scene::Scene) -> Result<(), OutputError> {
    let path = dir.join("scene.toml");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        // A missing directory, or a file in the way of one (which creating it reports).
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
            ) =>
        {
            return Ok(());
        }
        Err(source) => return Err(OutputError::Read { path, source }),
    };
    let want = format!("{:016x}", checkpoint::scene_hash(scene));
    let found = text
        .lines()
        .take_while(|l| l.starts_with('#'))
        .find_map(|l| l.strip_prefix(RUN_ID_PREFIX));
    if found == Some(want.as_str()) {
        return Ok(());
    }
    let from = text
        .lines()
        .next()
        .and_then(|l| l.split(" from ").nth(1))
        .and_then(|l| l.split(", every default").next())
        .unwrap_or("an unknown scene");
    Err(OutputError::Format {
        path,
        message: format!(
            "the directory holds the output of another run ({from}, other scene values or \
             another thaw version); choose another output directory with -o, or pass \
             --force to overwrite it"
        ),
    })
}

/// Writes a run's output directory frame by frame.
pub struct RunWriter {
    dir: PathBuf,
    options: OutputOptions,
    csv: String,
    pvd: Vec<(f64, String)>,
    frames: u64,
    /// Simulated time of the checkpoint this writer wrote last, s.
    checkpoint_time: Option<f64>,
}

impl RunWriter {
    /// Create `dir` and `dir/frames`, and write `scene.toml`.
    pub fn create(
        dir: &Path,
        sim: &Simulation,
        options: OutputOptions,
    ) -> Result<RunWriter, OutputError> {
        create_dir(&dir.join("frames"))?;
        remove_stale_temps(dir)?;
        remove_stale_temps(&dir.join("frames"))?;
        let mut scene = String::new();
        scene.push_str(&format!(
            "# scene as run by thaw {} from {}, every default written out\n{RUN_ID_PREFIX}{:016x}\n",
            crate::VERSION,
            sim.scene.origin,
            checkpoint::scene_hash(&sim.scene)
        ));
        scene.push_str(&sim.scene.to_toml());
        write_atomic_in(&dir.join("scene.toml"), scene.as_bytes(), &options.space)?;
        let mut csv = STATS_COLUMNS.join(",");
        csv.push('\n');
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            options,
            csv,
            pvd: Vec::new(),
            frames: 0,
            checkpoint_time: None,
        })
    }

    /// Continue a run in `dir` from a checkpoint's writer state (the files of frames
    /// before `state.frames` are kept; later ones are rewritten), removing the temporary
    /// files of writes the interruption cut short.
    pub fn resume(
        dir: &Path,
        options: OutputOptions,
        state: WriterState,
    ) -> Result<RunWriter, OutputError> {
        create_dir(&dir.join("frames"))?;
        remove_stale_temps(dir)?;
        remove_stale_temps(&dir.join("frames"))?;
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            options,
            csv: state.csv,
            pvd: state.pvd,
            frames: state.frames,
            checkpoint_time: None,
        })
    }

    /// What the writer has accumulated, for a checkpoint.
    pub fn state(&self) -> WriterState {
        WriterState {
            frames: self.frames,
            csv: self.csv.clone(),
            pvd: self.pvd.clone(),
        }
    }

    /// Simulated time of the last checkpoint this writer wrote, s (`None` before the first).
    pub fn checkpoint_time(&self) -> Option<f64> {
        self.checkpoint_time
    }

    /// Write `DIR/checkpoint.bin` atomically: the simulation's state and this writer's.
    pub fn write_checkpoint(&mut self, sim: &Simulation) -> Result<(), OutputError> {
        let path = self.dir.join(CHECKPOINT_FILE);
        let state = sim.checkpoint_state(self.state());
        let bytes =
            checkpoint::encode(&sim.scene, &state).map_err(|message| OutputError::Format {
                path: path.clone(),
                message,
            })?;
        write_atomic_in(&path, &bytes, &self.options.space)?;
        self.checkpoint_time = Some(sim.time);
        Ok(())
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
        let space = &self.options.space;
        write_atomic_in(
            &frames.join(frame_file_name(n, "ply")),
            &ply::encode_particles(&sim.particles, &comment),
            space,
        )?;
        if self.options.vtk {
            let name = frame_file_name(n, "vtp");
            write_atomic_in(
                &frames.join(&name),
                &vtk::encode_vtp(&sim.particles, stats.time),
                space,
            )?;
            let mut pvd = self.pvd.clone();
            pvd.push((stats.time, format!("frames/{name}")));
            write_atomic_in(
                &self.dir.join("particles.pvd"),
                &vtk::encode_pvd(&pvd),
                space,
            )?;
            self.pvd = pvd;
        }
        // The row joins the in-memory table only once stats.csv holds it, so that a failed
        // write leaves the writer as it was.
        let mut csv = self.csv.clone();
        csv.push_str(&stats.values().join(","));
        csv.push('\n');
        write_atomic_in(&self.dir.join("stats.csv"), csv.as_bytes(), space)?;
        self.csv = csv;
        self.frames += 1;
        Ok(())
    }

    /// Write `run.json`.
    pub fn finish(&self, info: &serde_json::Value) -> Result<(), OutputError> {
        let text = serde_json::to_string_pretty(info).unwrap_or_default();
        write_atomic_in(
            &self.dir.join("run.json"),
            text.as_bytes(),
            &self.options.space,
        )
    }
}

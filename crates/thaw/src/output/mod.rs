//! Everything thaw writes: particle frames (PLY, VTK), `stats.csv`, the resolved scene and
//! `run.json`. All files are written atomically ([`atomic`]).
//!
//! Frames are written on a thread of their own while the simulation steps on towards the
//! next frame (at most one frame in flight): [`RunWriter::write_frame`] streams the
//! particle file into its temporary file (a buffer at a time, so a frame is never held in
//! memory whole) and hands it and the frame's small files over to the thread, which waits
//! for the disk and puts them in place; a failed write is reported, naming the file, by
//! that call (the PLY file) or by the writer's next call (what the thread writes), and [`RunWriter::flush`], checkpoints and `run.json` wait for
//! the frames before them, so a checkpoint never claims a frame that is not on disk.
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
use atomic::{
    DiskSpace, Staged, create_dir, remove_stale_temps, stage_with, write_atomic_in,
    write_atomic_with,
};
use checkpoint::{CHECKPOINT_FILE, WriterState};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

/// A file of a frame: its bytes, or its contents already staged ([`stage_with`]).
enum FrameFile {
    Bytes(PathBuf, Vec<u8>),
    Staged(Staged),
}

/// The files of one frame, put in place in this order.
type FrameJob = Vec<FrameFile>;

/// The thread that writes frames, and the frame it has not yet reported on.
struct FrameThread {
    jobs: Option<mpsc::SyncSender<FrameJob>>,
    done: mpsc::Receiver<Result<(), OutputError>>,
    handle: Option<JoinHandle<()>>,
}

impl FrameThread {
    fn start(space: DiskSpace) -> FrameThread {
        let (jobs, inbox) = mpsc::sync_channel::<FrameJob>(1);
        let (report, done) = mpsc::channel();
        let handle = std::thread::spawn(move || {
            for job in inbox {
                let r = job.into_iter().try_for_each(|file| match file {
                    FrameFile::Bytes(path, bytes) => write_atomic_in(&path, &bytes, &space),
                    FrameFile::Staged(staged) => staged.commit(),
                });
                let failed = r.is_err();
                // After a failure nothing more is written: the run stops at it.
                if report.send(r).is_err() || failed {
                    break;
                }
            }
        });
        FrameThread {
            jobs: Some(jobs),
            done,
            handle: Some(handle),
        }
    }
}

impl Drop for FrameThread {
    fn drop(&mut self) {
        // Let a frame in flight finish (no temporary file is left behind), then stop.
        self.jobs = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// What the writer will hold once the frame in flight is on disk.
struct InFlight {
    csv: String,
    pvd: Vec<(f64, String)>,
    /// A file of the frame, to name if the writer thread is lost.
    path: PathBuf,
}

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
    /// The frame writer thread (started with the first frame).
    thread: Option<FrameThread>,
    /// The frame handed to the thread and not yet reported written.
    in_flight: Option<InFlight>,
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
            thread: None,
            in_flight: None,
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
            thread: None,
            in_flight: None,
        })
    }

    /// Wait until the frame in flight is on disk; its error, naming the file, if its write
    /// failed (the writer then stays as before that frame).
    pub fn flush(&mut self) -> Result<(), OutputError> {
        let Some(f) = self.in_flight.take() else {
            return Ok(());
        };
        let report = self.thread.as_ref().map(|t| t.done.recv());
        match report {
            Some(Ok(Ok(()))) => {
                self.csv = f.csv;
                self.pvd = f.pvd;
                self.frames += 1;
                Ok(())
            }
            Some(Ok(Err(e))) => {
                self.thread = None;
                Err(e)
            }
            _ => {
                self.thread = None;
                Err(OutputError::Format {
                    path: f.path,
                    message: "the frame writer thread stopped before writing this frame"
                        .to_string(),
                })
            }
        }
    }

    /// What the writer has accumulated (frames on disk), for a checkpoint.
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
        self.flush()?;
        let path = self.dir.join(CHECKPOINT_FILE);
        let writer = self.state();
        let view = sim.checkpoint_view(&writer);
        write_atomic_with(&path, &self.options.space, |w| {
            checkpoint::write_to(&sim.scene, &view, w)
        })?;
        self.checkpoint_time = Some(sim.time);
        Ok(())
    }

    /// Output directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Frames written so far, or handed to the writer thread (see [`RunWriter::flush`]).
    pub fn frames(&self) -> u64 {
        self.frames + u64::from(self.in_flight.is_some())
    }

    /// Write frame `n`: particle files, then the updated `stats.csv` (and `.pvd`). Once
    /// the frame before is on disk (an error of its write is returned here), the PLY file
    /// is streamed to its temporary file and the rest encoded; the writer thread syncs
    /// them and puts them in place.
    pub fn write_frame(&mut self, sim: &Simulation, stats: &FrameStats) -> Result<(), OutputError> {
        // The frame before must be on disk before this one's stats.csv and .pvd, which
        // extend it, are made.
        self.flush()?;
        let n = stats.frame;
        let frames = self.dir.join("frames");
        let comment = format!(
            "thaw {} frame {n} time {:e} s thermal_time {:e} s",
            crate::VERSION,
            stats.time,
            stats.thermal_time
        );
        let ply_path = frames.join(frame_file_name(n, "ply"));
        let staged = stage_with(&ply_path, &self.options.space, |w| {
            ply::write_particles(w, &sim.particles, &comment)
        })?;
        let mut job: FrameJob = vec![FrameFile::Staged(staged)];
        let mut pvd = self.pvd.clone();
        if self.options.vtk {
            let name = frame_file_name(n, "vtp");
            job.push(FrameFile::Bytes(
                frames.join(&name),
                vtk::encode_vtp(&sim.particles, stats.time),
            ));
            pvd.push((stats.time, format!("frames/{name}")));
            job.push(FrameFile::Bytes(
                self.dir.join("particles.pvd"),
                vtk::encode_pvd(&pvd),
            ));
        }
        // The row joins the in-memory table only once stats.csv holds it, so that a failed
        // write leaves the writer as it was.
        let mut csv = self.csv.clone();
        csv.push_str(&stats.values().join(","));
        csv.push('\n');
        job.push(FrameFile::Bytes(
            self.dir.join("stats.csv"),
            csv.clone().into_bytes(),
        ));
        let space = self.options.space.clone();
        let thread = self.thread.get_or_insert_with(|| FrameThread::start(space));
        if let Some(jobs) = &thread.jobs
            && jobs.send(job).is_ok()
        {
            self.in_flight = Some(InFlight {
                csv,
                pvd,
                path: ply_path,
            });
            return Ok(());
        }
        self.thread = None;
        Err(OutputError::Format {
            path: ply_path,
            message: "the frame writer thread stopped before writing this frame".to_string(),
        })
    }

    /// Write `run.json` (after the frames).
    pub fn finish(&mut self, info: &serde_json::Value) -> Result<(), OutputError> {
        self.flush()?;
        let text = serde_json::to_string_pretty(info).unwrap_or_default();
        write_atomic_in(
            &self.dir.join("run.json"),
            text.as_bytes(),
            &self.options.space,
        )
    }
}

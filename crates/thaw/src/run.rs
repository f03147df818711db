//! The run driver: steps a simulation to its duration and hands every frame to the
//! writer. Frame `k` is the state at `t = k / frame_rate`; frame 0 is the initial state.

use crate::error::{OutputError, SimError};
use crate::output::RunWriter;
use crate::output::checkpoint::CHECKPOINT_FILE;
use crate::simulation::Simulation;
use crate::stats::FrameStats;
use std::sync::atomic::{AtomicBool, Ordering};

/// Errors of a run: the simulation failed, or its output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// Number of frames a scene writes, frame 0 included.
pub fn frame_count(duration: f64, frame_rate: f64) -> u64 {
    (duration * frame_rate + 1e-9).floor() as u64 + 1
}

/// How a run is driven beyond its scene: checkpoints and an external stop request.
#[derive(Clone, Copy, Debug)]
pub struct RunControl<'a> {
    /// Write a checkpoint after every this many frames (and after the last); 0 for none.
    pub checkpoint_every: u64,
    /// When set (by a Ctrl-C handler, say), the run stops after the current step, writes a
    /// checkpoint and returns [`RunEnd::Stopped`].
    pub stop: Option<&'a AtomicBool>,
}

/// How a run ended without error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunEnd {
    /// Every frame was written.
    Complete,
    /// Stopped on request; a checkpoint of the state after the last step was written.
    /// `frames` frames had been written.
    Stopped { frames: u64 },
}

/// Run `sim` to the end of its scene's duration, writing every frame and the checkpoints
/// `control` asks for. `on_frame` is called after each frame is handed to the writer (for
/// progress display). A writer resumed from a checkpoint continues at its next frame.
/// Every frame is on disk when this returns; if one could not be written, that error
/// (naming the file) is returned, also in place of a failure of the simulation after it.
pub fn run_to_end(
    sim: &mut Simulation,
    writer: &mut RunWriter,
    control: &RunControl<'_>,
    mut on_frame: impl FnMut(&FrameStats, u64),
) -> Result<RunEnd, RunError> {
    run_to_end_with(sim, writer, control, |_, st, n| on_frame(st, n))
}

/// [`run_to_end`] with an `on_frame` that also sees the simulation after each frame (to
/// report, say, the first particles that left the domain: [`Simulation::retired`]).
pub fn run_to_end_with(
    sim: &mut Simulation,
    writer: &mut RunWriter,
    control: &RunControl<'_>,
    on_frame: impl FnMut(&Simulation, &FrameStats, u64),
) -> Result<RunEnd, RunError> {
    let result = run_frames(sim, writer, control, on_frame);
    match writer.flush() {
        Ok(()) => result,
        // A failure of the simulation says which frames are complete: not so.
        Err(e) => match result {
            Err(RunError::Output(first)) => Err(RunError::Output(first)),
            _ => Err(e.into()),
        },
    }
}

fn run_frames(
    sim: &mut Simulation,
    writer: &mut RunWriter,
    control: &RunControl<'_>,
    mut on_frame: impl FnMut(&Simulation, &FrameStats, u64),
) -> Result<RunEnd, RunError> {
    let s = &sim.scene.file.simulation;
    let rate = s.frame_rate;
    let frames = frame_count(s.duration, rate);
    let every = control.checkpoint_every;
    let stop_requested = || control.stop.is_some_and(|f| f.load(Ordering::SeqCst));
    let stop = |sim: &mut Simulation, writer: &mut RunWriter| -> Result<RunEnd, RunError> {
        // Between frames the GPU backend's state is on the device.
        sim.sync_device()?;
        writer.write_checkpoint(sim)?;
        Ok(RunEnd::Stopped {
            frames: writer.frames(),
        })
    };
    let first = writer.frames();
    if first == 0 {
        let st = sim.stats(0);
        writer.write_frame(sim, &st)?;
        on_frame(sim, &st, frames);
    }
    for k in first.max(1)..frames {
        if stop_requested() {
            return stop(sim, writer);
        }
        let target = k as f64 / rate;
        loop {
            let remaining = target - sim.time;
            if remaining <= crate::simulation::SLIVER * target.max(1.0) {
                sim.time = target;
                break;
            }
            sim.step(remaining).map_err(|e| match e {
                SimError::Unstable(m) => SimError::Unstable(format!(
                    "unstable while computing frame {k}: {m}. Frames 0 to {} in {} are \
                     complete; {}",
                    k - 1,
                    writer.dir().join("frames").display(),
                    match writer.checkpoint_time() {
                        Some(t) => format!(
                            "{} (t = {t} s) is kept",
                            writer.dir().join(CHECKPOINT_FILE).display()
                        ),
                        None if first > 0 => format!(
                            "{} (the one this run resumed from) is kept",
                            writer.dir().join(CHECKPOINT_FILE).display()
                        ),
                        None => "no checkpoint was written yet".to_string(),
                    }
                )),
                e => e,
            })?;
            if stop_requested() {
                return stop(sim, writer);
            }
        }
        let st = sim.stats(k);
        writer.write_frame(sim, &st)?;
        on_frame(sim, &st, frames);
        if every > 0 && (k % every == 0 || k + 1 == frames) {
            writer.write_checkpoint(sim)?;
        }
    }
    Ok(RunEnd::Complete)
}

/// The contents of `run.json` for a run of `sim` that wrote `frames` frames in
/// `wall_seconds` (`threads`: the worker threads it ran on). `thaw run` and the Python
/// module's `thaw.run` both write this.
pub fn run_info(
    sim: &Simulation,
    frames: u64,
    wall_seconds: f64,
    threads: usize,
) -> serde_json::Value {
    let stages: serde_json::Map<String, serde_json::Value> = crate::simulation::Stage::ALL
        .iter()
        .map(|s| (s.name().to_string(), sim.stage_times.0[*s as usize].into()))
        .collect();
    serde_json::json!({
        "thaw_version": crate::VERSION,
        "scene": sim.scene.origin,
        "threads": threads,
        "device": sim.device_json(),
        "device_note": sim.device_note,
        "device_seconds": sim.device_seconds,
        "simd": crate::simd::path().name(),
        "wall_seconds": wall_seconds,
        "particles": sim.particles.len(),
        "particles_per_object": sim.per_object,
        "frames": frames,
        "frame_rate": sim.scene.file.simulation.frame_rate,
        "steps": sim.steps,
        "thermal_substeps": sim.thermal_substeps,
        "neighbor_builds": sim.neighbor_builds,
        "simulated_seconds": sim.time,
        "thermal_seconds": sim.time * sim.scene.file.simulation.thermal_time_scale,
        "stage_seconds": stages,
        "fluid_seconds": {
            "gather": sim.fluid.times.neighbors,
            "densities": sim.fluid.times.densities,
            "forces": sim.fluid.times.forces,
            "pressure": sim.fluid.times.pressure,
            "integration": sim.fluid.times.integration,
        },
        "fluid_steps": sim.solver_totals.fluid_steps,
        "density_iterations": sim.solver_totals.density_iterations,
        "divergence_iterations": sim.solver_totals.divergence_iterations,
        // Unbounded (a scene with nothing to hold particles): null.
        "domain": (!crate::domain::is_unbounded(&sim.domain)).then(|| serde_json::json!({
            "min": sim.domain.min.to_array(),
            "max": sim.domain.max.to_array(),
        })),
        "lost_particles": sim.retired.count(),
        "lost_particles_per_object": sim.retired.per_object(sim.scene.file.objects.len()),
        "lost_mass": sim.retired.mass,
        "lost_energy": sim.retired.energy,
        "lost_exit_bounds": (sim.retired.count() > 0).then(|| {
            let b = sim.retired.exit_bounds();
            serde_json::json!({ "min": b.min.to_array(), "max": b.max.to_array() })
        }),
        "complete": true,
    })
}

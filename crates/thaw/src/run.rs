//! The run driver: steps a simulation to its duration and hands every frame to the
//! writer. Frame `k` is the state at `t = k / frame_rate`; frame 0 is the initial state.

use crate::error::{OutputError, SimError};
use crate::output::RunWriter;
use crate::simulation::Simulation;
use crate::stats::FrameStats;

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

/// Run `sim` to the end of its scene's duration, writing every frame. `on_frame` is called
/// after each frame is written (for progress display).
pub fn run_to_end(
    sim: &mut Simulation,
    writer: &mut RunWriter,
    mut on_frame: impl FnMut(&FrameStats, u64),
) -> Result<(), RunError> {
    let s = &sim.scene.file.simulation;
    let rate = s.frame_rate;
    let frames = frame_count(s.duration, rate);
    let first = writer.frames();
    if first == 0 {
        let st = sim.stats(0);
        writer.write_frame(sim, &st)?;
        on_frame(&st, frames);
    }
    for k in first.max(1)..frames {
        let target = k as f64 / rate;
        loop {
            let remaining = target - sim.time;
            if remaining <= 1e-12 * target.max(1.0) {
                sim.time = target;
                break;
            }
            sim.step(remaining)?;
        }
        let st = sim.stats(k);
        writer.write_frame(sim, &st)?;
        on_frame(&st, frames);
    }
    Ok(())
}

//! `--device`: which backend a run's water step uses, and what `thaw check` reports of it.

use thaw::Simulation;

/// `thaw run --device`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// The CPU backend.
    Cpu,
    /// A GPU adapter, hardware or software (such as Mesa's lavapipe); exit 2 without one,
    /// or for a scene the GPU backend does not run yet.
    Gpu,
    /// A hardware GPU adapter if there is one and the scene runs there, else the CPU.
    Auto,
}

/// Put `sim` on the device `arg` asks for. Returns a line for the log, and sets
/// `sim.device_note` when `auto` runs a scene on the CPU because the GPU backend does not
/// run it yet. Errors are
/// input errors (exit 2): no adapter for `gpu`, a scene the GPU does not run yet, a build
/// without the backend.
#[cfg(feature = "gpu")]
pub fn choose(sim: &mut Simulation, arg: DeviceArg) -> Result<String, String> {
    use thaw::gpu::{DeviceRequest, GpuError, adapter_line, select, unsupported};
    let req = match arg {
        DeviceArg::Cpu => return Ok("device: cpu".into()),
        DeviceArg::Gpu => DeviceRequest::Gpu,
        DeviceArg::Auto => DeviceRequest::Auto,
    };
    if let Some((key, what)) = unsupported(sim) {
        let e = GpuError::Unsupported { key, what };
        if req == DeviceRequest::Gpu {
            return Err(e.to_string());
        }
        // Auto: the CPU, and the log and run.json say why.
        let note = format!("{e}; running on the CPU");
        sim.device_note = Some(note.clone());
        return Ok(format!("device: cpu (--device auto: {note})"));
    }
    match select(req) {
        Ok(Some(dev)) => {
            let line = format!("device: {}", adapter_line(&dev.info));
            sim.attach_gpu(dev).map_err(|e| e.to_string())?;
            Ok(line)
        }
        Ok(None) => Ok("device: cpu (no hardware GPU adapter)".into()),
        Err(e) => Err(e.to_string()),
    }
}

/// Without the backend, only the CPU.
#[cfg(not(feature = "gpu"))]
pub fn choose(_sim: &mut Simulation, arg: DeviceArg) -> Result<String, String> {
    match arg {
        DeviceArg::Gpu => Err("--device gpu: this thaw was built without the GPU backend \
                               (cargo feature gpu); --device cpu runs the scene"
            .into()),
        _ => Ok("device: cpu".into()),
    }
}

/// Lines for `thaw check`: what `--device auto` would pick, and whether the GPU backend
/// runs the scene.
#[cfg(feature = "gpu")]
pub fn check_lines(sim: &Simulation) -> Vec<String> {
    let mut out = Vec::new();
    let support = thaw::gpu::unsupported(sim);
    match (thaw::gpu::auto_choice(), &support) {
        (Some(a), None) => out.push(format!("device: --device auto runs on {a}")),
        (Some(a), Some((key, what))) => out.push(format!(
            "device: --device auto runs on the CPU: {key}: {what} is not on the GPU backend \
             yet (adapter {a})"
        )),
        (None, _) => out.push(format!(
            "device: --device auto runs on the CPU (no hardware GPU adapter among {})",
            thaw::gpu::backend_names()
        )),
    }
    let adapters = thaw::gpu::adapters();
    if adapters.is_empty() {
        out.push(format!(
            "  no GPU adapter at all (looked for {}): --device gpu would exit 2",
            thaw::gpu::backend_names()
        ));
    }
    for a in adapters {
        out.push(format!("  adapter: {a}"));
    }
    if let Some((key, what)) = support {
        out.push(format!(
            "  --device gpu refuses this scene: {key}: {what} is not on the GPU backend yet"
        ));
    }
    out
}

#[cfg(not(feature = "gpu"))]
pub fn check_lines(_sim: &Simulation) -> Vec<String> {
    vec!["device: --device auto runs on the CPU (built without the GPU backend)".into()]
}

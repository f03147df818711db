//! The GPU backend (cargo feature `gpu`): the water's step and its heat stage in WGSL
//! compute shaders on a wgpu adapter (Vulkan, Metal or DX12), the particle state resident
//! on the device between frames. See docs/gpu.md for what runs there and what is refused.
//!
//! [`select`] picks the adapter for a [`DeviceRequest`]; [`unsupported`] names the first
//! part of a scene the device does not run yet; [`crate::simulation::Simulation::attach_gpu`]
//! moves a simulation's water, fixed solids and moving bodies onto the device. The shaders compute in
//! single precision with positions relative to the scene's centre; parameters, kernels
//! and the step-size rules come from the CPU's code ([`crate::fluid::Fluid`],
//! [`crate::thermal::HeatModel`]).

pub mod bodies;
pub mod fluid;

use crate::materials::Phase;
use crate::simulation::Simulation;

pub use fluid::{DeviceState, GpuFluid, GpuHeatRates, GpuHeatReport, GpuStepReport, HeatSetup};

/// Which device a run asks for (`thaw run --device`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceRequest {
    /// The CPU backend.
    Cpu,
    /// A GPU adapter, hardware or software (lavapipe); an error if there is none.
    Gpu,
    /// A hardware GPU adapter (discrete or integrated) if there is one, else the CPU.
    Auto,
}

impl std::str::FromStr for DeviceRequest {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cpu" => Ok(DeviceRequest::Cpu),
            "gpu" => Ok(DeviceRequest::Gpu),
            "auto" => Ok(DeviceRequest::Auto),
            _ => Err(format!("unknown device '{s}': cpu, gpu or auto")),
        }
    }
}

/// Errors of the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all.
    #[error(
        "no GPU adapter found (looked for {looked_for} adapters, hardware or software); on \
         Linux without a GPU, Mesa's software Vulkan driver lavapipe (Debian/Ubuntu package \
         mesa-vulkan-drivers) provides one; or run with --device cpu"
    )]
    NoAdapter { looked_for: String },
    /// The scene uses something the device does not run yet.
    #[error(
        "{key}: {what} is not on the GPU backend yet; --device cpu runs this scene (and \
         --device auto runs it on the CPU)"
    )]
    Unsupported { key: String, what: String },
    /// The device failed.
    #[error("GPU: {0}")]
    Device(String),
}

/// An opened adapter: its device and queue, and what it is.
pub struct GpuDevice {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    /// The staging buffer of [`read_back`], kept between calls (a step with moving
    /// bodies reads back several times) and grown when a read needs more.
    staging: std::sync::Mutex<Option<wgpu::Buffer>>,
}

impl GpuDevice {
    /// `{name, backend, driver, type}` of the adapter, for run.json.
    pub fn describe(&self) -> serde_json::Value {
        describe_info(&self.info)
    }
}

fn describe_info(i: &wgpu::AdapterInfo) -> serde_json::Value {
    serde_json::json!({
        "name": i.name,
        "backend": i.backend.to_str(),
        "driver": format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        "type": format!("{:?}", i.device_type),
    })
}

/// One line naming an adapter: `NAME (BACKEND, DRIVER, TYPE)`.
pub fn adapter_line(i: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({}, {} {}, {:?})",
        i.name,
        i.backend.to_str(),
        i.driver,
        i.driver_info,
        i.device_type
    )
}

/// The backends this build looks for adapters on.
pub fn backends() -> wgpu::Backends {
    wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12
}

/// Names of [`backends`], for messages.
pub fn backend_names() -> String {
    "Vulkan, Metal and DX12".to_string()
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends();
    wgpu::Instance::new(desc)
}

fn hardware(t: wgpu::DeviceType) -> bool {
    matches!(
        t,
        wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu
    )
}

/// Preference among adapters: discrete, integrated, virtual, software (`Cpu`), other.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// The adapter a request picks, if any: for `Auto` only a hardware one, for `Gpu` the best
/// of any kind; `None` for `Cpu`.
fn pick(req: DeviceRequest) -> Option<wgpu::Adapter> {
    if req == DeviceRequest::Cpu {
        return None;
    }
    let inst = instance();
    let adapters = pollster::block_on(inst.enumerate_adapters(backends()));
    adapters
        .into_iter()
        .filter(|a| req == DeviceRequest::Gpu || hardware(a.get_info().device_type))
        .min_by_key(|a| rank(a.get_info().device_type))
}

/// What `--device auto` would run on: the adapter's line, or `None` for the CPU.
pub fn auto_choice() -> Option<String> {
    pick(DeviceRequest::Auto).map(|a| adapter_line(&a.get_info()))
}

/// Every adapter found, one line each (for `thaw check`).
pub fn adapters() -> Vec<String> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(backends()))
        .iter()
        .map(|a| adapter_line(&a.get_info()))
        .collect()
}

/// Open the adapter a request picks: `Ok(None)` for the CPU (asked for, or `Auto` without
/// a hardware adapter), [`GpuError::NoAdapter`] for `Gpu` without any adapter.
pub fn select(req: DeviceRequest) -> Result<Option<GpuDevice>, GpuError> {
    let Some(adapter) = pick(req) else {
        return match req {
            DeviceRequest::Gpu => Err(GpuError::NoAdapter {
                looked_for: backend_names(),
            }),
            _ => Ok(None),
        };
    };
    open(adapter).map(Some)
}

fn open(adapter: wgpu::Adapter) -> Result<GpuDevice, GpuError> {
    let info = adapter.get_info();
    let limits = adapter.limits();
    let need = fluid::BINDINGS - 1;
    if limits.max_storage_buffers_per_shader_stage < need {
        return Err(GpuError::Device(format!(
            "{} allows {} storage buffers per shader stage; the water's shaders need {need}",
            info.name, limits.max_storage_buffers_per_shader_stage
        )));
    }
    let desc = wgpu::DeviceDescriptor {
        label: Some("thaw"),
        required_features: wgpu::Features::empty(),
        required_limits: limits,
        ..Default::default()
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&desc))
        .map_err(|e| GpuError::Device(format!("cannot open {}: {e}", info.name)))?;
    Ok(GpuDevice {
        device,
        queue,
        info,
        staging: std::sync::Mutex::new(None),
    })
}

/// The first part of a simulation the GPU backend does not run yet, as `(scene key, what)`;
/// `None` when all of it runs there: water (any shape, flowing), fixed solids (ice, snow
/// and rigid objects with `fixed = true`, fixed-temperature sources among them) and rigid
/// bodies that move (coupled to the water's pressure solves on the device, moved and
/// their contacts solved on the host from per-body sums), at
/// any temperatures of the particles, the air, the ground and the container (the heat
/// stage runs on the device: conduction, exchange with air, ground and container, ice and
/// snow melting into the water and, with `freezing = true`, water freezing into ice,
/// handed over on the host) and radiation (sunlight with its shadows, the sky's
/// longwave exchange).
pub fn unsupported(sim: &Simulation) -> Option<(String, String)> {
    let p = &sim.particles;
    if (0..p.len()).any(|i| {
        p.phase[i] != Phase::Water
            && p.flags[i] & crate::particles::flags::FIXED == 0
            && p.body[i] < 0
    }) {
        return Some((
            "object".into(),
            "solid particles of no body that move".into(),
        ));
    }
    None
}

/// The heat stage's constants of a simulation the GPU backend runs
/// ([`unsupported`] is `None`): the water's, from the CPU's heat model.
pub fn heat_setup(sim: &Simulation) -> HeatSetup {
    let hp = &sim.heat.params;
    HeatSetup {
        water: sim.heat.water_constants(),
        spacing: hp.spacing,
        ground: hp.ground.map(|g| g.0),
        container: hp.container.map(|c| (c.min, c.max)),
        temperature_bounds: sim.temperature_bounds(),
        radiation: hp
            .radiation
            .map(|r| (r, sim.heat.radiation_reference_temperature(&r))),
    }
}

/// Map `staging` for reading and wait for the device to have filled it.
pub(crate) fn wait_map(dev: &GpuDevice, staging: &wgpu::Buffer) -> Result<(), GpuError> {
    wait_map_slice(dev, staging.slice(..))
}

/// Map `slice` of a staging buffer for reading and wait for the device to have filled it.
fn wait_map_slice(dev: &GpuDevice, slice: wgpu::BufferSlice<'_>) -> Result<(), GpuError> {
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    dev.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Device(format!("waiting for the device: {e}")))?;
    match rx.recv() {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(GpuError::Device(format!(
            "reading back from the device: {e}"
        ))),
        Err(_) => Err(GpuError::Device(
            "reading back from the device: no answer".into(),
        )),
    }
}

/// Append to `enc` the copies `(buffer, byte offset, bytes)` into the device's staging
/// buffer, one after the other, submit it and read the staging buffer back as `T`s
/// (`u32` words, or `f32` components of `vec4<f32>` records). The staging buffer is
/// reused from call to call and replaced by a larger one (a power of two of bytes) when
/// a read needs more.
pub(crate) fn read_back<T: bytemuck::Pod>(
    dev: &GpuDevice,
    mut enc: wgpu::CommandEncoder,
    copies: &[(&wgpu::Buffer, u64, u64)],
) -> Result<Vec<T>, GpuError> {
    let size: u64 = copies.iter().map(|c| c.2).sum();
    if size == 0 {
        dev.queue.submit([enc.finish()]);
        return Ok(Vec::new());
    }
    let mut slot = dev
        .staging
        .lock()
        .map_err(|_| GpuError::Device("the staging buffer's lock is poisoned".into()))?;
    if slot.as_ref().is_none_or(|b| b.size() < size) {
        *slot = Some(dev.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("thaw read-back staging"),
            size: size.next_power_of_two().max(256),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }));
    }
    let Some(staging) = slot.as_ref() else {
        return Err(GpuError::Device("no staging buffer".into()));
    };
    let mut at = 0;
    for &(buf, offset, bytes) in copies {
        enc.copy_buffer_to_buffer(buf, offset, staging, at, bytes);
        at += bytes;
    }
    dev.queue.submit([enc.finish()]);
    wait_map_slice(dev, staging.slice(..size))?;
    // Unmapped whatever the outcome: the next read maps it again.
    let out = match staging.get_mapped_range(..size) {
        Ok(mapped) => Ok(bytemuck::cast_slice::<u8, T>(&mapped).to_vec()),
        Err(e) => Err(GpuError::Device(format!(
            "reading back from the device: {e}"
        ))),
    };
    staging.unmap();
    out
}

/// The `xyz` of each `vec4<f32>` record of `f`, in double precision.
pub(crate) fn vec3s(f: &[f32]) -> Vec<glam::DVec3> {
    f.chunks_exact(4)
        .map(|c| glam::DVec3::new(c[0].into(), c[1].into(), c[2].into()))
        .collect()
}

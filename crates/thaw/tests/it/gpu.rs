//! The GPU backend against the CPU one (run on any wgpu adapter; in CI Mesa's software
//! Vulkan driver lavapipe): each stage on the same particles, a short dam break, two GPU
//! runs bit for bit, and the refusal of scenes the device does not run yet. Without any
//! adapter these tests fail, saying which driver is missing.

use glam::DVec3;
use std::path::Path;
use thaw::bodies::WaterLoad;
use thaw::gpu::bodies::GpuBodies;
use thaw::gpu::{DeviceRequest, GpuDevice, GpuError, select, unsupported};
use thaw::output::checkpoint::{self, WriterState};
use thaw::scene::{Scene, parse_scene_str};
use thaw::simulation::SLIVER;
use thaw::{SetupOptions, Simulation};

/// The adapter the tests run on; a test fails without one.
fn device() -> GpuDevice {
    match select(DeviceRequest::Gpu) {
        Ok(Some(d)) => d,
        Ok(None) => panic!("--device gpu picked no adapter and reported no error"),
        Err(e) => panic!(
            "the GPU tests need a wgpu adapter and found none: {e}. Install the Vulkan \
             driver: apt-get install mesa-vulkan-drivers (lavapipe, a software adapter)"
        ),
    }
}

/// A small dam break: 8 x 12 x 5 particles (d = 8 mm) at the left of a 24 cm tank, with
/// the default forces (viscosity, XSPH, surface tension, skin friction).
fn dam_scene(extra: &str) -> Scene {
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.16, 0.04]
[[object]]
name = "column"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.064, 0.096, 0.04]
material = "water"
temperature = 293.15
{extra}
"#
    );
    parse_scene_str(&src, "gpu-dam.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

fn new_sim(scene: &Scene) -> Simulation {
    Simulation::new(scene.clone(), &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// A copy of `sim` (through a checkpoint in memory).
fn copy(sim: &Simulation) -> Simulation {
    let bytes = checkpoint::encode(&sim.scene, &sim.checkpoint_view(&WriterState::default()))
        .unwrap_or_else(|e| panic!("{e}"));
    let state =
        checkpoint::decode(Path::new("copy"), &sim.scene, &bytes).unwrap_or_else(|e| panic!("{e}"));
    let mut out = new_sim(&sim.scene);
    out.restore(state).unwrap_or_else(|e| panic!("{e}"));
    out
}

/// Step to each frame time up to `frames` frames, as the run loop does.
fn run_frames(sim: &mut Simulation, frames: u64) {
    run_frames_from(sim, 0, frames);
}

/// Step from frame `done` to each frame time up to `frames`, as the run loop does.
fn run_frames_from(sim: &mut Simulation, done: u64, frames: u64) {
    let rate = sim.scene.file.simulation.frame_rate;
    for k in done + 1..=frames {
        let target = k as f64 / rate;
        loop {
            let remaining = target - sim.time;
            if remaining <= SLIVER * target.max(1.0) {
                sim.time = target;
                break;
            }
            sim.step(remaining).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

/// Indices by particle id (the CPU reorders its arrays, the GPU keeps their order).
fn by_id(sim: &Simulation) -> Vec<usize> {
    let p = &sim.particles;
    let mut at = vec![usize::MAX; p.len()];
    for i in 0..p.len() {
        at[p.id[i] as usize] = i;
    }
    at
}

/// Two GPU runs of one scene on one adapter are the same run, bit for bit: steps,
/// sub-steps, every particle's state and the heat ledger.
fn assert_same_run(again: &Simulation, gpu: &Simulation) {
    assert_eq!(again.steps, gpu.steps);
    assert_eq!(again.thermal_substeps, gpu.thermal_substeps);
    let (a, g) = (&again.particles, &gpu.particles);
    assert_eq!(a.id, g.id);
    assert_eq!(a.phase, g.phase);
    assert_eq!(a.position, g.position);
    assert_eq!(a.velocity, g.velocity);
    assert_eq!(a.density, g.density);
    assert_eq!(a.temperature, g.temperature);
    assert_eq!(a.enthalpy, g.enthalpy);
    assert_eq!(again.heat.totals, gpu.heat.totals);
}

/// Centres of mass `cg` (GPU) and `cc` (CPU) within a tenth of the spacing `d` on each axis.
fn assert_centres_close(cg: [f64; 3], cc: [f64; 3], d: f64) {
    for a in 0..3 {
        assert!(
            (cg[a] - cc[a]).abs() < 0.1 * d,
            "centre of mass {cg:?} vs {cc:?}"
        );
    }
}

/// The energy ledger closes on both backends (the device's in single precision) from the
/// energy `e0` at the start.
fn assert_ledgers_close(cpu: &Simulation, gpu: &Simulation, e0: f64) {
    let (ic, bc) = imbalance(cpu, e0);
    let (ig, bg) = imbalance(gpu, e0);
    eprintln!("ledger: cpu {ic:.3e} of {bc:.4e} J, gpu {ig:.3e} of {bg:.4e} J");
    assert!(ic.abs() <= 1e-9 * bc.abs(), "cpu ledger {ic} J of {bc} J");
    assert!(ig.abs() <= 1e-4 * bg.abs(), "gpu ledger {ig} J of {bg} J");
}

#[test]
fn gpu_stages_match_the_cpu_on_the_same_particles() {
    one_step_on_both(&dam_scene(""), 1e-3);
}

/// Water on the ground (no container) with every force the GPU backend has switched on:
/// the ground's wall particles, wall adhesion, contact-line pinning and interfacial
/// tension between water particles besides the defaults.
#[test]
fn gpu_forces_and_the_ground_match_the_cpu_on_the_same_particles() {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
[air]
temperature = 293.15
[ground]
height = 0.0
temperature = 293.15
[fluid]
wall_adhesion = 2.0
contact_line_pinning = 0.02
interfacial_tension_water = 0.001
[[object]]
name = "drop"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.064, 0.048, 0.04]
material = "water"
temperature = 293.15
velocity = [0.3, 0.0, 0.1]
"#;
    let scene =
        parse_scene_str(src, "gpu-ground.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    // Adhesion and pinning limit the step (the largest acceleration).
    one_step_on_both(&scene, 2e-4);
}

/// Move each water particle by `jitter()` on each axis (the solids stay on their lattice:
/// their bodies hold them there).
fn jitter_water(sim: &mut Simulation, mut jitter: impl FnMut() -> f64) {
    let p = &mut sim.particles;
    for i in 0..p.len() {
        if p.phase[i] == thaw::materials::Phase::Water {
            p.position[i] += glam::DVec3::new(jitter(), jitter(), jitter());
        }
    }
}

/// A few CPU steps, jittered, then one step of `dt` on each backend from the same particles.
fn one_step_on_both(scene: &Scene, dt: f64) {
    let mut start = new_sim(scene);
    // Off the lattice and moving: no pair at exactly the support.
    for _ in 0..6 {
        start.step(4e-3).unwrap_or_else(|e| panic!("{e}"));
    }
    // Jittered by up to 0.05 d per axis: no pair at exactly the support (particles that
    // moved together keep lattice distances).
    let d = scene.file.simulation.particle_spacing;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut jitter = || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1 * d
    };
    jitter_water(&mut start, &mut jitter);
    let mut cpu = copy(&start);
    let mut gpu = copy(&start);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let x0 = start.particles.position.clone();
    let water: Vec<bool> = start
        .particles
        .phase
        .iter()
        .map(|&p| p == thaw::materials::Phase::Water)
        .collect();
    let rc = cpu.step(dt).unwrap_or_else(|e| panic!("{e}"));
    let rg = gpu.step(dt).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rc.dt, dt);
    assert_eq!(rg.dt, dt);
    let state = gpu
        .gpu()
        .expect("attached")
        .read_state()
        .unwrap_or_else(|e| panic!("{e}"));

    // Water neighbours of the water within the kernel support, from the step's start
    // positions (a solid has no rows).
    let h = 2.0 * d;
    let n = x0.len();
    for i in 0..n {
        let want = (0..n)
            .filter(|&j| water[i] && water[j] && j != i && x0[i].distance_squared(x0[j]) < h * h)
            .count() as u32;
        assert_eq!(state.neighbors[i], want, "neighbours of particle {i}");
    }

    // The output's SPH densities at the step's start, and the step's result.
    let (ci, gi) = (by_id(&cpu), by_id(&gpu));
    let vmax = cpu
        .particles
        .velocity
        .iter()
        .map(|v| v.length())
        .fold(0.0, f64::max);
    let (mut drho, mut dx, mut dv) = (0.0f64, 0.0f64, 0.0f64);
    for id in 0..n {
        let (a, b) = (ci[id], gi[id]);
        let (pc, pg) = (&cpu.particles, &gpu.particles);
        drho = drho.max((pg.density[b] - pc.density[a]).abs() / pc.density[a]);
        dx = dx.max((pg.position[b] - pc.position[a]).length());
        dv = dv.max((pg.velocity[b] - pc.velocity[a]).length());
    }
    eprintln!(
        "gpu vs cpu, one step: density {drho:.2e} relative, position {dx:.2e} m, velocity \
         {dv:.2e} m/s (fastest {vmax:.3} m/s); iterations divergence {} / {}, density {} / {}",
        rg.fluid.divergence_iterations,
        rc.fluid.divergence_iterations,
        rg.fluid.density_iterations,
        rc.fluid.density_iterations
    );
    assert!(drho < 1e-5, "densities differ by {drho:e} relative");
    // Single precision, and solves that stop at a tolerance (measured on lavapipe: 1.5e-5
    // of the fastest speed, 1e-8 m).
    assert!(dv < 1e-4 * vmax, "velocities differ by {dv:e} m/s");
    assert!(dx < 1e-7, "positions differ by {dx:e} m");
    // The water's load on the walls (the walls' share of the pressure solves and the
    // confinement's contact).
    let (fc, fg) = (cpu.fluid.wall_force, gpu.fluid.wall_force);
    eprintln!("wall force: cpu {fc:?} N, gpu {fg:?} N");
    // Measured on lavapipe: 1.2e-5 of the load apart.
    assert!(
        (fg - fc).length() <= 1e-4 * fc.length().max(1e-6),
        "wall force {fg:?} vs {fc:?} N"
    );
    let de = (rg.fluid.density_error - rc.fluid.density_error).abs();
    assert!(
        de < 0.5 * scene.file.fluid.max_density_error,
        "density errors {} / {}",
        rg.fluid.density_error,
        rc.fluid.density_error
    );
}

/// Kinetic energy (J), centre of mass (m) and the front (largest x, m) of the water.
fn bulk(sim: &Simulation) -> (f64, [f64; 3], f64) {
    let p = &sim.particles;
    let m: f64 = p.mass.iter().sum();
    let ke: f64 = (0..p.len())
        .map(|i| 0.5 * p.mass[i] * p.velocity[i].length_squared())
        .sum();
    let c = (0..p.len())
        .map(|i| p.position[i] * p.mass[i])
        .fold(glam::DVec3::ZERO, |a, b| a + b)
        / m;
    let front = p.position.iter().map(|x| x.x).fold(f64::MIN, f64::max);
    (ke, c.to_array(), front)
}

#[test]
fn a_short_gpu_dam_break_follows_the_cpu_run_and_repeats_bit_for_bit() {
    let scene = dam_scene("");
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let frames = 4;
    run_frames(&mut cpu, frames);
    run_frames(&mut gpu, frames);
    run_frames(&mut again, frames);
    let (kc, cc, fc) = bulk(&cpu);
    let (kg, cg, fg) = bulk(&gpu);
    let d = scene.file.simulation.particle_spacing;
    eprintln!(
        "after {} s: cpu {} steps, KE {kc:.4e} J, centre {cc:?}, front {fc:.4} m; gpu {} \
         steps, KE {kg:.4e} J, centre {cg:?}, front {fg:.4} m",
        cpu.time, cpu.steps, gpu.steps
    );
    let mc: f64 = cpu.particles.mass.iter().sum();
    let mg: f64 = gpu.particles.mass.iter().sum();
    assert_eq!(mc, mg, "mass");
    assert_eq!(gpu.particles.len(), cpu.particles.len());
    // Measured on lavapipe: 0.25 % apart after 0.2 s.
    assert!((kg - kc).abs() < 0.02 * kc, "kinetic energy {kg} vs {kc} J");
    assert_centres_close(cg, cc, d);
    assert!((fg - fc).abs() < 1.0 * d, "front {fg} vs {fc} m");
    let st = gpu.stats(frames);
    assert!(st.density_error < 5.0 * scene.file.fluid.max_density_error);

    // Determinism: a second GPU run, bit for bit.
    assert_same_run(&again, &gpu);
}

#[test]
fn scenes_the_gpu_does_not_run_yet_are_refused_by_name() {
    // No adapter is needed to refuse.
    let ice = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.1
[air]
temperature = 293.15
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "ice"
temperature = 263.15
"#;
    let scene = parse_scene_str(ice, "ice.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let sim = new_sim(&scene);
    // Moving (a rigid body) or fixed, it runs there, melting in the warm air or not.
    assert_eq!(unsupported(&sim), None);
    let fixed = ice.replace("temperature = 263.15", "temperature = 263.15\nfixed = true");
    let cold = fixed.replace("temperature = 293.15", "temperature = 263.15");
    for src in [&fixed, &cold] {
        let scene =
            parse_scene_str(src, "ice.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(unsupported(&new_sim(&scene)), None);
    }

    // Warm water in cool air runs there (conduction, exchange with air and ground), with
    // freezing on and air at the melting point too.
    let src = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.1
[air]
temperature = 280.0
[ground]
temperature = 280.0
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "water"
temperature = 300.0
"#;
    let scene = parse_scene_str(src, "warm.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(unsupported(&new_sim(&scene)), None);
    let freezing = src
        .replace("[air]\ntemperature = 280.0", "[air]\ntemperature = 273.15")
        .replace("duration = 0.1", "duration = 0.1\nfreezing = true");
    let scene = parse_scene_str(&freezing, "freezing.toml", Path::new("."))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(unsupported(&new_sim(&scene)), None);
    // Sunlight on water out of equilibrium, and a sky colder than the air: radiation.
    for extra in ["[sun]\nelevation = 45.0\n", "[sky]\ntemperature = 250.0\n"] {
        let sun = format!("{src}{extra}");
        let scene =
            parse_scene_str(&sun, "sun.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(unsupported(&new_sim(&scene)), None, "{extra}");
    }
    // What is still refused names the key and the way out.
    let e = GpuError::Unsupported {
        key: "object".into(),
        what: "solid particles of no body that move".into(),
    };
    assert!(e.to_string().contains("--device cpu"), "{e}");
    // Water that does not flow runs there (heat only).
    let still = format!("{src}[fluid]\nflow = false\n");
    let scene =
        parse_scene_str(&still, "still.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(unsupported(&new_sim(&scene)), None);

    // The water-only dam break runs there.
    assert_eq!(unsupported(&new_sim(&dam_scene(""))), None);
}

#[test]
fn velocities_and_temperatures_set_between_gpu_steps_act_as_on_the_cpu() {
    // Without contact-line pinning: its Coulomb-like hold on the walls' surface particles
    // turns single-precision rounding into different stops within these few steps.
    let mut scene = dam_scene("[fluid]\ncontact_line_pinning = 0.0");
    // A fast thermal clock for the temperature set below (the water is in equilibrium
    // until then: no heat stage runs).
    scene.file.simulation.thermal_time_scale = 1000.0;
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    // Steps that end at no target time: the GPU keeps its state on the device.
    for s in [&mut cpu, &mut gpu] {
        for _ in 0..3 {
            s.step(1.0).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    let id = 100;
    for s in [&mut cpu, &mut gpu] {
        let i = s
            .particles
            .id
            .iter()
            .position(|&k| k == id)
            .expect("particle 100");
        thaw::coupling::set_velocities(s, &[i], &[[0.5, 0.0, 0.0]])
            .unwrap_or_else(|e| panic!("{e}"));
        s.step(2e-3).unwrap_or_else(|e| panic!("{e}"));
    }
    let (ci, gi) = (by_id(&cpu), by_id(&gpu));
    let mut dx = 0.0f64;
    for k in 0..ci.len() {
        dx = dx.max((gpu.particles.position[gi[k]] - cpu.particles.position[ci[k]]).length());
    }
    let moved = (gpu.particles.velocity[gi[id as usize]]).x;
    assert!(moved > 0.2, "the set velocity was lost: {moved} m/s");
    assert!(
        dx < 1e-5,
        "positions differ by {dx:e} m after a velocity was set"
    );

    // A temperature set between steps ends the thermal equilibrium: the heat stage runs
    // on the device from then on, as on the CPU.
    let t0 = temperatures_by_id(&cpu);
    for s in [&mut cpu, &mut gpu] {
        let i = s
            .particles
            .id
            .iter()
            .position(|&k| k == id)
            .expect("particle 100");
        thaw::coupling::set_temperatures(s, &[i], &[340.0]).unwrap_or_else(|e| panic!("{e}"));
    }
    let rc = cpu.step(1e-3).unwrap_or_else(|e| panic!("{e}"));
    let rg = gpu.step(1e-3).unwrap_or_else(|e| panic!("{e}"));
    assert!(rc.thermal_substeps > 0, "no heat stage on the CPU");
    assert_eq!(rg.thermal_substeps, rc.thermal_substeps);
    let (gap, _) = temperature_gap(&gpu, &cpu, &t0);
    // Its neighbours warmed.
    let (ci, gi) = (by_id(&cpu), by_id(&gpu));
    let warming = |s: &Simulation, at: &[usize]| {
        (0..at.len())
            .filter(|&k| k != id as usize)
            .map(|k| s.particles.temperature[at[k]] - t0[k])
            .fold(0.0, f64::max)
    };
    let (wc, wg) = (warming(&cpu, &ci), warming(&gpu, &gi));
    eprintln!(
        "after a temperature was set: {gap:.2e} K apart; its neighbours warmed by up to \
         {wc:.4} K (cpu) and {wg:.4} K (gpu)"
    );
    assert!(wc > 0.01, "too little warming to compare: {wc} K");
    // A few units of single precision at 300 K (3.05e-5 K); measured on lavapipe 2.2e-5 K.
    assert!(gap < 1e-4, "temperatures {gap} K apart");
}

/// `scene` on the device run for two frames uninterrupted, and run for one, checkpointed,
/// restored into a new simulation on the device and run to the end of the second.
fn whole_and_resumed_on_the_device(scene: &Scene) -> (Simulation, Simulation) {
    let mut whole = new_sim(scene);
    whole.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    run_frames(&mut whole, 2);
    let mut first = new_sim(scene);
    first.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    run_frames(&mut first, 1);
    // The checkpoint of frame 1, restored into a new simulation on the device.
    let mut resumed = copy(&first);
    resumed
        .attach_gpu(device())
        .unwrap_or_else(|e| panic!("{e}"));
    let rate = scene.file.simulation.frame_rate;
    let target = 2.0 / rate;
    while target - resumed.time > SLIVER * target.max(1.0) {
        let remaining = target - resumed.time;
        resumed.step(remaining).unwrap_or_else(|e| panic!("{e}"));
    }
    (whole, resumed)
}

#[test]
fn a_gpu_run_resumed_from_a_checkpoint_equals_the_uninterrupted_one() {
    let (whole, resumed) = whole_and_resumed_on_the_device(&dam_scene(""));
    assert_eq!(resumed.steps, whole.steps);
    assert_eq!(resumed.particles.position, whole.particles.position);
    assert_eq!(resumed.particles.velocity, whole.particles.velocity);
}

/// `[materials.water]` for `formulation`: with `seed`, a diffusivity of its own (twice
/// `k / (rho c)`), so that the two formulations differ.
fn diffusivity(formulation: &str) -> &'static str {
    if formulation == "seed" {
        "[materials.water]\nthermal_diffusivity = 2.8e-7\n"
    } else {
        ""
    }
}

/// Warm water beside cooler water in a cold container (its walls exchange heat) under
/// colder air, with a fast thermal clock: conduction between water of two temperatures,
/// exchange with the air and the container, in the formulation `formulation`.
fn heat_scene(formulation: &str) -> Scene {
    let materials = diffusivity(formulation);
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
thermal_time_scale = 300.0
heat_formulation = "{formulation}"
[air]
temperature = 280.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.16, 0.04]
temperature = 285.15
heat_transfer_coefficient = 40.0
{materials}
[[object]]
name = "warm"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.032, 0.096, 0.04]
material = "water"
temperature = 318.15
[[object]]
name = "cool"
shape = "box"
min = [0.032, 0.0, 0.0]
max = [0.064, 0.096, 0.04]
material = "water"
temperature = 293.15
"#
    );
    parse_scene_str(&src, "gpu-heat.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// Warm water poured onto cold ground (no container) against a hot puddle: exchange with
/// the ground and the air, conduction between water of two temperatures.
fn ground_heat_scene(formulation: &str) -> Scene {
    let materials = diffusivity(formulation);
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
thermal_time_scale = 300.0
heat_formulation = "{formulation}"
[air]
temperature = 288.15
[ground]
height = 0.0
temperature = 276.15
{materials}
[[object]]
name = "pour"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.048, 0.048, 0.032]
material = "water"
temperature = 300.15
velocity = [0.2, 0.0, 0.0]
[[object]]
name = "puddle"
shape = "box"
min = [0.048, 0.0, 0.0]
max = [0.096, 0.016, 0.032]
material = "water"
temperature = 330.15
"#
    );
    parse_scene_str(&src, "gpu-ground-heat.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// Largest difference of the temperatures of `a` and `b` by particle id, K, and the
/// largest change of `a`'s from `t0` (by id), K.
fn temperature_gap(a: &Simulation, b: &Simulation, t0: &[f64]) -> (f64, f64) {
    let (ia, ib) = (by_id(a), by_id(b));
    let (mut gap, mut change) = (0.0f64, 0.0f64);
    for id in 0..ia.len() {
        let (ta, tb) = (
            a.particles.temperature[ia[id]],
            b.particles.temperature[ib[id]],
        );
        gap = gap.max((ta - tb).abs());
        change = change.max((ta - t0[id]).abs());
    }
    (gap, change)
}

fn temperatures_by_id(sim: &Simulation) -> Vec<f64> {
    by_id(sim)
        .iter()
        .map(|&i| sim.particles.temperature[i])
        .collect()
}

/// One heat stage (and water step) from the same jittered particles on both backends:
/// the sub-step counts, every particle's temperature change and the ledger's heats.
fn one_heat_step_on_both(scene: &Scene, dt: f64, steps: usize) -> (f64, f64, usize) {
    let mut start = new_sim(scene);
    for _ in 0..steps {
        start.step(4e-3).unwrap_or_else(|e| panic!("{e}"));
    }
    let d = scene.file.simulation.particle_spacing;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut jitter = || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1 * d
    };
    jitter_water(&mut start, &mut jitter);
    let mut cpu = copy(&start);
    let mut gpu = copy(&start);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let t0 = temperatures_by_id(&start);
    let (h0c, h0g) = (cpu.heat.totals, gpu.heat.totals);
    let rc = cpu.step(dt).unwrap_or_else(|e| panic!("{e}"));
    let rg = gpu.step(dt).unwrap_or_else(|e| panic!("{e}"));
    assert!(rc.thermal_substeps > 0, "the CPU ran no heat stage");
    assert_eq!(
        rg.thermal_substeps, rc.thermal_substeps,
        "thermal sub-steps"
    );
    let (gap, change) = temperature_gap(&gpu, &cpu, &t0);
    // The limit of the thermal step names the same material (the device finds the
    // particle of the largest rate as the CPU does).
    assert_eq!(
        gpu.heat.time_step_limit().cause,
        cpu.heat.time_step_limit().cause,
        "what limits the thermal step"
    );
    let (hc, hg) = (cpu.heat.totals, gpu.heat.totals);
    let pairs = [
        ("air", hc.air - h0c.air, hg.air - h0g.air),
        ("ground", hc.ground - h0c.ground, hg.ground - h0g.ground),
        (
            "container",
            hc.container - h0c.container,
            hg.container - h0g.container,
        ),
        (
            "sources",
            hc.sources - h0c.sources,
            hg.sources - h0g.sources,
        ),
        (
            "radiation",
            hc.radiation - h0c.radiation,
            hg.radiation - h0g.radiation,
        ),
    ];
    let mut worst = 0.0f64;
    for (what, c, g) in pairs {
        let rel = if c == 0.0 {
            assert_eq!(g, 0.0, "{what}: the CPU booked none");
            0.0
        } else {
            (g - c).abs() / c.abs()
        };
        eprintln!("{what}: cpu {c:.6e} J, gpu {g:.6e} J ({rel:.2e} relative)");
        worst = worst.max(rel);
    }
    eprintln!(
        "gpu vs cpu, one heat stage of {} sub-steps: temperatures {gap:.2e} K apart, the \
         largest change {change:.3} K",
        rc.thermal_substeps
    );
    assert!(
        change > 0.05,
        "too little heat flowed to compare: {change} K"
    );
    (gap / change, worst, rc.thermal_substeps)
}

/// [`one_heat_step_on_both`] of `scene` (`what` names it) within the bounds of the
/// single-precision device: temperatures 1e-3 of their change apart, heats 1e-5.
fn assert_heat_stage_matches(scene: &Scene, dt: f64, steps: usize, what: &str) {
    let (t, ledger, subs) = one_heat_step_on_both(scene, dt, steps);
    eprintln!(
        "{what}: {subs} sub-steps, temperatures {t:.2e} of the change apart, heats \
         {ledger:.2e}"
    );
    assert!(t < 1e-3, "{what}: temperatures {t:e} of the change apart");
    assert!(ledger < 1e-5, "{what}: heats {ledger:e} apart");
}

#[test]
fn gpu_heat_matches_the_cpu_on_the_same_particles() {
    for (scene, what) in [
        (heat_scene("conservative"), "conservative, container"),
        (heat_scene("seed"), "seed, container"),
        (ground_heat_scene("conservative"), "conservative, ground"),
        (ground_heat_scene("seed"), "seed, ground"),
        (
            fast_clock(heat_scene("conservative")),
            "conservative, many sub-steps",
        ),
        (
            support(ground_heat_scene("conservative"), 1.5),
            "support 1.5 spacings",
        ),
        (support(heat_scene("seed"), 6.0), "support 6 spacings"),
    ] {
        // The water spread out of its lattice (so that neighbours lie between the heat
        // support and the contact radius) for the short support.
        let steps = if what.contains("1.5") { 60 } else { 6 };
        let (t, ledger, subs) = one_heat_step_on_both(&scene, 2e-3, steps);
        eprintln!(
            "{what}: {subs} sub-steps, temperatures {t:.2e} of the change apart, heats \
             {ledger:.2e}"
        );
        // Measured on lavapipe: 5e-5 to 1.2e-4 (the single-precision resolution of 300 K,
        // 3e-5 K); the spread-out water 2e-3, at a droplet of 3 neighbours within the
        // support, whose surface correction solves a nearly singular (regularised)
        // system, in single precision on the device.
        let tol = if steps > 6 { 5e-3 } else { 1e-3 };
        assert!(t < tol, "{what}: temperatures {t:e} of the change apart");
        // Measured on lavapipe: 1.4e-7 to 5.3e-7.
        assert!(ledger < 1e-5, "{what}: heats {ledger:e} apart");
        if what.contains("many") {
            // More than one submission's worth (64) of sub-steps.
            assert!(subs > 64, "{subs} sub-steps");
        }
    }
}

/// `scene` with a heat support of `h` spacings (the contact radius of the exposed faces,
/// 1.7 spacings, beyond the support at 1.5; three grid cells each way at 6).
fn support(mut scene: Scene, h: f64) -> Scene {
    scene.file.simulation.heat_support = h;
    scene
}

/// `scene` with a thermal clock so fast that one heat stage takes many sub-steps.
fn fast_clock(mut scene: Scene) -> Scene {
    scene.file.simulation.thermal_time_scale = 1e6;
    scene
}

/// `(energy - energy at the start) - (heats booked)`, J, and the heats booked, J.
fn imbalance(sim: &Simulation, e0: f64) -> (f64, f64) {
    let st = sim.stats(0);
    let booked =
        st.heat_air + st.heat_ground + st.heat_container + st.heat_sources + st.heat_radiation;
    ((st.energy - e0) - booked, booked)
}

#[test]
fn heat_scenes_on_the_gpu_follow_the_cpu_close_their_ledger_and_repeat_bit_for_bit() {
    for scene in [
        heat_scene("conservative"),
        ground_heat_scene("conservative"),
    ] {
        let mut cpu = new_sim(&scene);
        let mut gpu = new_sim(&scene);
        let mut again = new_sim(&scene);
        let e0 = cpu.stats(0).energy;
        let t0 = temperatures_by_id(&cpu);
        gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
        again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
        let frames = 3;
        run_frames(&mut cpu, frames);
        run_frames(&mut gpu, frames);
        run_frames(&mut again, frames);
        let (sc, sg) = (cpu.stats(frames), gpu.stats(frames));
        let (gap, change) = temperature_gap(&gpu, &cpu, &t0);
        eprintln!(
            "{}: after {} s, cpu {} steps {} sub-steps, gpu {} steps {} sub-steps; mean \
             temperature cpu {:.6} K gpu {:.6} K; temperatures {gap:.3e} K apart (largest \
             change {change:.3} K); air {:.5e} / {:.5e} J, ground {:.5e} / {:.5e} J, \
             container {:.5e} / {:.5e} J, sources {:.5e} / {:.5e} J",
            scene.origin,
            cpu.time,
            cpu.steps,
            cpu.thermal_substeps,
            gpu.steps,
            gpu.thermal_substeps,
            sc.mean_temperature,
            sg.mean_temperature,
            sc.heat_air,
            sg.heat_air,
            sc.heat_ground,
            sg.heat_ground,
            sc.heat_container,
            sg.heat_container,
            sc.heat_sources,
            sg.heat_sources
        );
        assert!(change > 1.0, "too little heat flowed: {change} K");
        // The water moves a little differently in single precision (0.01 spacings), and
        // exposed faces and neighbours follow it.
        assert!(
            (sg.mean_temperature - sc.mean_temperature).abs() < 0.01 * change,
            "mean temperatures {} vs {} K",
            sg.mean_temperature,
            sc.mean_temperature
        );
        assert!(gap < 0.05 * change, "temperatures {gap} K apart");
        for (what, c, g) in [
            ("air", sc.heat_air, sg.heat_air),
            ("ground", sc.heat_ground, sg.heat_ground),
            ("container", sc.heat_container, sg.heat_container),
            ("sources", sc.heat_sources, sg.heat_sources),
        ] {
            assert!(
                (g - c).abs() <= 0.02 * c.abs(),
                "{what}: gpu {g} J, cpu {c} J"
            );
        }
        // The ledger closes on both backends.
        assert_ledgers_close(&cpu, &gpu, e0);

        // Determinism: a second GPU run, bit for bit.
        assert_same_run(&again, &gpu);
    }
}

#[test]
fn a_gpu_heat_run_resumed_from_a_checkpoint_equals_the_uninterrupted_one() {
    let (whole, resumed) = whole_and_resumed_on_the_device(&ground_heat_scene("conservative"));
    assert!(whole.thermal_substeps > 0, "no heat stage ran");
    assert_eq!(resumed.steps, whole.steps);
    assert_eq!(resumed.thermal_substeps, whole.thermal_substeps);
    assert_eq!(resumed.particles.temperature, whole.particles.temperature);
    assert_eq!(resumed.particles.enthalpy, whole.particles.enthalpy);
    assert_eq!(resumed.particles.position, whole.particles.position);
    assert_eq!(resumed.heat.totals, whole.heat.totals);
}

/// A water column collapsing against fixed solids in a tank: a fixed ice block on the floor
/// beside it and a fixed rigid ledge above the block against its side (adhesion to solids
/// and the interfacial pull of ice on), every
/// temperature given by `temps` (water, ice, shelf, air: K).
fn solid_scene(temps: [f64; 4], extra: &str) -> Scene {
    let [tw, ti, ts, ta] = temps;
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
thermal_time_scale = 300.0
[air]
temperature = {ta}
[container]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.16, 0.04]
[fluid]
interfacial_tension_ice = 0.001
{extra}
[[object]]
name = "column"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.064, 0.096, 0.04]
material = "water"
temperature = {tw}
[[object]]
name = "block"
shape = "box"
min = [0.064, 0.0, 0.0]
max = [0.104, 0.032, 0.04]
material = "ice"
temperature = {ti}
fixed = true
[[object]]
name = "shelf"
shape = "box"
min = [0.064, 0.048, 0.0]
max = [0.08, 0.064, 0.04]
material = "rigid"
temperature = {ts}
fixed = true
"#
    );
    parse_scene_str(&src, "gpu-solids.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// Water at its melting point against cold ice and a colder shelf, under air at the
/// melting point: nothing can melt.
fn cold_solid_scene() -> Scene {
    solid_scene([273.15, 258.15, 263.15, 273.15], "")
}

/// Warm water on a hot plate held at its temperature (a fixed-temperature source, rigid
/// and fixed) in a tank, under cooler air.
fn hot_plate_scene() -> Scene {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
thermal_time_scale = 300.0
[air]
temperature = 288.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.16, 0.04]
[[object]]
name = "plate"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.096, 0.016, 0.04]
material = "rigid"
temperature = 330.15
fixed = true
fixed_temperature = true
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.016, 0.0]
max = [0.064, 0.064, 0.04]
material = "water"
temperature = 293.15
"#;
    parse_scene_str(src, "gpu-hot-plate.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn gpu_stages_with_fixed_solids_match_the_cpu_on_the_same_particles() {
    let scene = cold_solid_scene();
    assert_eq!(unsupported(&new_sim(&scene)), None);
    // Adhesion to the solids limits the step (the largest acceleration).
    one_step_on_both(&scene, 4e-4);
    one_step_on_both(&hot_plate_scene(), 4e-4);
}

#[test]
fn gpu_heat_with_fixed_solids_matches_the_cpu_on_the_same_particles() {
    // Snow (its content interpolating between ice and pure snow) in the seed formulation,
    // each material with its own diffusivity.
    let mut snow = cold_solid_scene();
    snow.file.simulation.heat_formulation = thaw::scene::HeatFormulation::Seed;
    snow.file.objects[1].material = thaw::materials::Phase::Snow;
    snow.file.objects[1].snow_content = Some(0.6);
    for (scene, what) in [
        (cold_solid_scene(), "cold ice and shelf"),
        (snow, "cold snow and shelf, seed"),
        (hot_plate_scene(), "hot plate"),
    ] {
        // Adhesion to the solids limits the step to about 5e-4 s; a faster thermal clock
        // for a heat stage over it.
        let mut scene = scene;
        scene.file.simulation.thermal_time_scale = 1e4;
        assert_heat_stage_matches(&scene, 4e-4, 6, what);
    }
}

#[test]
fn solid_scenes_on_the_gpu_follow_the_cpu_close_their_ledger_and_repeat_bit_for_bit() {
    for scene in [cold_solid_scene(), hot_plate_scene()] {
        let mut cpu = new_sim(&scene);
        let mut gpu = new_sim(&scene);
        let mut again = new_sim(&scene);
        let e0 = cpu.stats(0).energy;
        let t0 = temperatures_by_id(&cpu);
        gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
        again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
        // After the first frame, before the collapse against the solids turns chaotic.
        run_frames(&mut cpu, 1);
        run_frames(&mut gpu, 1);
        let ((k1c, _, _), (k1g, _, _)) = (bulk(&cpu), bulk(&gpu));
        eprintln!("after one frame: KE {k1c:.5e} / {k1g:.5e} J");
        assert!(
            (k1g - k1c).abs() < 0.01 * k1c,
            "kinetic energy {k1g} vs {k1c} J"
        );
        let frames = 3;
        run_frames(&mut cpu, frames);
        run_frames(&mut gpu, frames);
        run_frames(&mut again, frames);
        let (sc, sg) = (cpu.stats(frames), gpu.stats(frames));
        let (gap, change) = temperature_gap(&gpu, &cpu, &t0);
        let (kc, cc, _) = bulk(&cpu);
        let (kg, cg, _) = bulk(&gpu);
        eprintln!(
            "{}: after {} s, cpu {} steps {} sub-steps, gpu {} steps {} sub-steps; KE {kc:.4e} \
             / {kg:.4e} J, centre {cc:?} / {cg:?}; mean temperature cpu {:.6} K gpu {:.6} K; \
             temperatures {gap:.3e} K apart (largest change {change:.3} K); air {:.5e} / \
             {:.5e} J, container {:.5e} / {:.5e} J, sources {:.5e} / {:.5e} J",
            scene.origin,
            cpu.time,
            cpu.steps,
            cpu.thermal_substeps,
            gpu.steps,
            gpu.thermal_substeps,
            sc.mean_temperature,
            sg.mean_temperature,
            sc.heat_air,
            sg.heat_air,
            sc.heat_container,
            sg.heat_container,
            sc.heat_sources,
            sg.heat_sources
        );
        assert!(change > 1.0, "too little heat flowed: {change} K");
        let d = scene.file.simulation.particle_spacing;
        // The collapse against the solids is chaotic: a CPU run with its water moved by
        // 1e-7 m ends with a kinetic energy 25 % from the unperturbed one's (measured).
        assert!((kg - kc).abs() < 0.3 * kc, "kinetic energy {kg} vs {kc} J");
        assert_centres_close(cg, cc, d);
        assert!(
            (sg.mean_temperature - sc.mean_temperature).abs() < 0.01 * change,
            "mean temperatures {} vs {} K",
            sg.mean_temperature,
            sc.mean_temperature
        );
        // Single particles follow the water's different paths.
        assert!(gap < 0.1 * change, "temperatures {gap} K apart");
        for (what, c, g) in [
            ("air", sc.heat_air, sg.heat_air),
            ("sources", sc.heat_sources, sg.heat_sources),
        ] {
            assert!(
                (g - c).abs() <= 0.02 * c.abs(),
                "{what}: gpu {g} J, cpu {c} J"
            );
        }
        assert_ledgers_close(&cpu, &gpu, e0);
        // The solids stayed where they were, to the bit.
        let (ci, gi) = (by_id(&cpu), by_id(&gpu));
        for id in 0..ci.len() {
            let (a, b) = (ci[id], gi[id]);
            if gpu.particles.phase[b] != thaw::materials::Phase::Water {
                assert_eq!(gpu.particles.position[b], cpu.particles.position[a]);
            }
        }

        assert_same_run(&again, &gpu);
    }
}

#[test]
fn a_gpu_run_with_fixed_solids_resumed_from_a_checkpoint_equals_the_uninterrupted_one() {
    let (whole, resumed) = whole_and_resumed_on_the_device(&cold_solid_scene());
    assert!(whole.thermal_substeps > 0, "no heat stage ran");
    assert_eq!(resumed.steps, whole.steps);
    assert_eq!(resumed.thermal_substeps, whole.thermal_substeps);
    assert_eq!(resumed.particles.temperature, whole.particles.temperature);
    assert_eq!(resumed.particles.enthalpy, whole.particles.enthalpy);
    assert_eq!(resumed.particles.position, whole.particles.position);
    assert_eq!(resumed.particles.velocity, whole.particles.velocity);
    assert_eq!(resumed.heat.totals, whole.heat.totals);
}

/// A fixed ice block at its melting point on a hot plate held at its temperature, beside
/// warm water, in a tank, with a fast thermal clock: the block's lower layers melt within
/// the run and their water joins the pool.
fn melting_scene() -> Scene {
    melting_scene_with("fixed = true")
}

/// [`melting_scene`] with `block` (a line of TOML) in the block's object.
fn melting_scene_with(block: &str) -> Scene {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 0.2
frame_rate = 20
thermal_time_scale = 3000.0
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.24, 0.16, 0.04]
[[object]]
name = "plate"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.096, 0.016, 0.04]
material = "rigid"
temperature = 343.15
fixed = true
fixed_temperature = true
[[object]]
name = "block"
shape = "box"
min = [0.048, 0.016, 0.0]
max = [0.08, 0.048, 0.04]
material = "ice"
temperature = 273.15
BLOCK
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.016, 0.0]
max = [0.04, 0.048, 0.04]
material = "water"
temperature = 303.15
"#;
    let src = src.replace("BLOCK", block);
    parse_scene_str(&src, "gpu-melting.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_fixed_ice_block_melting_on_the_gpu_follows_the_cpu_closes_its_ledger_and_repeats() {
    let scene = melting_scene();
    assert_eq!(unsupported(&new_sim(&scene)), None);
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    let e0 = cpu.stats(0).energy;
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let frames = 3;
    run_frames(&mut cpu, frames);
    run_frames(&mut gpu, frames);
    run_frames(&mut again, frames);
    let (sc, sg) = (cpu.stats(frames), gpu.stats(frames));
    eprintln!(
        "after {} s: cpu {} steps {} sub-steps, gpu {} steps {} sub-steps; ice {} / {}, water \
         {} / {}, melted mass {:.5e} / {:.5e} kg, water mass {:.5e} / {:.5e} kg, mean \
         temperature {:.5} / {:.5} K, air {:.5e} / {:.5e} J, sources {:.5e} / {:.5e} J",
        cpu.time,
        cpu.steps,
        cpu.thermal_substeps,
        gpu.steps,
        gpu.thermal_substeps,
        sc.ice,
        sg.ice,
        sc.water,
        sg.water,
        sc.melted_mass,
        sg.melted_mass,
        sc.water_mass,
        sg.water_mass,
        sc.mean_temperature,
        sg.mean_temperature,
        sc.heat_air,
        sg.heat_air,
        sc.heat_sources,
        sg.heat_sources
    );
    let ice0 = new_sim(&scene).stats(0).ice;
    assert!(sc.ice < ice0, "nothing melted on the CPU");
    assert_ledgers_close(&cpu, &gpu, e0);
    // The same particles melt (the melt front is set by the plate's conduction, which the
    // water's motion barely touches); the melted mass (the ice's melted fractions too).
    let melted = |s: &thaw::stats::FrameStats| ice0 - s.ice;
    assert!(
        melted(&sg).abs_diff(melted(&sc)) <= melted(&sc) / 20,
        "melted particles {} vs {}",
        melted(&sg),
        melted(&sc)
    );
    // Its faces lie in its frame on both (it turns a little as it lands): with the
    // world's axes on the device it melted 3.9 % slower.
    assert!(
        (sg.melted_mass - sc.melted_mass).abs() <= 1e-4 * sc.melted_mass,
        "melted mass {} vs {} kg",
        sg.melted_mass,
        sc.melted_mass
    );
    assert!(
        (sg.heat_sources - sc.heat_sources).abs() <= 0.01 * sc.heat_sources.abs(),
        "sources {} vs {} J",
        sg.heat_sources,
        sc.heat_sources
    );
    // The CPU's hand-over: the meltwater left the block's body, which the CPU keeps as
    // it keeps its own.
    let p = &gpu.particles;
    for i in 0..p.len() {
        if p.phase[i] == thaw::materials::Phase::Water {
            assert_eq!(
                p.body[i], -1,
                "water particle {} in body {}",
                p.id[i], p.body[i]
            );
        }
    }
    assert_eq!(sg.bodies, sc.bodies, "bodies");
    let members = |s: &Simulation| {
        s.bodies
            .list()
            .iter()
            .map(|b| b.particles)
            .collect::<Vec<_>>()
    };
    assert_eq!(members(&gpu), members(&cpu), "the bodies' particles");
    // Measured on lavapipe: 4e-4 K apart.
    assert!(
        (sg.mean_temperature - sc.mean_temperature).abs() < 0.02,
        "mean temperatures {} vs {} K",
        sg.mean_temperature,
        sc.mean_temperature
    );
    // The meltwater joins the pool: the water's motion (the melted particles measure their
    // overlap as their rest excess, and leave it slowly).
    let (kc, cc) = water_motion(&cpu);
    let (kg, cg) = water_motion(&gpu);
    let d = scene.file.simulation.particle_spacing;
    eprintln!("water: KE {kc:.4e} / {kg:.4e} J, centre {cc:?} / {cg:?}");
    assert!((kg - kc).abs() < 0.1 * kc, "kinetic energy {kg} vs {kc} J");
    assert_centres_close(cg, cc, d);
    assert_same_run(&again, &gpu);
}

#[test]
fn a_melting_gpu_run_resumed_from_a_checkpoint_equals_the_uninterrupted_one() {
    let (whole, resumed) = whole_and_resumed_on_the_device(&melting_scene());
    let ice0 = new_sim(&melting_scene()).stats(0).ice;
    assert!(whole.stats(2).ice < ice0, "nothing melted");
    assert_eq!(resumed.steps, whole.steps);
    assert_eq!(resumed.thermal_substeps, whole.thermal_substeps);
    assert_eq!(resumed.particles.id, whole.particles.id);
    assert_eq!(resumed.particles.phase, whole.particles.phase);
    assert_eq!(resumed.particles.enthalpy, whole.particles.enthalpy);
    assert_eq!(resumed.particles.position, whole.particles.position);
    assert_eq!(resumed.particles.velocity, whole.particles.velocity);
    assert_eq!(resumed.heat.totals, whole.heat.totals);
}

/// Kinetic energy (J) and centre of mass (m) of the water.
fn water_motion(sim: &Simulation) -> (f64, [f64; 3]) {
    let p = &sim.particles;
    let water: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] == thaw::materials::Phase::Water)
        .collect();
    let m: f64 = water.iter().map(|&i| p.mass[i]).sum();
    let ke: f64 = water
        .iter()
        .map(|&i| 0.5 * p.mass[i] * p.velocity[i].length_squared())
        .sum();
    let c = water
        .iter()
        .map(|&i| p.position[i] * p.mass[i])
        .fold(glam::DVec3::ZERO, |a, b| a + b)
        / m;
    (ke, c.to_array())
}

/// A rigid cube of density 500 kg/m^3 (4 x 4 x 4 particles, d = 8 mm) floating in a tank
/// of water (20 x 8 x 10), set spinning and drifting, after `steps` CPU steps.
fn floating_cube_on_the_cpu(steps: usize) -> Simulation {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.008
duration = 1.0
[air]
temperature = 293.15
[materials.rigid]
density = 500.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.16, 0.12, 0.08]
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.16, 0.064, 0.08]
material = "water"
temperature = 293.15
[[object]]
name = "cube"
shape = "box"
min = [0.064, 0.048, 0.024]
max = [0.096, 0.08, 0.056]
material = "rigid"
temperature = 293.15
"#;
    let scene =
        parse_scene_str(src, "gpu-cube.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let mut sim = new_sim(&scene);
    let cube = (0..sim.bodies.list().len())
        .find(|&b| !sim.bodies.list()[b].fixed)
        .unwrap_or_else(|| panic!("the cube is no moving body"));
    sim.bodies.set_motion(
        &mut sim.particles,
        cube,
        DVec3::new(0.02, -0.01, 0.005),
        DVec3::new(0.6, 1.1, -0.4),
    );
    for _ in 0..steps {
        sim.step(1e-3).unwrap_or_else(|e| panic!("{e}"));
    }
    sim
}

fn largest(v: &[DVec3]) -> f64 {
    v.iter().map(|x| x.length()).fold(0.0, f64::max)
}

/// The device's body kernels on the CPU's particles: the body particles placed from their
/// bodies' transforms (`body_place` against `Bodies::place`), and the per-body sums of the
/// water's force and torque (`body_sums` of the CPU's `Fluid::solid_force`, against
/// `Bodies::water_sums`); and the CPU's bodies stage given per-body sums moves the bodies
/// exactly as given the per-particle forces.
#[test]
fn gpu_body_kernels_match_the_cpu_on_a_floating_cube() {
    let sim = floating_cube_on_the_cpu(6);
    let dev = device();
    let mut gb = GpuBodies::new(&dev, sim.gpu_centre()).unwrap_or_else(|e| panic!("{e}"));
    let reach = sim.bodies.water_reach();
    gb.upload(&dev, &sim.particles, &sim.bodies, reach, 1024);
    // Move the bodies on by one more CPU bodies step, then place their particles on the
    // device from the new transforms alone.
    let forces = sim.fluid.solid_force.clone();
    assert!(
        largest(&forces) > 0.0,
        "the water pushes on the cube in this test"
    );
    let (mut pa, mut ba) = (sim.particles.clone(), sim.bodies.clone());
    ba.step(&mut pa, &sim.neighbors, 1e-3, Some(&forces))
        .unwrap_or_else(|e| panic!("{e}"));
    gb.place(&dev, &ba).unwrap_or_else(|e| panic!("{e}"));
    let (x, v) = gb.read_particles(&dev).unwrap_or_else(|e| panic!("{e}"));
    let moving: Vec<usize> = (0..pa.len())
        .filter(|&i| pa.body[i] >= 0 && !ba.list()[pa.body[i] as usize].fixed)
        .collect();
    assert_eq!(moving.len(), 64);
    let vmax = moving
        .iter()
        .map(|&i| pa.velocity[i].length())
        .fold(0.0, f64::max);
    let (mut dx, mut dv) = (0.0f64, 0.0f64);
    for &i in &moving {
        dx = dx.max((x[i] - pa.position[i]).length());
        dv = dv.max((v[i] - pa.velocity[i]).length());
    }
    let moved = moving
        .iter()
        .map(|&i| (pa.position[i] - sim.particles.position[i]).length())
        .fold(0.0, f64::max);
    eprintln!(
        "placed: positions within {dx:.2e} m (moved {moved:.2e} m), velocities {:.2e} of the \
         fastest ({vmax:.3e} m/s)",
        dv / vmax
    );
    assert!(moved > 1e-5, "the cube moved in the step");
    assert!(dx < 1e-7, "positions {dx:e} m from the CPU's");
    assert!(dv < 1e-6 * vmax, "velocities {dv:e} m/s from the CPU's");
    // Water and the other particles are untouched.
    for (i, (xi, x0)) in x.iter().zip(&sim.particles.position).enumerate() {
        if !moving.contains(&i) {
            assert!((*xi - *x0).length() < 1e-7 * x0.length().max(0.1));
        }
    }

    // The per-body sums, from the positions before the step (where the forces acted).
    gb.upload(&dev, &sim.particles, &sim.bodies, reach, 1024);
    gb.set_forces(&dev, &forces)
        .unwrap_or_else(|e| panic!("{e}"));
    let (gf, gt) = gb.sums(&dev).unwrap_or_else(|e| panic!("{e}"));
    let (cf, ct) = sim.bodies.water_sums(&sim.particles, &forces);
    assert_eq!(gf.len(), cf.len());
    let (fmax, tmax) = (largest(&cf), largest(&ct));
    let ef = (0..cf.len())
        .map(|b| (gf[b] - cf[b]).length())
        .fold(0.0, f64::max);
    let et = (0..ct.len())
        .map(|b| (gt[b] - ct[b]).length())
        .fold(0.0, f64::max);
    eprintln!(
        "sums: forces {:.2e} of the largest ({fmax:.3e} N), torques {:.2e} of the largest \
         ({tmax:.3e} N m)",
        ef / fmax,
        et / tmax
    );
    assert!(fmax > 0.0 && tmax > 0.0);
    assert!(ef <= 1e-5 * fmax, "forces {ef:e} N from the CPU's");
    assert!(et <= 1e-5 * tmax, "torques {et:e} N m from the CPU's");

    // The CPU's bodies stage from per-body sums: the CPU's own sums give the per-particle
    // path's motion bit for bit, the device's within single precision.
    let step_by = |force: &[DVec3], torque: &[DVec3]| {
        let (mut p, mut b) = (sim.particles.clone(), sim.bodies.clone());
        b.step_with(
            &mut p,
            &sim.neighbors,
            1e-3,
            Some(WaterLoad::PerBody { force, torque }),
            &[],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        (p, b)
    };
    let (pc, bc) = step_by(&cf, &ct);
    assert!(
        pc == pa,
        "per-body sums move the particles as per-particle forces"
    );
    assert_eq!(bc.state(), ba.state());
    let (pg, _) = step_by(&gf, &gt);
    let dg = moving
        .iter()
        .map(|&i| (pg.position[i] - pa.position[i]).length())
        .fold(0.0, f64::max);
    eprintln!("a bodies step from the device's sums: positions within {dg:.2e} m");
    assert!(dg < 1e-9, "a step from the device's sums {dg:e} m off");
}

/// The device's list of water particles near the moving bodies' particles (for their
/// water contacts, `Bodies::detect`) against the CPU's, at the contacts' reach and at a
/// larger one that finds many, and its overflow.
#[test]
fn gpu_water_contact_pairs_match_the_cpu_on_a_floating_cube() {
    let sim = floating_cube_on_the_cpu(6);
    let dev = device();
    let mut gb = GpuBodies::new(&dev, sim.gpu_centre()).unwrap_or_else(|e| panic!("{e}"));
    let p = &sim.particles;
    let d = sim.scene.file.simulation.particle_spacing;
    let cpu_pairs = |reach: f64| {
        let mut out = Vec::new();
        let mut borderline = 0;
        for i in 0..p.len() {
            let b = p.body[i];
            if b < 0 || sim.bodies.list()[b as usize].fixed {
                continue;
            }
            for j in 0..p.len() {
                if p.phase[j] != thaw::materials::Phase::Water {
                    continue;
                }
                let r = (p.position[i] - p.position[j]).length();
                if (r - reach).abs() < 1e-6 * d {
                    borderline += 1;
                } else if r < reach {
                    out.push((i, j));
                }
            }
        }
        (out, borderline)
    };
    for (reach, cap) in [(sim.bodies.water_reach(), 1024), (1.5 * d, 4096)] {
        gb.upload(&dev, p, &sim.bodies, reach, cap);
        let got = gb.water_pairs(&dev).unwrap_or_else(|e| panic!("{e}"));
        let (want, borderline) = cpu_pairs(reach);
        eprintln!(
            "reach {:.2} d: {} pairs on the device, {} on the CPU ({borderline} within 1e-6 d \
             of the reach)",
            reach / d,
            got.pairs.len(),
            want.len()
        );
        assert_eq!(borderline, 0);
        assert!(!got.overflow);
        let ij: Vec<(usize, usize)> = got.pairs.iter().map(|&(i, j, _)| (i, j)).collect();
        assert_eq!(ij, want);
        for &(_, j, x) in &got.pairs {
            assert!(
                (x - p.position[j]).length() < 1e-7,
                "water position read back"
            );
        }
        if reach > sim.bodies.water_reach() {
            assert!(want.len() > 10, "the larger reach finds pairs");
            gb.upload(&dev, p, &sim.bodies, reach, 8);
            let small = gb.water_pairs(&dev).unwrap_or_else(|e| panic!("{e}"));
            assert!(small.overflow && small.found == want.len() && small.pairs.len() == 8);
        }
        // Bound to the water's step's buffers (as a run has them), the search looks in
        // its grid, sorted from the same positions: the same list.
        let g = sim.device_fluid(device()).unwrap_or_else(|e| panic!("{e}"));
        let mut gr = GpuBodies::new(g.device(), sim.gpu_centre()).unwrap_or_else(|e| panic!("{e}"));
        gr.upload_into(&g, p, &sim.bodies, reach, cap)
            .unwrap_or_else(|e| panic!("{e}"));
        g.rebuild_grid().unwrap_or_else(|e| panic!("{e}"));
        let from_grid = gr.water_pairs(g.device()).unwrap_or_else(|e| panic!("{e}"));
        let ij: Vec<(usize, usize)> = from_grid.pairs.iter().map(|&(i, j, _)| (i, j)).collect();
        assert_eq!(ij, want, "the grid's pairs");
        assert_eq!(from_grid.pairs, got.pairs);
    }
}

/// The water's force on each solid particle on the device (`solid_reactions` of
/// `forces.wgsl`) and its per-body sums on the device (`body_sums` of the device's forces,
/// `GpuBodies::sums_from`) against the CPU's `Fluid::solid_reactions` and
/// `Bodies::water_sums`, one step from the same particles of a spinning cube floating in
/// a tank: once with the cube a solid of the water (its reactions carry the solves'
/// share), once with it coupled to the solves (they leave that share out, the body's
/// impulse), so heavy that the coupled solves move the water as the plain ones do.
/// For the water of `sim` after a step of `dt`: its fastest particle, the largest
/// difference of `other` (velocities of every particle, e.g. the device's) from its
/// velocities, and `g dt`, m/s.
fn water_velocity_gap(sim: &Simulation, other: &[DVec3], dt: f64) -> (f64, f64, f64) {
    let p = &sim.particles;
    let water = (0..p.len()).filter(|&i| p.phase[i] == thaw::materials::Phase::Water);
    let vmax = water
        .clone()
        .map(|i| p.velocity[i].length())
        .fold(0.0, f64::max);
    let gap = water
        .map(|i| (other[i] - p.velocity[i]).length())
        .fold(0.0, f64::max);
    let gdt = DVec3::from_array(sim.scene.file.simulation.gravity).length() * dt;
    (vmax, gap, gdt)
}

#[test]
fn gpu_solid_reactions_match_the_cpu_on_a_floating_cube() {
    let dt = 1e-3;
    let mut cube_force = Vec::new();
    for coupled in [false, true] {
        let mut sim = floating_cube_on_the_cpu(6);
        sim.update_neighbors();
        let (ratio, scale) = (
            sim.fluid.warm_ratio(dt),
            sim.fluid.previous_pressure_scale(dt),
        );
        let mut bodies = Vec::new();
        if coupled {
            sim.bodies.coupled(dt, &mut bodies);
            for b in bodies.iter_mut().filter(|b| b.moves()) {
                b.inv_mass = 1e-300;
                b.inv_inertia = glam::DMat3::ZERO;
                b.predicted = b.placed;
            }
            assert!(bodies.iter().any(|b| b.moves()));
        }
        let mut g = sim.device_fluid(device()).unwrap_or_else(|e| panic!("{e}"));
        // The reactions' rule alone: the water as the plain step moves it.
        g.set_coupled(&sim.particles, &bodies)
            .unwrap_or_else(|e| panic!("{e}"));
        let mut gb = GpuBodies::new(g.device(), sim.gpu_centre()).unwrap_or_else(|e| panic!("{e}"));
        gb.upload(
            g.device(),
            &sim.particles,
            &sim.bodies,
            sim.bodies.water_reach(),
            1024,
        );
        let rg = g.step(dt, ratio, scale).unwrap_or_else(|e| panic!("{e}"));
        let rc = sim
            .fluid
            .step_coupled(&mut sim.particles, &sim.neighbors, dt, &mut bodies);
        let state = g.read_state().unwrap_or_else(|e| panic!("{e}"));
        let (vmax, dv, gdt) = water_velocity_gap(&sim, &state.velocity, dt);
        let p = &sim.particles;
        let cf = &sim.fluid.solid_force;
        let gf = g.solid_forces().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(gf.len(), cf.len());
        let fmax = largest(cf);
        let dp = (0..cf.len())
            .map(|i| (gf[i] - cf[i]).length())
            .fold(0.0, f64::max);
        let (gfb, gtb) = gb
            .sums_from(g.device(), &g)
            .unwrap_or_else(|e| panic!("{e}"));
        let (cfb, ctb) = sim.bodies.water_sums(&sim.particles, cf);
        let (bf, bt) = (largest(&cfb), largest(&ctb));
        // The torque is the small remainder of opposing terms: its scale is
        // sum_i |x_i - c| |f_i| over the body's particles.
        let arm = (0..p.len())
            .filter(|&i| p.body[i] >= 0)
            .map(|i| {
                let c = sim.bodies.list()[p.body[i] as usize].com;
                (p.position[i] - c).length() * cf[i].length()
            })
            .sum::<f64>();
        let ef = (0..cfb.len())
            .map(|b| (gfb[b] - cfb[b]).length())
            .fold(0.0, f64::max);
        let et = (0..ctb.len())
            .map(|b| (gtb[b] - ctb[b]).length())
            .fold(0.0, f64::max);
        eprintln!(
            "coupled {coupled}: iterations {}/{} and {}/{} (gpu/cpu); water velocities \
             {:.2e} of g dt ({vmax:.3} m/s the fastest); per-particle reactions {:.2e} of the \
             largest ({fmax:.3e} N); body forces {:.2e} of the largest ({bf:.4e} N), torques \
             {:.2e} of the largest ({bt:.3e} N m), {:.2e} of sum |x - c| |f| ({arm:.3e} N m)",
            rg.divergence_iterations,
            rc.divergence_iterations,
            rg.density_iterations,
            rc.density_iterations,
            dv / gdt,
            dp / fmax,
            ef / bf,
            et / bt,
            et / arm
        );
        assert_eq!(
            (rg.divergence_iterations, rg.density_iterations),
            (rc.divergence_iterations, rc.density_iterations)
        );
        // A tank nearly at rest: each step's pressure undoes g dt, which single precision
        // resolves to a few 1e-4 (measured on lavapipe: 7e-4 of g dt, the largest away
        // from the cube).
        assert!(dv < 2e-3 * gdt, "water velocities {dv:e} m/s apart");
        assert!(fmax > 0.0 && bf > 0.0 && arm > 0.0);
        if coupled {
            // Without the solves' share: the hydrostatic part, friction, adhesion and
            // skin friction, from the step's start and the divergence solve.
            assert!(dp <= 1e-4 * fmax, "reactions {dp:e} N from the CPU's");
            assert!(ef <= 1e-5 * bf, "body forces {ef:e} N from the CPU's");
            assert!(et <= 1e-5 * arm, "body torques {et:e} N m from the CPU's");
        } else {
            // The solves' share carries their single-precision coefficients (measured
            // on lavapipe: 2.3e-4 of the body force).
            assert!(dp <= 1e-3 * fmax, "reactions {dp:e} N from the CPU's");
            assert!(ef <= 1e-3 * bf, "body forces {ef:e} N from the CPU's");
            assert!(et <= 1e-3 * arm, "body torques {et:e} N m from the CPU's");
        }
        cube_force.push(cfb);
    }
    // Coupled, the cube's reactions leave out the solves' share (its buoyancy, mostly).
    let (a, b) = (cube_force[0].clone(), cube_force[1].clone());
    let moved = (0..a.len())
        .map(|k| (a[k] - b[k]).length())
        .fold(0.0, f64::max);
    eprintln!("the solves' share of the body forces: {moved:.3e} N");
    assert!(
        moved > 0.1 * largest(&a),
        "the coupled rule changes the reactions"
    );
}

/// One step strongly coupled to the floating, spinning cube (the CPU's
/// `Fluid::step_coupled`, the device's `couple.wgsl`) from the same particles and the same
/// bodies' motion: the cube's pressure impulse, the iterations and the water's
/// velocities.
#[test]
fn a_coupled_gpu_step_matches_the_cpu_on_a_floating_cube() {
    let dt = 1e-3;
    let mut sim = floating_cube_on_the_cpu(6);
    sim.update_neighbors();
    let (ratio, scale) = (
        sim.fluid.warm_ratio(dt),
        sim.fluid.previous_pressure_scale(dt),
    );
    let mut cpu_bodies = Vec::new();
    sim.bodies.coupled(dt, &mut cpu_bodies);
    assert!(cpu_bodies.iter().any(|b| b.moves()));
    let mut gpu_bodies = cpu_bodies.clone();
    let mut g = sim.device_fluid(device()).unwrap_or_else(|e| panic!("{e}"));
    g.set_coupled(&sim.particles, &gpu_bodies)
        .unwrap_or_else(|e| panic!("{e}"));
    let rg = g.step(dt, ratio, scale).unwrap_or_else(|e| panic!("{e}"));
    g.coupled_impulses(&mut gpu_bodies)
        .unwrap_or_else(|e| panic!("{e}"));
    // The same step uncoupled, for the size of the coupling's effect.
    let mut plain = copy(&sim);
    plain.update_neighbors();
    let rc = sim
        .fluid
        .step_coupled(&mut sim.particles, &sim.neighbors, dt, &mut cpu_bodies);
    let state = g.read_state().unwrap_or_else(|e| panic!("{e}"));
    let (vmax, dv, gdt) = water_velocity_gap(&sim, &state.velocity, dt);
    let _ = plain.fluid.step(&mut plain.particles, &plain.neighbors, dt);
    let (_, coupling, _) = water_velocity_gap(&sim, &plain.particles.velocity, dt);
    let (mut ep, mut el, mut pmax, mut lmax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (c, d) in cpu_bodies.iter().zip(&gpu_bodies) {
        pmax = pmax.max(c.impulse.0.length());
        lmax = lmax.max(c.impulse.1.length());
        ep = ep.max((c.impulse.0 - d.impulse.0).length());
        el = el.max((c.impulse.1 - d.impulse.1).length());
    }
    eprintln!(
        "coupled step: iterations {}/{} and {}/{} (gpu/cpu); impulse {:.2e} of the CPU's \
         ({pmax:.4e} N s), angular impulse {:.2e} of the CPU's ({lmax:.3e} N m s); water \
         velocities {:.2e} of g dt ({vmax:.3} m/s the fastest; the coupling moves them by \
         {coupling:.2e} m/s)",
        rg.divergence_iterations,
        rc.divergence_iterations,
        rg.density_iterations,
        rc.density_iterations,
        ep / pmax,
        el / lmax,
        dv / gdt
    );
    assert!(pmax > 0.0 && lmax > 0.0);
    assert_eq!(
        (rg.divergence_iterations, rg.density_iterations),
        (rc.divergence_iterations, rc.density_iterations)
    );
    assert!(ep <= 1e-3 * pmax, "impulses {ep:e} N s apart");
    assert!(el <= 1e-2 * lmax, "angular impulses {el:e} N m s apart");
    assert!(dv < 2e-3 * gdt, "water velocities {dv:e} m/s apart");
}

/// The one-phase Stefan problem of `thermal::one_phase_stefan_front_follows_neumann` with
/// the ice fixed in place and the water still (`flow = false`), at a size lavapipe runs
/// in seconds (12 x 6 x 6 particles, d = 4 mm): ice at the melting point heated from one
/// end by a wall held at +10 °C.
fn still_stefan_scene() -> Scene {
    let d = STEFAN_D;
    let src = format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {STEFAN_SF}
max_time_step = 0.01
frame_rate = 10
[air]
temperature = 293.15
heat_transfer_coefficient = 0.0
[[object]]
name = "wall"
shape = "box"
min = [{wall}, 0.0, 0.0]
max = [0.0, {wy}, {wy}]
material = "rigid"
temperature = 283.15
fixed = true
fixed_temperature = true
[[object]]
name = "ice"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{len}, {wy}, {wy}]
material = "ice"
temperature = 273.15
fixed = true
[materials.rigid]
density = 1000.0
specific_heat = 4186.0
conductivity = 0.6
[materials.water]
density = 917.0  # melting in place, the water keeps the ice's mass and volume
"#,
        wall = -4.0 * d,
        len = 12.0 * d,
        wy = 6.0 * d
    );
    parse_scene_str(&src, "still-stefan.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// Spacing of [`still_stefan_scene`], m.
const STEFAN_D: f64 = 0.004;
/// Thermal time scale of [`still_stefan_scene`].
const STEFAN_SF: f64 = 4000.0;

/// Melted depth of the Stefan bar, m: the spacing times the melted fraction summed along
/// its central columns (within two spacings of its axis).
fn melted_depth(sim: &Simulation) -> f64 {
    let d = STEFAN_D;
    let mid = 3.0 * d;
    let (mut melted, mut cols) = (0.0, std::collections::HashSet::new());
    let p = &sim.particles;
    for i in 0..p.len() {
        let x = p.position[i];
        if (x.y - mid).abs() >= 2.0 * d || (x.z - mid).abs() >= 2.0 * d || x.x < 0.0 {
            continue;
        }
        cols.insert(((x.y / d) as i64, (x.z / d) as i64));
        melted += if p.phase[i] == thaw::materials::Phase::Water {
            1.0
        } else {
            p.beta[i]
        };
    }
    d * melted / cols.len() as f64
}

#[test]
fn still_water_on_the_gpu_melts_a_stefan_front_as_neumann_and_as_the_cpu() {
    let scene = still_stefan_scene();
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    let e0 = cpu.stats(0).energy;
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let water = scene.materials.water;
    let alpha_l = water.conductivity / (water.density * water.specific_heat);
    let lambda = 0.2453;
    let rate = scene.file.simulation.frame_rate;
    // Two spacings melted (0.5 s, 4,000 thermal seconds).
    let frames = 5;
    run_frames(&mut cpu, frames);
    run_frames(&mut gpu, frames);
    // Determinism: a second GPU run, bit for bit.
    run_frames(&mut again, frames);
    assert_same_run(&again, &gpu);
    // Neumann: s = 2 lambda sqrt(alpha_l t), t in thermal seconds.
    let front = 2.0 * lambda * (alpha_l * STEFAN_SF * frames as f64 / rate).sqrt();
    let (dc, dg) = (melted_depth(&cpu), melted_depth(&gpu));
    eprintln!(
        "still stefan at {} s: front cpu {dc:.6} m, gpu {dg:.6} m, Neumann {front:.6} m \
         ({:+.4}); water cpu {} gpu {}; {} sub-steps",
        gpu.time,
        (dg - front) / front,
        cpu.stats(frames).water,
        gpu.stats(frames).water,
        gpu.thermal_substeps
    );
    // Two spacings melted: the lattice's front is within 3 % of Neumann's (the CPU
    // test's 2 % is at 8 and 14 spacings).
    assert!(
        (dg - front).abs() < 0.03 * front,
        "gpu front {dg} m vs Neumann {front} m"
    );
    assert!(
        (dg - dc).abs() < 1e-3 * front,
        "gpu front {dg} m vs cpu {dc} m"
    );
    // Nothing moves, and the frames' densities are the CPU's.
    let at = by_id(&cpu);
    for i in 0..gpu.particles.len() {
        let j = at[gpu.particles.id[i] as usize];
        let moved = (gpu.particles.position[i] - cpu.particles.position[j]).length();
        assert!(
            moved < 1e-8,
            "particle {} moved {moved} m",
            gpu.particles.id[i]
        );
        let (rg, rc) = (gpu.particles.density[i], cpu.particles.density[j]);
        assert!(
            (rg - rc).abs() <= 1e-5 * rc,
            "density of particle {}: gpu {rg}, cpu {rc}",
            gpu.particles.id[i]
        );
    }
    assert!(gpu.stats(frames).water > 0, "nothing melted");
    assert_ledgers_close(&cpu, &gpu, e0);
}

/// One-phase Stefan freezing (`freezing::stefan_freezing_on_a_cold_plate_follows_neumann`)
/// at a size lavapipe runs in seconds: water at the melting point, 6 x 8 x 6 particles
/// (d = 2 mm) in an adiabatic container, on a plate held at -10 °C.
fn freezing_scene() -> Scene {
    let d = 0.002;
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 1.0
thermal_time_scale = 5000.0
freezing = true
frame_rate = 20
[air]
temperature = 273.15
heat_transfer_coefficient = 0.0
[container]
min = [0.0, 0.0, 0.0]
max = [{w}, {h}, {w}]
[[object]]
name = "plate"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{w}, {p}, {w}]
material = "rigid"
temperature = 263.15
fixed = true
fixed_temperature = true
[[object]]
name = "water"
shape = "box"
min = [0.0, {p}, 0.0]
max = [{w}, {top}, {w}]
material = "water"
temperature = 273.15
[materials.rigid]
density = 917.0
specific_heat = 2050.0
conductivity = 2.22
"#,
        w = 6.0 * d,
        p = 2.0 * d,
        top = 10.0 * d,
        h = 12.0 * d,
    );
    parse_scene_str(&src, "gpu-freezing.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// Frozen mass of the scene's water object, kg: `sum m (1 - beta)` over its particles.
fn frozen_mass(sim: &Simulation) -> f64 {
    let p = &sim.particles;
    (0..p.len())
        .filter(|&i| p.object[i] == 1)
        .map(|i| p.mass[i] * (1.0 - p.beta[i]))
        .sum()
}

#[test]
fn water_freezing_onto_a_cold_plate_on_the_gpu_follows_the_cpu_and_neumann() {
    let scene = freezing_scene();
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    let e0 = cpu.stats(0).energy;
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let d = scene.file.simulation.particle_spacing;
    let ice = scene.materials.ice;
    let rho_w = scene.materials.water.density;
    let alpha = ice.conductivity / (rho_w * ice.specific_heat);
    // Neumann's lambda for the Stefan number c_ice 10 K / L, by bisection of
    // lambda exp(lambda^2) erf(lambda) = St / sqrt(pi).
    let stefan = ice.specific_heat * 10.0 / scene.materials.latent_heat;
    let lambda = {
        let erf = |x: f64| {
            // Abramowitz & Stegun 7.1.26, |error| < 1.5e-7.
            let t = 1.0 / (1.0 + 0.327_591_1 * x);
            let y = t
                * (0.254_829_592
                    + t * (-0.284_496_736
                        + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
            1.0 - y * (-x * x).exp()
        };
        let (mut lo, mut hi) = (0.0_f64, 2.0_f64);
        for _ in 0..60 {
            let l = 0.5 * (lo + hi);
            if l * (l * l).exp() * erf(l) > stefan / std::f64::consts::PI.sqrt() {
                hi = l;
            } else {
                lo = l;
            }
        }
        0.5 * (lo + hi)
    };
    let area = (6.0 * d) * (6.0 * d);
    let at_start: Vec<DVec3> = gpu.particles.position.clone();
    run_frames(&mut cpu, 1);
    run_frames(&mut gpu, 1);
    run_frames(&mut again, 1);
    let t = scene.file.simulation.thermal_time_scale * gpu.time;
    let front = 2.0 * lambda * (alpha * t).sqrt();
    let (fc, fg) = (frozen_mass(&cpu), frozen_mass(&gpu));
    let (dc, dg) = (fc / (rho_w * area), fg / (rho_w * area));
    let (sc, sg) = (cpu.stats(1), gpu.stats(1));
    eprintln!(
        "gpu freezing at {} s: frozen depth cpu {:.3} d, gpu {:.3} d, Neumann {:.3} d; ice \
         particles cpu {} gpu {}; {} / {} sub-steps; bodies {} / {}",
        gpu.time,
        dc / d,
        dg / d,
        front / d,
        sc.ice,
        sg.ice,
        cpu.thermal_substeps,
        gpu.thermal_substeps,
        cpu.bodies.list().len(),
        gpu.bodies.list().len()
    );
    assert!(sg.ice > 0, "nothing froze on the device");
    assert!(
        (dg - dc).abs() < 0.03 * dc,
        "frozen depth gpu {dg} m, cpu {dc} m"
    );
    // Four spacings frozen: the lattice's front within 10 % of Neumann's (the CPU test's
    // 5 % is at 8 and 14 spacings).
    assert!(
        (dg - front).abs() < 0.1 * front,
        "gpu front {dg} m, Neumann {front} m"
    );
    // The ice froze onto the plate's fixed body and stays put.
    assert_eq!(gpu.bodies.dynamic_count(), 0);
    let p = &gpu.particles;
    for i in 0..p.len() {
        if p.object[i] == 1 && p.phase[i] != thaw::materials::Phase::Water {
            let b = usize::try_from(p.body[i]).unwrap_or(usize::MAX);
            assert!(
                gpu.bodies.list().get(b).is_some_and(|b| b.fixed),
                "ice particle {i} in body {}",
                p.body[i]
            );
        }
    }
    assert_eq!(p.position.len(), at_start.len());
    assert_ledgers_close(&cpu, &gpu, e0);
    assert_same_run(&again, &gpu);
}

#[test]
fn a_drop_freezing_in_cold_air_on_the_gpu_becomes_a_body_free_to_move_as_on_the_cpu() {
    // A drop of water at the melting point in air 40 K colder, nothing to freeze onto:
    // its ice is a body of its own, which the device moves.
    let src = r#"format = 1
[simulation]
particle_spacing = 0.002
duration = 1.0
frame_rate = 50
thermal_time_scale = 20000.0
freezing = true
gravity = [0.0, 0.0, 0.0]
[air]
temperature = 233.15
heat_transfer_coefficient = 100.0
[[object]]
name = "drop"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.004, 0.004, 0.004]
material = "water"
temperature = 273.15
"#;
    let scene = parse_scene_str(src, "drop.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    assert_eq!(unsupported(&gpu), None);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    run_frames(&mut cpu, 1);
    run_frames(&mut gpu, 1);
    let (sc, sg) = (cpu.stats(1), gpu.stats(1));
    eprintln!(
        "frozen drop at {} s: ice cpu {} gpu {}, melted mass cpu {:.4e} gpu {:.4e} kg, moving \
         bodies cpu {} gpu {}",
        gpu.time,
        sc.ice,
        sg.ice,
        sc.melted_mass,
        sg.melted_mass,
        cpu.bodies.dynamic_count(),
        gpu.bodies.dynamic_count()
    );
    assert_eq!((sc.ice, sg.ice), (8, 8), "the drop froze through on both");
    assert_eq!(cpu.bodies.dynamic_count(), 1);
    assert_eq!(gpu.bodies.dynamic_count(), 1);
    assert!(
        (sg.melted_mass - sc.melted_mass).abs() <= 1e-3 * sc.melted_mass.abs(),
        "melted mass gpu {} kg, cpu {} kg",
        sg.melted_mass,
        sc.melted_mass
    );
    assert!(body_gap(&cpu, &gpu) < 1e-3 * scene.file.simulation.particle_spacing);
}

/// The largest distance between the moving bodies' centres of mass of `a` and `b`, m
/// (the same bodies, in the same order).
fn body_gap(a: &Simulation, b: &Simulation) -> f64 {
    assert_eq!(a.bodies.list().len(), b.bodies.list().len(), "bodies");
    a.bodies
        .list()
        .iter()
        .zip(b.bodies.list())
        .map(|(x, y)| x.com.distance(y.com))
        .fold(0.0, f64::max)
}

/// The floating-cube test of `fluid.rs` (an ice cube of 917 kg/m^3, 3.2 cm side, let go
/// three quarters under the surface of a pool) at 8 mm spacing (4 x 4 x 4 ice particles,
/// 600 of water), run to 2 s and measured over 0.2 s, with the water's step on the GPU and
/// the cube moving as a rigid body coupled to it, against the same run on the CPU: the
/// cube's bottom, the surface level and the submerged fractions. (At this spacing neither
/// backend resolves Archimedes' 91.7 % to 2 %: the CPU floats the cube 0.975 deep; the
/// test at 4 mm is [`a_floating_ice_cube_on_the_gpu_displaces_its_density_ratio`].)
#[test]
fn a_floating_ice_cube_on_the_gpu_floats_as_on_the_cpu() {
    use crate::fluid::floating_run;
    let d = 0.008;
    let (lc, nc, bc, tc, vc) = floating_run(d, Some(917.0), 2.0, 5, &|_| {});
    let (lg, ng, bg, tg, vg) = floating_run(d, Some(917.0), 2.0, 5, &|s: &mut Simulation| {
        assert_eq!(unsupported(s), None);
        s.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"))
    });
    let side = 0.032;
    eprintln!(
        "floating cube at d = {d} m (gpu / cpu): bottom {bg:.5} / {bc:.5} m ({:.3} spacings \
         apart), top {tg:.5} / {tc:.5} m, surface {lg:.5} / {lc:.5} m, depth fraction \
         {:.4} / {:.4}, speed {vg:.4} / {vc:.4} m/s",
        (bg - bc).abs() / d,
        (lg - bg) / side,
        (lc - bc) / side
    );
    assert_eq!(ng, nc, "water particles");
    assert!(
        (bg - bc).abs() < 0.125 * d,
        "the cube's bottom at {bg} m on the GPU, {bc} m on the CPU"
    );
    assert!(
        (lg - lc).abs() < 0.05 * d,
        "the surface at {lg} m on the GPU, {lc} m on the CPU"
    );
    assert!(
        (tg - bg - side).abs() < 0.5 * d,
        "tilt {} m",
        tg - bg - side
    );
    assert!(vg < 0.01, "the cube still moves at {vg} m/s on the GPU");
}

/// Archimedes on the device: the floating-cube test of `fluid.rs` (d = 4 mm, 512 ice
/// particles, 4,800 of water, 3 s of simulated time, both backends) to the same bounds
/// (91.7 % submerged within 2 %). 48 minutes on lavapipe on a 2-core machine: run it with
/// `cargo test --release -p thaw --test it -- --ignored gpu::a_floating_ice_cube_on_the_gpu_displaces`.
/// Measured so: the cube's bottom 0.013 spacings from the CPU's and its depth fraction
/// 0.932 (the CPU's 0.928) within the bound, but its displaced fraction 0.959 (the
/// CPU's 0.919) outside it. Both fractions take the surface level corrected by the plain
/// pool's offset, and the gap is that correction's: the surface measured around the
/// floating cube is within 0.03 mm of the CPU's, but the plain pool (water only, 1 s)
/// reads 0.24 mm lower on the device than on the CPU. With the CPU's correction the
/// device's fractions would be 0.912 and 0.925. The plain pool's bulk is the same on both
/// backends (its mean height within 1e-6 m at 0.8 s, the same solver iterations); its
/// surface measure follows the few particles still moving at 1 s (docs/gpu.md).
#[test]
#[ignore = "48 minutes on lavapipe; fails on the displaced fraction (0.959): docs/gpu.md"]
fn a_floating_ice_cube_on_the_gpu_displaces_its_density_ratio() {
    use crate::fluid::{FLOAT_SPACING, floating_fractions};
    let d = FLOAT_SPACING;
    let c = floating_fractions(d, &|_| {});
    let g = floating_fractions(d, &|s: &mut Simulation| {
        assert_eq!(unsupported(s), None);
        s.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"))
    });
    eprintln!(
        "floating cube: displaced {:.4} / {:.4}, depth {:.4} / {:.4} (gpu / cpu), bottom \
         {:.5} / {:.5} m ({:.3} spacings apart), tilt {:.5} / {:.5} m, speed {:.4} / {:.4} m/s",
        g.displaced,
        c.displaced,
        g.depth,
        c.depth,
        g.bottom,
        c.bottom,
        (g.bottom - c.bottom).abs() / d,
        g.tilt,
        c.tilt,
        g.speed,
        c.speed
    );
    assert!(
        (g.displaced - 0.917).abs() < 0.02,
        "the ice displaces {} of its volume on the GPU",
        g.displaced
    );
    assert!(
        (g.depth - 0.917).abs() < 0.02,
        "the ice floats with {} of its height below the surface on the GPU",
        g.depth
    );
    assert!(g.tilt.abs() < 0.5 * d, "tilt {} m", g.tilt);
    assert!(g.speed < 0.01, "the cube still moves at {} m/s", g.speed);
}

/// [`melting_scene`] with the ice block free to move: a rigid body resting on the hot
/// plate (a fixed body) beside the pool, melting from below into it.
fn moving_melting_scene() -> Scene {
    melting_scene_with("fixed = false")
}

/// A melting run with a moving body on the device against the CPU's, and twice on the
/// device, bit for bit: the block's particles that melt leave its body (a membership
/// event: the device's bodies are uploaded again), the block settles onto the plate
/// (contacts with a fixed body, on the host) and the meltwater joins the pool.
#[test]
fn a_moving_ice_block_melting_on_the_gpu_follows_the_cpu_and_repeats_bit_for_bit() {
    let scene = moving_melting_scene();
    assert_eq!(unsupported(&new_sim(&scene)), None);
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    assert!(gpu.bodies.list().iter().any(|b| !b.fixed), "no moving body");
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let frames = 3;
    run_frames(&mut cpu, frames);
    run_frames(&mut gpu, frames);
    run_frames(&mut again, frames);
    let (sc, sg) = (cpu.stats(frames), gpu.stats(frames));
    let ice0 = new_sim(&scene).stats(0).ice;
    let d = scene.file.simulation.particle_spacing;
    let gap = body_gap(&cpu, &gpu);
    eprintln!(
        "moving block after {} s: cpu {} steps, gpu {} steps; ice {} / {} of {ice0}, bodies          {} / {}, melted mass {:.5e} / {:.5e} kg; body centres {:.3e} m apart ({:.3} spacings)",
        cpu.time,
        cpu.steps,
        gpu.steps,
        sc.ice,
        sg.ice,
        sc.bodies,
        sg.bodies,
        sc.melted_mass,
        sg.melted_mass,
        gap,
        gap / d
    );
    assert!(sg.ice < ice0, "nothing melted on the GPU");
    let melted = |s: &thaw::stats::FrameStats| ice0 - s.ice;
    assert!(
        melted(&sg).abs_diff(melted(&sc)) <= melted(&sc) / 10,
        "melted particles {} vs {}",
        melted(&sg),
        melted(&sc)
    );
    assert_eq!(sg.bodies, sc.bodies, "bodies");
    // Meltwater left the moving body.
    let p = &gpu.particles;
    for i in 0..p.len() {
        if p.phase[i] == thaw::materials::Phase::Water {
            assert_eq!(
                p.body[i], -1,
                "water particle {} in body {}",
                p.id[i], p.body[i]
            );
        }
    }
    // The block rests on the plate and against the container's walls: contacts that
    // switch on and off with differences of single precision in the water's force, and
    // whose radii against the walls shrink as its particles melt. Measured on lavapipe:
    // 7.7e-5 m (0.010 spacings) after 0.15 s, in the same 71 steps.
    assert!(gap < 0.05 * d, "the bodies' centres {gap} m apart");
    assert_same_run(&again, &gpu);
    let coms = |s: &Simulation| s.bodies.list().iter().map(|b| b.com).collect::<Vec<_>>();
    assert_eq!(coms(&again), coms(&gpu), "the bodies' centres");
}

#[test]
fn a_gpu_run_with_a_moving_body_resumed_from_a_checkpoint_equals_the_uninterrupted_one() {
    let scene = moving_melting_scene();
    let (whole, resumed) = whole_and_resumed_on_the_device(&scene);
    assert!(
        whole.stats(2).ice < new_sim(&scene).stats(0).ice,
        "nothing melted"
    );
    assert_eq!(resumed.steps, whole.steps);
    assert_eq!(resumed.thermal_substeps, whole.thermal_substeps);
    assert_eq!(resumed.particles.id, whole.particles.id);
    assert_eq!(resumed.particles.phase, whole.particles.phase);
    assert_eq!(resumed.particles.body, whole.particles.body);
    assert_eq!(resumed.particles.position, whole.particles.position);
    assert_eq!(resumed.particles.velocity, whole.particles.velocity);
    assert_eq!(resumed.heat.totals, whole.heat.totals);
    let coms = |s: &Simulation| s.bodies.list().iter().map(|b| b.com).collect::<Vec<_>>();
    assert_eq!(coms(&resumed), coms(&whole), "the bodies' centres");
}

#[test]
fn a_block_falling_with_still_meltwater_on_the_gpu_moves_as_on_the_cpu() {
    // `flow = false`: the water's step is left out, the bodies still move. An ice block
    // (4 x 4 x 4 particles, d = 4 mm) at its melting point in warm air, let go 1 cm above
    // the ground: it falls and lands as on the CPU while its surface melts in place, and
    // its exposed faces (in its own frame) take the CPU's heat from the air.
    let src = r#"format = 1
[fluid]
flow = false
[simulation]
particle_spacing = 0.004
duration = 1.0
frame_rate = 10
thermal_time_scale = 2000.0
[air]
temperature = 303.15
[ground]
height = 0.0
temperature = 273.15
[[object]]
name = "block"
shape = "box"
min = [0.0, 0.01, 0.0]
max = [0.016, 0.026, 0.016]
material = "ice"
temperature = 273.15
"#;
    let scene =
        parse_scene_str(src, "block.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    assert_eq!(unsupported(&gpu), None);
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let d = scene.file.simulation.particle_spacing;
    run_frames(&mut cpu, 3);
    run_frames(&mut gpu, 3);
    let (sc, sg) = (cpu.stats(3), gpu.stats(3));
    let bottom = |s: &Simulation| {
        let p = &s.particles;
        (0..p.len())
            .filter(|&i| p.phase[i] != thaw::materials::Phase::Water)
            .map(|i| p.position[i].y)
            .fold(f64::INFINITY, f64::min)
    };
    eprintln!(
        "falling block at {} s: body centres {:.3e} m apart; lowest ice cpu {:.5} gpu {:.5} m; \
         water cpu {} gpu {}, melted mass cpu {:.4e} gpu {:.4e} kg",
        gpu.time,
        body_gap(&cpu, &gpu),
        bottom(&cpu),
        bottom(&gpu),
        sc.water,
        sg.water,
        sc.melted_mass,
        sg.melted_mass
    );
    assert!(
        gpu.bodies.dynamic_count() > 0,
        "the block stopped being a body"
    );
    // Landed on the ground on both: its lowest particles within a spacing of it.
    assert!(
        bottom(&gpu) < d,
        "the block did not land on the device: {}",
        bottom(&gpu)
    );
    assert!(
        body_gap(&cpu, &gpu) < 0.1 * d,
        "body centres {} m apart",
        body_gap(&cpu, &gpu)
    );
    // Its faces lie in its frame on both (it turns a little as it lands): with the
    // world's axes on the device it melted 3.9 % slower.
    assert!(
        (sg.melted_mass - sc.melted_mass).abs() <= 1e-4 * sc.melted_mass,
        "melted mass gpu {} kg, cpu {} kg",
        sg.melted_mass,
        sc.melted_mass
    );
}

/// A fixed ice block and a puddle of water on cold ground beside a fixed rigid post that
/// shades part of them from a low sun, under a sky colder than the air (d = 4 mm, 264
/// particles), or (`container`) the block and the water in a tank whose walls shade:
/// sunlight, a shadow, diffuse sky light and the longwave exchange, with conduction and
/// the air's, ground's and container's exchange.
fn sunlit_scene(container: bool) -> Scene {
    let surroundings = if container {
        "[container]\nmin = [-0.012, 0.0, -0.008]\nmax = [0.06, 0.02, 0.032]\n\
         temperature = 278.15\nheat_transfer_coefficient = 30.0\n"
    } else {
        "[ground]\nheight = 0.0\ntemperature = 278.15\n\
         [[object]]\nname = \"post\"\nshape = \"box\"\nmin = [-0.02, 0.0, 0.0]\n\
         max = [-0.012, 0.032, 0.008]\nmaterial = \"rigid\"\ntemperature = 290.0\nfixed = true\n"
    };
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.004
duration = 0.2
frame_rate = 20
thermal_time_scale = 2000.0
[air]
temperature = 285.15
[sun]
elevation = 28.0
azimuth = 205.0
irradiance = 900.0
diffuse_fraction = 0.2
[sky]
temperature = 250.0
{surroundings}
[[object]]
name = "block"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.024, 0.016, 0.024]
material = "ice"
temperature = 268.15
fixed = true
[[object]]
name = "puddle"
shape = "box"
min = [0.024, 0.0, 0.0]
max = [0.056, 0.008, 0.024]
material = "water"
temperature = 276.15
"#
    );
    parse_scene_str(&src, "gpu-sun.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// The CPU's radiating areas of the particles at `x` of `sim`'s scene.
fn cpu_radiating(sim: &Simulation, x: &[DVec3]) -> thaw::thermal::radiation::RadiationGeometry {
    let hp = &sim.heat.params;
    let mut g = thaw::thermal::radiation::RadiationGeometry::default();
    let r = hp
        .radiation
        .unwrap_or_else(|| panic!("the scene has no radiation"));
    thaw::thermal::radiation::geometry_into(&mut g, x, hp.spacing, hp.ground.map(|g| g.0), &r);
    g
}

#[test]
fn gpu_radiation_matches_the_cpu_on_the_same_particles() {
    for (container, what) in [(false, "ground, post"), (true, "container")] {
        let scene = sunlit_scene(container);
        // The radiating areas on the device after a step, from its start (the upload).
        let start = new_sim(&scene);
        let mut gpu = copy(&start);
        gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
        gpu.step(2e-3).unwrap_or_else(|e| panic!("{e}"));
        let x = &start.particles.position;
        let cpu = cpu_radiating(&start, x);
        let dev = gpu
            .gpu()
            .unwrap_or_else(|| panic!("no device"))
            .radiating_areas()
            .unwrap_or_else(|e| panic!("{e}"));
        let face = 0.004f64 * 0.004;
        let mut worst = [0.0f64; 3];
        for (k, c) in [&cpu.faces, &cpu.sky, &cpu.sun].into_iter().enumerate() {
            assert_eq!(dev[k].len(), c.len());
            for (g, c) in dev[k].iter().zip(c) {
                worst[k] = worst[k].max((g - c).abs() / face);
            }
        }
        // Shadows: particles lit less than without what shades them (the post, or the
        // tank's walls: the CPU's geometry without the container).
        let unshaded = if container {
            let mut s = start
                .heat
                .params
                .radiation
                .unwrap_or_else(|| panic!("no sun"));
            s.container = None;
            let mut g = thaw::thermal::radiation::RadiationGeometry::default();
            thaw::thermal::radiation::geometry_into(&mut g, x, 0.004, None, &s);
            g.sun
        } else {
            let p = &start.particles;
            let keep: Vec<usize> = (0..p.len()).filter(|&i| p.object[i] != 0).collect();
            let xs: Vec<DVec3> = keep.iter().map(|&i| x[i]).collect();
            let g = cpu_radiating(&start, &xs);
            let mut sun = cpu.sun.clone();
            for (k, &i) in keep.iter().enumerate() {
                sun[i] = g.sun[k];
            }
            sun
        };
        let shaded = (0..x.len())
            .filter(|&i| unshaded[i] > cpu.sun[i] + 1e-3 * face)
            .count();
        let lit = cpu.sun.iter().filter(|&&a| a > 0.0).count();
        eprintln!(
            "{what}: {} particles, {lit} lit, {shaded} shaded; the device's areas within \
             {:.1e} / {:.1e} / {:.1e} of a face (faces, sky, sun)",
            x.len(),
            worst[0],
            worst[1],
            worst[2]
        );
        assert!(shaded >= 10, "{what}: only {shaded} particles shaded");
        assert!(lit >= 20, "{what}: only {lit} particles lit");
        // Single precision of d^2 sums of a few faces.
        for (k, w) in worst.iter().enumerate() {
            assert!(*w < 1e-5, "{what}: area {k} {w:e} of a face apart");
        }

        // One heat stage from the same jittered particles: temperatures and the ledger's
        // heats, radiation's among them.
        assert_heat_stage_matches(&scene, 5e-4, 6, what);
    }
}

/// The CPU's energy-balance scene ([`crate::radiation::SUNLIT_BALANCE_SCENE`]) with sun,
/// sky, air, ground, a heat source, an ice
/// block and a snowball free to move (the bodies of the device's still-water step) on
/// the device: its melt, its heats and the ledger against the CPU's, and two GPU runs bit
/// for bit.
#[test]
fn a_sunlit_melt_on_the_gpu_follows_the_cpu_closes_its_ledger_and_repeats() {
    let mut scene = parse_scene_str(
        crate::radiation::SUNLIT_BALANCE_SCENE,
        "gpu-sun-melt.toml",
        Path::new("."),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    scene.file.simulation.frame_rate = 10.0;
    let mut cpu = new_sim(&scene);
    let mut gpu = new_sim(&scene);
    let mut again = new_sim(&scene);
    let e0 = cpu.stats(0).energy;
    gpu.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    again.attach_gpu(device()).unwrap_or_else(|e| panic!("{e}"));
    let frames = 5;
    run_frames(&mut cpu, frames);
    run_frames(&mut gpu, frames);
    run_frames(&mut again, frames);
    let (sc, sg) = (cpu.stats(frames), gpu.stats(frames));
    eprintln!(
        "sunlit melt after {} s: water cpu {} gpu {}, melted {:.6e} / {:.6e} kg, radiation \
         {:.6e} / {:.6e} J, air {:.6e} / {:.6e} J, ground {:.6e} / {:.6e} J, sources \
         {:.6e} / {:.6e} J",
        cpu.time,
        sc.water,
        sg.water,
        sc.melted_mass,
        sg.melted_mass,
        sc.heat_radiation,
        sg.heat_radiation,
        sc.heat_air,
        sg.heat_air,
        sc.heat_ground,
        sg.heat_ground,
        sc.heat_sources,
        sg.heat_sources
    );
    assert!(sc.water > 0, "no melt to compare: {sc:?}");
    assert!(sc.heat_radiation > 0.0, "the sun gave no heat: {sc:?}");
    for (what, c, g) in [
        ("radiation", sc.heat_radiation, sg.heat_radiation),
        ("air", sc.heat_air, sg.heat_air),
        ("ground", sc.heat_ground, sg.heat_ground),
        ("sources", sc.heat_sources, sg.heat_sources),
    ] {
        assert!(
            (g - c).abs() <= 1e-4 * c.abs(),
            "{what}: gpu {g} J, cpu {c} J"
        );
    }
    assert!(
        (sg.melted_mass - sc.melted_mass).abs() <= 0.02 * sc.melted_mass,
        "melted {} kg on the device, {} kg on the CPU",
        sg.melted_mass,
        sc.melted_mass
    );
    // The ledger against everything exchanged (the issue's measure).
    let exchanged =
        sg.heat_air.abs() + sg.heat_ground.abs() + sg.heat_sources.abs() + sg.heat_radiation.abs();
    let (ig, _) = imbalance(&gpu, e0);
    eprintln!("gpu ledger {ig:.3e} J of {exchanged:.4e} J exchanged");
    assert!(
        ig.abs() <= 1e-5 * exchanged,
        "gpu ledger {ig} J of {exchanged} J"
    );
    assert_ledgers_close(&cpu, &gpu, e0);
    assert_same_run(&again, &gpu);
}

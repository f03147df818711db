//! Meltwater that oozes (issue 26): ice resting on its melting layer sinks into it as it
//! melts and its meltwater drains out from under it, so nothing is squeezed out as jets;
//! bodies of a few particles melting in warm water and meltwater on the corners of a
//! coarse cube run to their end.

use std::path::Path;
use thaw::materials::Phase;
use thaw::scene::{builtin_scene, parse_scene_str};
use thaw::{SetupOptions, Simulation};

const G: f64 = 9.81;

/// Frame interval of the checks, s (50 frames a second).
const FRAME: f64 = 0.02;

/// What [`run_checked`] measured.
struct Melt {
    /// Bound on any speed, m/s: `sqrt(2 g H)`, `H` the scene's height at the start.
    bound: f64,
    /// Fastest water particle at any frame, m/s, and when, s.
    max_speed: f64,
    at: f64,
    /// Largest ratio of the water's kinetic energy to the potential energy released.
    ke_ratio: f64,
    /// Share of the water at the end within twice the radius of a puddle [`PUDDLE_DEPTH`]
    /// deep of its volume around the solids' footprint (1 with no water).
    within: f64,
    sim: Simulation,
}

/// Depth of the puddle the meltwater would form, m (issue 26: 3.5 mm).
const PUDDLE_DEPTH: f64 = 0.0035;

/// The solids' footprint at the start: its centre (x, z) and the radius of a disc of the
/// area of their lattice columns, m.
fn footprint(p: &thaw::particles::Particles, d: f64) -> ((f64, f64), f64) {
    let solids: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] != Phase::Water)
        .collect();
    let columns: std::collections::HashSet<(i64, i64)> = solids
        .iter()
        .map(|&i| {
            let x = p.position[i];
            ((x.x / d).round() as i64, (x.z / d).round() as i64)
        })
        .collect();
    let n = solids.len().max(1) as f64;
    let cx = solids.iter().map(|&i| p.position[i].x).sum::<f64>() / n;
    let cz = solids.iter().map(|&i| p.position[i].z).sum::<f64>() / n;
    let radius = (columns.len() as f64 * d * d / std::f64::consts::PI).sqrt();
    ((cx, cz), radius)
}

/// Run `sim` to `end` s, checking at every frame the water's fastest particle and its
/// kinetic energy against the potential energy the whole system has released (over the
/// particles still there, by id: retired ones, which took theirs with them, are left out),
/// or a millionth of the scene's `M g H` until that much has been released.
fn run_checked(mut sim: Simulation, end: f64) -> Melt {
    let p = &sim.particles;
    let ys = || p.position.iter().map(|x| x.y);
    let height = ys().fold(f64::MIN, f64::max) - ys().fold(f64::MAX, f64::min);
    let mut y0 = vec![0.0; p.len()];
    for i in 0..p.len() {
        y0[p.id[i] as usize] = p.position[i].y;
    }
    let bound = (2.0 * G * height).sqrt();
    let d = sim.scene.file.simulation.particle_spacing;
    let ((cx, cz), r_foot) = footprint(p, d);
    // Until a millionth of the scene's potential energy `M g H` has been released, the
    // kinetic energy is held to that.
    let floor = 1e-6 * p.mass.iter().sum::<f64>() * G * height;
    let (mut max_speed, mut at, mut ke_ratio) = (0.0, 0.0, 0.0_f64);
    let frames = (end / FRAME).round() as usize;
    for k in 1..=frames {
        let target = k as f64 * FRAME;
        while target - sim.time > thaw::simulation::SLIVER * target.max(1.0) {
            let remaining = target - sim.time;
            if let Err(e) = sim.step(remaining) {
                panic!("frame {k} (t = {:.4} s): {e}", sim.time);
            }
        }
        sim.time = target;
        let p = &sim.particles;
        let (mut ke, mut released) = (0.0, 0.0);
        for i in 0..p.len() {
            released += p.mass[i] * G * (y0[p.id[i] as usize] - p.position[i].y);
            if p.phase[i] == Phase::Water {
                let v2 = p.velocity[i].length_squared();
                ke += 0.5 * p.mass[i] * v2;
                if v2.sqrt() > max_speed {
                    (max_speed, at) = (v2.sqrt(), target);
                }
            }
        }
        if ke > 0.0 {
            ke_ratio = ke_ratio.max(ke / released.max(floor));
        }
    }
    // Where the water ended: within twice the radius of a puddle of its volume?
    let p = &sim.particles;
    let water: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] == Phase::Water)
        .collect();
    let rho_w = sim.scene.materials.water.density;
    let volume = water.iter().map(|&i| p.mass[i]).sum::<f64>() / rho_w;
    let r_puddle = (r_foot * r_foot + volume / (std::f64::consts::PI * PUDDLE_DEPTH)).sqrt();
    let near = water
        .iter()
        .filter(|&&i| {
            let x = p.position[i];
            (x.x - cx).hypot(x.z - cz) <= 2.0 * r_puddle
        })
        .count();
    // Particles that left the domain are water far away.
    let all = water.len() + sim.retired.count() as usize;
    let within = if all == 0 {
        1.0
    } else {
        near as f64 / all as f64
    };
    Melt {
        bound,
        max_speed,
        at,
        ke_ratio,
        within,
        sim,
    }
}

/// `ice-cube` as shipped (contact-line pinning 0.02 N/m, the default): over its 10 seconds
/// at 50 frames a second no water particle is faster than free fall from the cube's top,
/// and the water's kinetic energy never exceeds the potential energy released. Before
/// the meltwater drained from under the cube, a melted bottom layer let it drop a spacing
/// onto its meltwater and squeeze it out at 2.5 m/s.
#[test]
fn ice_cube_meltwater_never_outruns_free_fall() {
    let scene = builtin_scene("ice-cube").unwrap_or_else(|e| panic!("{e}"));
    let end = scene.file.simulation.duration;
    let sim = Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let m = run_checked(sim, end);
    let p = &m.sim.particles;
    let melted =
        p.phase.iter().filter(|&&ph| ph == Phase::Water).count() + m.sim.retired.count() as usize;
    eprintln!(
        "ice-cube: fastest water {:.3} m/s at t = {:.2} s (bound {:.3}); kinetic energy at \
         most {:.3} of the potential energy released; {melted} particles melted; {:.3} of \
         the water within twice the puddle's radius",
        m.max_speed, m.at, m.bound, m.ke_ratio, m.within
    );
    assert!(
        m.within >= 0.9,
        "only {:.3} of the water within twice the puddle's radius",
        m.within
    );
    assert!(melted > 1000, "only {melted} particles melted");
    assert!(
        m.max_speed <= m.bound,
        "water at {:.3} m/s at t = {:.2} s, faster than free fall from the top ({:.3} m/s)",
        m.max_speed,
        m.at,
        m.bound
    );
    assert!(
        m.ke_ratio <= 1.0,
        "kinetic energy {:.3} of that released",
        m.ke_ratio
    );
}

/// A hundred 2 x 2 x 2-particle ice chips (1 cm at d = 5 mm) dropped into and floating in
/// 30 °C water melt to their end (the case that blew up: a moving body of a few particles
/// in water): every chip melts, nothing is lost, the mass is conserved, no water is faster
/// than free fall from the highest chip and the water's kinetic energy never exceeds the
/// potential energy released. (`thermal_time_scale` 1250 melts the last chip within the
/// 3 s: at 1000 one particle of the 800 was left.)
#[test]
fn a_hundred_ice_chips_melt_to_their_end_in_warm_water() {
    let d = 0.005;
    let mut src = format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 3.0
frame_rate = 50
thermal_time_scale = 1250.0
preset = "physical"
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.12, 0.1, 0.12]
[[object]]
name = "water"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.12, 0.04, 0.12]
material = "water"
temperature = 303.15
"#
    );
    for i in 0..10 {
        for j in 0..10 {
            let (x, z) = (0.005 + 0.011 * i as f64, 0.005 + 0.011 * j as f64);
            let y = if (i + j) % 2 == 0 { 0.03 } else { 0.045 };
            src += &format!(
                "[[object]]\nname = \"chip{}\"\nshape = \"box\"\nmin = [{x}, {y}, {z}]\n\
                 max = [{}, {}, {}]\nmaterial = \"ice\"\ntemperature = 268.15\n",
                10 * i + j,
                x + 0.01,
                y + 0.01,
                z + 0.01
            );
        }
    }
    let scene = parse_scene_str(&src, "chips", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let sim = Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let mass0: f64 = sim.particles.mass.iter().sum();
    let ice0 = sim
        .particles
        .phase
        .iter()
        .filter(|&&ph| ph == Phase::Ice)
        .count();
    let bodies0 = sim.bodies.dynamic_count();
    let m = run_checked(sim, 3.0);
    let p = &m.sim.particles;
    let ice = p.phase.iter().filter(|&&ph| ph == Phase::Ice).count();
    let mass: f64 = p.mass.iter().sum();
    eprintln!(
        "chips: {bodies0} bodies of {ice0} particles; {ice} ice left after 3 s; fastest water \
         {:.3} m/s at t = {:.2} s (bound {:.3}); kinetic energy at most {:.3} of the released; \
         mass {mass:.6e} of {mass0:.6e} kg, {} particles left the domain",
        m.max_speed,
        m.at,
        m.bound,
        m.ke_ratio,
        m.sim.retired.count()
    );
    assert_eq!(bodies0, 100);
    assert_eq!(ice, 0, "{ice} of {ice0} chip particles still ice");
    assert_eq!(m.sim.retired.count(), 0);
    assert!(
        (mass - mass0).abs() <= 1e-12 * mass0,
        "mass {mass} of {mass0} kg"
    );
    assert!(m.max_speed <= m.bound, "water at {:.3} m/s", m.max_speed);
    assert!(
        m.ke_ratio <= 1.0,
        "kinetic energy {:.3} of that released",
        m.ke_ratio
    );
}

/// The case that blew up at a coarse spacing: an 8 cm ice cube at d = 1 cm (512 particles)
/// melting on 20 °C ground, whose meltwater adhesion pulls into the cube's corners, runs
/// until it has melted through, with no water faster than free fall from its top.
#[test]
fn a_coarse_ice_cube_melts_through_on_warm_ground() {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 8.0
frame_rate = 50
thermal_time_scale = 2000.0
preset = "physical"
[air]
temperature = 293.15
[ground]
height = 0.0
temperature = 293.15
[[object]]
name = "cube"
shape = "box"
min = [-0.04, 0.0, -0.04]
max = [0.04, 0.08, 0.04]
material = "ice"
temperature = 268.15
"#;
    let scene = parse_scene_str(src, "coarse", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    let sim = Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let m = run_checked(sim, 8.0);
    let p = &m.sim.particles;
    let ice = p.phase.iter().filter(|&&ph| ph == Phase::Ice).count();
    eprintln!(
        "coarse cube: {ice} of {} particles still ice after 8 s; fastest water {:.3} m/s at \
         t = {:.2} s (bound {:.3}); kinetic energy at most {:.3} of the released",
        p.len(),
        m.max_speed,
        m.at,
        m.bound,
        m.ke_ratio
    );
    assert!(ice < p.len() / 4, "{ice} of {} still ice", p.len());
    assert!(m.max_speed <= m.bound, "water at {:.3} m/s", m.max_speed);
    assert!(
        m.ke_ratio <= 1.0,
        "kinetic energy {:.3} of that released",
        m.ke_ratio
    );
}

//! Every built-in scene runs to its end (at twice its particle spacing, eight times fewer
//! particles, to keep the suite short), and the scenes whose water flows from the start
//! do not slow to a crawl: their steps per frame at the end are at most twice their median
//! over the first simulated second (a particle falling for ever below a tank made
//! `ice-in-water` take 17 times as many by its 42nd frame). In a melting scene the water
//! appears as the ice melts, so its steps per frame grow with it: those only run to their
//! end. `ice-in-glass`, whose glass is two particles thick, runs at its own spacing in
//! `bodies::ice_in_glass_runs_ten_seconds_stably`.

use thaw::scene::{BUILTIN_SCENES, builtin_scene};
use thaw::{SetupOptions, Simulation};

/// Run built-in scene `name` at `coarsen` times its spacing to its end; returns the steps
/// each frame took and the simulation.
fn run_builtin(name: &str, coarsen: f64) -> (Vec<u64>, Simulation) {
    let mut scene = builtin_scene(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    scene.file.simulation.particle_spacing *= coarsen;
    let mut sim = Simulation::new(scene, &SetupOptions::default())
        .unwrap_or_else(|e| panic!("{name} at {coarsen} x its spacing: {e}"));
    let s = &sim.scene.file.simulation;
    let (rate, frames) = (
        s.frame_rate,
        thaw::run::frame_count(s.duration, s.frame_rate),
    );
    let mut per_frame = Vec::new();
    for k in 1..frames {
        let target = k as f64 / rate;
        let before = sim.steps;
        while target - sim.time > thaw::simulation::SLIVER * target.max(1.0) {
            let remaining = target - sim.time;
            if let Err(e) = sim.step(remaining) {
                panic!("{name}: frame {k} (t = {:.4} s): {e}", sim.time);
            }
        }
        sim.time = target;
        per_frame.push(sim.steps - before);
    }
    (per_frame, sim)
}

fn median(v: &[u64]) -> u64 {
    let mut v = v.to_vec();
    v.sort_unstable();
    v[v.len() / 2]
}

/// Run `name` to its end; with `paced`, check its steps per frame at the end against its
/// first second.
fn check(name: &str, paced: bool) {
    let (per_frame, sim) = run_builtin(name, 2.0);
    let rate = sim.scene.file.simulation.frame_rate;
    let first_second = &per_frame[..(rate.round() as usize).clamp(1, per_frame.len())];
    let m = median(first_second);
    let end = *per_frame.last().unwrap_or(&0);
    eprintln!(
        "{name}: {} frames, {} steps, median {m} steps a frame over the first second, {end} \
         at the end, {} particles lost",
        per_frame.len() + 1,
        sim.steps,
        sim.retired.count()
    );
    assert!(
        !paced || end <= 2 * m.max(1),
        "{name}: {end} steps in its last frame, more than twice the median {m} of its first \
         second"
    );
}

#[test]
fn every_builtin_scene_is_tested_here() {
    let tested = [
        "ice-cube",
        "hot-plate",
        "snowman",
        "sunny-snowman",
        "dumbbell",
        "dam-break",
        "ice-in-water",
        "ice-in-glass",
        "pond",
    ];
    for (name, _, _) in BUILTIN_SCENES {
        assert!(
            tested.contains(name),
            "add a test that runs {name} to its end"
        );
    }
}

#[test]
fn ice_cube_runs_to_its_end() {
    check("ice-cube", false);
}

#[test]
fn hot_plate_runs_to_its_end() {
    check("hot-plate", false);
}

#[test]
fn snowman_runs_to_its_end() {
    check("snowman", false);
}

/// `pond` freezes over: its ice freezes onto the basin's walls and the stone, so every ice
/// particle is in a fixed body, none is lost, and ice lies above all the water that is
/// left beneath it.
#[test]
fn pond_freezes_over_to_its_end() {
    let (per_frame, sim) = run_builtin("pond", 2.0);
    let p = &sim.particles;
    let ice: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] == thaw::materials::Phase::Ice)
        .collect();
    let water: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] == thaw::materials::Phase::Water)
        .collect();
    eprintln!(
        "pond: {} frames, {} ice, {} water, {} dynamic bodies",
        per_frame.len() + 1,
        ice.len(),
        water.len(),
        sim.bodies.dynamic_count()
    );
    assert!(
        !ice.is_empty() && !water.is_empty(),
        "{} ice, {} water",
        ice.len(),
        water.len()
    );
    assert_eq!(sim.retired.count(), 0);
    for &i in &ice {
        let b = p.body[i];
        assert!(
            b >= 0 && sim.bodies.list()[b as usize].fixed,
            "ice particle {i} in body {b}"
        );
    }
    let top_water = water
        .iter()
        .map(|&i| p.position[i].y)
        .fold(f64::MIN, f64::max);
    let top_ice = ice
        .iter()
        .map(|&i| p.position[i].y)
        .fold(f64::MIN, f64::max);
    assert!(
        top_ice > top_water,
        "ice tops at {top_ice} m, water at {top_water} m"
    );
}

#[test]
fn sunny_snowman_runs_to_its_end() {
    check("sunny-snowman", false);
}

#[test]
fn dumbbell_runs_to_its_end() {
    check("dumbbell", false);
}

#[test]
fn dam_break_runs_to_its_end() {
    check("dam-break", true);
}

#[test]
fn ice_in_water_runs_to_its_end_at_the_pace_of_its_first_second() {
    check("ice-in-water", true);
}

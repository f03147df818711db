//! The simulation domain: particles that leave it are retired, counted and booked; the
//! rest of the run goes on as if they had never been there.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use thaw::domain::inside;
use thaw::output::checkpoint::{self, WriterState};
use thaw::output::{OutputOptions, RunWriter};
use thaw::run::{RunControl, run_to_end};
use thaw::scene::{Scene, parse_scene_str};
use thaw::{SetupOptions, Simulation};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-domain-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn scene(src: &str) -> Scene {
    parse_scene_str(src, "domain.toml", Path::new(".")).unwrap_or_else(|e| panic!("{e}"))
}

/// An open container without ground: a pool of warm water at rest and a blob of 8 water
/// particles fired out of it over the rim, in cold air (so heat flows all the while).
fn fired_scene(duration: f64) -> Scene {
    scene(&format!(
        r#"format = 1
[simulation]
particle_spacing = 0.01
duration = {duration}
frame_rate = 20
thermal_time_scale = 1000
[air]
temperature = 280.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.03, 0.1]
material = "water"
temperature = 300.0
[[object]]
name = "blob"
shape = "box"
min = [0.04, 0.06, 0.04]
max = [0.06, 0.08, 0.06]
material = "water"
temperature = 310.0
velocity = [2.0, 1.5, 0.0]
"#
    ))
}

/// Particle ids of a run's frame.
fn frame_ids(dir: &Path, frame: u64) -> Vec<u32> {
    let path = dir.join(format!("frames/particles_{frame:05}.ply"));
    let t = thaw::output::ply::read_ply(&path).unwrap_or_else(|e| panic!("{e}"));
    t.get("id")
        .unwrap_or_else(|| panic!("{} has no id", path.display()))
        .iter()
        .map(|&x| x as u32)
        .collect()
}

#[test]
fn a_particle_fired_out_of_an_open_container_is_retired_counted_and_booked() {
    let dir = scratch("fired");
    let mut sim = Simulation::new(fired_scene(0.5), &SetupOptions::default()).unwrap();
    let n0 = sim.particles.len();
    let blob: Vec<u32> = (0..n0)
        .filter(|&i| sim.particles.object[i] == 1)
        .map(|i| sim.particles.id[i])
        .collect();
    assert_eq!(blob.len(), 8);
    let blob_mass: f64 = (0..n0)
        .filter(|&i| sim.particles.object[i] == 1)
        .map(|i| sim.particles.mass[i])
        .sum();
    let e0 = sim.stats(0).energy;
    let mut w = RunWriter::create(&dir, &sim, OutputOptions::default()).unwrap();
    let control = RunControl {
        checkpoint_every: 5,
        stop: None,
    };
    run_to_end(&mut sim, &mut w, &control, |_, _| {}).unwrap();
    let last = sim.stats(10);

    // Retired: exactly the blob, at places outside the domain, and only it.
    let gone: HashSet<u32> = sim.retired.particles.iter().map(|r| r.id).collect();
    assert_eq!(
        gone,
        blob.iter().copied().collect(),
        "the blob and only it left"
    );
    for r in &sim.retired.particles {
        assert!(!inside(&sim.domain, r.position), "{r:?} left the domain");
        assert_eq!(r.object, 1);
    }
    assert_eq!(sim.particles.len(), n0 - blob.len());
    // Counted.
    assert_eq!(last.lost_particles, 8);
    assert_eq!(last.particles, (n0 - 8) as u64);
    assert!((last.lost_mass - blob_mass).abs() <= 1e-12 * blob_mass);
    // Booked: the heat balance closes with what the blob carried out.
    let heat = last.heat_air + last.heat_ground + last.heat_sources;
    let balance = last.energy + last.lost_energy - e0 - heat;
    assert!(
        last.lost_energy > 0.0 && heat.abs() > 1.0,
        "the test exercises both: lost {} J, heat {} J",
        last.lost_energy,
        heat
    );
    assert!(
        balance.abs() <= 1e-9 * e0.abs(),
        "energy balance: {balance:e} J of {e0:e} J (lost {:e} J, heat {heat:e} J)",
        last.lost_energy
    );
    // The melted mass (all water here) is conserved with the retired share.
    let mass0: f64 = blob_mass
        + (0..sim.particles.len())
            .map(|i| sim.particles.mass[i])
            .sum::<f64>();
    assert!((last.melted_mass - mass0).abs() <= 1e-12 * mass0);

    // stats.csv carries the columns; the frames lose the blob, and keep every other id.
    let csv = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!(row[col("lost_particles")], "8");
    assert_eq!(row[col("particles")], (n0 - 8).to_string());
    let first = frame_ids(&dir, 0);
    let end = frame_ids(&dir, 10);
    assert_eq!(first.len(), n0);
    assert_eq!(end.len(), n0 - 8);
    let end: HashSet<u32> = end.into_iter().collect();
    for id in first {
        assert_eq!(end.contains(&id), !gone.contains(&id), "particle {id}");
    }
    // The pictures of frames of changing length.
    let pictures = thaw::render::write_preview(&dir, &thaw::render::PreviewOptions::default())
        .unwrap_or_else(|e| panic!("preview of a run that lost particles: {e}"));
    assert_eq!(pictures.frames, 11);
    assert!(pictures.png.is_file() && pictures.gif.is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A water column taller than its container's walls, and no ground: what overtops the
/// walls falls out of the domain.
fn overtopping_scene() -> Scene {
    scene(
        r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.2
frame_rate = 10
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.03, 0.05]
[[object]]
name = "column"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.12, 0.05]
material = "water"
temperature = 293.15
"#,
    )
}

#[test]
fn a_dam_break_over_a_low_wall_loses_exactly_the_particles_that_leave_the_domain() {
    let mut sim = Simulation::new(overtopping_scene(), &SetupOptions::default()).unwrap();
    let all: HashSet<u32> = sim.particles.id.iter().copied().collect();
    let mut steps = 0;
    while sim.time < 1.2 - 1e-9 {
        let before = sim.retired.count();
        sim.step(1.2 - sim.time).unwrap();
        steps += 1;
        // Every particle still simulated is inside; every one retired this step was out.
        let p = &sim.particles;
        for i in 0..p.len() {
            assert!(
                inside(&sim.domain, p.position[i]),
                "step {steps}: particle {} at {:?} is outside the domain and not retired",
                p.id[i],
                p.position[i]
            );
        }
        for r in &sim.retired.particles[before as usize..] {
            assert!(!inside(&sim.domain, r.position), "{r:?}");
            assert!((r.time - sim.time).abs() < 1e-12, "retired in this step");
        }
    }
    let kept: HashSet<u32> = sim.particles.id.iter().copied().collect();
    let gone: HashSet<u32> = sim.retired.particles.iter().map(|r| r.id).collect();
    assert!(kept.is_disjoint(&gone));
    assert_eq!(kept.union(&gone).copied().collect::<HashSet<_>>(), all);
    let lost = gone.len();
    assert!(
        lost > 10 && lost < all.len() / 2,
        "the test needs water overtopping the wall and water staying: {lost} of {} lost",
        all.len()
    );
    // The water left behind is sound: inside the walls, at the pace of a calm pool.
    let st = sim.stats(12);
    assert!(
        st.max_speed < 1.0,
        "fastest remaining water {} m/s",
        st.max_speed
    );
    assert_eq!(st.lost_particles as usize, lost);
}

fn state_bytes(sim: &Simulation) -> Vec<u8> {
    checkpoint::encode(&sim.scene, &sim.checkpoint_view(&WriterState::default()))
        .expect("encode a checkpoint")
}

#[test]
fn a_run_with_retired_particles_resumes_bitwise_identically() {
    let scene = fired_scene(0.5);
    let mut a = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    while a.retired.count() == 0 {
        a.step(2e-3).unwrap();
    }
    for _ in 0..5 {
        a.step(2e-3).unwrap();
    }
    let bytes = state_bytes(&a);
    let state = checkpoint::decode(Path::new("c.bin"), &scene, &bytes).unwrap();
    let mut b = Simulation::new(scene, &SetupOptions::default()).unwrap();
    b.restore(state).unwrap();
    assert_eq!(b.retired, a.retired, "the retired set is restored");
    assert_eq!(state_bytes(&a), state_bytes(&b), "restored state");
    let at_checkpoint = a.retired.count();
    for k in 0..250 {
        let ra = a.step(2e-3).unwrap();
        let rb = b.step(2e-3).unwrap();
        assert_eq!(ra.dt.to_bits(), rb.dt.to_bits(), "step {k}");
    }
    assert_eq!(state_bytes(&a), state_bytes(&b), "after 250 more steps");
    assert_eq!(a.stats(1), b.stats(1));
    assert!(
        at_checkpoint < 8 && a.retired.count() == 8,
        "particles retired before and after the checkpoint: {at_checkpoint} then {}",
        a.retired.count()
    );
}

#[test]
fn a_domain_that_leaves_objects_out_is_refused_naming_the_key() {
    let src = fired_scene(0.5);
    let mut text = toml::to_string(&src.file).unwrap();
    text = text.replacen(
        "[simulation]",
        "[simulation]\ndomain_min = [0.0, 0.0, 0.0]\ndomain_max = [0.05, 1.0, 1.0]",
        1,
    );
    let s = parse_scene_str(&text, "d.toml", Path::new(".")).unwrap();
    let e = match Simulation::new(s, &SetupOptions::default()) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("a domain that cuts the pool is refused"),
    };
    assert!(
        e.contains("simulation.domain_max") && e.contains("outside the domain"),
        "{e}"
    );
    let bad = text.replace(
        "domain_max = [0.05, 1.0, 1.0]",
        "domain_max = [0.0, 1.0, 1.0]",
    );
    let e = parse_scene_str(&bad, "d.toml", Path::new("."))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("simulation.domain_min") && e.contains("below"),
        "{e}"
    );
}

#[test]
fn the_default_domain_holds_the_scene_with_its_margins() {
    let sim = Simulation::new(fired_scene(0.5), &SetupOptions::default()).unwrap();
    // Container 0.1 m: margins of half of it (10 spacings = 0.1 m is larger), headroom of
    // its side more above.
    let d = sim.domain;
    assert!(
        (d.min.x + 0.1).abs() < 1e-12 && (d.max.x - 0.2).abs() < 1e-12,
        "{d:?}"
    );
    assert!((d.min.y + 0.1).abs() < 1e-12, "{d:?}");
    assert!((d.max.y - 0.3).abs() < 1e-12, "{d:?}");
    // Nothing to hold particles (no ground, container or fixed object): unbounded.
    let free = scene(
        r#"format = 1
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.05, 0.05, 0.05]
material = "ice"
temperature = 263.15
"#,
    );
    let sim = Simulation::new(free, &SetupOptions::default()).unwrap();
    assert!(thaw::domain::is_unbounded(&sim.domain));
}

/// With a domain far larger than the scene, a drop fired out of the container falls freely
/// until it is faster than the scene's speed bound: the run stops, and the message says it
/// is in free flight far from the scene (not a pressure solve that is not keeping up) and
/// names the domain's keys.
#[test]
fn a_particle_in_free_fall_is_told_from_a_solver_that_is_not_keeping_up() {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 3.5
frame_rate = 10
domain_min = [-1000.0, -1000.0, -1000.0]
domain_max = [1000.0, 1000.0, 1000.0]
[container]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.02, 0.1]
material = "water"
temperature = 293.15
[[object]]
name = "drop"
shape = "box"
min = [0.05, 0.06, 0.05]
max = [0.06, 0.07, 0.06]
material = "water"
temperature = 293.15
velocity = [0.5, 1.6, 0.0]
"#;
    let mut sim = Simulation::new(scene(src), &SetupOptions::default()).unwrap();
    let e = loop {
        if sim.time >= 3.5 - 1e-9 {
            panic!(
                "the drop fell for 3.5 s without exceeding {} m/s",
                sim.speed_bound()
            );
        }
        if let Err(e) = sim.step(3.5 - sim.time) {
            break e.to_string();
        }
    };
    assert!(
        e.contains("free flight") && e.contains("object 'drop'") && e.contains("domain_min"),
        "{e}"
    );
    assert!(!e.contains("not keeping up"), "{e}");
    assert_eq!(sim.retired.count(), 0);
}

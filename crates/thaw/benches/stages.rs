//! Benchmarks of the step's stages and of frame output, on the public API. Short by
//! design (`cargo bench -p thaw` finishes in a few minutes): 10 samples, a 3 s budget each.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;
use thaw::neighbors::NeighborList;
use thaw::output::atomic::{DiskSpace, write_atomic_in};
use thaw::output::ply;
use thaw::scene::{builtin_scene, parse_scene_str};
use thaw::{SetupOptions, Simulation};

/// Voxel centres of an `n`^3 block of spacing `d`.
fn lattice(n: usize, d: f64) -> Vec<DVec3> {
    let mut v = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                v.push(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * d);
            }
        }
    }
    v
}

/// An ice block of `n`^3 particles at 2.5 mm on warm ground (the default scene's
/// spacing and heat support).
fn ice_block(n: usize) -> Simulation {
    let e = n as f64 * 0.0025;
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.0025
duration = 1.0
thermal_time_scale = 1000.0
[air]
temperature = 293.15
[ground]
temperature = 283.15
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{e}, {e}, {e}]
material = "ice"
temperature = 263.15
"#
    );
    let scene = parse_scene_str(&src, "bench", Path::new(".")).expect("bench scene");
    Simulation::new(scene, &SetupOptions::default()).expect("bench simulation")
}

fn config() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
}

fn neighbours(c: &mut Criterion) {
    let d = 0.0025;
    for n in [31usize, 46] {
        let points = lattice(n, d);
        // The default scene's list radius: heat support 3 d plus a 0.5 d skin.
        let mut nl = NeighborList::build(&points, 3.5 * d);
        c.bench_function(
            &format!("neighbours/rebuild {} particles", points.len()),
            |b| {
                b.iter(|| {
                    nl.rebuild(black_box(&points), 3.5 * d);
                    black_box(nl.total())
                })
            },
        );
    }
}

fn densities(c: &mut Criterion) {
    let mut s = ice_block(31);
    c.bench_function("densities/29791 particles", |b| {
        b.iter(|| {
            s.refresh_densities();
            black_box(s.particles.density[0])
        })
    });
}

fn heat(c: &mut Criterion) {
    let mut s = ice_block(31);
    let dt = 1e-3;
    c.bench_function(
        "heat/moved + update_rates + substep, 29791 particles",
        |b| {
            b.iter(|| {
                // As in a step after particles moved: areas and rates, then one sub-step.
                s.heat.moved(&s.particles, &s.neighbors);
                s.heat.update_rates(&s.particles, &s.neighbors);
                black_box(s.heat.substep(&mut s.particles, &s.neighbors, dt))
            })
        },
    );
}

fn bodies(c: &mut Criterion) {
    // The default scene: one 4096-particle cube falling onto the ground.
    let scene = builtin_scene("ice-cube").expect("ice-cube");
    let s = Simulation::new(scene, &SetupOptions::default()).expect("ice-cube");
    let dt = 1e-3;
    c.bench_function("bodies/step, ice-cube (4096 particles)", |b| {
        b.iter_batched(
            || (s.particles.clone(), s.bodies.clone()),
            |(mut p, mut bodies)| black_box(bodies.step(&mut p, &s.neighbors, dt, None).is_ok()),
            BatchSize::SmallInput,
        )
    });
}

fn fluid(c: &mut Criterion) {
    // A small dam break: the built-in one at 1 cm (1,000 water particles).
    let src = thaw::scene::builtin_scene_source("dam-break")
        .expect("dam-break")
        .replace("particle_spacing = 0.005", "particle_spacing = 0.01");
    let scene = parse_scene_str(&src, "bench", Path::new(".")).expect("dam-break");
    let s = Simulation::new(scene, &SetupOptions::default()).expect("dam-break");
    let dt = s.max_step();
    c.bench_function(
        &format!(
            "fluid/step, dam-break at 1 cm ({} particles)",
            s.particles.len()
        ),
        |b| {
            b.iter_batched(
                || (s.particles.clone(), s.fluid.clone()),
                |(mut p, mut f)| black_box(f.step(&mut p, &s.neighbors, dt)),
                BatchSize::SmallInput,
            )
        },
    );
}

/// The reference dam break of `bench/dam_break.py` (31^3 water particles in a 4 x 3 x 1.5 m
/// box), stepped to `t`.
fn reference_dam_break(t: f64) -> Simulation {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.03125
duration = 1.0
max_time_step = 0.005
[fluid]
max_density_error = 0.0005
max_divergence_error = 0.001
[container]
min = [0.0, 0.0, 0.0]
max = [4.0, 3.0, 1.5]
[[object]]
name = "water"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.96875, 0.96875, 0.96875]
material = "water"
temperature = 293.15
"#;
    let scene = parse_scene_str(src, "bench", Path::new(".")).expect("dam break");
    let mut s = Simulation::new(scene, &SetupOptions::default()).expect("dam break");
    while s.time < t {
        let dt = s.max_step();
        s.step(dt).expect("dam break step");
    }
    s
}

fn pressure(c: &mut Criterion) {
    // One Jacobi iteration of the density solve (its two passes over the water's pairs) in
    // the collapsing column at t = 0.3 s.
    let s = reference_dam_break(0.3);
    let f = &s.fluid;
    let dt = f.dt_prev;
    let mut scratch = Vec::new();
    c.bench_function(
        &format!(
            "pressure/one DFSPH iteration, reference dam break ({} particles)",
            s.particles.len()
        ),
        |b| {
            b.iter_batched_ref(
                || f.water_velocities().to_vec(),
                |v| black_box(f.density_iteration(v, dt, &mut scratch)),
                BatchSize::LargeInput,
            )
        },
    );
}

fn output(c: &mut Criterion) {
    let s = ice_block(31);
    let dir = std::env::temp_dir().join(format!("thaw-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("bench directory");
    let path = dir.join("particles_00000.ply");
    let space = DiskSpace::unlimited();
    c.bench_function("output/PLY encode, 29791 particles", |b| {
        b.iter(|| black_box(ply::encode_particles(&s.particles, "bench").len()))
    });
    c.bench_function("output/PLY encode + atomic write, 29791 particles", |b| {
        b.iter(|| {
            let bytes = ply::encode_particles(&s.particles, "bench");
            write_atomic_in(&path, &bytes, &space).expect("write the frame")
        })
    });
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group! {
    name = stages;
    config = config();
    targets = neighbours, densities, heat, bodies, fluid, pressure, output
}
criterion_main!(stages);

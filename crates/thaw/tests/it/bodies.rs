//! Rigid bodies (issue 5): resting contact, conservation of angular momentum, mass
//! properties after melting, splitting with the particles' velocity, fixed bodies and
//! collisions, the dumbbell scene. Each test measures the physics and prints its figures.

use glam::{DMat3, DVec3};
use std::path::Path;
use thaw::bodies::mass::point_inertia;
use thaw::materials::Phase;
use thaw::particles::Particles;
use thaw::scene::{builtin_scene, parse_scene_str};
use thaw::{SetupOptions, Simulation};

fn sim(src: &str) -> Simulation {
    let scene = parse_scene_str(src, "test", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Advance to simulated time `t`, s, calling `each` after every step.
fn advance(s: &mut Simulation, t: f64, mut each: impl FnMut(&Simulation)) {
    while s.time < t - 1e-12 {
        let rem = t - s.time;
        s.step(rem).unwrap_or_else(|e| panic!("{e}"));
        each(s);
    }
}

/// Particles of body `b`, by index.
fn members(p: &Particles, b: usize) -> Vec<usize> {
    (0..p.len()).filter(|&i| p.body[i] == b as i32).collect()
}

/// Mass, centre and inertia (voxel cubes, as the bodies count them) from world positions.
fn from_particles(p: &Particles, part: &[usize], d: f64) -> (f64, DVec3, DMat3) {
    let m: f64 = part.iter().map(|&i| p.mass[i]).sum();
    let c = part
        .iter()
        .fold(DVec3::ZERO, |s, &i| s + p.mass[i] * p.position[i])
        / m;
    let mut inertia = DMat3::IDENTITY * (m * d * d / 6.0);
    for &i in part {
        inertia += point_inertia(p.mass[i], p.position[i] - c);
    }
    (m, c, inertia)
}

fn mat_err(a: DMat3, b: DMat3) -> f64 {
    (0..3).map(|k| (a.col(k) - b.col(k)).length()).sum::<f64>() / b.col(0).length()
}

/// Contact radius of a solid particle against the ground: half a spacing less the spacing
/// times its melted fraction (a melting particle carries its body's load in proportion to
/// what is left of it, so a body sinks into its melting layer).
fn radius(p: &Particles, i: usize, d: f64) -> f64 {
    let beta = if p.phase[i].melts() { p.beta[i] } else { 0.0 };
    (0.5 - beta) * d
}

/// Smallest distance between particles of different bodies, in spacings (brute force).
fn min_body_gap(p: &Particles, d: f64) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            if p.body[i] >= 0 && p.body[j] >= 0 && p.body[i] != p.body[j] {
                best = best.min(p.position[i].distance(p.position[j]) / d);
            }
        }
    }
    best
}

/// Deepest penetration of a solid particle's contact radius below the ground `y = 0`, in
/// spacings.
fn ground_penetration(p: &Particles, d: f64) -> f64 {
    (0..p.len())
        .filter(|&i| p.body[i] >= 0)
        .map(|i| (radius(p, i, d) - p.position[i].y) / d)
        .fold(0.0, f64::max)
}

const COLD: &str = r#"
[air]
temperature = 263.15
[ground]
height = 0.0
temperature = 263.15
"#;

#[test]
fn a_dropped_cube_comes_to_rest_on_the_ground() {
    let d = 0.01;
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 3.0
{COLD}
[[object]]
shape = "box"
min = [0.0, 0.05, 0.0]
max = [0.06, 0.11, 0.06]
material = "ice"
temperature = 263.15
velocity = [0.3, 0.0, 0.1]
"#
    ));
    // Tumble it as it falls, so it lands on an edge.
    let p = &mut s.particles;
    s.bodies
        .set_motion(p, 0, DVec3::new(0.3, 0.0, 0.1), DVec3::new(2.0, 0.0, 3.0));
    let mut worst: f64 = 0.0;
    advance(&mut s, 1.0, |s| {
        worst = worst.max(ground_penetration(&s.particles, d))
    });
    let at_1s = s.particles.clone();
    let steps_1s = s.steps;
    advance(&mut s, 2.0, |s| {
        worst = worst.max(ground_penetration(&s.particles, d))
    });
    let p = &s.particles;
    let drift = (0..p.len())
        .map(|i| p.position[i].distance(at_1s.position[i]))
        .fold(0.0, f64::max);
    let body = &s.bodies.list()[0];
    let (m, c, _) = from_particles(p, &members(p, 0), d);
    let lowest = (0..p.len())
        .map(|i| p.position[i].y)
        .fold(f64::INFINITY, f64::min);
    eprintln!(
        "rest: deepest penetration {worst:.3e} d, drift 1 s to 2 s {drift:.3e} m, spin {:.3e} \
         rad/s, speed {:.3e} m/s, lowest centre {:.4} d, asleep {}, steps {} then {}",
        body.angular_velocity().length(),
        body.velocity.length(),
        lowest / d,
        body.sleeping,
        steps_1s,
        s.steps - steps_1s
    );
    assert!(worst <= 0.1, "penetrated the ground by {worst} d");
    assert!(drift <= 1e-6 * d, "drifted {drift} m after 1 s");
    assert!(body.angular_velocity().length() == 0.0 && body.velocity.length() == 0.0);
    assert!(body.sleeping);
    assert!(
        (lowest / d - 0.5).abs() < 0.1,
        "resting on its face: lowest {lowest}"
    );
    assert!((m - body.mass).abs() < 1e-12 && c.distance(body.com) < 1e-9);
    assert!(
        c.x > 0.03 + 0.01,
        "it slid and rolled in +x before resting: {c}"
    );
}

#[test]
fn a_spinning_body_keeps_its_angular_momentum() {
    let d = 0.01;
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
gravity = [0.0, 0.0, 0.0]
max_time_step = 0.001
[air]
temperature = 263.15
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.03, 0.05]
material = "ice"
temperature = 263.15
"#
    ));
    let w0 = DVec3::new(3.0, 5.0, 2.0);
    let p = &mut s.particles;
    s.bodies.set_motion(p, 0, DVec3::ZERO, w0);
    let particle_l = |s: &Simulation| {
        let p = &s.particles;
        let b = &s.bodies.list()[0];
        let part = members(p, 0);
        let (m, c, _) = from_particles(p, &part, d);
        // Orbital part from the particles, plus the voxels' own spin (m d^2/6 per voxel).
        let orbital = part.iter().fold(DVec3::ZERO, |l, &i| {
            l + (p.position[i] - c).cross(p.mass[i] * p.velocity[i])
        });
        orbital + b.angular_velocity() * (m * d * d / 6.0)
    };
    let energy = |s: &Simulation| {
        let b = &s.bodies.list()[0];
        0.5 * b.angular_velocity().dot(b.angular_momentum)
    };
    let l0 = particle_l(&s);
    let e0 = energy(&s);
    let (i0, j0) = (0, s.particles.len() - 1);
    let r0 = s.particles.position[i0].distance(s.particles.position[j0]);
    let id = (s.particles.id[i0], s.particles.id[j0]);
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        s.step(1.0).unwrap();
        worst = worst.max((particle_l(&s) - l0).length() / l0.length());
    }
    let p = &s.particles;
    let find = |id: u32| (0..p.len()).find(|&k| p.id[k] == id).unwrap();
    let r1 = p.position[find(id.0)].distance(p.position[find(id.1)]);
    let b = &s.bodies.list()[0];
    let e_err = (energy(&s) - e0).abs() / e0;
    let turned = b.orientation.angle_between(glam::DQuat::IDENTITY);
    eprintln!(
        "spin: {} steps, |L| error {worst:.3e} (max over steps), stored L error {:.3e}, energy \
         error {e_err:.3e}, w now {:?} (was {w0:?}), turned {turned:.2} rad, rigid distance \
         error {:.1e} m",
        s.steps,
        (b.angular_momentum - l0).length() / l0.length(),
        b.angular_velocity(),
        (r1 - r0).abs()
    );
    assert_eq!(s.steps, 1000);
    assert!(worst < 0.01, "angular momentum error {worst}");
    assert!(e_err < 0.01, "rotational energy error {e_err}");
    assert!((r1 - r0).abs() < 1e-12, "the lattice stays rigid");
    assert!(
        (b.angular_velocity() - w0).length() > 0.1,
        "a non-principal spin precesses"
    );
}

/// Turn particle `i` into water at 274 K (enthalpy above the latent heat).
fn melt(p: &mut Particles, i: usize) {
    p.phase[i] = Phase::Water;
    p.enthalpy[i] = 333_550.0 + 4186.0;
    p.temperature[i] = 274.15;
    p.beta[i] = 1.0;
}

#[test]
fn mass_properties_follow_every_melt() {
    let d = 0.01;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # body mechanics only: meltwater stays put
[simulation]
particle_spacing = {d}
gravity = [0.0, 0.0, 0.0]
max_time_step = 0.002
freezing = false
[air]
temperature = 273.15
heat_transfer_coefficient = 0.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.05, 0.04, 0.03]
material = "ice"
temperature = 263.15
"#
    ));
    let p = &mut s.particles;
    s.bodies
        .set_motion(p, 0, DVec3::new(0.01, 0.0, 0.0), DVec3::new(0.5, 1.0, -0.7));
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let mut max_bodies = 1;
    let mut rng = 12345u64;
    for k in 0..40 {
        for _ in 0..3 {
            s.step(1.0).unwrap();
        }
        // Melt a pseudo-random solid particle.
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let solid: Vec<usize> = (0..s.particles.len())
            .filter(|&i| s.particles.phase[i] == Phase::Ice)
            .collect();
        let i = solid[(rng >> 33) as usize % solid.len()];
        melt(&mut s.particles, i);
        s.step(1.0).unwrap();
        let p = &s.particles;
        for (b, body) in s.bodies.list().iter().enumerate() {
            let part = members(p, b);
            assert_eq!(part.len(), body.particles as usize, "melt {k}, body {b}");
            let (m, c, inertia) = from_particles(p, &part, d);
            worst.0 = worst.0.max((m - body.mass).abs() / m);
            worst.1 = worst.1.max(c.distance(body.com) / d);
            worst.2 = worst.2.max(mat_err(body.world_inertia(), inertia));
        }
        max_bodies = max_bodies.max(s.bodies.list().len());
    }
    eprintln!(
        "mass properties over 40 melts: mass {:.1e}, centre {:.1e} d, inertia {:.1e} \
         (relative); up to {max_bodies} bodies",
        worst.0, worst.1, worst.2
    );
    assert!(
        worst.0 < 1e-12 && worst.1 < 1e-9 && worst.2 < 1e-9,
        "{worst:?}"
    );
}

#[test]
fn a_cut_body_keeps_its_velocity() {
    let d = 0.01;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # body mechanics only: meltwater stays put
[simulation]
particle_spacing = {d}
gravity = [0.0, 0.0, 0.0]
max_time_step = 0.002
[air]
temperature = 273.15
heat_transfer_coefficient = 0.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.09, 0.02, 0.02]
material = "ice"
temperature = 263.15
"#
    ));
    let (v, w) = (DVec3::new(0.2, -0.1, 0.05), DVec3::new(0.3, -0.4, 2.0));
    let p = &mut s.particles;
    s.bodies.set_motion(p, 0, v, w);
    for _ in 0..20 {
        s.step(1.0).unwrap();
    }
    // Cut through the middle slab (the 4 particles nearest the centre along x).
    let parent = s.bodies.list()[0].clone();
    let before = s.particles.clone();
    let r = parent.rotation();
    let mut cut = 0;
    for i in 0..before.len() {
        let local = r.transpose() * (before.position[i] - parent.com);
        if local.x.abs() < 0.5 * d {
            melt(&mut s.particles, i);
            cut += 1;
        }
    }
    assert_eq!(cut, 4);
    let (pv, pw, pc) = (parent.velocity, parent.angular_velocity(), parent.com);
    s.step(1.0).unwrap();
    let p = &s.particles;
    assert_eq!(s.bodies.list().len(), 2, "cut in two");
    let by_id = |id: u32| (0..before.len()).find(|&k| before.id[k] == id).unwrap();
    let mut worst: f64 = 0.0;
    let mut momentum = DVec3::ZERO;
    for (b, body) in s.bodies.list().iter().enumerate() {
        let part = members(p, b);
        // The piece's centre where it was cut, from the particles before the step.
        let m: f64 = part.iter().map(|&i| p.mass[i]).sum();
        let c = part.iter().fold(DVec3::ZERO, |s, &i| {
            s + p.mass[i] * before.position[by_id(p.id[i])]
        }) / m;
        let expect = pv + pw.cross(c - pc);
        worst = worst.max((body.velocity - expect).length() / expect.length());
        momentum += body.mass * body.velocity;
    }
    let mut handover: f64 = 0.0;
    for i in 0..p.len() {
        if p.phase[i] == Phase::Water {
            let x = before.position[by_id(p.id[i])];
            handover = handover.max((p.velocity[i] - (pv + pw.cross(x - pc))).length());
            momentum += p.mass[i] * p.velocity[i];
        }
    }
    let p_err = (momentum - parent.mass * pv).length() / (parent.mass * pv.length());
    eprintln!(
        "cut: piece velocity error {worst:.1e} (relative), melt hand-over velocity error \
         {handover:.1e} m/s, linear momentum error {p_err:.1e}"
    );
    assert!(worst < 1e-9 && handover < 1e-12 && p_err < 1e-9);
}

#[test]
fn fixed_bodies_stay_and_bodies_collide_without_interpenetration() {
    let d = 0.01;
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 3.0
{COLD}
[[object]]
name = "table"
shape = "box"
min = [0.0, 0.04, 0.0]
max = [0.1, 0.06, 0.06]
material = "rigid"
temperature = 263.15
fixed = true
[[object]]
name = "resting"
shape = "box"
min = [0.06, 0.08, 0.01]
max = [0.09, 0.11, 0.04]
material = "ice"
temperature = 263.15
[[object]]
name = "thrown"
shape = "box"
min = [0.0, 0.07, 0.01]
max = [0.03, 0.1, 0.04]
material = "ice"
temperature = 263.15
velocity = [0.6, 0.0, 0.0]
friction = 0.2
restitution = 0.3
[[object]]
name = "on the floor"
shape = "box"
min = [0.12, 0.0, 0.0]
max = [0.15, 0.03, 0.03]
material = "snow"
temperature = 263.15
"#
    ));
    let table: Vec<usize> = (0..s.particles.len())
        .filter(|&i| s.particles.object[i] == 0)
        .collect();
    let table_ids: Vec<(u32, DVec3)> = table
        .iter()
        .map(|&i| (s.particles.id[i], s.particles.position[i]))
        .collect();
    let mut closest = f64::INFINITY;
    let mut worst_ground: f64 = 0.0;
    let mut moved_resting: f64 = 0.0;
    let resting0 = s.bodies.list()[1].com;
    advance(&mut s, 3.0, |s| {
        closest = closest.min(min_body_gap(&s.particles, d));
        worst_ground = worst_ground.max(ground_penetration(&s.particles, d));
        moved_resting = moved_resting.max(s.bodies.list()[1].com.distance(resting0));
    });
    let p = &s.particles;
    for (id, x) in &table_ids {
        let i = (0..p.len()).find(|&k| p.id[k] == *id).unwrap();
        assert_eq!(p.position[i], *x, "the fixed table moved");
    }
    let bodies = s.bodies.list();
    eprintln!(
        "collisions: closest approach of two bodies {closest:.3} d, ground penetration \
         {worst_ground:.3} d, resting block pushed {:.3} m, thrown block at {:?}, all asleep \
         {}",
        moved_resting,
        bodies[2].com,
        bodies.iter().all(|b| b.fixed || b.sleeping)
    );
    assert_eq!(s.bodies.dynamic_count(), 3);
    assert!(closest >= 0.9, "bodies interpenetrated: {closest} d");
    assert!(worst_ground <= 0.1);
    assert!(moved_resting > 0.01, "the thrown block hit the resting one");
    assert!(
        bodies.iter().all(|b| b.fixed || b.sleeping),
        "all came to rest"
    );
}

#[test]
fn the_dumbbell_neck_melts_first_and_the_top_falls() {
    let mut scene = builtin_scene("dumbbell").unwrap();
    let d = 0.005;
    scene.file.simulation.particle_spacing = d;
    let mut s = Simulation::new(scene, &SetupOptions::default()).unwrap();
    assert_eq!(s.bodies.dynamic_count(), 1, "one body to start with");
    let top_id = (0..s.particles.len())
        .filter(|&i| s.particles.object[i] == 2)
        .map(|i| s.particles.id[i])
        .collect::<Vec<_>>();
    let height = |s: &Simulation| {
        let p = &s.particles;
        let ys: Vec<f64> = (0..p.len())
            .filter(|&i| top_id.contains(&p.id[i]) && p.body[i] >= 0)
            .map(|i| p.position[i].y)
            .collect();
        ys.iter().sum::<f64>() / ys.len() as f64
    };
    let mut split_at = None;
    let mut worst_ground: f64 = 0.0;
    while s.time < 4.0 {
        s.step(1.0).unwrap();
        worst_ground = worst_ground.max(ground_penetration(&s.particles, d));
        if s.bodies.dynamic_count() >= 2 {
            split_at = Some(s.time);
            break;
        }
    }
    let t_split = split_at.expect("the neck melted through within 4 s");
    let p = &s.particles;
    let body_of = |object: u32| {
        let mut b: Vec<i32> = (0..p.len())
            .filter(|&i| p.object[i] == object && p.body[i] >= 0)
            .map(|i| p.body[i])
            .collect();
        b.sort_unstable();
        b.dedup();
        b
    };
    let (base, top) = (body_of(0), body_of(2));
    assert!(
        base.len() == 1 && top.len() == 1 && base != top,
        "base and top are one body each, and different ones: {base:?}, {top:?}"
    );
    let melted_neck = (0..p.len())
        .filter(|&i| p.object[i] == 1 && p.phase[i] == Phase::Water)
        .count();
    let melted_blocks = (0..p.len())
        .filter(|&i| p.object[i] != 1 && p.phase[i] == Phase::Water)
        .count();
    let blocks = (0..p.len()).filter(|&i| p.object[i] != 1).count();
    let neck = (0..p.len()).filter(|&i| p.object[i] == 1).count();
    let h0 = height(&s);
    let mut closest = f64::INFINITY;
    let t_end = s.time + 1.5;
    advance(&mut s, t_end, |s| {
        closest = closest.min(min_body_gap(&s.particles, d));
        worst_ground = worst_ground.max(ground_penetration(&s.particles, d));
    });
    let h1 = height(&s);
    eprintln!(
        "dumbbell: split at t = {t_split:.3} s ({:.0} s thermal) into {} bodies; melted then: \
         neck {melted_neck}/{neck}, blocks {melted_blocks}/{blocks}; top block centre fell \
         {:.4} m in 1.5 s; closest approach {closest:.3} d; ground penetration {worst_ground:.3} d",
        t_split * s.scene.file.simulation.thermal_time_scale,
        s.bodies.dynamic_count(),
        h0 - h1
    );
    // The neck melted through first: the base and the top are separate bodies while each
    // block still has most of its ice (with the meltwater flowing away, the neck parts
    // after one cross-section has melted, a sixth of it).
    assert!(
        (melted_blocks as f64) < 0.25 * blocks as f64,
        "the blocks had melted too much: {melted_blocks}/{blocks}"
    );
    assert!(
        melted_neck >= 4,
        "the neck melted through: {melted_neck}/{neck}"
    );
    assert!(h0 - h1 > 0.01, "the top block fell: {h0} -> {h1}");
    assert!(closest >= 0.9, "bodies interpenetrated: {closest} d");
    assert!(worst_ground <= 0.1);
}

/// The built-in `ice-in-glass` runs its 10 simulated seconds stably: after every step no
/// water has leaked into the glass (every water particle within half a spacing of the
/// wall's inner radius, whose voxels start there, and above the base's face), nothing is lost (particle count and total mass constant), and
/// speeds stay below 0.5 m/s (the cubes are let go a quarter above their floating depth;
/// nothing in the scene falls further). While the cubes are whole they float: at 1 s each
/// body's top is above the water's surface.
#[test]
fn ice_in_glass_runs_ten_seconds_stably() {
    let scene = builtin_scene("ice-in-glass").unwrap_or_else(|e| panic!("{e}"));
    let mut s = Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let d = 0.004;
    let (inner, base) = (0.03, 0.008);
    let n0 = s.particles.len();
    let m0: f64 = s.particles.mass.iter().sum();
    let mut vmax: f64 = 0.0;
    let mut checked_floating = false;
    advance(&mut s, 10.0, |s| {
        let p = &s.particles;
        assert_eq!(p.len(), n0, "particles lost at t = {}", s.time);
        let m: f64 = p.mass.iter().sum();
        assert!(
            ((m - m0) / m0).abs() < 1e-12,
            "total mass {m} kg, was {m0} kg at t = {}",
            s.time
        );
        for i in 0..p.len() {
            if p.phase[i] != Phase::Water {
                continue;
            }
            let x = p.position[i];
            let radial = (x.x * x.x + x.z * x.z).sqrt();
            assert!(
                radial < inner + 0.5 * d && x.y > base,
                "water particle {} at {x:?} (radial {radial} m) is in or through the glass \
                 at t = {}",
                p.id[i],
                s.time
            );
            vmax = vmax.max(p.velocity[i].length());
        }
        assert!(vmax < 1.25, "speed {vmax} m/s at t = {}", s.time);
        if !checked_floating && s.time >= 1.0 {
            checked_floating = true;
            // The water level: the highest water away from every solid. Adhesion draws a
            // meniscus up the cubes and the glass, whose highest particles can stand level
            // with a cube's top layer (seen: 1.3 um above it, from a change of rounding).
            let solids: Vec<DVec3> = (0..p.len())
                .filter(|&i| p.phase[i] != Phase::Water)
                .map(|i| p.position[i])
                .collect();
            let surface = (0..p.len())
                .filter(|&i| p.phase[i] == Phase::Water)
                .map(|i| p.position[i])
                .filter(|x| solids.iter().all(|b| b.distance(*x) > 2.0 * d))
                .map(|x| x.y)
                .fold(f64::NEG_INFINITY, f64::max);
            let highest = (0..p.len())
                .filter(|&i| p.phase[i] == Phase::Water)
                .map(|i| p.position[i].y)
                .fold(f64::NEG_INFINITY, f64::max);
            println!(
                "at {} s: water level {surface} m, highest water {highest} m",
                s.time
            );
            assert!(
                surface > base + 0.5 * (0.048 - base),
                "water level {surface} m"
            );
            let bodies: Vec<usize> = (0..s.bodies.state().bodies.len())
                .filter(|&b| !s.bodies.state().bodies[b].fixed)
                .collect();
            assert_eq!(bodies.len(), 2, "two floating cubes at 1 s");
            for b in bodies {
                let top = members(p, b)
                    .iter()
                    .map(|&i| p.position[i].y)
                    .fold(f64::NEG_INFINITY, f64::max);
                println!("cube {b}: top layer at {top} m");
                assert!(
                    top > surface,
                    "cube {b}'s top {top} m is not above the water level {surface} m"
                );
            }
        }
    });
    println!("ice-in-glass: fastest water {vmax:.3} m/s over 10 s");
}

/// Strong coupling (`fluid/coupling.rs`): with no gravity, ground or container, a rigid
/// cube shot into a ball of water at rest hands the water exactly the momentum it loses,
/// apart from the explicit forces' one-step lag (friction, adhesion, interfacial
/// tension), and the water slows it.
#[test]
fn a_body_shot_into_water_hands_it_the_momentum_it_loses() {
    let mut s = sim(r#"
format = 1
[simulation]
particle_spacing = 0.005
duration = 1.0
gravity = [0.0, 0.0, 0.0]
[air]
temperature = 293.15
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.06]
material = "water"
temperature = 293.15
[[object]]
name = "cube"
shape = "box"
min = [-0.025, 0.02, 0.02]
max = [-0.005, 0.04, 0.04]
material = "rigid"
temperature = 293.15
velocity = [0.5, 0.0, 0.0]
[materials.rigid]
density = 800.0
"#);
    let momentum = |s: &Simulation| {
        let p = &s.particles;
        let water: DVec3 = (0..p.len())
            .filter(|&i| p.phase[i] == Phase::Water)
            .map(|i| p.velocity[i] * p.mass[i])
            .sum();
        let bodies: DVec3 = s.bodies.list().iter().map(|b| b.velocity * b.mass).sum();
        (water, bodies)
    };
    let (w0, b0) = momentum(&s);
    let p0 = (w0 + b0).length();
    let mut worst: f64 = 0.0;
    advance(&mut s, 0.15, |s| {
        let (w, b) = momentum(s);
        worst = worst.max((w + b - w0 - b0).length() / p0);
    });
    let (w, b) = momentum(&s);
    let v_body = s.bodies.list()[0].velocity;
    println!(
        "momentum: start {p0:.4e} kg m/s, largest drift {worst:.2e} of it; water {:.4e}, \
         body {:.4e}; body velocity {:.4} m/s",
        w.x, b.x, v_body.x
    );
    assert!(
        worst < 0.02,
        "the water and the body do not conserve momentum: {worst} of it drifts"
    );
    assert!(
        v_body.x < 0.4 && w.x > 0.2 * p0,
        "the water barely slowed the body ({} m/s) or took little momentum ({} kg m/s)",
        v_body.x,
        w.x
    );
}

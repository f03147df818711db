//! Integration tests: water that freezes (issue 28) against Neumann's and the quasi-steady
//! lake-ice solutions, the container's thermal boundary, and the ledgers of a freezing run.
//! Each fails if the physics is wrong.

use std::path::Path;
use thaw::materials::Phase;
use thaw::scene::parse_scene_str;
use thaw::{SetupOptions, Simulation};

fn sim(src: &str) -> Simulation {
    let scene = parse_scene_str(src, "test", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Advance to simulated time `t`, s, returning the fastest particle seen at the end of
/// any step (m/s).
fn advance(s: &mut Simulation, t: f64) -> f64 {
    let mut fastest: f64 = 0.0;
    while s.time < t - 1e-12 {
        let rem = t - s.time;
        s.step(rem).unwrap_or_else(|e| panic!("{e}"));
        let v = s.particles.velocity.iter().map(|v| v.length());
        fastest = fastest.max(v.fold(0.0, f64::max));
    }
    fastest
}

const TM: f64 = 273.15;

/// Frozen mass of the particles of object `obj`: `m (1 - beta)` summed, kg.
fn frozen_mass(s: &Simulation, obj: u32) -> f64 {
    let p = &s.particles;
    (0..p.len())
        .filter(|&i| p.object[i] == obj)
        .map(|i| p.mass[i] * (1.0 - p.beta[i]))
        .sum()
}

/// `lambda` of Neumann's one-phase solution: `lambda exp(lambda^2) erf(lambda) =
/// St / sqrt(pi)`, by bisection (erf by its Taylor series, exact to round-off here).
fn neumann_lambda(stefan: f64) -> f64 {
    let erf = |x: f64| {
        let (mut term, mut sum) = (x, x);
        for n in 1..60 {
            term *= -x * x / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        2.0 / std::f64::consts::PI.sqrt() * sum
    };
    let f = |l: f64| l * (l * l).exp() * erf(l) - stefan / std::f64::consts::PI.sqrt();
    let (mut lo, mut hi) = (1e-6, 2.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// One-phase Stefan freezing (issue 28): water at the melting point on a plate held at
/// -10 °C, gravity and flow on, in an adiabatic container. The frozen depth over the
/// central columns follows Neumann's `2 lambda sqrt(alpha t)` within 5 % at 8 d and 14 d
/// (measured -3.0 % and -1.8 %; the plate, held at its temperature to its surface, is a
/// perfect conductor), and the ice stays put: it freezes onto the plate's body, which is
/// fixed, and no ice particle moves.
///
/// Frozen water keeps its mass and rest volume `d^3` (thaw does not model the 9 %
/// expansion of freezing), so the ice it makes holds the water's density: `alpha =
/// k_ice / (rho_water c_ice)` and the latent heat per volume `rho_water L`.
#[test]
fn stefan_freezing_on_a_cold_plate_follows_neumann() {
    let d = 0.002;
    let (n, depth) = (12.0, 20.0);
    let sf = 5000.0;
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 2.0
thermal_time_scale = {sf}
freezing = true
[air]
temperature = {TM}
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
temperature = {TM}
[materials.rigid]
density = 917.0
specific_heat = 2050.0
conductivity = 2.22
"#,
        w = n * d,
        p = 4.0 * d,
        top = (4.0 + depth) * d,
        h = (6.0 + depth) * d,
    ));
    let ice = s.scene.materials.ice;
    let rho_w = s.scene.materials.water.density;
    let alpha = ice.conductivity / (rho_w * ice.specific_heat);
    let stefan = ice.specific_heat * 10.0 / s.scene.materials.latent_heat;
    let lambda = neumann_lambda(stefan);
    // The frozen depth over the central 4 x 4 columns, away from the walls.
    let (c, half) = (0.5 * n * d, 2.0 * d);
    let area = (2.0 * half) * (2.0 * half);
    let mut frozen_at = std::collections::HashMap::new();
    for front in [8.0 * d, 14.0 * d] {
        let front: f64 = front;
        let t = (front / (2.0 * lambda)).powi(2) / alpha;
        advance(&mut s, t / sf);
        let p = &s.particles;
        let frozen: f64 = (0..p.len())
            .filter(|&i| {
                let x = p.position[i];
                p.object[i] == 1 && (x.x - c).abs() < half && (x.z - c).abs() < half
            })
            .map(|i| p.mass[i] * (1.0 - p.beta[i]))
            .sum();
        let depth = frozen / (rho_w * area);
        let rel = (depth - front) / front;
        println!("stefan freezing: front {depth:.5} m vs Neumann {front:.5} m ({rel:+.4})");
        assert!(
            rel.abs() < 0.05,
            "front {depth} m vs Neumann {front} m ({rel:+.3})"
        );
        let p = &s.particles;
        for i in 0..p.len() {
            if p.object[i] != 1 || p.phase[i] == Phase::Water {
                continue;
            }
            let b = p.body[i];
            assert!(
                b >= 0 && s.bodies.list()[b as usize].fixed,
                "ice particle {i} is in body {b}, not the plate's fixed body"
            );
            let x0 = *frozen_at.entry(p.id[i]).or_insert(p.position[i]);
            let moved = p.position[i].distance(x0);
            assert!(moved <= 0.1 * d, "ice particle {i} moved {moved} m");
        }
    }
    assert_eq!(s.bodies.dynamic_count(), 0);
}

/// Lake ice (issue 28): a pond at the melting point in an adiabatic container under air
/// 20 K colder grows one sheet from its surface down, frozen onto the walls (one fixed
/// body), whose thickness follows the quasi-steady `s^2/(2 k) + s/h = dT t/(rho L)` within
/// 10 % at 1.5 d and 2.5 d (measured +6.5 % and +8.0 %; its disordered top exposes 1.07 of
/// its area to the air); once the water has settled from its lattice nothing moves faster
/// than 0.05 m/s (measured 0.046 m/s, water freezing under the sheet; before freezing water
/// stopped adhering in proportion to its frozen fraction and its overlap with new ice was
/// let go, water that had nearly frozen was squeezed out from between ice particles at
/// 0.068 m/s); the energy ledger closes and the frozen mass is the ice's. The settling of
/// its first 0.2 s (0.069 m/s, where surface tension pulls the top layer's edges off the
/// unwetted walls and pairs particles to 0.36 d) is the same without freezing.
#[test]
fn lake_ice_grows_one_sheet_at_the_quasi_steady_rate() {
    let d = 0.004;
    let (side, deep) = (0.06, 0.024);
    let sf = 5000.0;
    let (h, dt) = (30.0, 20.0);
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 2.0
thermal_time_scale = {sf}
freezing = true
[air]
temperature = {ta}
heat_transfer_coefficient = {h}
[container]
min = [0.0, 0.0, 0.0]
max = [{side}, 0.04, {side}]
[[object]]
name = "pond"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{side}, {deep}, {side}]
material = "water"
temperature = {TM}
"#,
        ta = TM - dt,
    ));
    let e0 = s.stats(0).energy;
    let water0 = s.stats(0).water_mass;
    let k = s.scene.materials.ice.conductivity;
    let rho_w = s.scene.materials.water.density;
    let latent = s.scene.materials.latent_heat;
    let area = side * side;
    // Thermal time at which the quasi-steady sheet is `x` thick.
    let time_of = |x: f64| (x * x / (2.0 * k) + x / h) * rho_w * latent / dt;
    // The water settles from its voxel lattice first (up to 0.067 m/s in its first 0.1 s).
    let settling = advance(&mut s, 0.2);
    let mut fastest: f64 = 0.0;
    for x in [1.5 * d, 2.5 * d] {
        let x: f64 = x;
        fastest = fastest.max(advance(&mut s, time_of(x) / sf));
        let depth = frozen_mass(&s, 0) / (rho_w * area);
        let rel = (depth - x) / x;
        let air: f64 = s.heat.exposed().air.iter().sum();
        println!(
            "lake ice: {depth:.5} m vs quasi-steady {x:.5} m ({rel:+.4}); air faces {:.3} of the top",
            air / area
        );
        assert!(rel.abs() < 0.10, "sheet {depth} m vs {x} m ({rel:+.3})");
    }
    println!("lake ice: fastest particle {fastest:.4} m/s after 0.2 s, {settling:.4} m/s before");
    assert!(fastest < 0.05, "a particle reached {fastest} m/s");
    // One sheet, frozen onto the container's walls: one body, fixed, from the top down.
    let p = &s.particles;
    let ice: Vec<usize> = (0..p.len())
        .filter(|&i| p.phase[i] != Phase::Water)
        .collect();
    assert!(ice.len() > 225, "{} ice particles", ice.len());
    let bodies: std::collections::HashSet<i32> = ice.iter().map(|&i| p.body[i]).collect();
    assert_eq!(bodies.len(), 1, "the ice forms {} bodies", bodies.len());
    let lowest_ice = ice
        .iter()
        .map(|&i| p.position[i].y)
        .fold(f64::MAX, f64::min);
    assert!(lowest_ice > deep - 4.0 * d, "ice at y = {lowest_ice} m");
    // Ledgers: energy, and the frozen mass is the ice's.
    let st = s.stats(0);
    let exchanged = st.heat_air.abs() + st.heat_container.abs();
    let imbalance = (st.energy - e0) - (st.heat_air + st.heat_ground + st.heat_container);
    println!("lake ice: energy imbalance {imbalance:e} J of {exchanged:e} J");
    assert!(imbalance.abs() <= 1e-9 * exchanged);
    assert_eq!(st.heat_container, 0.0, "adiabatic walls exchanged heat");
    let body_mass: f64 = s.bodies.list().iter().map(|b| b.mass).sum();
    let ice_mass: f64 = ice.iter().map(|&i| p.mass[i]).sum();
    assert!((body_mass - ice_mass).abs() <= 1e-12 * ice_mass);
    let frozen = water0 - st.melted_mass;
    assert!((frozen - frozen_mass(&s, 0)).abs() <= 1e-12 * water0);
}

/// The container's walls are adiabatic unless given a temperature; then they exchange
/// heat as the ground does, booked in `heat_container`, and the energy ledger closes.
#[test]
fn container_walls_exchange_heat_only_when_given_a_temperature() {
    let scene = |walls: &str| {
        format!(
            r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
thermal_time_scale = 100.0
[air]
temperature = 293.15
heat_transfer_coefficient = 0.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.08, 0.06]
{walls}
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.04, 0.06]
material = "water"
temperature = 303.15
"#
        )
    };
    let mut adiabatic = sim(&scene(""));
    let e0 = adiabatic.stats(0).energy;
    advance(&mut adiabatic, 0.2);
    let st = adiabatic.stats(0);
    assert_eq!(st.heat_container, 0.0);
    assert!(
        (st.energy - e0).abs() <= 1e-12 * e0.abs(),
        "{} J",
        st.energy - e0
    );

    let mut cold = sim(&scene(
        "temperature = 283.15\nheat_transfer_coefficient = 50.0",
    ));
    let e0 = cold.stats(0).energy;
    let t = 0.2;
    advance(&mut cold, t);
    let st = cold.stats(0);
    // Floor 36 faces and walls 4 x 6 x 4 = 96 faces of 1 cm^2, 20 K colder, 50 W/(m^2 K),
    // at the start: the cooling is at most what they would take at 20 K for the whole run.
    let area = (36.0 + 96.0) * 1e-4;
    let bound = 50.0 * area * 20.0 * t * 100.0;
    assert!(
        st.heat_container < -0.5 * bound && st.heat_container > -bound,
        "heat_container {} J (bound {bound} J)",
        st.heat_container
    );
    let imbalance = (st.energy - e0) - (st.heat_air + st.heat_container);
    assert!(
        imbalance.abs() <= 1e-9 * st.heat_container.abs(),
        "{imbalance} J"
    );
}

/// A scene that gives the walls a heat transfer coefficient without their temperature is
/// refused, naming the key.
#[test]
fn container_coefficient_without_temperature_is_refused() {
    let src = "format = 1\n[container]\nmin = [0.0, 0.0, 0.0]\nmax = [0.1, 0.1, 0.1]\n\
               heat_transfer_coefficient = 10.0\n[[object]]\nshape = \"box\"\n\
               min = [0.0, 0.0, 0.0]\nmax = [0.05, 0.05, 0.05]\nmaterial = \"water\"\ntemperature = 280.0\n";
    let e = match parse_scene_str(src, "test", Path::new(".")) {
        Ok(_) => String::new(),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("container.heat_transfer_coefficient") && e.contains("container.temperature"),
        "{e}"
    );
}

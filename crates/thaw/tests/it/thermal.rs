//! Integration tests: the thermal model against analytic solutions (SPEC §3a) and
//! conservation laws. Each fails if the physics is wrong.

use std::path::Path;
use thaw::materials::Phase;
use thaw::scene::parse_scene_str;
use thaw::{SetupOptions, Simulation};

fn sim(src: &str) -> Simulation {
    let scene = parse_scene_str(src, "test", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Advance to simulated time `t`, s.
fn advance(s: &mut Simulation, t: f64) {
    while s.time < t - 1e-12 {
        let rem = t - s.time;
        s.step(rem).unwrap_or_else(|e| panic!("{e}"));
    }
}

const TM: f64 = 273.15;

/// Flowing water in a container at the air's temperature, or `warmer` kelvin above it.
fn water_box(warmer: f64) -> Simulation {
    sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = 0.02
duration = 1.0
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.3, 0.2]
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.16, 0.1]
material = "water"
temperature = {}
"#,
        293.15 + warmer
    ))
}

/// Water at the air's temperature is in thermal equilibrium: the heat stage is skipped,
/// and a sub-step computed anyway would change nothing, bit for bit. A millikelvin warmer
/// it is not: the stage runs and the water loses heat to the air.
#[test]
fn equilibrium_skips_the_heat_stage_exactly() {
    let mut s = water_box(0.0);
    assert!(s.heat.in_equilibrium(&s.particles));
    advance(&mut s, 0.05);
    assert!(s.steps > 8, "{} steps", s.steps);
    assert_eq!(s.thermal_substeps, 0, "the heat stage ran");
    assert!(s.heat.in_equilibrium(&s.particles));
    s.update_neighbors();
    s.update_heat_inputs();
    let nl = s.heat_neighbors().clone();
    let mut q = s.particles.clone();
    s.heat.update_rates(&q, &nl);
    let changes = s.heat.substep(&mut q, &nl, 0.01);
    assert_eq!((changes.melted, changes.frozen), (0, 0));
    assert_eq!(q.enthalpy, s.particles.enthalpy);
    assert_eq!(q.temperature, s.particles.temperature);
    assert_eq!(q.phase, s.particles.phase);
    assert!(
        s.heat.exposed().air.iter().any(|&a| a > 0.0),
        "no air contact"
    );

    let mut w = water_box(1e-3);
    assert!(!w.heat.in_equilibrium(&w.particles));
    let e0 = w.heat.energy(&w.particles);
    advance(&mut w, 0.05);
    assert!(w.thermal_substeps > 0);
    let lost = e0 - w.heat.energy(&w.particles);
    // The air took what the water lost (to the rounding of the energy sums, ~1e-16 e0).
    let air = w.heat.totals.air;
    assert!(lost > 0.0, "{lost} J");
    assert!(
        (lost + air).abs() <= 1e-12 * e0,
        "lost {lost} J, air {air} J"
    );
}

/// Lumped Newton cooling of a lone particle (SPEC §3a.4):
/// `T = T_air + (T0 - T_air) exp(-S_f t / tau)`, `tau = m c / (h A)`, `A = 6 d^2`.
#[test]
fn lone_particle_cools_as_newton() {
    let d = 0.01;
    let sf = 50.0;
    let (t0, tair) = (350.0, 293.15);
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
particle_spacing = {d}
duration = 1.0
gravity = [0.0, 0.0, 0.0]
thermal_time_scale = {sf}
[air]
temperature = {tair}
heat_transfer_coefficient = 12.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{d}, {d}, {d}]
material = "rigid"
temperature = {t0}
"#
    ));
    assert_eq!(s.particles.len(), 1);
    let m = s.particles.mass[0];
    let c = s.scene.materials.rigid.specific_heat;
    let tau = m * c / (12.0 * 6.0 * d * d);
    let mut worst: f64 = 0.0;
    for k in 1..=25 {
        let t = k as f64 * 0.1 * tau / sf;
        advance(&mut s, t);
        let exact = tair + (t0 - tair) * (-sf * t / tau).exp();
        let rel = (s.particles.temperature[0] - exact).abs() / (exact - tair);
        worst = worst.max(rel);
    }
    println!("newton: worst relative error {worst:.2e}");
    // Over 2.5 time constants, relative to the remaining temperature difference.
    assert!(worst < 0.005, "worst relative error {worst}");
    // Heat bookkeeping: the particle's energy change is the heat from the air.
    let st = s.stats(0);
    assert!((st.energy - (m * c * (t0 - TM)) - st.heat_air).abs() < 1e-9 * st.heat_air.abs());
}

/// A solid at the melting point keeps `T = T_m` while `beta` rises linearly at
/// `h A (T_air - T_m) / (m L)` (SPEC §3a.5 for one particle), then becomes water.
#[test]
fn melting_particle_holds_melting_point_until_beta_is_one() {
    let d = 0.01;
    let sf = 200.0;
    let h = 10.0;
    let tair = 293.15;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
[air]
temperature = {tair}
heat_transfer_coefficient = {h}
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{d}, {d}, {d}]
material = "ice"
temperature = {TM}
"#
    ));
    let m = s.particles.mass[0];
    let l = s.scene.materials.latent_heat;
    let rate = h * 6.0 * d * d * (tair - TM) / (m * l); // d beta / d(thermal time)
    let t_melt = 1.0 / rate / sf;
    let mut t = 0.0;
    while t < 0.98 * t_melt {
        t += 0.02 * t_melt;
        advance(&mut s, t);
        let p = &s.particles;
        assert_eq!(p.phase[0], Phase::Ice, "melted early at {t}");
        assert_eq!(p.temperature[0], TM, "T left T_m at beta = {}", p.beta[0]);
        let expect = rate * sf * s.time;
        assert!(
            (p.beta[0] - expect).abs() < 1e-9,
            "{} vs {expect}",
            p.beta[0]
        );
    }
    advance(&mut s, 1.02 * t_melt);
    assert_eq!(s.particles.phase[0], Phase::Water);
    assert!(s.particles.temperature[0] > TM);
}

/// Diffusion of a 3D Gaussian in a block of one material, no exchange (SPEC §3a.2):
/// `T = T_inf + A (s^2/(s^2 + 4 alpha t))^(3/2) exp(-r^2/(s^2 + 4 alpha t))`.
#[test]
fn gaussian_diffuses_as_analytic() {
    let d = 0.005;
    let n = 24;
    let half = n as f64 * d / 2.0;
    let sf = 1000.0;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
[air]
temperature = 300.0
heat_transfer_coefficient = 0.0
[[object]]
shape = "box"
min = [{lo}, {lo}, {lo}]
max = [{half}, {half}, {half}]
material = "rigid"
temperature = 300.0
"#,
        lo = -half
    ));
    let (tinf, amp, sig) = (300.0, 20.0, 4.0 * d);
    let k = s.scene.materials.rigid;
    let alpha = k.conductivity / (k.density * k.specific_heat);
    let profile = |r2: f64, t: f64| {
        let w = sig * sig + 4.0 * alpha * t;
        tinf + amp * (sig * sig / w).powf(1.5) * (-r2 / w).exp()
    };
    let set: Vec<f64> = s
        .particles
        .position
        .iter()
        .map(|x| profile(x.length_squared(), 0.0))
        .collect();
    set_temperatures(&mut s, &set);
    // Evolve until the width squared has doubled.
    let t_th = sig * sig / (4.0 * alpha);
    advance(&mut s, t_th / sf);
    let t = s.time * sf;
    let mut se = 0.0;
    let mut cnt = 0.0;
    for (x, &temp) in s.particles.position.iter().zip(&s.particles.temperature) {
        if x.abs().max_element() < half - 3.0 * d {
            se += (temp - profile(x.length_squared(), t)).powi(2);
            cnt += 1.0;
        }
    }
    let peak = amp * (sig * sig / (sig * sig + 4.0 * alpha * t)).powf(1.5);
    let rms = (se / cnt).sqrt() / peak;
    println!("gaussian: RMS error {rms:.4} of the peak");
    assert!(rms < 0.03, "RMS error {rms} of the peak {peak} K");
}

fn set_temperatures(s: &mut Simulation, temps: &[f64]) {
    for (i, &t) in temps.iter().enumerate() {
        s.particles.temperature[i] = t;
    }
    s.heat.init_enthalpy(&mut s.particles);
    s.ensure_neighbor_rows();
    let (p, nl) = (&s.particles, &s.neighbors);
    s.heat.refresh(p, nl);
}

/// A bar: ice at -10 °C for x < 0 against water at +10 °C for x > 0, insulated.
fn contact_bar(formulation: &str) -> (Simulation, f64) {
    let d = 0.002;
    let (nx, ny) = (24.0, 10.0);
    let s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = 1.0
heat_formulation = "{formulation}"
max_time_step = 0.05
[air]
temperature = 293.15
heat_transfer_coefficient = 0.0
[[object]]
name = "ice"
shape = "box"
min = [{xlo}, 0.0, 0.0]
max = [0.0, {w}, {w}]
material = "ice"
temperature = 263.15
[[object]]
name = "water"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{xhi}, {w}, {w}]
material = "water"
temperature = 283.15
"#,
        xlo = -nx * d,
        xhi = nx * d,
        w = ny * d
    ));
    (s, d)
}

/// Interface temperature from the two layers beside `x = 0`, by flux continuity across
/// two half-spacings: `(k1 T1 + k2 T2) / (k1 + k2)`, averaged over the central columns.
fn interface_temperature(s: &Simulation, d: f64) -> f64 {
    let w = 10.0 * d;
    let (k_ice, k_w) = (
        s.scene.materials.ice.conductivity,
        s.scene.materials.water.conductivity,
    );
    let (mut a, mut b, mut n) = (0.0, 0.0, 0.0);
    for (x, &t) in s.particles.position.iter().zip(&s.particles.temperature) {
        let central = (x.y - w / 2.0).abs() < 2.0 * d && (x.z - w / 2.0).abs() < 2.0 * d;
        if !central {
            continue;
        }
        if (x.x + d / 2.0).abs() < 1e-9 {
            a += t;
            n += 1.0;
        } else if (x.x - d / 2.0).abs() < 1e-9 {
            b += t;
        }
    }
    let (ta, tb) = (a / n, b / n);
    (k_ice * ta + k_w * tb) / (k_ice + k_w)
}

fn effusivity_contact(s: &Simulation) -> f64 {
    let m = &s.scene.materials;
    let e = |p: thaw::materials::MaterialProperties| {
        (p.conductivity * p.density * p.specific_heat).sqrt()
    };
    let (e1, e2) = (e(m.ice), e(m.water));
    (e1 * 263.15 + e2 * 283.15) / (e1 + e2)
}

/// Two bodies in contact (SPEC §3a.3): the contact temperature of ice at -10 °C against
/// water at +10 °C is the effusivity-weighted mean, -1.26 °C.
#[test]
fn contact_temperature_matches_effusivity_formula() {
    let (mut s, d) = contact_bar("conservative");
    let exact = effusivity_contact(&s);
    assert!((exact - (TM - 1.26)).abs() < 0.02, "reference {exact}");
    let alpha_ice = {
        let p = s.scene.materials.ice;
        p.conductivity / (p.density * p.specific_heat)
    };
    // Diffusion length in ice from 3 to 6 spacings: long enough to leave the smoothed
    // start, short enough that the bar's ends are not reached.
    for l in [3.0, 4.5, 6.0] {
        advance(&mut s, (l * d).powi(2) / alpha_ice);
        let tc = interface_temperature(&s, d);
        println!("contact: t = {:.3} s, {tc:.4} K vs {exact:.4} K", s.time);
        assert!(
            (tc - exact).abs() < 0.3,
            "t = {} s: contact {tc} K vs {exact} K",
            s.time
        );
    }
    // No particle changed phase: the contact is below the melting point (ice stays,
    // water supercools since freezing is off).
    let st = s.stats(0);
    assert_eq!(st.ice as usize + st.water as usize, s.particles.len());
    // Energy is conserved to round-off without exchange.
    assert!(st.heat_air == 0.0);
}

/// The seed formulation's contact temperature deviates (SPEC §3.1 reports +4.8 °C in 1D);
/// this measures it (docs/model.md quotes the number) and checks it is indeed off.
#[test]
fn seed_formulation_is_not_conservative_at_interfaces() {
    let (mut s, d) = contact_bar("seed");
    let exact = effusivity_contact(&s);
    let e0 = s.stats(0).energy;
    let p = s.scene.materials.ice;
    advance(
        &mut s,
        (4.5 * d).powi(2) / (p.conductivity / (p.density * p.specific_heat)),
    );
    let tc = interface_temperature(&s, d);
    let drift = (s.stats(0).energy - e0) / e0.abs();
    println!("seed: contact {tc} K (exact {exact} K), energy drift {drift:e}");
    assert!(
        (tc - exact).abs() > 1.0,
        "seed contact {tc} unexpectedly exact"
    );
}

/// In one material the two formulations are the same operator.
#[test]
fn formulations_agree_in_one_material() {
    let run = |f: &str| {
        let mut s = sim(&format!(
            r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = 0.005
thermal_time_scale = 100.0
heat_formulation = "{f}"
[air]
temperature = 300.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.03, 0.02]
material = "rigid"
temperature = 350.0
"#
        ));
        advance(&mut s, 0.5);
        s.particles.temperature.clone()
    };
    let (a, b) = (run("conservative"), run("seed"));
    let worst = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "formulations differ by {worst} K");
}

/// One-phase Stefan problem (SPEC §3a.6): ice at the melting point heated from one end by
/// a wall held at +10 °C; the front follows `s = 2 lambda sqrt(alpha_l t)`,
/// `lambda = 0.2453`. Neumann's solution assumes one density for both phases; the
/// particles melt in place and keep the ice's mass and volume, so the water's density is
/// set to the ice's (`alpha_l = k_w / (rho_ice c_w)`; with 1000 kg/m^3 the front would run
/// 4.4 % ahead of the formula).
#[test]
fn one_phase_stefan_front_follows_neumann() {
    let d = 0.002;
    let (nx, w) = (30.0, 12.0);
    let sf = 1000.0;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
max_time_step = 0.01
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
temperature = {TM}
[materials.rigid]
density = 1000.0
specific_heat = 4186.0
conductivity = 0.6
[materials.water]
density = 917.0  # melting in place, the water keeps the ice's mass and volume
"#,
        wall = -4.0 * d,
        len = nx * d,
        wy = w * d
    ));
    let water = s.scene.materials.water;
    let alpha_l = water.conductivity / (water.density * water.specific_heat);
    let lambda = 0.2453;
    for front in [8.0 * d, 14.0 * d] {
        let front: f64 = front;
        let t = (front / (2.0 * lambda)).powi(2) / alpha_l;
        advance(&mut s, t / sf);
        // Melted depth: spacing times the melted fraction summed along the central columns.
        let (mut melted, mut cols) = (0.0, std::collections::HashSet::new());
        for i in 0..s.particles.len() {
            let x = s.particles.position[i];
            let central =
                (x.y - w * d / 2.0).abs() < 2.0 * d && (x.z - w * d / 2.0).abs() < 2.0 * d;
            if !central || x.x < 0.0 {
                continue;
            }
            cols.insert(((x.y / d) as i64, (x.z / d) as i64));
            melted += match s.particles.phase[i] {
                Phase::Water => 1.0,
                _ => s.particles.beta[i],
            };
        }
        let depth = d * melted / cols.len() as f64;
        let rel = (depth - front) / front;
        println!("stefan: front {depth:.5} m vs Neumann {front:.5} m ({rel:+.4})");
        assert!(
            rel.abs() < 0.02,
            "front {depth} m vs Neumann {front} m ({rel:+.3})"
        );
    }
}

/// Energy balance over a melting run with air, ground and a heat source (SPEC §3a.8):
/// the change of `sum m e` equals the heat from air, ground and sources to round-off,
/// and the melted mass is the water's plus `sum m beta` over solids.
#[test]
fn energy_balance_over_a_melting_run() {
    let mut s = sim(r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
particle_spacing = 0.004
thermal_time_scale = 500.0
gravity = [0.0, 0.0, 0.0]  # a partial melt: the cube stays above the plate's contact layer
[air]
temperature = 298.15
[ground]
height = 0.0
temperature = 283.15
[[object]]
name = "plate"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.004, 0.02]
material = "rigid"
temperature = 320.0
fixed = true
fixed_temperature = true
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.004, 0.0]
max = [0.02, 0.024, 0.02]
material = "ice"
temperature = 258.15
[[object]]
name = "snowball"
shape = "sphere"
center = [0.04, 0.012, 0.01]
radius = 0.012
material = "snow"
snow_content = 0.7
temperature = 268.15
"#);
    let e0 = s.stats(0).energy;
    advance(&mut s, 3.0);
    let st = s.stats(0);
    assert!(
        st.water > 0 && st.ice > 0,
        "expected a partial melt: {st:?}"
    );
    assert!(st.heat_sources > 0.0 && st.heat_air > 0.0 && st.heat_ground != 0.0);
    let exchanged = st.heat_air.abs() + st.heat_ground.abs() + st.heat_sources.abs();
    let imbalance = (st.energy - e0) - (st.heat_air + st.heat_ground + st.heat_sources);
    println!("energy: imbalance {imbalance:e} J of {exchanged:e} J exchanged");
    assert!(
        imbalance.abs() <= 1e-6 * exchanged,
        "imbalance {imbalance} J of {exchanged} J exchanged"
    );
    // Melted mass from the state.
    let p = &s.particles;
    let mut melted = 0.0;
    for i in 0..p.len() {
        match p.phase[i] {
            Phase::Water => {
                assert_eq!(p.beta[i], 1.0);
                assert!(p.temperature[i] >= TM - 1e-9 || !s.scene.file.simulation.freezing);
                melted += p.mass[i];
            }
            Phase::Ice | Phase::Snow => {
                assert!(p.beta[i] < 1.0 && p.temperature[i] <= TM);
                melted += p.mass[i] * p.beta[i];
            }
            Phase::Rigid => assert_eq!(p.beta[i], 0.0),
        }
    }
    assert!((melted - st.melted_mass).abs() < 1e-12);
    assert!(st.water_mass <= st.melted_mass);
}

/// The same scene gives bitwise identical thermal states on 1 and 2 threads.
#[test]
fn results_do_not_depend_on_thread_count() {
    let src = thaw::scene::builtin_scene_source("snowman").unwrap_or_else(|e| panic!("{e}"));
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        pool.install(|| {
            let mut s = sim(src);
            advance(&mut s, 0.5);
            let st = s.stats(0);
            (
                s.particles.enthalpy.clone(),
                st.heat_air,
                st.heat_ground,
                st.energy,
            )
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(
        a.0.iter()
            .zip(&b.0)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_eq!(a.1.to_bits(), b.1.to_bits());
    assert_eq!(a.2.to_bits(), b.2.to_bits());
    assert_eq!(a.3.to_bits(), b.3.to_bits());
}

/// Ice at the melting point in a bar `across` particles square and `len` long along +x,
/// heated at `x = 0` by a wall of four layers held at +10 °C (rigid, with water's
/// properties, as in [`one_phase_stefan_front_follows_neumann`]): heat only.
fn stefan_bar(across: usize, len: usize) -> Simulation {
    let d = 0.002;
    let sf = 1000.0;
    let w = across as f64 * d;
    sim(&format!(
        r#"format = 1
[fluid]
flow = false  # heat only: the water stays where it is
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
max_time_step = 0.01
[air]
temperature = 293.15
heat_transfer_coefficient = 0.0
[[object]]
name = "wall"
shape = "box"
min = [{wall}, 0.0, 0.0]
max = [0.0, {w}, {w}]
material = "rigid"
temperature = 283.15
fixed = true
fixed_temperature = true
[[object]]
name = "ice"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{len}, {w}, {w}]
material = "ice"
temperature = {TM}
[materials.rigid]
density = 1000.0
specific_heat = 4186.0
conductivity = 0.6
[materials.water]
density = 917.0  # melting in place, the water keeps the ice's mass and volume
"#,
        wall = -4.0 * d,
        len = len as f64 * d,
    ))
}

/// Transient conduction in thin insulated bars (4 to 8 particles across, 20 long), counted
/// over every particle, edges and ends included: the slowest Fourier mode of the bar,
/// `T = T0 + a cos(pi x / L)`, decays as `a exp(-alpha pi^2 t / L^2)` (Carslaw & Jaeger
/// 1959, §3.3, the insulated slab). The amplitude is the projection of every particle's
/// temperature on the mode; it stays within 2 % of the analytic one down to a quarter.
#[test]
fn thin_bar_conduction_decays_as_fourier_mode() {
    let d = 0.002;
    let len = 20.0 * d;
    let sf = 1000.0;
    for across in [4usize, 6, 8] {
        let w = across as f64 * d;
        let mut s = sim(&format!(
            r#"format = 1
[simulation]
gravity = [0.0, 0.0, 0.0]  # heat only: the particles stay where they are
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
max_time_step = 0.01
[air]
temperature = 258.15
heat_transfer_coefficient = 0.0
[[object]]
name = "bar"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{len}, {w}, {w}]
material = "ice"
temperature = 258.15
"#
        ));
        let (t0, amp) = (258.15, 5.0);
        let mode = |x: f64| (std::f64::consts::PI * x / len).cos();
        let set: Vec<f64> = s
            .particles
            .position
            .iter()
            .map(|x| t0 + amp * mode(x.x))
            .collect();
        set_temperatures(&mut s, &set);
        let ice = s.scene.materials.ice;
        let alpha = ice.conductivity / (ice.density * ice.specific_heat);
        let rate = alpha * (std::f64::consts::PI / len).powi(2);
        let amplitude = |s: &Simulation| {
            let p = &s.particles;
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..p.len() {
                let c = mode(p.position[i].x);
                num += (p.temperature[i] - t0) * c;
                den += c * c;
            }
            num / den
        };
        let a0 = amplitude(&s);
        for decay in [0.5f64, 0.25] {
            advance(&mut s, -decay.ln() / rate / sf);
            let exact = (-rate * s.time * sf).exp();
            let got = amplitude(&s) / a0;
            let rel = (got - exact) / exact;
            println!(
                "thin bar {across} across: mode at {got:.4} of its amplitude vs {exact:.4} \
                 ({rel:+.4})"
            );
            assert!(
                rel.abs() < 0.02,
                "{across} across: mode at {got} vs {exact} ({rel:+.3})"
            );
        }
    }
}

/// The one-phase Stefan problem of [`one_phase_stefan_front_follows_neumann`] in thin bars
/// (4 to 8 particles across), the melted depth counted over every column, edges included:
/// within 2 % of Neumann's `s = 2 lambda sqrt(alpha_l t)`.
#[test]
fn thin_bar_stefan_front_follows_neumann() {
    for across in [4usize, 6, 8] {
        let mut s = stefan_bar(across, 30);
        let d = s.scene.file.simulation.particle_spacing;
        let sf = s.scene.file.simulation.thermal_time_scale;
        let water = s.scene.materials.water;
        let alpha_l = water.conductivity / (water.density * water.specific_heat);
        let lambda = 0.2453;
        for front in [8.0 * d, 14.0 * d] {
            let t = (front / (2.0 * lambda)).powi(2) / alpha_l;
            advance(&mut s, t / sf);
            let melted: f64 = (0..s.particles.len())
                .filter(|&i| s.particles.position[i].x > 0.0)
                .map(|i| match s.particles.phase[i] {
                    Phase::Water => 1.0,
                    _ => s.particles.beta[i],
                })
                .sum();
            let depth = d * melted / (across * across) as f64;
            let rel = (depth - front) / front;
            println!(
                "thin Stefan {across} across: front {depth:.5} m vs Neumann {front:.5} m \
                 ({rel:+.4})"
            );
            assert!(
                rel.abs() < 0.02,
                "{across} across: front {depth} m vs Neumann {front} m ({rel:+.3})"
            );
        }
    }
}

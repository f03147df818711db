//! Integration tests: radiation (`[sun]`, `[sky]`) against closed-form solutions, shadows,
//! and the energy balance with every exchange at once. Each fails if the physics is wrong.

use std::path::Path;
use thaw::materials::Phase;
use thaw::scene::parse_scene_str;
use thaw::thermal::radiation::STEFAN_BOLTZMANN;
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

/// `F(T) = ln((T - a)/(T + a)) / (4 a^3) - atan(T / a) / (2 a^3)`, an antiderivative of
/// `1 / (T^4 - a^4)`: the solution of `dT/dt = -k (T^4 - a^4)` is `F(T) = F(T0) - k t`.
fn radiative_antiderivative(t: f64, a: f64) -> f64 {
    ((t - a) / (t + a)).ln() / (4.0 * a.powi(3)) - (t / a).atan() / (2.0 * a.powi(3))
}

/// A lone particle with no air contact cools by longwave radiation to a sky and air at
/// `T_s`: `m c dT/dt = eps sigma A (T_s^4 - T^4)`, `A = 6 d^2`, whose implicit closed-form
/// solution is [`radiative_antiderivative`]. Within 0.5 % of the remaining temperature
/// difference, over three e-foldings of it; `heat_radiation` is the energy it lost.
#[test]
fn lone_particle_radiates_as_stefan_boltzmann() {
    let d = 0.01;
    let sf = 1000.0;
    let (t0, ts) = (320.0, 250.0);
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 1.0
gravity = [0.0, 0.0, 0.0]
thermal_time_scale = {sf}
max_time_step = 0.05
[air]
temperature = {ts}
heat_transfer_coefficient = 0.0
[sky]
temperature = {ts}
[materials.rigid]
emissivity = 0.9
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
    let k = 0.9 * STEFAN_BOLTZMANN * 6.0 * d * d / (m * c);
    let f0 = radiative_antiderivative(t0, ts);
    // The thermal time over which T - T_s falls to 1/e^3 of its start.
    let t_end = (f0 - radiative_antiderivative(ts + (t0 - ts) * (-3.0f64).exp(), ts)) / k;
    let mut worst: f64 = 0.0;
    for step in 1..=30 {
        let t = t_end * step as f64 / 30.0;
        advance(&mut s, t / sf);
        let target = f0 - k * s.time * sf;
        // Bisect F(T) = target on (T_s, T0]: F increases with T.
        let (mut lo, mut hi) = (ts + 1e-9, t0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if radiative_antiderivative(mid, ts) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let exact = 0.5 * (lo + hi);
        let rel = (s.particles.temperature[0] - exact).abs() / (exact - ts);
        worst = worst.max(rel);
    }
    println!("longwave: worst relative error {worst:.2e}");
    assert!(worst < 0.005, "worst relative error {worst}");
    let st = s.stats(0);
    let lost = m * c * (t0 - s.particles.temperature[0]);
    assert!(st.heat_radiation < 0.0);
    assert!(
        (st.heat_radiation + lost).abs() < 1e-9 * lost,
        "heat_radiation {} J, energy lost {lost} J",
        st.heat_radiation
    );
    assert_eq!(st.heat_air, 0.0);
}

/// A slab of ice at the melting point, 10 x 3 x 10 particles, in sunlight without diffuse
/// light, air, sky and longwave at its temperature: the lit top melts at
/// `(1 - albedo) I cos(theta) / (rho L)` per unit area, measured before any particle has
/// melted through.
fn slab_melt_rate(elevation: f64) -> (f64, f64) {
    let d = 0.01;
    let sf = 1.0e4;
    let irradiance = 1000.0;
    let mut s = sim(&format!(
        r#"format = 1
[fluid]
flow = false
[simulation]
particle_spacing = {d}
duration = 1.0
gravity = [0.0, 0.0, 0.0]
thermal_time_scale = {sf}
max_time_step = 0.02
[air]
temperature = {TM}
[sky]
temperature = {TM}
[sun]
elevation = {elevation}
azimuth = 0.0
irradiance = {irradiance}
diffuse_fraction = 0.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.03, 0.1]
material = "ice"
temperature = {TM}
"#
    ));
    let ice = s.scene.materials.ice;
    let l = s.scene.materials.latent_heat;
    let cos = (90.0 - elevation).to_radians().cos();
    let exact = (1.0 - ice.albedo) * irradiance * cos / (ice.density * l);
    // 30 % of the time the top layer takes to melt through: no particle has melted through
    // (the sunward edge, lit on top and side, takes 37 % at 60 degrees), so all stay at
    // the melting point and none conducts.
    let t = 0.3 * d / exact;
    advance(&mut s, t / sf);
    // The columns away from the sunward edge (x < 9 d), whose side faces see no sun.
    let p = &s.particles;
    let (mut melted, mut columns) = (0.0, std::collections::HashSet::new());
    for i in 0..p.len() {
        let x = p.position[i];
        if x.x > 0.09 {
            continue;
        }
        columns.insert(((x.x / d) as i64, (x.z / d) as i64));
        melted += p.mass[i]
            * match p.phase[i] {
                Phase::Water => 1.0,
                _ => p.beta[i],
            };
    }
    let area = columns.len() as f64 * d * d;
    let rate = melted / (ice.density * area * s.time * sf);
    (rate, exact)
}

#[test]
fn ice_slab_melts_at_the_absorbed_sunlight() {
    let (normal, exact) = slab_melt_rate(90.0);
    let rel = (normal - exact) / exact;
    println!("slab at normal incidence: {normal:.4e} m/s vs {exact:.4e} m/s ({rel:+.4})");
    assert!(rel.abs() < 0.02, "{normal} m/s vs {exact} m/s");
    let (oblique, _) = slab_melt_rate(30.0);
    let ratio = oblique / normal;
    println!("slab at 60 degrees from the normal: {ratio:.4} of normal incidence");
    assert!((ratio - 0.5).abs() < 0.01, "ratio {ratio}");
}

/// A fixed ice cube behind a fixed ice wall, the sun low (10 degrees) beyond the wall:
/// the cube receives no sunlight, and its energy does not change, until the wall has
/// melted and its water has fallen away; then it is lit on its sunward and top faces,
/// `A_sun = 16 d^2 (cos 10 + sin 10)`, and melts at `(1 - albedo) I A_sun`.
#[test]
fn shaded_cube_gets_sun_once_the_shade_melts_away() {
    let d = 0.01;
    let sf = 2.0e4;
    let irradiance = 1000.0;
    let mut s = sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = 1.0
thermal_time_scale = {sf}
[air]
temperature = {TM}
heat_transfer_coefficient = 0.0
[sky]
temperature = {TM}
[sun]
elevation = 10.0
azimuth = 0.0
irradiance = {irradiance}
diffuse_fraction = 0.0
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "ice"
temperature = {TM}
fixed = true
[[object]]
name = "wall"
shape = "box"
min = [0.1, -0.02, -0.02]
max = [0.11, 0.08, 0.06]
material = "ice"
temperature = {TM}
fixed = true
"#
    ));
    let cube: Vec<u32> = (0..s.particles.len())
        .filter(|&i| s.particles.object[i] == 0)
        .map(|i| s.particles.id[i])
        .collect();
    assert_eq!(cube.len(), 64);
    let cube_energy = |s: &Simulation| -> f64 {
        let p = &s.particles;
        (0..p.len())
            .filter(|&i| p.object[i] == 0)
            .map(|i| p.mass[i] * p.enthalpy[i])
            .sum()
    };
    let cube_sun = |s: &Simulation| -> f64 {
        let p = &s.particles;
        let g = s.heat.radiating();
        (0..p.len())
            .filter(|&i| p.object[i] == 0)
            .map(|i| g.sun[i])
            .sum()
    };
    let wall_left = |s: &Simulation| {
        let p = &s.particles;
        (0..p.len())
            .filter(|&i| p.object[i] == 1 && p.position[i].y > -0.03)
            .count()
    };
    let e0 = cube_energy(&s);
    assert_eq!(cube_sun(&s), 0.0, "the shaded cube is lit");
    // The wall (one particle thick, lit on its face at cos 10) melts in about
    // rho d L / ((1 - albedo) I cos 10) of thermal time.
    let ice = s.scene.materials.ice;
    let l = s.scene.materials.latent_heat;
    let t_melt = ice.density * d * l / ((1.0 - ice.albedo) * irradiance * 10f64.to_radians().cos());
    advance(&mut s, 0.5 * t_melt / sf);
    assert!(wall_left(&s) > 0);
    assert_eq!(cube_energy(&s), e0, "the cube took heat in the shade");
    assert_eq!(cube_sun(&s), 0.0);
    // Until the wall's water has fallen below the cube.
    let mut guard = 0;
    while wall_left(&s) > 0 {
        let t = s.time + 0.05;
        advance(&mut s, t);
        guard += 1;
        assert!(guard < 200, "the wall never went: {} left", wall_left(&s));
    }
    s.update_neighbors();
    s.update_heat_inputs();
    let expected = 16.0 * d * d * (10f64.to_radians().cos() + 10f64.to_radians().sin());
    let lit = cube_sun(&s);
    println!("cube in sun: lit area {lit:.6e} m^2 vs {expected:.6e} m^2");
    assert!(
        (lit - expected).abs() < 1e-9 * expected,
        "{lit} vs {expected}"
    );
    let (e1, t1) = (cube_energy(&s), s.time);
    advance(&mut s, t1 + 0.05);
    let power = (cube_energy(&s) - e1) / ((s.time - t1) * sf);
    let exact = (1.0 - ice.albedo) * irradiance * expected;
    println!("cube in sun: {power:.5} W vs {exact:.5} W");
    assert!(
        (power - exact).abs() < 0.01 * exact,
        "{power} W vs {exact} W"
    );
}

/// A melting run with sun, sky, air, ground, a heat source (a plate held at 300 K), an
/// ice block and a snowball, the water still (also run on the device, `gpu.rs`).
pub(crate) const SUNLIT_BALANCE_SCENE: &str = r#"format = 1
[fluid]
flow = false
[simulation]
particle_spacing = 0.004
thermal_time_scale = 500.0
gravity = [0.0, 0.0, 0.0]
[air]
temperature = 285.15
[ground]
height = 0.0
temperature = 278.15
[sun]
elevation = 35.0
azimuth = 60.0
irradiance = 900.0
diffuse_fraction = 0.2
[sky]
temperature = 250.0
[[object]]
name = "plate"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.004, 0.02]
material = "rigid"
temperature = 300.0
fixed = true
fixed_temperature = true
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.004, 0.0]
max = [0.02, 0.024, 0.02]
material = "ice"
temperature = 265.15
[[object]]
name = "snowball"
shape = "sphere"
center = [0.04, 0.012, 0.01]
radius = 0.012
material = "snow"
snow_content = 0.7
temperature = 268.15
"#;

/// Energy balance of a melting run with sun, sky, air, ground and a heat source: the
/// change of `sum m e` equals the heat from air, ground, sources and radiation to 1e-9 of
/// the heat exchanged.
#[test]
fn energy_balance_with_sun_sky_air_and_ground() {
    let mut s = sim(SUNLIT_BALANCE_SCENE);
    let e0 = s.stats(0).energy;
    advance(&mut s, 2.0);
    let st = s.stats(0);
    assert!(st.water > 0, "expected a partial melt: {st:?}");
    assert!(st.heat_radiation != 0.0 && st.heat_air != 0.0 && st.heat_ground != 0.0);
    let exchanged =
        st.heat_air.abs() + st.heat_ground.abs() + st.heat_sources.abs() + st.heat_radiation.abs();
    let imbalance =
        (st.energy - e0) - (st.heat_air + st.heat_ground + st.heat_sources + st.heat_radiation);
    println!(
        "energy with radiation: imbalance {imbalance:e} J of {exchanged:e} J exchanged \
         (radiation {:e} J)",
        st.heat_radiation
    );
    assert!(
        imbalance.abs() <= 1e-9 * exchanged,
        "imbalance {imbalance} J of {exchanged} J exchanged"
    );
}

/// Out-of-range radiation keys are refused with the key, the value and the valid range.
#[test]
fn bad_radiation_keys_are_refused_by_name() {
    let base = "format = 1\n[[object]]\nshape = \"box\"\nmin = [0.0, 0.0, 0.0]\n\
                max = [0.01, 0.01, 0.01]\nmaterial = \"ice\"\ntemperature = 260.0\n";
    for (extra, key, hint) in [
        ("[sun]\nelevation = 120.0\n", "sun.elevation", "0 to 90"),
        (
            "[sun]\ndiffuse_fraction = 1.5\n",
            "sun.diffuse_fraction",
            "0 to 1",
        ),
        ("[sun]\nirradiance = -5.0\n", "sun.irradiance", ">= 0"),
        ("[sky]\ntemperature = 0.0\n", "sky.temperature", "K"),
        (
            "[materials.snow]\nalbedo = 1.2\n",
            "materials.snow.albedo",
            "0 to 1",
        ),
        (
            "[materials.ice]\nemissivity = -0.1\n",
            "materials.ice.emissivity",
            "0 to 1",
        ),
    ] {
        let src = format!("{base}{extra}");
        let e = parse_scene_str(&src, "test", Path::new("."))
            .err()
            .unwrap_or_else(|| panic!("{extra} was accepted"))
            .to_string();
        assert!(e.contains(key) && e.contains(hint), "{extra}: {e}");
    }
}

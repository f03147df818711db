//! The run-time SIMD paths (`thaw::simd`): the AVX2 and portable kernels give the same
//! results bit for bit, as docs/performance.md states.

use std::path::Path;
use thaw::materials::Phase;
use thaw::scene::{builtin_scene_source, parse_scene_str};
use thaw::simd::{self, Path as SimdPath};
use thaw::{SetupOptions, Simulation};

fn sim(src: &str) -> Simulation {
    let scene = parse_scene_str(src, "test", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Every particle's position, velocity, enthalpy and temperature after `steps` steps of
/// at most `dt`, and the total energy, as bits.
fn run(src: &str, steps: usize, dt: f64) -> Vec<u64> {
    let mut s = sim(src);
    for _ in 0..steps {
        s.step(dt).unwrap_or_else(|e| panic!("{e}"));
    }
    let p = &s.particles;
    // The water's kernels ran (in `ice-cube`, next to the ice: its first meltwater).
    assert!(
        p.phase.contains(&Phase::Water),
        "no water after {steps} steps"
    );
    let mut bits = Vec::new();
    for i in 0..p.len() {
        bits.extend(p.position[i].to_array().map(f64::to_bits));
        bits.extend(p.velocity[i].to_array().map(f64::to_bits));
        bits.push(p.enthalpy[i].to_bits());
        bits.push(p.temperature[i].to_bits());
    }
    bits.push(s.stats(0).energy.to_bits());
    bits
}

/// Water alone (its pairs taken from the grid), with surface tension and XSPH, poured
/// into a container.
const POUR: &str = r#"format = 1
[simulation]
particle_spacing = 0.02
duration = 1.0
[fluid]
surface_tension = 0.05
[container]
min = [0.0, 0.0, 0.0]
max = [0.4, 0.3, 0.3]
[[object]]
name = "water"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.16, 0.16, 0.2]
material = "water"
temperature = 293.15
"#;

/// `ice-cube` (heat conduction, melting, a rigid body, the neighbour list's rows) and a
/// pour of water, run on the portable path and on the one this CPU supports: the same
/// bits. Where the CPU has AVX2 and FMA the second run takes the AVX2 path (else both
/// runs are portable and the comparison is vacuous, which the output says).
#[test]
fn simd_paths_are_bit_identical() {
    let ice = builtin_scene_source("ice-cube").unwrap_or_else(|e| panic!("{e}"));
    // `ice-cube`'s first water appears after about 200 steps.
    let cases = [(ice, 270, 0.005), (POUR, 60, 0.005)];
    let before = simd::path();
    assert_eq!(simd::force_portable(true), SimdPath::Portable);
    let portable: Vec<Vec<u64>> = cases.iter().map(|&(s, n, dt)| run(s, n, dt)).collect();
    let now = simd::force_portable(false);
    assert_eq!(now == SimdPath::Avx2, simd::supported());
    if now == SimdPath::Portable {
        eprintln!("this CPU has no AVX2 and FMA: both runs took the portable path");
    }
    let detected: Vec<Vec<u64>> = cases.iter().map(|&(s, n, dt)| run(s, n, dt)).collect();
    eprintln!("compared the portable path with the {} path", now.name());
    simd::force_portable(before == SimdPath::Portable);
    for (k, (a, b)) in portable.iter().zip(&detected).enumerate() {
        assert_eq!(a.len(), b.len());
        let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differ, 0, "case {k}: {differ} of {} values differ", a.len());
    }
}

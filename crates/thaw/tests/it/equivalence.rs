//! The optimised paths against straightforward recomputations: the Verlet neighbour list
//! (filtered by radius) against brute force after displacements, the simulation's list
//! while its water moves, SPH densities against an O(n^2) sum, and the heat stage's cached
//! conduction (skin list, reused powers, moved areas) against the formula evaluated over
//! all pairs.

use glam::DVec3;
use proptest::prelude::*;
use std::collections::HashMap;
use std::path::Path;
use thaw::kernels::{CubicSpline, ViscosityLaplacian};
use thaw::neighbors::{NeighborList, brute_force_neighbors};
use thaw::particles::flags;
use thaw::scene::parse_scene_str;
use thaw::thermal::diffusion::{pair_conductivity, surface_corrections_into};
use thaw::{SetupOptions, Simulation};

fn sim(src: &str) -> Simulation {
    let scene = parse_scene_str(src, "test", Path::new(".")).unwrap_or_else(|e| panic!("{e}"));
    Simulation::new(scene, &SetupOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// The rows of `nl` restricted to pairs closer than `radius` at `points`, ascending.
fn filtered(nl: &NeighborList, points: &[DVec3], radius: f64) -> Vec<Vec<u32>> {
    let r2 = radius * radius;
    (0..points.len())
        .map(|i| {
            let mut row: Vec<u32> = nl
                .of(i)
                .iter()
                .copied()
                .filter(|&j| points[i].distance_squared(points[j as usize]) < r2)
                .collect();
            row.sort_unstable();
            row
        })
        .collect()
}

/// A point set, a radius and a skin, then displacement steps of each point, all within
/// half the skin of the point's start in total.
fn moving_cloud() -> impl Strategy<Value = (Vec<DVec3>, f64, f64, Vec<Vec<DVec3>>)> {
    (1usize..250, 0.05f64..0.4, 0.0f64..0.3, any::<bool>()).prop_flat_map(
        |(n, radius, skin_frac, lattice)| {
            let points = if lattice {
                // A voxel lattice of spacing radius / 3 (the simulation's heat support).
                let d = radius / 3.0;
                let side = (n as f64).cbrt().ceil() as usize;
                Just(
                    (0..n)
                        .map(|k| {
                            let (x, y, z) = (k % side, k / side % side, k / (side * side));
                            DVec3::new(x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5) * d
                        })
                        .collect::<Vec<_>>(),
                )
                .boxed()
            } else {
                proptest::collection::vec(
                    (0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64)
                        .prop_map(|(x, y, z)| DVec3::new(x, y, z)),
                    n,
                )
                .boxed()
            };
            let skin = skin_frac * radius;
            let unit = (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
                .prop_map(|(x, y, z)| DVec3::new(x, y, z).clamp_length_max(1.0));
            let steps = proptest::collection::vec(proptest::collection::vec(unit, n), 1..6);
            (points, Just(radius), Just(skin), steps)
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A list built with `radius + skin`, filtered by `radius`, is exact as long as no
    /// point has moved more than half the skin since the build.
    #[test]
    fn verlet_list_filtered_matches_brute_force_after_displacements(
        (start, radius, skin, steps) in moving_cloud()
    ) {
        let nl = NeighborList::build(&start, radius + skin);
        let mut points = start.clone();
        for step in &steps {
            for ((x, x0), u) in points.iter_mut().zip(&start).zip(step) {
                // Move towards a new target, keeping within half the skin of the start.
                *x = *x0 + (*x - *x0 + *u * (0.2 * skin)).clamp_length_max(0.49 * skin);
            }
            let got = filtered(&nl, &points, radius);
            let want = brute_force_neighbors(&points, radius);
            prop_assert_eq!(got, want);
        }
    }
}

/// A small dam break: the water moves fast at first and then slows, so the simulation's
/// list is built with and without a skin.
fn dam_break() -> Simulation {
    dam_break_at(293.15)
}

/// [`dam_break`] with the water at `temperature`, K (the air is at 293.15 K).
fn dam_break_at(temperature: f64) -> Simulation {
    sim(&format!(
        r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.08]
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.1, 0.08]
material = "water"
temperature = {temperature}
"#
    ))
}

/// A scene that starts in thermal equilibrium never runs its heat stage: its lists stop
/// at the water's support. The thermal step it reports (and `thaw check` checks) is still
/// that of the full conduction support: the same as the scene's a millikelvin warmer,
/// whose lists hold the heat's support.
#[test]
fn a_scene_in_equilibrium_searches_the_water_support_only() {
    let (rest, warm) = (dam_break(), dam_break_at(293.151));
    let d = 0.01;
    assert!(
        (rest.search_radius() - 2.0 * d).abs() < 1e-12,
        "{}",
        rest.search_radius()
    );
    assert!(
        (warm.search_radius() - 3.0 * d).abs() < 1e-12,
        "{}",
        warm.search_radius()
    );
    let (a, b) = (
        rest.heat.time_step_limit().dt,
        warm.heat.time_step_limit().dt,
    );
    assert!(
        a.is_finite() && (a - b).abs() <= 1e-9 * b,
        "thermal steps {a} and {b}"
    );
    // A caller that sets a temperature ends the equilibrium: the next step's lists hold
    // the heat's support again, as conduction needs.
    let mut rest = rest;
    rest.particles.temperature[0] += 10.0;
    let dt = rest.max_step();
    rest.step(dt).unwrap();
    assert!(
        (rest.search_radius() - 3.0 * d).abs() < 1e-12,
        "{}",
        rest.search_radius()
    );
    rest.update_neighbors();
    rest.update_heat_inputs();
    let x = rest.particles.position.clone();
    assert_eq!(
        filtered(rest.heat_neighbors(), &x, 3.0 * d),
        brute_force_neighbors(&x, 3.0 * d)
    );
}

#[test]
fn simulation_neighbors_hold_every_pair_within_the_search_radius() {
    // Water warmer than the air: the heat stage runs and its support is the larger.
    let mut s = dam_break_at(303.15);
    let mut split = 0;
    for k in 0..120 {
        let dt = s.max_step();
        s.step(dt).unwrap();
        s.update_neighbors();
        if k % 10 == 9 {
            s.ensure_neighbor_rows();
            let x = &s.particles.position.clone();
            let r = s.list_search_radius();
            assert_eq!(
                filtered(&s.neighbors, x, r),
                brute_force_neighbors(x, r),
                "after step {}",
                k + 1
            );
            // The conduction list, split off while the water moves fast, holds every pair
            // within the heat support at the heat stage's positions.
            s.update_heat_inputs();
            let r = s.search_radius();
            assert_eq!(
                filtered(s.heat_neighbors(), x, r),
                brute_force_neighbors(x, r),
                "conduction list after step {}",
                k + 1
            );
            split += usize::from(s.split_heat_list());
        }
    }
    println!("{} builds in {} steps", s.neighbor_builds, s.steps);
    assert!(split > 0, "the lists were never split");
}

/// While the list is rebuilt at every step, the water takes its pairs straight from the
/// grid, without the list's rows. That path gives the very pairs, in the same order, as
/// the rows: a run whose rows are built before each step (so the water reads them) moves
/// every particle bit for bit as the run without them does, through the fast start (no
/// skin, where the grid is used) and the slowing flow (with a skin). So do the frame
/// densities, which are taken from the grid as well when there are no rows.
#[test]
fn water_pairs_from_the_grid_equal_those_from_the_rows() {
    let (mut fast, mut rows) = (dam_break(), dam_break());
    let mut from_grid = 0;
    for k in 0..150 {
        fast.update_neighbors();
        from_grid += usize::from(!fast.neighbors.has_rows());
        rows.update_neighbors();
        rows.ensure_neighbor_rows();
        assert!(rows.neighbors.has_rows());
        let dt = fast.max_step();
        assert_eq!(dt.to_bits(), rows.max_step().to_bits(), "step {k}");
        fast.step(dt).unwrap();
        rows.step(dt).unwrap();
        let same = |a: &[DVec3], b: &[DVec3]| {
            a.iter()
                .zip(b)
                .all(|(a, b)| a.to_array().map(f64::to_bits) == b.to_array().map(f64::to_bits))
        };
        assert!(
            same(&fast.particles.position, &rows.particles.position)
                && same(&fast.particles.velocity, &rows.particles.velocity),
            "step {k}: the runs differ"
        );
        // Each step ends at its caller's target, so each computed the frame densities,
        // from the grid where the water did.
        let bits = |s: &Simulation| {
            s.particles
                .density
                .iter()
                .map(|d| d.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&fast), bits(&rows), "step {k}: the densities differ");
    }
    println!("{from_grid} of 150 steps took the water's pairs from the grid");
    assert!(
        from_grid > 50,
        "the grid path ran in only {from_grid} steps"
    );
}

/// A column collapsing from rest accelerates: a skin sized from its past mean speed would
/// be outrun within a few steps. The skin is sized from each particle's velocity and
/// acceleration since the build, so none is built while the column falls (without a body,
/// a list without a skin keeps only its grid: no rows next to the water's pairs). Sized
/// from the mean speed, or required to last only 4 steps, one was (both fail this test).
#[test]
fn accelerating_water_builds_no_skin_it_would_outrun() {
    let mut s = dam_break();
    let support = s.search_radius();
    let (mut builds, mut built_at, mut skinned) = (s.neighbor_builds, 0, Vec::new());
    for k in 1..=60 {
        let dt = s.max_step();
        s.step(dt).unwrap();
        s.update_neighbors();
        if s.neighbor_builds != builds {
            builds = s.neighbor_builds;
            built_at = k;
        }
        if s.list_radius() > support + 1e-12 {
            skinned.push((k, built_at));
        }
    }
    // Only the set-up list (the minimum skin, nothing moving yet) has one, for its first
    // few steps.
    assert!(
        skinned.iter().all(|&(_, at)| at == 0),
        "lists with a skin built while the column fell (step, built at): {skinned:?}"
    );
    assert!(
        skinned.len() < 8,
        "the set-up list lasted {} steps",
        skinned.len()
    );
}

/// Water at rest in a container: the list with a skin is built a few times, not at every
/// step, and stays exact.
#[test]
fn resting_water_rebuilds_its_list_rarely() {
    let mut s = sim(r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.06, 0.1, 0.06]
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.05, 0.06]
material = "water"
temperature = 293.15
"#);
    let r = s.search_radius();
    let before = s.neighbor_builds;
    for _ in 0..100 {
        let dt = s.max_step();
        s.step(dt).unwrap();
    }
    s.update_neighbors();
    s.ensure_neighbor_rows();
    let builds = s.neighbor_builds - before;
    println!("{builds} builds in 100 steps");
    assert!(builds < 50, "{builds} builds in 100 steps of resting water");
    let x = &s.particles.position;
    assert_eq!(filtered(&s.neighbors, x, r), brute_force_neighbors(x, r));
}

/// `rho_i = m_i W(0) + sum_{j != i, r_ij < 2d} m_j W(r_ij)` over all pairs.
fn brute_force_densities(x: &[DVec3], m: &[f64], w: CubicSpline) -> Vec<f64> {
    let h2 = w.support().powi(2);
    (0..x.len())
        .map(|i| {
            let mut s = m[i] * w.w(0.0);
            for j in 0..x.len() {
                let r2 = x[i].distance_squared(x[j]);
                if j != i && r2 < h2 {
                    s += m[j] * w.w(r2.sqrt());
                }
            }
            s
        })
        .collect()
}

#[test]
fn densities_equal_the_sum_over_all_pairs_at_the_start_of_the_frames_last_step() {
    let mut s = dam_break();
    let w = CubicSpline::new(2.0 * s.scene.file.simulation.particle_spacing);
    let check = |s: &Simulation, by_id: &HashMap<u32, f64>, what: &str| {
        let mut worst: f64 = 0.0;
        for (i, &id) in s.particles.id.iter().enumerate() {
            let want = by_id[&id];
            let got = s.particles.density[i];
            worst = worst.max(((got - want) / want).abs());
        }
        assert!(worst < 1e-12, "{what}: relative density error {worst:e}");
    };
    let x0 = s.particles.position.clone();
    let rho = brute_force_densities(&x0, &s.particles.mass, w);
    let by_id: HashMap<u32, f64> = s.particles.id.iter().copied().zip(rho).collect();
    check(&s, &by_id, "initial");
    for k in 0..40 {
        // Positions (by id) at the start of the step.
        let x = s.particles.position.clone();
        let rho = brute_force_densities(&x, &s.particles.mass, w);
        let by_id: HashMap<u32, f64> = s.particles.id.iter().copied().zip(rho).collect();
        // A step that ends at its target (as the last step of a frame does).
        let dt = s.max_step();
        s.step(dt).unwrap();
        if k % 8 == 7 {
            check(&s, &by_id, &format!("step {}", k + 1));
        }
    }
}

/// Ice in a tank of warm water, no exchange with the air: the enthalpy change of a heat
/// sub-step is the conduction power of the conservative formula, with its surface
/// correction, over all pairs.
#[test]
fn heat_powers_equal_the_formula_over_all_pairs() {
    let mut s = sim(r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
thermal_time_scale = 100.0
[air]
temperature = 293.15
heat_transfer_coefficient = 0.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
[[object]]
name = "water"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.05, 0.1]
material = "water"
temperature = 300.0
[[object]]
name = "ice"
shape = "box"
min = [0.03, 0.06, 0.03]
max = [0.07, 0.1, 0.07]
material = "ice"
temperature = 260.0
"#);
    for _ in 0..30 {
        let dt = s.max_step();
        s.step(dt).unwrap();
    }
    s.update_neighbors();
    s.update_heat_inputs();
    let d = s.scene.file.simulation.particle_spacing;
    let support = s.heat.params.support;
    let lap = ViscosityLaplacian::new(support);
    let gamma = lap.lattice_normalization(d);
    let p = s.particles.clone();
    let n = p.len();
    let k: Vec<f64> = (0..n)
        .map(|i| {
            s.heat
                .materials
                .properties(p.phase[i], p.snow_content[i] as f64)
                .conductivity
        })
        .collect();
    let h2 = support * support;
    // The surface corrections `Q_i` from the exact list, and the pair weight
    // `c_ij = e . (Q_i + Q_j) e / 2` clamped to [0, 10] (1 between full neighbourhoods).
    let exact = NeighborList::build(&p.position, support);
    let mut q_exact = Vec::new();
    surface_corrections_into(&mut q_exact, &p, &exact, &lap, gamma);
    let identity = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
    assert!(
        q_exact.iter().any(|q| *q != identity),
        "no surface particle"
    );
    let c = |i: usize, j: usize| {
        let (a, b) = (&q_exact[i], &q_exact[j]);
        if *a == identity && *b == identity {
            return 1.0;
        }
        let r = p.position[j] - p.position[i];
        let s: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + y).collect();
        let q = s[0] * r.x * r.x
            + s[1] * r.y * r.y
            + s[2] * r.z * r.z
            + 2.0 * (s[3] * r.x * r.y + s[4] * r.x * r.z + s[5] * r.y * r.z);
        (0.5 * q / r.length_squared()).clamp(0.0, 10.0)
    };
    let power: Vec<f64> = (0..n)
        .map(|i| {
            let mut sum = 0.0;
            for j in 0..n {
                let r2 = p.position[i].distance_squared(p.position[j]);
                if j != i && r2 < h2 {
                    sum += p.volume[i]
                        * p.volume[j]
                        * pair_conductivity(k[i], k[j])
                        * gamma
                        * lap.lap(r2.sqrt())
                        * c(i, j)
                        * (p.temperature[j] - p.temperature[i]);
                }
            }
            sum
        })
        .collect();
    // Exposed areas against the exact list.
    let exact = NeighborList::build(&p.position, support);
    let mut areas = Default::default();
    let around = thaw::thermal::exchange::Surroundings {
        ground: None,
        container: Some((glam::DVec3::ZERO, glam::DVec3::splat(0.1))),
    };
    let frames: Vec<glam::DMat3> = s.bodies.list().iter().map(|b| b.rotation()).collect();
    thaw::thermal::exchange::exposed_areas_into(&mut areas, &p.position, &exact, d, around, |i| {
        usize::try_from(p.body[i]).ok().map(|b| frames[b])
    });
    let areas: thaw::thermal::exchange::ExposedAreas = areas;
    assert_eq!(s.heat.exposed().air, areas.air);

    let dt = 1e-4;
    let mut q = p.clone();
    let nl = s.heat_neighbors().clone();
    s.heat.update_rates(&q, &nl);
    // The model's corrections, from its own list, are those of the exact list.
    let model = s.heat.surface_corrections();
    assert_eq!(model.len(), n);
    for (a, b) in model.iter().zip(&q_exact) {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{a:?} vs {b:?}");
        }
    }
    s.heat.substep(&mut q, &nl, dt);
    let sdt = s.heat.params.thermal_time_scale * dt;
    let scale = power.iter().map(|x| x.abs()).fold(0.0, f64::max);
    assert!(scale > 0.0, "no conduction at all");
    let mut worst: f64 = 0.0;
    let mut nonzero = 0;
    for (i, &want) in power.iter().enumerate() {
        if p.has(i, flags::FIXED_TEMPERATURE) {
            continue;
        }
        let got = (q.enthalpy[i] - p.enthalpy[i]) * p.mass[i] / sdt;
        worst = worst.max((got - want).abs() / scale);
        nonzero += usize::from(want.abs() > 1e-6 * scale);
    }
    println!("worst relative power error {worst:e}, {nonzero} particles conducting");
    assert!(nonzero > 100, "only {nonzero} particles conduct");
    assert!(
        worst < 1e-9,
        "power differs from the formula by {worst:e} of the largest"
    );
}

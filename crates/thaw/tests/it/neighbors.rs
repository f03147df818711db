//! Neighbour search against brute force (property tests over random clouds, lattices,
//! sparse clouds in hashed mode, duplicates), and the Morton reordering.

use glam::DVec3;
use proptest::prelude::*;
use thaw::materials::Phase;
use thaw::neighbors::{CellGrid, NeighborList, brute_force_neighbors, morton_order};
use thaw::particles::Particles;

/// Check the grid search against brute force, neighbour set by neighbour set.
fn check_against_brute_force(points: &[DVec3], radius: f64) -> Result<(), TestCaseError> {
    let nl = NeighborList::build(points, radius);
    let reference = brute_force_neighbors(points, radius);
    prop_assert_eq!(nl.len(), points.len());
    let mut total = 0;
    for (i, expected) in reference.iter().enumerate() {
        let mut got = nl.of(i).to_vec();
        got.sort_unstable();
        prop_assert_eq!(&got, expected, "particle {} at {}", i, points[i]);
        total += got.len();
    }
    prop_assert_eq!(nl.total(), total);
    Ok(())
}

fn vec3(extent: f64) -> impl Strategy<Value = DVec3> {
    (0.0..extent, 0.0..extent, 0.0..extent).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

/// A cloud: `n` points in a box of edge `extent` about an offset (negative coordinates
/// too), and a radius relative to the extent.
fn cloud() -> impl Strategy<Value = (Vec<DVec3>, f64)> {
    (0usize..300, 1e-3f64..10.0, 0.01f64..0.6, -5.0f64..5.0).prop_flat_map(
        |(n, extent, r, offset)| {
            (
                proptest::collection::vec(vec3(extent), n).prop_map(move |v| {
                    v.into_iter()
                        .map(|p| p + DVec3::splat(offset * extent))
                        .collect::<Vec<_>>()
                }),
                Just(r * extent),
            )
        },
    )
}

/// Check a list with an inner radius against brute force: every row holds the pairs
/// within `radius`, those within `inner` first.
fn check_split_rows(points: &[DVec3], radius: f64, inner: f64) -> Result<(), TestCaseError> {
    let mut nl = NeighborList::default();
    nl.rebuild_split(points, radius, inner);
    let all = brute_force_neighbors(points, radius);
    let near = brute_force_neighbors(points, inner);
    for i in 0..points.len() {
        let mut got = nl.of(i).to_vec();
        got.sort_unstable();
        prop_assert_eq!(&got, &all[i], "particle {} at {}", i, points[i]);
        let mut got = nl.within(i).to_vec();
        got.sort_unstable();
        prop_assert_eq!(&got, &near[i], "inner, particle {} at {}", i, points[i]);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Rows split at an inner radius, on random clouds and on lattices whose distances
    /// land exactly on both radii.
    #[test]
    fn split_rows_match_brute_force(
        (points, radius) in cloud(),
        frac in 0.3f64..1.0,
        n in 1usize..7,
        d in prop::sample::select(vec![0.01, 0.1, 1.0]),
    ) {
        check_split_rows(&points, radius, frac * radius)?;
        let lattice: Vec<DVec3> = (0..n * n * n)
            .map(|k| DVec3::new((k % n) as f64, ((k / n) % n) as f64, (k / (n * n)) as f64) * d)
            .collect();
        check_split_rows(&lattice, 2.0 * d, d)?;
        check_split_rows(&lattice, 3.0 * d, 2.0f64.sqrt() * d)?;
    }

    /// Far from the origin and over a wide extent, where single precision is coarsest
    /// relative to the radius.
    #[test]
    fn far_and_wide_clouds_match_brute_force(
        (points, radius) in cloud(),
        far in prop::sample::select(vec![1e3, -1e4, 1e5]),
    ) {
        let mut moved: Vec<DVec3> = points.iter().map(|p| *p + DVec3::splat(far)).collect();
        // One point far away makes the grid's extent huge next to the radius.
        if let Some(p) = moved.first().copied() {
            moved.push(p + DVec3::new(1e3 * radius.max(1e-3), 0.0, 0.0));
        }
        check_against_brute_force(&moved, radius)?;
    }

    #[test]
    fn random_clouds_match_brute_force((points, radius) in cloud()) {
        check_against_brute_force(&points, radius)?;
    }

    /// Voxel-centre lattices, with radii that land exactly on lattice distances (the
    /// search is strict: `|x_i - x_j| < r`) and in between.
    #[test]
    fn lattices_match_brute_force(
        nx in 1usize..9, ny in 1usize..9, nz in 1usize..9,
        d in prop::sample::select(vec![0.005, 0.01, 0.1, 1.0]),
        k in prop::sample::select(vec![0.5, 1.0, std::f64::consts::SQRT_2, 1.5, 2.0, 2.5, 3.0]),
        shift in -3i64..3,
    ) {
        let mut points = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                for l in 0..nz {
                    let c = [i as i64 + shift, j as i64, l as i64 - shift];
                    points.push(DVec3::new(
                        (c[0] as f64 + 0.5) * d,
                        (c[1] as f64 + 0.5) * d,
                        (c[2] as f64 + 0.5) * d,
                    ));
                }
            }
        }
        check_against_brute_force(&points, k * d)?;
    }

    /// Small clusters scattered over a huge box: the grid switches to hashed buckets,
    /// where unrelated far-away cells can share a bucket.
    #[test]
    fn sparse_clouds_use_hashing_and_match_brute_force(
        centres in proptest::collection::vec(vec3(1.0e4), 1..40),
        offsets in proptest::collection::vec(vec3(3.0), 1..8),
        radius in 0.5f64..2.0,
    ) {
        let points: Vec<DVec3> = centres
            .iter()
            .flat_map(|c| offsets.iter().map(move |o| *c + *o))
            .collect();
        if centres.len() > 1 {
            prop_assert!(CellGrid::build(&points, radius).is_hashed());
        }
        check_against_brute_force(&points, radius)?;
    }

    /// Points repeated several times (distance zero: neighbours of each other).
    #[test]
    fn duplicate_points_match_brute_force(
        base in proptest::collection::vec(vec3(1.0), 1..60),
        repeat in proptest::collection::vec(0usize..60, 0..120),
        radius in 0.05f64..0.5,
    ) {
        let mut points = base.clone();
        points.extend(repeat.iter().map(|&i| base[i % base.len()]));
        check_against_brute_force(&points, radius)?;
    }

    #[test]
    fn morton_order_is_a_permutation((points, radius) in cloud()) {
        let order = morton_order(&points, radius);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        prop_assert_eq!(sorted, (0..points.len() as u32).collect::<Vec<_>>());
        // Deterministic.
        prop_assert_eq!(morton_order(&points, radius), order);
    }
}

#[test]
fn dense_grid_is_used_for_compact_clouds() {
    let points: Vec<DVec3> = (0..1000)
        .map(|i| DVec3::new((i % 10) as f64, (i / 10 % 10) as f64, (i / 100) as f64) * 0.01)
        .collect();
    assert!(!CellGrid::build(&points, 0.02).is_hashed());
    let nl = NeighborList::build(&points, 0.0101);
    // Interior points of a simple cubic lattice have 6 neighbours at one spacing.
    let interior = (0..points.len())
        .filter(|&i| {
            let p = points[i] / 0.01;
            [p.x, p.y, p.z]
                .iter()
                .all(|&c| c.round() > 0.0 && c.round() < 9.0)
        })
        .collect::<Vec<_>>();
    assert_eq!(interior.len(), 512);
    assert!(interior.iter().all(|&i| nl.of(i).len() == 6));
    assert!(NeighborList::build(&[], 1.0).is_empty());
}

#[test]
fn morton_order_groups_nearby_points() {
    // A 16^3 lattice in random-ish order: after sorting, consecutive points are close on
    // average (a Z-curve step is mostly one cell).
    let mut points: Vec<DVec3> = (0..4096u32)
        .map(|i| DVec3::new((i % 16) as f64, (i / 16 % 16) as f64, (i / 256) as f64))
        .collect();
    points.sort_by_key(|p| ((p.x * 7.0 + p.y * 13.0 + p.z * 5.0) as u64 * 2_654_435_761) % 4096);
    let order = morton_order(&points, 1.0);
    let mean_step = |idx: &[usize]| {
        idx.windows(2)
            .map(|w| points[w[0]].distance(points[w[1]]))
            .sum::<f64>()
            / (idx.len() - 1) as f64
    };
    let before = mean_step(&(0..points.len()).collect::<Vec<_>>());
    let after = mean_step(&order.iter().map(|&i| i as usize).collect::<Vec<_>>());
    println!("mean step between consecutive points: {before:.2} before, {after:.2} after");
    assert!(after < 3.0 && after < before / 3.0);
}

#[test]
fn permute_keeps_each_particles_attributes_together() {
    let n = 500;
    let mut p = Particles::default();
    let phases = [Phase::Ice, Phase::Snow, Phase::Water, Phase::Rigid];
    for k in 0..n {
        let f = k as f64;
        // Positions in a scrambled order so that the Morton sort really moves things.
        let s = (k * 7919) % n;
        p.position
            .push(DVec3::new((s % 8) as f64, (s / 8 % 8) as f64, (s / 64) as f64) * 0.01);
        p.velocity.push(DVec3::new(f, -f, 2.0 * f));
        p.mass.push(1.0 + f);
        p.volume.push(2.0 + f);
        p.density.push(3.0 + f);
        p.enthalpy.push(4.0 + f);
        p.temperature.push(5.0 + f);
        p.beta.push(f / n as f64);
        p.phase.push(phases[k % 4]);
        p.snow_content.push(k as f32 * 0.5);
        p.body.push(k as i32 - 7);
        p.object.push(k as u32 * 3);
        p.flags.push((k % 4) as u8);
        p.id.push(k as u32);
        p.warm_density.push(6.0 + f);
        p.warm_divergence.push(7.0 + f);
        p.rest_excess.push(0.5 * f);
    }
    let original = p.clone();
    let order = morton_order(&p.position, 0.01);
    assert_ne!(
        order,
        (0..n as u32).collect::<Vec<_>>(),
        "the order must move particles"
    );
    p.permute(&order);
    assert_eq!(p.len(), n);
    let mut seen = vec![false; n];
    for (i, &from) in order.iter().enumerate() {
        let k = p.id[i] as usize;
        assert!(!seen[k], "id {k} twice");
        seen[k] = true;
        assert_eq!(k, from as usize);
        let o = &original;
        assert_eq!(p.position[i], o.position[k]);
        assert_eq!(p.velocity[i], o.velocity[k]);
        assert_eq!(p.mass[i], o.mass[k]);
        assert_eq!(p.volume[i], o.volume[k]);
        assert_eq!(p.density[i], o.density[k]);
        assert_eq!(p.enthalpy[i], o.enthalpy[k]);
        assert_eq!(p.temperature[i], o.temperature[k]);
        assert_eq!(p.beta[i], o.beta[k]);
        assert_eq!(p.phase[i], o.phase[k]);
        assert_eq!(p.snow_content[i], o.snow_content[k]);
        assert_eq!(p.body[i], o.body[k]);
        assert_eq!(p.object[i], o.object[k]);
        assert_eq!(p.flags[i], o.flags[k]);
        assert_eq!(p.warm_density[i], o.warm_density[k]);
        assert_eq!(p.warm_divergence[i], o.warm_divergence[k]);
        assert_eq!(p.rest_excess[i], o.rest_excess[k]);
    }
    // Sorted along the curve: Morton codes of consecutive particles never decrease.
    let again = morton_order(&p.position, 0.01);
    assert_eq!(again, (0..n as u32).collect::<Vec<_>>());
}

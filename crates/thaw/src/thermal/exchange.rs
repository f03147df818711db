//! Heat exchange with the air and the ground by Newton's law of cooling (SPEC §3.3):
//! `Q_air = h (T_air - T_i) dA_air dt`, `Q_ground = h_g (T_ground - T_i) dA_ground dt`.
//!
//! Exposed area: a voxel has six faces, `A = 6 d^2`. `n` counts the particles within the
//! contact radius (between `d` and `sqrt(2) d`, so that on the initial lattice only the six
//! face neighbours count); `dA = (6 - n)/6 A`, clamped to zero. A particle whose lower face
//! lies on the ground has one face, `A/6`, touching the ground instead of the air.

use crate::neighbors::NeighborList;
use glam::DVec3;
use rayon::prelude::*;

/// Contact radius for face neighbours, in particle spacings: between 1 and sqrt 2.
pub const CONTACT_RADIUS: f64 = 1.2;

/// A particle is on the ground when its lower face is within this many spacings of it.
pub const GROUND_CONTACT_TOLERANCE: f64 = 0.25;

/// Faces of each particle exposed to air and touching the ground, as areas, m^2.
#[derive(Clone, Debug, Default)]
pub struct ExposedAreas {
    pub air: Vec<f64>,
    pub ground: Vec<f64>,
}

/// Count face neighbours and derive exposed areas for every particle.
/// `ground` is the plane height if the scene has one.
pub fn exposed_areas(
    positions: &[DVec3],
    neighbors: &NeighborList,
    spacing: f64,
    ground: Option<f64>,
) -> ExposedAreas {
    let mut a = ExposedAreas::default();
    exposed_areas_into(&mut a, positions, neighbors, spacing, ground);
    a
}

/// [`exposed_areas`] into `out`, reusing its buffers.
pub fn exposed_areas_into(
    out: &mut ExposedAreas,
    positions: &[DVec3],
    neighbors: &NeighborList,
    spacing: f64,
    ground: Option<f64>,
) {
    let face = spacing * spacing;
    let rc2 = (CONTACT_RADIUS * spacing).powi(2);
    out.air.resize(positions.len(), 0.0);
    out.ground.resize(positions.len(), 0.0);
    out.air
        .par_iter_mut()
        .zip(out.ground.par_iter_mut())
        .enumerate()
        .for_each(|(i, (air, gr))| {
            let p = positions[i];
            // The contact radius is inside the list's inner radius unless that is shorter.
            let row = if neighbors.inner_radius * neighbors.inner_radius >= rc2 {
                neighbors.within(i)
            } else {
                neighbors.of(i)
            };
            let n = row
                .iter()
                .filter(|&&j| positions[j as usize].distance_squared(p) < rc2)
                .count();
            let on_ground = ground
                .is_some_and(|g| p.y - 0.5 * spacing <= g + GROUND_CONTACT_TOLERANCE * spacing);
            let covered = n.min(6) + usize::from(on_ground);
            let air_faces = 6usize.saturating_sub(covered);
            *air = air_faces as f64 * face;
            *gr = if on_ground { face } else { 0.0 };
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count_faces(cells: &[[i64; 3]]) -> (usize, usize) {
        // Brute force: faces not shared with another cell; bottom faces at y = 0 touch ground.
        let set: std::collections::HashSet<_> = cells.iter().copied().collect();
        let mut air = 0;
        let mut ground = 0;
        for c in cells {
            for (axis, s) in [(0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)] {
                let mut n = *c;
                n[axis] += s;
                if !set.contains(&n) {
                    if axis == 1 && s == -1 && c[1] == 0 {
                        ground += 1;
                    } else {
                        air += 1;
                    }
                }
            }
        }
        (air, ground)
    }

    fn check(cells: Vec<[i64; 3]>) {
        let d = 0.01;
        let pos: Vec<DVec3> = cells
            .iter()
            .map(|c| DVec3::new(c[0] as f64 + 0.5, c[1] as f64 + 0.5, c[2] as f64 + 0.5) * d)
            .collect();
        let nl = NeighborList::build(&pos, 3.0 * d);
        let a = exposed_areas(&pos, &nl, d, Some(0.0));
        let (air, ground) = count_faces(&cells);
        let sum_air: f64 = a.air.iter().sum();
        let sum_ground: f64 = a.ground.iter().sum();
        assert!(
            (sum_air / (d * d) - air as f64).abs() < 1e-9,
            "{sum_air} vs {air}"
        );
        assert!((sum_ground / (d * d) - ground as f64).abs() < 1e-9);
    }

    #[test]
    fn cube_on_ground_exposes_its_faces() {
        let mut cells = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    cells.push([i, j, k]);
                }
            }
        }
        // 5 faces of 16 in air, 16 on the ground.
        assert_eq!(count_faces(&cells), (80, 16));
        check(cells);
    }

    #[test]
    fn l_shape_exposes_its_faces() {
        let mut cells = Vec::new();
        for i in 0..5 {
            for j in 0..3 {
                for k in 0..2 {
                    if i < 2 || j < 1 {
                        cells.push([i, j, k]);
                    }
                }
            }
        }
        check(cells);
    }
}

//! Heat exchange with the air and the ground by Newton's law of cooling (SPEC §3.3):
//! `Q_air = h (T_air - T_i) dA_air dt`, `Q_ground = h_g (T_ground - T_i) dA_ground dt`.
//!
//! Exposed area: a voxel has six faces, `A = 6 d^2`, in the particle's own frame (its
//! body's, so a rotated lattice stays exact; the world's for water and other loose
//! particles). A face is covered when a particle lies in front of it, within the contact
//! radius [`CONTACT_RADIUS`] and [`FACE_CONE_DEGREES`] of its normal; else it is covered in
//! part by the particles beside it within [`PARTIAL_RADIUS`]: by `cos theta / cos 40°` of
//! the one nearest the normal, `theta` its angle from it (a particle beside a face, raised
//! above it, shades it in part). On the lattice exactly the six face neighbours cover faces
//! (an edge neighbour lies 45° off both faces' normals, a corner neighbour beyond the
//! radius, and within the partial radius only face neighbours lie, at 0° or 90°); in a
//! liquid, whose nearest neighbours lie 0.7 d to 1.05 d away in no lattice's directions,
//! the cone finds the particle in front of a face where a count within a shorter radius
//! would not, and the partial cover keeps a rough surface from counting as more than its
//! area (the top of a pond freezing over: 1.05 to 1.10 of its area; by the cone alone
//! 1.23 to 1.27, and summing the partial covers 0.84 to 0.93). `n` sums the cover of the
//! six faces; `dA = (6 - n)/6 A`. A particle whose lower face
//! lies on the ground has one face, `A/6`, touching the ground instead of the air. A
//! particle inside the container touches its floor and each wall whose inner plane its
//! face lies on (a corner particle three of them): those faces touch the container, not
//! the air, and exchange heat only with a container given a temperature (issue 28).

use crate::neighbors::NeighborList;
use glam::{DMat3, DVec3};
use rayon::prelude::*;

/// Contact radius for face neighbours, in particle spacings: below `sqrt 3` (a lattice
/// corner neighbour).
pub const CONTACT_RADIUS: f64 = 1.7;

/// Half-angle of the cone in front of a face in which a neighbour covers it, degrees:
/// below 45° (a lattice edge neighbour).
pub const FACE_CONE_DEGREES: f64 = 40.0;

/// Radius within which neighbours cover a face in part, in particle spacings: below
/// `sqrt 2` (a lattice edge neighbour).
pub const PARTIAL_RADIUS: f64 = 1.3;

/// A particle is on the ground when its lower face is within this many spacings of it.
pub const GROUND_CONTACT_TOLERANCE: f64 = 0.25;

/// Faces of each particle exposed to air, touching the ground and touching the
/// container's walls and floor, as areas, m^2.
#[derive(Clone, Debug, Default)]
pub struct ExposedAreas {
    pub air: Vec<f64>,
    pub ground: Vec<f64>,
    pub container: Vec<f64>,
}

/// What bounds the particles: the ground plane's height (m) and the container's corners
/// (m), each if the scene has one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Surroundings {
    pub ground: Option<f64>,
    pub container: Option<(DVec3, DVec3)>,
}

/// Count covered faces and derive exposed areas for every particle, each in the world's
/// frame.
pub fn exposed_areas(
    positions: &[DVec3],
    neighbors: &NeighborList,
    spacing: f64,
    around: Surroundings,
) -> ExposedAreas {
    let mut a = ExposedAreas::default();
    exposed_areas_into(&mut a, positions, neighbors, spacing, around, |_| None);
    a
}

/// Cover of the six faces (`+x, -x, +y, -y, +z, -z`) by neighbours at offsets `rows` (in
/// the particle's frame), each 0 to 1: see the module's doc. `rc2` and `rp2` are the
/// squared contact and partial radii, `cos` the cone's cosine.
#[inline]
fn face_cover(rows: impl Iterator<Item = DVec3>, rc2: f64, rp2: f64, cos: f64) -> f64 {
    let mut full = [false; 6];
    let mut part = [0.0f64; 6];
    for r in rows {
        let r2 = r.length_squared();
        if r2 >= rc2 || r2 == 0.0 {
            continue;
        }
        let len = r2.sqrt();
        for (k, c) in [r.x, r.y, r.z].into_iter().enumerate() {
            // The face this component points to, and its cosine with that face's normal.
            let face = 2 * k + usize::from(c < 0.0);
            let cos_theta = c.abs() / len;
            if cos_theta > cos {
                full[face] = true;
            } else if r2 < rp2 {
                part[face] = f64::max(part[face], cos_theta / cos);
            }
        }
    }
    full.iter()
        .zip(&part)
        .map(|(&f, &p)| if f { 1.0 } else { p })
        .sum()
}

/// True when a particle at `p` (spacing `spacing`, m) has its lower face on the ground
/// plane at height `g`: within [`GROUND_CONTACT_TOLERANCE`] spacings of it.
#[inline]
pub fn on_ground(p: DVec3, spacing: f64, g: f64) -> bool {
    p.y - 0.5 * spacing <= g + GROUND_CONTACT_TOLERANCE * spacing
}

/// True when `p` lies over the container's floor (within its footprint, not below it).
#[inline]
fn over_floor(p: DVec3, lo: DVec3, hi: DVec3) -> bool {
    p.x >= lo.x && p.x <= hi.x && p.z >= lo.z && p.z <= hi.z && p.y >= lo.y
}

/// Faces of a particle at `p` that lie on the container's floor and walls (0 to 5): within
/// [`GROUND_CONTACT_TOLERANCE`] spacings of an inner plane, inside the box and below its
/// rim.
pub fn container_faces(p: DVec3, spacing: f64, lo: DVec3, hi: DVec3) -> usize {
    let h = 0.5 * spacing;
    let tol = GROUND_CONTACT_TOLERANCE * spacing;
    if !over_floor(p, lo, hi) || p.y > hi.y {
        return 0;
    }
    let touches = [
        p.y - h <= lo.y + tol,
        p.x - h <= lo.x + tol,
        p.x + h >= hi.x - tol,
        p.z - h <= lo.z + tol,
        p.z + h >= hi.z - tol,
    ];
    touches.iter().filter(|&&t| t).count()
}

/// [`exposed_areas`] into `out`, reusing its buffers, with each particle's faces in the
/// frame `frame(i)` gives (a rotation from its frame to the world; `None`: the world's).
pub fn exposed_areas_into(
    out: &mut ExposedAreas,
    positions: &[DVec3],
    neighbors: &NeighborList,
    spacing: f64,
    around: Surroundings,
    frame: impl Fn(usize) -> Option<DMat3> + Sync,
) {
    let face = spacing * spacing;
    let rc2 = (CONTACT_RADIUS * spacing).powi(2);
    let cos = FACE_CONE_DEGREES.to_radians().cos();
    let rp2 = (PARTIAL_RADIUS * spacing).powi(2);
    out.air.resize(positions.len(), 0.0);
    out.ground.resize(positions.len(), 0.0);
    out.container.resize(positions.len(), 0.0);
    out.air
        .par_iter_mut()
        .zip(out.ground.par_iter_mut())
        .zip(out.container.par_iter_mut())
        .enumerate()
        .for_each(|(i, ((air, gr), wall))| {
            let p = positions[i];
            // The contact radius is inside the list's inner radius unless that is shorter.
            let row = if neighbors.inner_radius * neighbors.inner_radius >= rc2 {
                neighbors.within(i)
            } else {
                neighbors.of(i)
            };
            let to_frame = frame(i).map(|r| r.transpose());
            let offsets = row.iter().map(|&j| {
                let r = positions[j as usize] - p;
                to_frame.map_or(r, |t| t * r)
            });
            let n = face_cover(offsets, rc2, rp2, cos);
            let walls = around
                .container
                .map_or(0, |(lo, hi)| container_faces(p, spacing, lo, hi));
            // The container's floor covers the ground beneath it.
            let on_floor = around
                .container
                .is_some_and(|(lo, hi)| over_floor(p, lo, hi));
            let on_ground = !on_floor && around.ground.is_some_and(|g| on_ground(p, spacing, g));
            let covered = n + f64::from(u8::from(on_ground)) + walls as f64;
            *air = (6.0 - covered).max(0.0) * face;
            *gr = if on_ground { face } else { 0.0 };
            *wall = walls as f64 * face;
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
        let around = Surroundings {
            ground: Some(0.0),
            container: None,
        };
        let a = exposed_areas(&pos, &nl, d, around);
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

    /// A box of water filling a container's corner: its faces on the floor and the two
    /// walls touch the container, the rest of the top and the open sides the air, and none
    /// the ground beneath the floor.
    #[test]
    fn faces_on_the_container_touch_it_not_the_air() {
        let d = 0.01;
        let (nx, ny, nz) = (4, 3, 5);
        let mut pos = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                for k in 0..nz {
                    pos.push(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * d);
                }
            }
        }
        let nl = NeighborList::build(&pos, 3.0 * d);
        let around = Surroundings {
            ground: Some(0.0),
            container: Some((DVec3::ZERO, DVec3::new(0.1, 0.2, nz as f64 * d))),
        };
        let a = exposed_areas(&pos, &nl, d, around);
        let faces = |v: &[f64]| v.iter().sum::<f64>() / (d * d);
        // Floor nx nz, wall x = 0: ny nz, walls z = 0 and z = max: 2 nx ny.
        let walls = (nx * nz + ny * nz + 2 * nx * ny) as f64;
        // Top nx nz and the open side x = 4 d: ny nz.
        let open = (nx * nz + ny * nz) as f64;
        assert!(
            (faces(&a.container) - walls).abs() < 1e-9,
            "{}",
            faces(&a.container)
        );
        assert!((faces(&a.air) - open).abs() < 1e-9, "{}", faces(&a.air));
        assert_eq!(faces(&a.ground), 0.0);
    }
}

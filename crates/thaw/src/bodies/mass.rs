//! Mass properties of a rigid body made of voxel particles: mass, centre of mass and the
//! inertia tensor about it.
//!
//! Each particle is a uniform cube of edge `d` and mass `m` centred on its place, so
//! the body's inertia tensor is the point-mass sum plus the cubes' own inertia (parallel
//! axis theorem, e.g. Goldstein, Classical Mechanics, 3rd ed. 2002, eq. 5.6 and §5.3):
//! `I = sum_i m_i [(r_i . r_i) E - r_i r_i^T] + sum_i m_i d^2 / 6 E`, `r_i = x_i - c`.

use glam::{DMat3, DVec3};

/// Mass, centre of mass and inertia tensor of a set of particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassProperties {
    /// Total mass, kg.
    pub mass: f64,
    /// Centre of mass, m (in the frame the points were given in).
    pub center: DVec3,
    /// Inertia tensor about the centre of mass, kg m^2 (same frame).
    pub inertia: DMat3,
}

/// The inertia tensor `m [(r . r) E - r r^T]` of a point mass `m` at `r`, kg m^2.
pub fn point_inertia(m: f64, r: DVec3) -> DMat3 {
    let rr = r.dot(r);
    DMat3::from_cols(
        DVec3::new(rr - r.x * r.x, -r.y * r.x, -r.z * r.x),
        DVec3::new(-r.x * r.y, rr - r.y * r.y, -r.z * r.y),
        DVec3::new(-r.x * r.z, -r.y * r.z, rr - r.z * r.z),
    ) * m
}

/// Mass properties of particles given as `(mass in kg, position in m)`, each a uniform cube
/// of edge `spacing` (m). Two passes (centre first, then the second moments about it), in
/// the order given, so the result is deterministic and free of the cancellation of the
/// one-pass formula far from the origin. `None` for no mass.
pub fn mass_properties(
    points: impl Iterator<Item = (f64, DVec3)> + Clone,
    spacing: f64,
) -> Option<MassProperties> {
    let mut mass = 0.0;
    let mut first = DVec3::ZERO;
    for (m, x) in points.clone() {
        mass += m;
        first += m * x;
    }
    if mass <= 0.0 || !mass.is_finite() {
        return None;
    }
    let center = first / mass;
    let mut inertia = DMat3::ZERO;
    for (m, x) in points {
        inertia += point_inertia(m, x - center);
    }
    inertia += DMat3::IDENTITY * (mass * spacing * spacing / 6.0);
    Some(MassProperties {
        mass,
        center,
        inertia,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lattice_box_has_the_inertia_of_a_solid_box() {
        // 4 x 2 x 3 cubes of edge 1 and mass 1: a solid 4 x 2 x 3 box of mass 24, whose
        // inertia about x is M (b^2 + c^2) / 12.
        let mut pts = Vec::new();
        for i in 0..4 {
            for j in 0..2 {
                for k in 0..3 {
                    pts.push((
                        1.0,
                        DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5),
                    ));
                }
            }
        }
        let mp = mass_properties(pts.iter().copied(), 1.0).unwrap();
        assert_eq!(mp.mass, 24.0);
        assert!((mp.center - DVec3::new(2.0, 1.0, 1.5)).length() < 1e-12);
        let expect = [
            24.0 * (4.0 + 9.0) / 12.0,
            24.0 * (16.0 + 9.0) / 12.0,
            24.0 * (16.0 + 4.0) / 12.0,
        ];
        for (k, e) in expect.iter().enumerate() {
            assert!(
                (mp.inertia.col(k)[k] - e).abs() < 1e-9,
                "{k}: {:?}",
                mp.inertia
            );
        }
        assert!(mp.inertia.col(0)[1].abs() < 1e-12);
    }
}

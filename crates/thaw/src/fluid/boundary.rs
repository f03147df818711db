//! Static boundary particles of the water: the ground plane and the container walls,
//! sampled on the voxel lattice of the scene (centres at `(k + 1/2) d`), `WALL_LAYERS`
//! layers deep, just outside the fluid domain.
//!
//! Boundary volumes. Akinci et al. (2012, eq. 4) give each boundary particle the volume
//! `V_b = 1 / sum_k W(x_b - x_k)` over the boundary particles around it, which is right
//! for a single layer of particles sampling a *surface*. thaw's walls and solids are
//! sampled *volumetrically* on the same lattice as the water (several layers, spacing
//! `d`), and there the Akinci volume of an interior particle is `d^3` exactly up to the
//! kernel's lattice sum (1.0000 for the cubic spline at support `2 d`), while a
//! surface-layer particle gets more (its outer neighbours are missing), which pushes the
//! water away by a fraction of a spacing. With `V_b = d^3` the water sees a wall or a solid
//! exactly as it would see water on the lattice: the fluid–solid interface lies on the
//! solid's surface, half a spacing outside its outer particle centres, and a floating body
//! displaces its own volume ([`boundary_volume`]).

use crate::geometry::Aabb;
use glam::DVec3;

/// Layers of wall particles: enough to fill a kernel support of `2 d`.
pub const WALL_LAYERS: i64 = 2;

/// The volume every boundary particle (wall or solid) has for the water, m^3: `d^3`.
pub fn boundary_volume(spacing: f64) -> f64 {
    spacing * spacing * spacing
}

/// Static wall particles of the ground and the container.
#[derive(Clone, Debug, Default)]
pub struct Walls {
    /// Positions, m.
    pub position: Vec<DVec3>,
}

impl Walls {
    /// Sample the ground plane `y = ground` over `extent` (x and z), and the container's
    /// floor and four side walls (an open-top box), `WALL_LAYERS` layers outside the fluid
    /// side, at spacing `d`. Where the container stands on the ground its floor replaces
    /// the ground's particles.
    pub fn sample(ground: Option<f64>, container: Option<Aabb>, extent: Aabb, d: f64) -> Walls {
        let mut pos = Vec::new();
        let cells = |lo: f64, hi: f64| {
            let a = (lo / d).floor() as i64;
            let b = (hi / d).ceil() as i64;
            (a..b).map(move |k| (k as f64 + 0.5) * d)
        };
        let m = WALL_LAYERS as f64 * d;
        if let Some(c) = container {
            let (lo, hi) = (c.min - DVec3::splat(m), c.max + DVec3::new(m, 0.0, m));
            for x in cells(lo.x, hi.x) {
                for y in cells(lo.y, hi.y) {
                    for z in cells(lo.z, hi.z) {
                        let inside =
                            x > c.min.x && x < c.max.x && y > c.min.y && z > c.min.z && z < c.max.z;
                        if !inside {
                            pos.push(DVec3::new(x, y, z));
                        }
                    }
                }
            }
        }
        if let Some(g) = ground {
            // Ground layers sit on the lattice below the plane: the plane is a voxel face
            // when `g` is a multiple of `d` (as in the built-in scenes); otherwise its
            // layers are offset so their top face is the plane.
            for x in cells(extent.min.x, extent.max.x) {
                for z in cells(extent.min.z, extent.max.z) {
                    if let Some(c) = container {
                        let under = x > c.min.x - m
                            && x < c.max.x + m
                            && z > c.min.z - m
                            && z < c.max.z + m;
                        if under && c.min.y <= g + 1e-9 * d {
                            continue;
                        }
                    }
                    for k in 0..WALL_LAYERS {
                        pos.push(DVec3::new(x, g - (k as f64 + 0.5) * d, z));
                    }
                }
            }
        }
        Walls { position: pos }
    }
}

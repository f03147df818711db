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

/// Largest search radius of [`Walls::for_each_near`], in spacings (the water's kernel
/// support is 2).
const MAX_REACH: i64 = 3;

/// The volume every boundary particle (wall or solid) has for the water, m^3: `d^3`.
pub fn boundary_volume(spacing: f64) -> f64 {
    spacing * spacing * spacing
}

/// The static wall particles of the ground and the container, never stored: they are the
/// lattice points (centres `(k + 1/2) d`) in `WALL_LAYERS`-deep bands just outside the
/// water's side of the ground plane and of the container's floor and four side walls (an
/// open-top box), enumerated around each water particle when it is near one. The ground is
/// infinite this way and costs no memory, however large the scene.
#[derive(Clone, Copy, Debug, Default)]
pub struct Walls {
    ground: Option<f64>,
    container: Option<Aabb>,
    spacing: f64,
}

impl Walls {
    /// The walls of a scene's ground plane `y = ground` and container, at spacing `d`.
    /// Where the container stands on the ground its floor replaces the ground.
    pub fn new(ground: Option<f64>, container: Option<Aabb>, d: f64) -> Walls {
        Walls {
            ground,
            container,
            spacing: d,
        }
    }

    /// True when there are no walls.
    pub fn is_empty(&self) -> bool {
        self.ground.is_none() && self.container.is_none()
    }

    /// Whether the lattice point `p` is a container wall particle.
    pub fn is_wall(&self, p: DVec3) -> bool {
        let d = self.spacing;
        let m = WALL_LAYERS as f64 * d;
        if let Some(c) = self.container {
            let band = p.x > c.min.x - m
                && p.x < c.max.x + m
                && p.z > c.min.z - m
                && p.z < c.max.z + m
                && p.y > c.min.y - m
                && p.y < c.max.y;
            let inside =
                p.x > c.min.x && p.x < c.max.x && p.y > c.min.y && p.z > c.min.z && p.z < c.max.z;
            if band {
                return !inside;
            }
        }
        false
    }

    /// Call `f` with the offset `x - x_b` of every wall particle `b` within `radius` of `x`.
    pub fn for_each_near(&self, x: DVec3, radius: f64, mut f: impl FnMut(DVec3)) {
        let d = self.spacing;
        let r2 = radius * radius;
        let reach = (radius / d).ceil() as i64;
        assert!(
            reach <= MAX_REACH,
            "wall search radius {radius} m beyond {MAX_REACH} spacings"
        );
        let wall = WALL_LAYERS as f64 * d;
        if let Some(c) = self.container {
            let m = WALL_LAYERS as f64 * d + radius;
            let near_box = x.x > c.min.x - m
                && x.x < c.max.x + m
                && x.z > c.min.z - m
                && x.z < c.max.z + m
                && x.y > c.min.y - m
                && x.y < c.max.y + radius;
            // Far from every wall of the box: nothing to do.
            let inner = x.x > c.min.x + radius
                && x.x < c.max.x - radius
                && x.z > c.min.z + radius
                && x.z < c.max.z - radius
                && x.y > c.min.y + radius;
            if near_box && !inner {
                // `is_wall` is a test per axis (inside the band and not inside the box), so
                // the 5^3 lattice points around `x` are tested from per-axis tables.
                let k = (x / d).floor();
                let span = (2 * reach + 1) as usize;
                let mut off = [[0.0; 2 * MAX_REACH as usize + 1]; 3];
                let mut band = [[false; 2 * MAX_REACH as usize + 1]; 3];
                let mut inside = [[false; 2 * MAX_REACH as usize + 1]; 3];
                for a in 0..3 {
                    for (t, o) in (-reach..=reach).enumerate() {
                        let q = (k[a] + o as f64 + 0.5) * d;
                        off[a][t] = x[a] - q;
                        let top = if a == 1 { c.max[a] } else { c.max[a] + wall };
                        band[a][t] = q > c.min[a] - wall && q < top;
                        inside[a][t] = q > c.min[a] && (a == 1 || q < c.max[a]);
                    }
                }
                for i in 0..span {
                    if !band[0][i] {
                        continue;
                    }
                    for j in 0..span {
                        let rxy = off[0][i] * off[0][i] + off[1][j] * off[1][j];
                        if !band[1][j] || rxy >= r2 {
                            continue;
                        }
                        let in_xy = inside[0][i] && inside[1][j];
                        for l in 0..span {
                            let r = DVec3::new(off[0][i], off[1][j], off[2][l]);
                            if band[2][l] && !(in_xy && inside[2][l]) && r.length_squared() < r2 {
                                f(r);
                            }
                        }
                    }
                }
            }
        }
        if let Some(g) = self.ground {
            if x.y - g >= radius {
                return;
            }
            let m = WALL_LAYERS as f64 * d;
            let kx = (x.x / d).floor();
            let kz = (x.z / d).floor();
            for i in -reach..=reach {
                for l in -reach..=reach {
                    let (px, pz) = ((kx + i as f64 + 0.5) * d, (kz + l as f64 + 0.5) * d);
                    if let Some(c) = self.container {
                        let under = px > c.min.x - m
                            && px < c.max.x + m
                            && pz > c.min.z - m
                            && pz < c.max.z + m;
                        if under && c.min.y <= g + 1e-9 * d {
                            continue;
                        }
                    }
                    for k in 0..WALL_LAYERS {
                        let p = DVec3::new(px, g - (k as f64 + 0.5) * d, pz);
                        let r = x - p;
                        if r.length_squared() < r2 {
                            f(r);
                        }
                    }
                }
            }
        }
    }
}

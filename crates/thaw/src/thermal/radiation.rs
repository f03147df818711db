//! Radiation (`[sun]`, `[sky]`): sunlight absorbed on the exposed faces that see the sun,
//! diffuse sky light, and longwave exchange with the sky and the surroundings.
//!
//! Faces. Each particle is a voxel with six faces of area `d^2` and outward normals
//! `+-x, +-y, +-z`. An occupancy grid of cell `d` on the scene's lattice (cell `k` spans
//! `[k d, (k + 1) d)`) marks every cell that holds a particle of any phase (ice, snow,
//! water, rigid objects) or a container wall. A face is exposed when the cell beyond it
//! is empty and, for a downward face, when the particle does not rest on the ground (the
//! rule of [`super::exchange`]).
//!
//! Direct sunlight, Lambert's cosine law: an exposed face with normal `n` receives
//! `I_b max(0, n . s) d^2` from the beam of direct-normal irradiance
//! `I_b = (1 - diffuse_fraction) irradiance` and direction `s` towards the sun, unless a
//! ray from the face's centre towards the sun meets an occupied cell (the shadow). The
//! rays are marched through the grid cell by cell (Amanatides & Woo 1987); the sun is
//! above the horizon, so no ray reaches the ground plane. The grid and the faces are
//! rebuilt whenever particles move (every heat stage of a moving scene), so shadows
//! follow moving bodies and vanish when the shading ice melts and its water flows away.
//!
//! Diffuse sky light of irradiance `I_d = diffuse_fraction irradiance` on a horizontal
//! surface reaches an exposed face with the view factor of a plane tilted by `beta` to an
//! isotropic sky, `F = (1 + cos beta) / 2` (Liu & Jordan 1963): 1 for an upward face,
//! 1/2 for a side face, 0 for a downward one. Shading of the diffuse light by other
//! objects is neglected.
//!
//! Absorbed shortwave power: `(1 - albedo) (I_b A_sun + I_d A_sky)` with
//! `A_sun = sum_faces lit max(0, n . s) d^2` and `A_sky = sum_faces F d^2`.
//!
//! Longwave, Stefan–Boltzmann with Kirchhoff's law (absorptivity = emissivity `eps`): each
//! exposed face exchanges with the sky (view factor `F`, at `T_sky`) and with the
//! surroundings below the horizon (`1 - F`, at the air's temperature):
//! `P_lw = eps sigma (A_sky T_sky^4 + (A_faces - A_sky) T_air^4 - A_faces T^4)
//!       = eps sigma A_faces (T_env^4 - T^4)`.

use glam::DVec3;
use rayon::prelude::*;

use super::exchange::on_ground;

/// Stefan–Boltzmann constant, W/(m^2 K^4) (CODATA 2018, exact in the SI).
pub const STEFAN_BOLTZMANN: f64 = 5.670_374_419e-8;

/// Layers of the container's walls outside its box, as the fluid's walls
/// ([`crate::fluid::boundary::WALL_LAYERS`]).
const WALL_LAYERS: f64 = crate::fluid::boundary::WALL_LAYERS as f64;

/// Swinbank's (1963) clear-sky effective temperature from the screen-level air
/// temperature, K: `T_sky = 0.0552 T_air^1.5` (from his `L = 5.31e-13 T^6` W/m^2).
pub fn swinbank_sky_temperature(air_temperature: f64) -> f64 {
    0.0552 * air_temperature.powf(1.5)
}

/// The sun of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sun {
    /// Unit vector towards the sun.
    pub direction: DVec3,
    /// Direct-normal irradiance `I_b`, W/m^2.
    pub direct: f64,
    /// Diffuse irradiance on a horizontal surface `I_d`, W/m^2.
    pub diffuse: f64,
}

impl Sun {
    /// The sun at `elevation` degrees above the horizon and `azimuth` degrees from +x
    /// towards +z (y up), of total `irradiance` (W/m^2) with `diffuse_fraction` diffuse.
    pub fn new(elevation: f64, azimuth: f64, irradiance: f64, diffuse_fraction: f64) -> Sun {
        let (e, a) = (elevation.to_radians(), azimuth.to_radians());
        let direction = if elevation >= 90.0 {
            DVec3::Y
        } else {
            DVec3::new(e.cos() * a.cos(), e.sin(), e.cos() * a.sin())
        };
        Sun {
            direction,
            direct: (1.0 - diffuse_fraction) * irradiance,
            diffuse: diffuse_fraction * irradiance,
        }
    }
}

/// The radiative surroundings of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RadiationParams {
    pub sun: Option<Sun>,
    /// Effective sky temperature, K.
    pub sky_temperature: f64,
    /// The container's box (min, max), m, whose walls occupy the grid.
    pub container: Option<(DVec3, DVec3)>,
}

/// The six face normals, in the order `+x, -x, +y, -y, +z, -z`.
const FACES: [[i64; 3]; 6] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
];

/// Each particle's radiating areas, m^2, and the occupancy grid they came from.
#[derive(Clone, Debug, Default)]
pub struct RadiationGeometry {
    /// Exposed face area `A_faces`.
    pub faces: Vec<f64>,
    /// View-factor-weighted exposed area `A_sky`.
    pub sky: Vec<f64>,
    /// Sunlit area projected normal to the sun `A_sun`.
    pub sun: Vec<f64>,
    grid: Grid,
}

/// A box of cells of the lattice, 1 where occupied.
#[derive(Clone, Debug, Default)]
struct Grid {
    lo: [i64; 3],
    dims: [i64; 3],
    cells: Vec<u8>,
}

impl Grid {
    #[inline]
    fn index(&self, k: [i64; 3]) -> Option<usize> {
        let mut idx = 0i64;
        for ((&k, &lo), &n) in k.iter().zip(&self.lo).zip(&self.dims) {
            let r = k - lo;
            if r < 0 || r >= n {
                return None;
            }
            idx = idx * n + r;
        }
        Some(idx as usize)
    }

    #[inline]
    fn occupied(&self, k: [i64; 3]) -> bool {
        self.index(k).is_some_and(|i| self.cells[i] != 0)
    }
}

/// The lattice cell that holds `x`.
#[inline]
fn cell(x: DVec3, d: f64) -> [i64; 3] {
    [
        (x.x / d).floor() as i64,
        (x.y / d).floor() as i64,
        (x.z / d).floor() as i64,
    ]
}

/// True when a ray from `start` in direction `s` meets an
/// occupied cell before it leaves the grid (Amanatides & Woo 1987's voxel traversal).
fn blocked(grid: &Grid, start: DVec3, s: DVec3, d: f64) -> bool {
    let mut k = cell(start, d);
    let mut step = [0i64; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for a in 0..3 {
        let (x, v) = (start[a], s[a]);
        if v > 0.0 {
            step[a] = 1;
            t_max[a] = ((k[a] + 1) as f64 * d - x) / v;
            t_delta[a] = d / v;
        } else if v < 0.0 {
            step[a] = -1;
            t_max[a] = (k[a] as f64 * d - x) / v;
            t_delta[a] = -d / v;
        }
    }
    loop {
        match grid.index(k) {
            None => return false,
            Some(i) if grid.cells[i] != 0 => return true,
            Some(_) => {}
        }
        let a = if t_max[0] <= t_max[1] && t_max[0] <= t_max[2] {
            0
        } else if t_max[1] <= t_max[2] {
            1
        } else {
            2
        };
        if !t_max[a].is_finite() {
            return false;
        }
        k[a] += step[a];
        t_max[a] += t_delta[a];
    }
}

/// Rebuild the occupancy grid and every particle's radiating areas into `out`, reusing its
/// buffers (the grid grows only when the occupied box does). `ground` is the ground
/// plane's height, if any.
pub fn geometry_into(
    out: &mut RadiationGeometry,
    positions: &[DVec3],
    spacing: f64,
    ground: Option<f64>,
    params: &RadiationParams,
) {
    let d = spacing;
    let n = positions.len();
    out.faces.resize(n, 0.0);
    out.sky.resize(n, 0.0);
    out.sun.resize(n, 0.0);
    // The box of occupied cells and walls, one cell wider on every side so that the cell
    // beyond any face lies inside it.
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    let mut include = |k: [i64; 3]| {
        for a in 0..3 {
            lo[a] = lo[a].min(k[a]);
            hi[a] = hi[a].max(k[a]);
        }
    };
    for &x in positions {
        include(cell(x, d));
    }
    let walls = params.container.map(|(min, max)| {
        let m = WALL_LAYERS * d;
        let outer_min = min - DVec3::splat(m);
        let outer_max = DVec3::new(max.x + m, max.y, max.z + m);
        (min, max, outer_min, outer_max)
    });
    if let Some((_, _, omin, omax)) = walls {
        include(cell(omin, d));
        include(cell(omax, d));
    }
    let grid = &mut out.grid;
    if n == 0 && walls.is_none() {
        grid.dims = [0; 3];
        grid.cells.clear();
        return;
    }
    for a in 0..3 {
        grid.lo[a] = lo[a] - 1;
        grid.dims[a] = hi[a] - lo[a] + 3;
    }
    let total = (grid.dims[0] * grid.dims[1] * grid.dims[2]) as usize;
    grid.cells.clear();
    grid.cells.resize(total, 0);
    if let Some((min, max, omin, omax)) = walls {
        // The cells whose centres are wall sites of the fluid's boundary.
        let (k0, k1) = (cell(omin, d), cell(omax, d));
        for i in k0[0]..=k1[0] {
            for j in k0[1]..=k1[1] {
                for k in k0[2]..=k1[2] {
                    let c = DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * d;
                    let band = c.x > omin.x
                        && c.x < omax.x
                        && c.z > omin.z
                        && c.z < omax.z
                        && c.y > omin.y
                        && c.y < omax.y;
                    let inside =
                        c.x > min.x && c.x < max.x && c.y > min.y && c.z > min.z && c.z < max.z;
                    if band
                        && !inside
                        && let Some(idx) = grid.index([i, j, k])
                    {
                        grid.cells[idx] = 1;
                    }
                }
            }
        }
    }
    for &x in positions {
        if let Some(idx) = grid.index(cell(x, d)) {
            grid.cells[idx] = 1;
        }
    }
    let grid = &out.grid;
    let face = d * d;
    let sun = params.sun;
    out.faces
        .par_iter_mut()
        .zip(out.sky.par_iter_mut())
        .zip(out.sun.par_iter_mut())
        .enumerate()
        .for_each(|(i, ((af, asky), asun))| {
            let x = positions[i];
            let k = cell(x, d);
            let on_ground = ground.is_some_and(|g| on_ground(x, d, g));
            let (mut f, mut sky, mut lit) = (0.0, 0.0, 0.0);
            for nf in FACES {
                if grid.occupied([k[0] + nf[0], k[1] + nf[1], k[2] + nf[2]])
                    || (nf[1] == -1 && on_ground)
                {
                    continue;
                }
                let normal = DVec3::new(nf[0] as f64, nf[1] as f64, nf[2] as f64);
                f += face;
                sky += face * 0.5 * (1.0 + normal.y);
                if let Some(s) = sun {
                    let cos = normal.dot(s.direction);
                    // The centre of the cell's face, a millionth of a spacing outside it:
                    // in the empty cell beyond the face.
                    let centre = DVec3::new(k[0] as f64, k[1] as f64, k[2] as f64) + 0.5;
                    let start = (centre + normal * (0.5 + 1e-6)) * d;
                    if cos > 0.0 && !blocked(grid, start, s.direction, d) {
                        lit += face * cos;
                    }
                }
            }
            *af = f;
            *asky = sky;
            *asun = lit;
        });
}

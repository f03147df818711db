//! The rasteriser: particles drawn as ray-cast sphere impostors with a depth buffer, over
//! a gradient background and an optional checkered ground plane with a soft contact
//! shadow, supersampled and rendered in parallel bands of rows.
//!
//! Each particle's screen rectangle is found from its bounding cube; inside it, every
//! pixel's eye ray is intersected with the sphere exactly, so depth and normal are those
//! of a true sphere. Particles are sorted nearest first, so most hidden ones are rejected
//! by the depth test before the intersection. Shading is deferred: a pixel is lit once,
//! for the sphere that ends up in front.
//!
//! Fixed rigid objects (a glass, a tank's walls) are drawn see-through where they hide
//! the rest: their particles have a depth buffer of their own, and where the nearest of
//! them lies in front of the nearest other particle, it is blended over that one at
//! [`SEE_THROUGH_OPACITY`]. Elsewhere (the inside of a glass above the water, its far
//! wall) they are opaque.

use super::camera::{Basis, Camera};
use super::colormap::{
    self, ColorMode, EncodeTable, Finish, TEMPERATURE_FINISH, TemperatureScale, to_linear,
};
use super::input::ParticleFrame;
use super::overlay;
use crate::materials::Phase;
use glam::{Vec2, Vec3};
use image::RgbImage;
use rayon::prelude::*;

/// Rows of the output picture rendered by one task.
const BAND_ROWS: u32 = 16;
/// Background gradient, sRGB: top of the picture.
const SKY_TOP: [f32; 3] = [0.33, 0.42, 0.55];
/// Background gradient, sRGB: bottom of the picture.
const SKY_BOTTOM: [f32; 3] = [0.78, 0.81, 0.86];
/// The two ground tiles, sRGB.
const GROUND_LIGHT: [f32; 3] = [0.80, 0.80, 0.81];
const GROUND_DARK: [f32; 3] = [0.73, 0.735, 0.75];
/// Ambient light from below and from above (hemisphere lighting), linear.
const AMBIENT_LOW: f32 = 0.16;
const AMBIENT_HIGH: f32 = 0.34;
/// Strength of the key light, linear.
const KEY: f32 = 0.85;
/// Opacity of a fixed rigid object in front of other particles.
pub const SEE_THROUGH_OPACITY: f32 = 0.3;

/// How particles are coloured, with what the colours need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Coloring {
    /// By phase code (0 ice, 1 snow, 2 water, 3 rigid).
    Phase,
    /// By temperature on this scale.
    Temperature(TemperatureScale),
}

impl Coloring {
    /// The colour mode this colouring belongs to.
    pub fn mode(&self) -> ColorMode {
        match self {
            Coloring::Phase => ColorMode::Phase,
            Coloring::Temperature(_) => ColorMode::Temperature,
        }
    }
}

/// Everything needed to draw frames of one run the same way: camera, picture size,
/// particle size, ground and colours.
#[derive(Clone, Debug)]
pub struct Renderer {
    /// The camera.
    pub camera: Camera,
    /// Picture width, pixels.
    pub width: u32,
    /// Picture height, pixels.
    pub height: u32,
    /// Samples per pixel along each axis (1 = no anti-aliasing); 1..=4.
    pub supersample: u32,
    /// Radius of the sphere drawn for each particle, m (half the particle spacing).
    pub particle_radius: f32,
    /// Height of the ground plane `y = ground`, m; `None` draws no ground.
    pub ground: Option<f32>,
    /// Bounds of the scene, m: the ground is drawn around them and fades out further away,
    /// and its tiles are sized to them.
    pub bounds: (Vec3, Vec3),
    /// How particles are coloured.
    pub coloring: Coloring,
    /// Draw the legend (temperature), the phase key and the time caption.
    pub overlays: bool,
    /// Phases listed in the key of phase pictures (usually those present in the run).
    pub key: Vec<Phase>,
    /// For each scene object (the particles' `object` property): whether its rigid
    /// particles are drawn see-through where they hide others (fixed rigid objects; see
    /// [`ParticleFrame::is_see_through`]). Empty: everything opaque.
    pub see_through: Vec<bool>,
}

/// The camera prepared for one picture size: the eye ray of every pixel.
#[derive(Clone, Copy, Debug)]
struct View {
    eye: Vec3,
    basis: Basis,
    tx: f32,
    ty: f32,
    w: u32,
    h: u32,
}

impl View {
    fn new(camera: &Camera, w: u32, h: u32) -> View {
        let ty = camera.tan_half_fov();
        View {
            eye: camera.position,
            basis: camera.basis(),
            tx: ty * w as f32 / h.max(1) as f32,
            ty,
            w,
            h,
        }
    }

    /// World to camera coordinates (x right, y up, z forward).
    fn camera_coords(&self, p: Vec3) -> Vec3 {
        let r = p - self.eye;
        Vec3::new(
            r.dot(self.basis.right),
            r.dot(self.basis.up),
            r.dot(self.basis.forward),
        )
    }

    /// A direction from camera to world coordinates.
    fn world_dir(&self, d: Vec3) -> Vec3 {
        self.basis.right * d.x + self.basis.up * d.y + self.basis.forward * d.z
    }

    /// Unit eye ray through the centre of pixel (`x`, `y`), camera coordinates.
    fn ray(&self, x: u32, y: u32) -> Vec3 {
        let sx = ((x as f32 + 0.5) / self.w as f32 * 2.0 - 1.0) * self.tx;
        let sy = (1.0 - (y as f32 + 0.5) / self.h as f32 * 2.0) * self.ty;
        Vec3::new(sx, sy, 1.0).normalize()
    }

    /// Screen x (pixels) of the camera-space slope `x / z`.
    fn screen_x(&self, slope: f32) -> f32 {
        (slope / self.tx + 1.0) * 0.5 * self.w as f32
    }

    /// Screen y (pixels) of the camera-space slope `y / z`.
    fn screen_y(&self, slope: f32) -> f32 {
        (1.0 - slope / self.ty) * 0.5 * self.h as f32
    }
}

/// One particle as the rasteriser sees it.
#[derive(Clone, Copy, Debug)]
struct Splat {
    /// Centre, camera coordinates, m.
    c: Vec3,
    /// `|c|^2 - r^2`.
    cc: f32,
    /// Distance of the sphere's nearest point from the eye, m.
    near: f32,
    albedo: [f32; 3],
    finish: Finish,
    /// Part of a see-through (fixed rigid) object.
    ghost: bool,
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

/// Lights in camera coordinates.
#[derive(Clone, Copy, Debug)]
struct Lights {
    /// Towards the key light, unit.
    key: Vec3,
    /// World up.
    up: Vec3,
}

/// A soft shadow on the ground: particle occupancy projected along the light onto the
/// ground and blurred, on a grid over x and z.
struct ShadowMap {
    origin: Vec2,
    cell: f32,
    nx: usize,
    nz: usize,
    /// Darkening, 0 (none) .. 1.
    value: Vec<f32>,
}

impl ShadowMap {
    const MAX_CELLS: usize = 512;

    /// The shadow of `frame` over the ground beneath `bounds` (m) and the shadow those
    /// bounds cast; particles outside cast none.
    fn new(
        frame: &ParticleFrame,
        bounds: (Vec3, Vec3),
        ground: f32,
        light: Vec3,
        radius: f32,
    ) -> Option<ShadowMap> {
        let slope = Vec2::new(light.x, light.z) / light.y.max(0.2);
        let foot = |p: Vec3| Vec2::new(p.x, p.z) - slope * (p.y - ground).max(0.0);
        let near_ground = 6.0 * radius;
        let (blo, bhi) = bounds;
        let mut lo = Vec2::new(blo.x, blo.z);
        let mut hi = Vec2::new(bhi.x, bhi.z);
        for corner in [
            blo,
            bhi,
            Vec3::new(blo.x, bhi.y, blo.z),
            Vec3::new(bhi.x, bhi.y, bhi.z),
        ] {
            let f = foot(corner);
            lo = lo.min(f);
            hi = hi.max(f);
        }
        if !lo.is_finite() || !hi.is_finite() {
            return None;
        }
        let blur_cells = 10.0;
        let mut cell = radius.max(1e-9);
        let span = (hi - lo).max_element();
        cell = cell.max(span / (Self::MAX_CELLS as f32 - 4.0 * blur_cells));
        let origin = lo - Vec2::splat(2.0 * blur_cells * cell);
        let nx = (((hi.x - origin.x) / cell) as usize + 2 * blur_cells as usize + 2).max(1);
        let nz = (((hi.y - origin.y) / cell) as usize + 2 * blur_cells as usize + 2).max(1);
        let mut sharp = vec![0.0f32; nx * nz];
        let mut halo = vec![0.0f32; nx * nz];
        // Each particle covers a disc of its radius (at least its own cell).
        let reach = (radius / cell).floor() as i64;
        let mark = |grid: &mut [f32], q: Vec2| {
            let ci = ((q.x - origin.x) / cell).floor() as i64;
            let ck = ((q.y - origin.y) / cell).floor() as i64;
            for dk in -reach..=reach {
                for di in -reach..=reach {
                    let (i, k) = (ci + di, ck + dk);
                    let inside = di * di + dk * dk <= reach * reach;
                    if inside && i >= 0 && k >= 0 && (i as usize) < nx && (k as usize) < nz {
                        grid[k as usize * nx + i as usize] = 1.0;
                    }
                }
            }
        };
        for &p in &frame.position {
            let height = p.y - ground;
            if height < -radius {
                continue;
            }
            mark(&mut sharp, foot(p));
            if height < near_ground {
                mark(&mut halo, Vec2::new(p.x, p.z));
            }
        }
        box_blur(&mut sharp, nx, nz, 2);
        box_blur(&mut sharp, nx, nz, 2);
        box_blur(&mut halo, nx, nz, blur_cells as usize / 2);
        box_blur(&mut halo, nx, nz, blur_cells as usize / 2);
        let value = sharp
            .iter()
            .zip(&halo)
            .map(|(s, h)| (0.5 * s + 0.35 * h).min(0.7))
            .collect();
        Some(ShadowMap {
            origin,
            cell,
            nx,
            nz,
            value,
        })
    }

    /// Darkening at ground point (`x`, `z`), bilinear.
    fn sample(&self, x: f32, z: f32) -> f32 {
        let u = (x - self.origin.x) / self.cell - 0.5;
        let v = (z - self.origin.y) / self.cell - 0.5;
        if !(u >= 0.0 && v >= 0.0) {
            return 0.0;
        }
        let (i, k) = (u as usize, v as usize);
        if i + 1 >= self.nx || k + 1 >= self.nz {
            return 0.0;
        }
        let (fu, fv) = (u - i as f32, v - k as f32);
        let at = |i: usize, k: usize| self.value[k * self.nx + i];
        let a = at(i, k) * (1.0 - fu) + at(i + 1, k) * fu;
        let b = at(i, k + 1) * (1.0 - fu) + at(i + 1, k + 1) * fu;
        a * (1.0 - fv) + b * fv
    }
}

/// Separable box blur of radius `r` cells, in place.
fn box_blur(v: &mut [f32], nx: usize, nz: usize, r: usize) {
    if r == 0 {
        return;
    }
    let norm = 1.0 / (2 * r + 1) as f32;
    let mut line = Vec::new();
    for k in 0..nz {
        line.clear();
        line.extend_from_slice(&v[k * nx..(k + 1) * nx]);
        for i in 0..nx {
            let lo = i.saturating_sub(r);
            let hi = (i + r).min(nx - 1);
            v[k * nx + i] = line[lo..=hi].iter().sum::<f32>() * norm;
        }
    }
    for i in 0..nx {
        line.clear();
        line.extend((0..nz).map(|k| v[k * nx + i]));
        for k in 0..nz {
            let lo = k.saturating_sub(r);
            let hi = (k + r).min(nz - 1);
            v[k * nx + i] = line[lo..=hi].iter().sum::<f32>() * norm;
        }
    }
}

/// A "nice" length near `x`: 1, 2 or 5 times a power of ten.
pub(crate) fn nice_length(x: f32) -> f32 {
    if !(x.is_finite() && x > 0.0) {
        return 1.0;
    }
    let p = 10f32.powf(x.log10().floor());
    let m = x / p;
    let n = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    n * p
}

fn mix(a: [f32; 3], b: [f32; 3], f: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
    ]
}

fn scale3(a: [f32; 3], f: f32) -> [f32; 3] {
    [a[0] * f, a[1] * f, a[2] * f]
}

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Everything a band task reads.
struct Stage<'a> {
    view: View,
    lights: Lights,
    splats: &'a [Splat],
    radius: f32,
    ground: Option<Ground<'a>>,
    sky_top: [f32; 3],
    sky_bottom: [f32; 3],
}

/// The ground as a band task sees it.
struct Ground<'a> {
    height: f32,
    tile: f32,
    centre: Vec2,
    fade_start: f32,
    fade_end: f32,
    light_y: f32,
    shadow: Option<&'a ShadowMap>,
    light: [f32; 3],
    dark: [f32; 3],
}

impl Stage<'_> {
    fn background(&self, y: u32) -> [f32; 3] {
        let f = (y as f32 + 0.5) / self.view.h as f32;
        mix(self.sky_top, self.sky_bottom, f)
    }

    /// Colour and ray distance of the ground seen along camera-space ray `d`.
    fn ground(&self, d: Vec3, sky: [f32; 3]) -> Option<([f32; 3], f32)> {
        let g = self.ground.as_ref()?;
        let dw = self.view.world_dir(d);
        if dw.y.abs() < 1e-7 {
            return None;
        }
        let t = (g.height - self.view.eye.y) / dw.y;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let p = self.view.eye + dw * t;
        let cx = (p.x / g.tile).floor() as i64;
        let cz = (p.z / g.tile).floor() as i64;
        // Fade the checker where a pixel covers a good part of a tile (no moiré).
        let footprint = t * 2.0 * self.view.ty / self.view.h as f32 / dw.y.abs().max(0.05);
        let contrast = 1.0 - smoothstep(0.15, 0.6, footprint / g.tile);
        let checker = if (cx + cz) & 1 == 0 { 1.0 } else { 0.0 };
        let base = mix(g.light, g.dark, checker * contrast);
        let shadow = g.shadow.map_or(0.0, |s| s.sample(p.x, p.z));
        let lit = (AMBIENT_HIGH + KEY * g.light_y) * (1.0 - shadow);
        let colour = scale3(base, lit);
        let r = (Vec2::new(p.x, p.z) - g.centre).length();
        let fade = smoothstep(g.fade_start, g.fade_end, r);
        Some((mix(colour, sky, fade), t))
    }

    fn shade(&self, s: &Splat, d: Vec3, t: f32) -> [f32; 3] {
        let n = ((d * t - s.c) / self.radius).normalize_or(Vec3::Z);
        let f = s.finish;
        let ndl = n.dot(self.lights.key);
        let diffuse = ((ndl + f.wrap) / (1.0 + f.wrap)).max(0.0);
        let hemi = 0.5 + 0.5 * n.dot(self.lights.up);
        let ambient = AMBIENT_LOW + (AMBIENT_HIGH - AMBIENT_LOW) * hemi;
        let v = -d;
        let mut extra = 0.0;
        if f.specular > 0.0 && ndl > 0.0 {
            let h = (self.lights.key + v).normalize_or(Vec3::Z);
            extra += f.specular * n.dot(h).max(0.0).powf(f.shininess);
        }
        if f.rim > 0.0 {
            let g = 1.0 - n.dot(v).clamp(0.0, 1.0);
            extra += f.rim * g * g * g;
        }
        let key = KEY * diffuse;
        let t = f.shade_tint;
        [
            s.albedo[0] * (ambient * t[0] + key) + extra,
            s.albedo[1] * (ambient * t[1] + key) + extra,
            s.albedo[2] * (ambient * t[2] + key) + extra,
        ]
    }

    /// Render rows `y0..y1` of the supersampled picture into linear colours.
    fn band(&self, y0: u32, y1: u32, bin: &[u32]) -> Vec<[f32; 3]> {
        let w = self.view.w as usize;
        let n = (y1 - y0) as usize * w;
        let mut rays = Vec::with_capacity(n);
        let mut depth = Vec::with_capacity(n);
        let mut colour = Vec::with_capacity(n);
        for y in y0..y1 {
            let sky = self.background(y);
            for x in 0..self.view.w {
                let d = self.view.ray(x, y);
                let (c, t) = self.ground(d, sky).unwrap_or((sky, f32::INFINITY));
                rays.push(d);
                depth.push(t);
                colour.push(c);
            }
        }
        // The nearest particle that is not see-through, and the nearest see-through one
        // in front of it (a see-through one behind the other is hidden either way).
        let mut hit = vec![u32::MAX; n];
        let mut ghost_depth = depth.clone();
        let mut ghost_hit = vec![u32::MAX; n];
        for &k in bin {
            let s = &self.splats[k as usize];
            for y in s.y0.max(y0)..s.y1.min(y1) {
                let row = (y - y0) as usize * w;
                for x in s.x0..s.x1 {
                    let i = row + x as usize;
                    let limit = if s.ghost {
                        ghost_depth[i].min(depth[i])
                    } else {
                        depth[i]
                    };
                    if s.near >= limit {
                        continue;
                    }
                    let d = rays[i];
                    let b = d.dot(s.c);
                    let disc = b * b - s.cc;
                    if disc < 0.0 {
                        continue;
                    }
                    let t = b - disc.sqrt();
                    if t > 0.0 && t < limit {
                        if s.ghost {
                            ghost_depth[i] = t;
                            ghost_hit[i] = k;
                        } else {
                            depth[i] = t;
                            hit[i] = k;
                        }
                    }
                }
            }
        }
        for i in 0..n {
            if hit[i] != u32::MAX {
                colour[i] = self.shade(&self.splats[hit[i] as usize], rays[i], depth[i]);
            }
            let g = ghost_hit[i];
            if g != u32::MAX && ghost_depth[i] < depth[i] {
                let front = self.shade(&self.splats[g as usize], rays[i], ghost_depth[i]);
                colour[i] = if hit[i] != u32::MAX {
                    mix(colour[i], front, SEE_THROUGH_OPACITY)
                } else {
                    front
                };
            }
        }
        colour
    }
}

impl Renderer {
    /// A renderer with the automatic camera for `bounds` (m), phase colours, 2×2
    /// supersampling and overlays on.
    pub fn new(width: u32, height: u32, particle_radius: f32, bounds: (Vec3, Vec3)) -> Renderer {
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        Renderer {
            camera: Camera::framing(bounds.0, bounds.1, aspect, super::DEFAULT_FIELD_OF_VIEW),
            width,
            height,
            supersample: 2,
            particle_radius,
            ground: None,
            bounds,
            coloring: Coloring::Phase,
            overlays: true,
            key: Vec::new(),
            see_through: Vec::new(),
        }
    }

    /// Edge of the ground's checker tiles, m (a round length, about a quarter of the
    /// scene's width); `None` without ground.
    pub fn ground_tile(&self) -> Option<f32> {
        let (lo, hi) = self.bounds;
        let extent = Vec2::new(hi.x - lo.x, hi.z - lo.z).max_element().max(1e-6);
        self.ground.map(|_| nice_length(extent / 4.0))
    }

    fn lights(&self, view: &View) -> Lights {
        let b = view.basis;
        let flat = Vec3::new(b.forward.x, 0.0, b.forward.z)
            .try_normalize()
            .unwrap_or(Vec3::Z);
        let key_world = (Vec3::Y * 1.0 - b.right * 0.55 - flat * 0.45).normalize();
        let to_cam = |v: Vec3| Vec3::new(v.dot(b.right), v.dot(b.up), v.dot(b.forward));
        Lights {
            key: to_cam(key_world),
            up: to_cam(Vec3::Y),
        }
    }

    fn key_light_world(&self, view: &View) -> Vec3 {
        let l = self.lights(view);
        view.world_dir(l.key)
    }

    fn splats(&self, frame: &ParticleFrame, view: &View) -> Vec<Splat> {
        let r = self.particle_radius.max(1e-9);
        let scale = match self.coloring {
            Coloring::Temperature(s) => Some(s),
            Coloring::Phase => None,
        };
        let mut splats: Vec<Splat> = (0..frame.position.len())
            .into_par_iter()
            .filter_map(|i| {
                let p = frame.position[i];
                if !p.is_finite() {
                    return None;
                }
                let c = view.camera_coords(p);
                if c.z - r <= r * 1e-3 {
                    return None;
                }
                let (lo_z, hi_z) = (c.z - r, c.z + r);
                let sx = [
                    (c.x - r) / lo_z,
                    (c.x - r) / hi_z,
                    (c.x + r) / lo_z,
                    (c.x + r) / hi_z,
                ];
                let sy = [
                    (c.y - r) / lo_z,
                    (c.y - r) / hi_z,
                    (c.y + r) / lo_z,
                    (c.y + r) / hi_z,
                ];
                let min_of = |a: [f32; 4]| a.iter().copied().fold(f32::INFINITY, f32::min);
                let max_of = |a: [f32; 4]| a.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let xa = view.screen_x(min_of(sx)).floor();
                let xb = view.screen_x(max_of(sx)).ceil() + 1.0;
                let ya = view.screen_y(max_of(sy)).floor();
                let yb = view.screen_y(min_of(sy)).ceil() + 1.0;
                let (w, h) = (view.w as f32, view.h as f32);
                if xb <= 0.0 || ya >= h || yb <= 0.0 || xa >= w {
                    return None;
                }
                let code = frame.phase.get(i).copied().unwrap_or(0);
                let (albedo, finish) = match (scale, frame.temperature.get(i)) {
                    (Some(s), Some(&t)) => (s.color(t as f64), TEMPERATURE_FINISH),
                    _ => match Phase::from_code(code) {
                        Some(p) => colormap::phase_look(p),
                        None => (colormap::phase_code_color(code), TEMPERATURE_FINISH),
                    },
                };
                Some(Splat {
                    c,
                    cc: c.length_squared() - r * r,
                    near: c.length() - r,
                    albedo: to_linear(albedo),
                    finish,
                    ghost: frame.is_see_through(i, &self.see_through),
                    x0: xa.max(0.0) as u32,
                    x1: xb.min(w) as u32,
                    y0: ya.max(0.0) as u32,
                    y1: yb.min(h) as u32,
                })
            })
            .collect();
        splats.par_sort_unstable_by(|a, b| a.near.total_cmp(&b.near));
        splats
    }

    /// Draw one frame.
    pub fn render(&self, frame: &ParticleFrame) -> RgbImage {
        let (width, height) = (self.width.max(1), self.height.max(1));
        let ss = self.supersample.clamp(1, 4);
        let view = View::new(&self.camera, width * ss, height * ss);
        let lights = self.lights(&view);
        let splats = self.splats(frame, &view);
        let band_rows = BAND_ROWS * ss;
        let bands = view.h.div_ceil(band_rows) as usize;
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
        for (k, s) in splats.iter().enumerate() {
            let (a, b) = (s.y0 / band_rows, s.y1.saturating_sub(1) / band_rows);
            for bin in &mut bins[a as usize..=(b as usize).min(bands - 1)] {
                bin.push(k as u32);
            }
        }
        let shadow = self.ground.and_then(|g| {
            let light = self.key_light_world(&view);
            ShadowMap::new(frame, self.bounds, g, light, self.particle_radius)
        });
        let (lo, hi) = self.bounds;
        let reach = 0.5 * Vec2::new(hi.x - lo.x, hi.z - lo.z).length().max(1e-6);
        let ground = self.ground.map(|height| Ground {
            height,
            tile: self.ground_tile().unwrap_or(1.0),
            centre: Vec2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.z + hi.z)),
            fade_start: 1.5 * reach,
            fade_end: 5.0 * reach,
            light_y: self.key_light_world(&view).y.max(0.0),
            shadow: shadow.as_ref(),
            light: to_linear(GROUND_LIGHT),
            dark: to_linear(GROUND_DARK),
        });
        let scene = Stage {
            view,
            lights,
            splats: &splats,
            radius: self.particle_radius.max(1e-9),
            ground,
            sky_top: to_linear(SKY_TOP),
            sky_bottom: to_linear(SKY_BOTTOM),
        };
        let table = EncodeTable::new();
        let row_bytes = width as usize * 3;
        let mut bytes = vec![0u8; row_bytes * height as usize];
        bytes
            .par_chunks_mut(row_bytes * BAND_ROWS as usize)
            .enumerate()
            .for_each(|(b, out)| {
                let y0 = b as u32 * band_rows;
                let y1 = (y0 + band_rows).min(view.h);
                let lin = scene.band(y0, y1, &bins[b]);
                let w = view.w as usize;
                let norm = 1.0 / (ss * ss) as f32;
                for (oy, row) in out.chunks_mut(row_bytes).enumerate() {
                    for ox in 0..width as usize {
                        let mut acc = [0.0f32; 3];
                        for sy in 0..ss as usize {
                            let base = (oy * ss as usize + sy) * w + ox * ss as usize;
                            for c in &lin[base..base + ss as usize] {
                                acc[0] += c[0];
                                acc[1] += c[1];
                                acc[2] += c[2];
                            }
                        }
                        for ch in 0..3 {
                            row[ox * 3 + ch] = table.encode(acc[ch] * norm);
                        }
                    }
                }
            });
        let mut img = RgbImage::from_raw(width, height, bytes)
            .unwrap_or_else(|| RgbImage::new(width, height));
        if self.overlays {
            overlay::draw(&mut img, self, frame);
        }
        img
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_lengths_are_one_two_five() {
        assert_eq!(nice_length(0.01), 0.01);
        assert!((nice_length(0.018) - 0.02).abs() < 1e-7);
        assert!((nice_length(0.04) - 0.05).abs() < 1e-7);
        assert!((nice_length(0.08) - 0.1).abs() < 1e-7);
        assert_eq!(nice_length(0.0), 1.0);
    }

    #[test]
    fn blur_keeps_the_total_away_from_edges() {
        let (nx, nz) = (21, 21);
        let mut v = vec![0.0; nx * nz];
        v[10 * nx + 10] = 1.0;
        box_blur(&mut v, nx, nz, 2);
        let total: f32 = v.iter().sum();
        assert!((total - 1.0).abs() < 1e-5);
        assert!((v[10 * nx + 12] - 1.0 / 25.0).abs() < 1e-6);
        assert_eq!(v[10 * nx + 13], 0.0);
    }
}

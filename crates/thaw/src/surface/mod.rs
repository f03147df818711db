//! Surface reconstruction: a closed triangle mesh around the water particles of a frame and,
//! separately, around its ice and snow particles (rigid particles are left out), by
//! `splashsurf_lib` (an SPH density level set polygonised by marching cubes), with the
//! particle temperature interpolated onto the vertices.
//!
//! Output of `thaw surface DIR` (and `thaw run --surface`), one pair per particle frame:
//! - `DIR/surfaces/water_NNNNN.ply`, `DIR/surfaces/ice_NNNNN.ply` ([`mesh_io`]): binary
//!   little-endian PLY, `element vertex` with `float x y z nx ny nz temperature`
//!   (m, unit outward normal, K) and `element face` with `list uchar int vertex_indices`.
//!
//! A phase that has no particles in a frame (or whose mesh comes out empty) gets **no
//! file** for that frame; a file of that name left by an earlier reconstruction is removed,
//! so the directory always describes the frames as they are now.
//!
//! Parameters ([`SurfaceParams::from_spacing`]) follow from the particle spacing `d`: each
//! particle stands for a cube of edge `d`, so splashsurf's particle radius is `d / 2` (its
//! particle volume is `(2 r)^3 = d^3`); the kernel's compact support is `2 d` (splashsurf's
//! recommended smoothing length of twice the radius), the marching-cubes cell `d / 4`
//! (half the radius), and the surface is the iso-level `0.6` of the density relative to the
//! rest density.

pub mod mesh_io;

use crate::error::OutputError;
use crate::kernels::CubicSpline;
use crate::materials::Phase;
use crate::neighbors::CellGrid;
use crate::output::atomic::{create_dir, write_atomic};
use crate::output::ply::{PlyTable, read_ply};
use glam::DVec3;
use rayon::prelude::*;
use splashsurf_lib::nalgebra::Vector3;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// Parameters of a reconstruction. Lengths in m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceParams {
    /// Particle radius `r`, m; splashsurf gives each particle the volume `(2 r)^3`.
    pub particle_radius: f64,
    /// Compact support radius of the density kernel (cubic spline), m; also the support of
    /// the temperature interpolation.
    pub compact_support_radius: f64,
    /// Edge of the marching-cubes grid cells, m.
    pub cube_size: f64,
    /// Iso-level of the surface, as a fraction of the rest density (0..1).
    pub iso_surface_threshold: f64,
}

impl SurfaceParams {
    /// Compact support radius in particle spacings.
    pub const SUPPORT_SPACINGS: f64 = 2.0;
    /// Marching-cubes cell edge in particle radii.
    pub const CUBE_RADII: f64 = 0.5;
    /// Iso-surface threshold (relative density).
    pub const ISO_THRESHOLD: f64 = 0.6;

    /// The parameters for particles on a lattice of spacing `d`, m: radius `d / 2`, support
    /// `2 d`, cells of `d / 4`, threshold 0.6.
    pub fn from_spacing(d: f64) -> SurfaceParams {
        let r = 0.5 * d;
        SurfaceParams {
            particle_radius: r,
            compact_support_radius: Self::SUPPORT_SPACINGS * d,
            cube_size: Self::CUBE_RADII * r,
            iso_surface_threshold: Self::ISO_THRESHOLD,
        }
    }

    fn check(&self) -> Result<(), SurfaceError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if ok(self.particle_radius)
            && ok(self.compact_support_radius)
            && ok(self.cube_size)
            && self.iso_surface_threshold > 0.0
            && self.iso_surface_threshold < 1.0
        {
            Ok(())
        } else {
            Err(SurfaceError::Input(format!(
                "invalid surface parameters {self:?}: lengths must be positive and finite, \
                 the threshold between 0 and 1"
            )))
        }
    }
}

/// Which particles a surface wraps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceKind {
    /// Water particles.
    Water,
    /// Ice and snow particles together.
    Ice,
}

impl SurfaceKind {
    /// Both kinds, in file order.
    pub const ALL: [SurfaceKind; 2] = [SurfaceKind::Water, SurfaceKind::Ice];

    /// The file name prefix: `water` or `ice`.
    pub fn name(self) -> &'static str {
        match self {
            SurfaceKind::Water => "water",
            SurfaceKind::Ice => "ice",
        }
    }

    /// Whether particles of this phase belong to the surface.
    pub fn includes(self, phase: Phase) -> bool {
        match self {
            SurfaceKind::Water => phase == Phase::Water,
            SurfaceKind::Ice => matches!(phase, Phase::Ice | Phase::Snow),
        }
    }

    /// File name of this kind's surface of frame `n`.
    pub fn file_name(self, n: u64) -> String {
        format!("{}_{n:05}.ply", self.name())
    }
}

/// A triangle mesh with per-vertex normals and temperatures.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceMesh {
    /// Vertex positions, m.
    pub vertices: Vec<[f32; 3]>,
    /// Unit vertex normals, pointing out of the material (zero where undefined).
    pub normals: Vec<[f32; 3]>,
    /// Vertex temperatures, K.
    pub temperature: Vec<f32>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl SurfaceMesh {
    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Enclosed volume by the divergence theorem, `V = 1/6 sum_t x0 . (x1 x x2)`, m^3
    /// (positive for outward-facing triangles; meaningful for closed meshes).
    pub fn volume(&self) -> f64 {
        let v = |i: u32| {
            let p = self.vertices[i as usize];
            DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
        };
        self.triangles
            .iter()
            .map(|t| v(t[0]).dot(v(t[1]).cross(v(t[2]))))
            .sum::<f64>()
            / 6.0
    }
}

/// The surfaces of one frame; `None` where the kind has no particles.
#[derive(Clone, Debug, Default)]
pub struct FrameSurfaces {
    pub water: Option<SurfaceMesh>,
    pub ice: Option<SurfaceMesh>,
}

impl FrameSurfaces {
    /// The surface of one kind.
    pub fn get(&self, kind: SurfaceKind) -> Option<&SurfaceMesh> {
        match kind {
            SurfaceKind::Water => self.water.as_ref(),
            SurfaceKind::Ice => self.ice.as_ref(),
        }
    }
}

/// Errors of surface reconstruction.
#[derive(Debug, thiserror::Error)]
pub enum SurfaceError {
    /// The user's input is unusable: no run directory, no frames, a bad range or scene.
    #[error("{0}")]
    Input(String),
    /// Reading a frame or writing a mesh failed.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// splashsurf failed on a frame.
    #[error("surface reconstruction of the {kind} particles of {what} failed: {message}")]
    Reconstruction {
        kind: &'static str,
        what: String,
        message: String,
    },
}

/// Reconstruct the surface around `positions` (m) and interpolate `temperature` (K, one per
/// position) onto its vertices. `None` when there are no positions or the mesh is empty.
pub fn reconstruct(
    positions: &[DVec3],
    temperature: &[f64],
    params: &SurfaceParams,
) -> Result<Option<SurfaceMesh>, String> {
    if positions.len() != temperature.len() {
        return Err(format!(
            "{} positions but {} temperatures",
            positions.len(),
            temperature.len()
        ));
    }
    if positions.is_empty() {
        return Ok(None);
    }
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(format!("particle {i} has a non-finite position"));
    }
    let points: Vec<Vector3<f32>> = positions
        .iter()
        .map(|p| Vector3::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let mut sp = splashsurf_lib::Parameters::<f32>::new(
        params.particle_radius as f32,
        params.compact_support_radius as f32,
        params.cube_size as f32,
    );
    sp.iso_surface_threshold = params.iso_surface_threshold as f32;
    let result = splashsurf_lib::reconstruct_surface::<i64, f32>(&points, &sp)
        .map_err(|e| error_chain(&e))?;
    let mesh = result.mesh;
    if mesh.triangles.is_empty() {
        return Ok(None);
    }
    let normals: Vec<[f32; 3]> = mesh
        .par_vertex_normals()
        .iter()
        .map(|n| {
            let v = [n.x, n.y, n.z];
            if v.iter().all(|c| c.is_finite()) {
                v
            } else {
                [0.0; 3]
            }
        })
        .collect();
    let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let n = vertices.len();
    if u32::try_from(n).is_err() {
        return Err(format!(
            "{n} vertices are more than a PLY int index can hold"
        ));
    }
    let triangles = mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
    let at: Vec<DVec3> = vertices
        .iter()
        .map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64))
        .collect();
    let temperature = interpolate(positions, temperature, &at, params.compact_support_radius)
        .into_iter()
        .map(|t| t as f32)
        .collect();
    Ok(Some(SurfaceMesh {
        vertices,
        normals,
        temperature,
        triangles,
    }))
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// SPH interpolation of `values` (at `points`) onto `at`, normalised by the kernel sum
/// (Shepard correction): `A(x) = sum_j A_j W(x - x_j, h) / sum_j W(x - x_j, h)`, with the
/// cubic spline of support `h`, m (Monaghan 2005, Rep. Prog. Phys. 68, eq. 2.7, normalised).
/// A point with no particle within `h` takes the value of the nearest particle in the
/// neighbouring grid cells, or the mean value if there is none.
pub fn interpolate(points: &[DVec3], values: &[f64], at: &[DVec3], h: f64) -> Vec<f64> {
    if points.is_empty() {
        return vec![0.0; at.len()];
    }
    let grid = CellGrid::build(points, h);
    let kernel = CubicSpline::new(h);
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    at.par_iter()
        .map(|&x| {
            let (mut wsum, mut vsum) = (0.0, 0.0);
            let mut nearest = (f64::INFINITY, mean);
            grid.for_each_candidate(x, |j| {
                let j = j as usize;
                let r = x.distance(points[j]);
                let w = kernel.w(r);
                wsum += w;
                vsum += w * values[j];
                if r < nearest.0 {
                    nearest = (r, values[j]);
                }
            });
            if wsum > 0.0 { vsum / wsum } else { nearest.1 }
        })
        .collect()
}

/// The columns of a particle frame a reconstruction needs.
fn columns<'a>(table: &'a PlyTable, what: &str) -> Result<[&'a [f64]; 5], SurfaceError> {
    let mut out: [&[f64]; 5] = [&[]; 5];
    for (k, name) in ["x", "y", "z", "temperature", "phase"].iter().enumerate() {
        out[k] = table.get(name).ok_or_else(|| {
            SurfaceError::Input(format!(
                "{what}: no '{name}' property; is it a thaw particle frame?"
            ))
        })?;
    }
    Ok(out)
}

/// Reconstruct both surfaces of a particle frame read with [`read_ply`]; `what` names the
/// frame in errors.
pub fn reconstruct_frame(
    table: &PlyTable,
    params: &SurfaceParams,
    what: &str,
) -> Result<FrameSurfaces, SurfaceError> {
    params.check()?;
    let [x, y, z, t, phase] = columns(table, what)?;
    let mut out = FrameSurfaces::default();
    for kind in SurfaceKind::ALL {
        let mut pos = Vec::new();
        let mut temp = Vec::new();
        for i in 0..table.count {
            let code = phase[i];
            let ph = Phase::ALL.into_iter().find(|p| *p as u8 as f64 == code);
            if ph.is_some_and(|p| kind.includes(p)) {
                pos.push(DVec3::new(x[i], y[i], z[i]));
                temp.push(t[i]);
            }
        }
        let mesh =
            reconstruct(&pos, &temp, params).map_err(|message| SurfaceError::Reconstruction {
                kind: kind.name(),
                what: what.to_string(),
                message,
            })?;
        match kind {
            SurfaceKind::Water => out.water = mesh,
            SurfaceKind::Ice => out.ice = mesh,
        }
    }
    Ok(out)
}

/// Write a frame's surfaces into `surfaces_dir` as `water_NNNNN.ply` and `ice_NNNNN.ply`;
/// a kind without a mesh gets no file (an old one is removed). Returns the files written.
pub fn write_frame_surfaces(
    surfaces_dir: &Path,
    frame: u64,
    surfaces: &FrameSurfaces,
) -> Result<Vec<PathBuf>, SurfaceError> {
    let mut written = Vec::new();
    for kind in SurfaceKind::ALL {
        let path = surfaces_dir.join(kind.file_name(frame));
        match surfaces.get(kind) {
            Some(mesh) => {
                let comment = format!(
                    "thaw {} {} surface of frame {frame}",
                    crate::VERSION,
                    kind.name()
                );
                write_atomic(&path, &mesh_io::encode_surface(mesh, &comment))?;
                written.push(path);
            }
            None => match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(OutputError::Write { path, source }.into()),
            },
        }
    }
    Ok(written)
}

/// The particle spacing `d`, m, of a run, from the `[simulation] particle_spacing` of its
/// `scene.toml` (default 0.005 m when the key is absent, as in the scene format).
pub fn run_particle_spacing(dir: &Path) -> Result<f64, SurfaceError> {
    let path = dir.join("scene.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        SurfaceError::Input(format!(
            "cannot read {}: {e}; is {} the output directory of `thaw run`?",
            path.display(),
            dir.display()
        ))
    })?;
    let table: toml::Table = toml::from_str(&text)
        .map_err(|e| SurfaceError::Input(format!("{}: {e}", path.display())))?;
    let value = table
        .get("simulation")
        .and_then(|s| s.get("particle_spacing"));
    let d = match value {
        None => crate::scene::SimulationSpec::default().particle_spacing,
        Some(v) => v
            .as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .ok_or_else(|| {
                SurfaceError::Input(format!(
                    "{}: simulation.particle_spacing is not a number",
                    path.display()
                ))
            })?,
    };
    if !(d.is_finite() && d > 0.0) {
        return Err(SurfaceError::Input(format!(
            "{}: simulation.particle_spacing = {d} must be a positive length in m",
            path.display()
        )));
    }
    Ok(d)
}

/// The particle frames `DIR/frames/particles_NNNNN.ply` of a run, sorted by number.
pub fn list_particle_frames(dir: &Path) -> Result<Vec<(u64, PathBuf)>, SurfaceError> {
    if !dir.is_dir() {
        return Err(SurfaceError::Input(format!(
            "{} is not a directory; give the output directory of `thaw run` (e.g. out/ice-cube)",
            dir.display()
        )));
    }
    let frames_dir = dir.join("frames");
    let entries = std::fs::read_dir(&frames_dir).map_err(|e| {
        SurfaceError::Input(format!(
            "cannot read {}: {e}; is {} the output directory of `thaw run`?",
            frames_dir.display(),
            dir.display()
        ))
    })?;
    let mut frames: Vec<(u64, PathBuf)> = entries
        .filter_map(Result::ok)
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = name
                .strip_prefix("particles_")?
                .strip_suffix(".ply")?
                .parse()
                .ok()?;
            Some((n, e.path()))
        })
        .collect();
    frames.sort();
    Ok(frames)
}

/// What [`reconstruct_run`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunSurfaces {
    /// `DIR/surfaces`.
    pub dir: PathBuf,
    /// Frames reconstructed.
    pub frames: usize,
    /// Files written.
    pub files: usize,
    /// Triangles written, over all files.
    pub triangles: usize,
}

/// Reconstruct the surfaces of every particle frame of run directory `dir` whose number is
/// in `frames` (all when `None`) into `DIR/surfaces/`, with parameters from the run's
/// particle spacing. `on_progress(done, total, frame)` is called after each frame.
pub fn reconstruct_run(
    dir: &Path,
    frames: Option<RangeInclusive<u64>>,
    mut on_progress: impl FnMut(usize, usize, u64),
) -> Result<RunSurfaces, SurfaceError> {
    let all = list_particle_frames(dir)?;
    if all.is_empty() {
        return Err(SurfaceError::Input(format!(
            "{} has no particle frames (frames/particles_NNNNN.ply); run `thaw run` first",
            dir.display()
        )));
    }
    let selected: Vec<(u64, PathBuf)> = match &frames {
        Some(r) => all.iter().filter(|(n, _)| r.contains(n)).cloned().collect(),
        None => all.clone(),
    };
    if selected.is_empty() {
        let (first, last) = (all[0].0, all[all.len() - 1].0);
        let want = frames.map(|r| format!("{}..{}", r.start(), r.end()));
        return Err(SurfaceError::Input(format!(
            "no frame of {} is in --frames {}; it has frames {first} to {last}",
            dir.display(),
            want.unwrap_or_default()
        )));
    }
    let params = SurfaceParams::from_spacing(run_particle_spacing(dir)?);
    let out_dir = dir.join("surfaces");
    create_dir(&out_dir)?;
    let mut summary = RunSurfaces {
        dir: out_dir.clone(),
        ..RunSurfaces::default()
    };
    let total = selected.len();
    for (k, (n, path)) in selected.iter().enumerate() {
        let table = read_ply(path)?;
        let what = path.display().to_string();
        let surfaces = reconstruct_frame(&table, &params, &what)?;
        summary.files += write_frame_surfaces(&out_dir, *n, &surfaces)?.len();
        summary.triangles += SurfaceKind::ALL
            .iter()
            .filter_map(|kind| surfaces.get(*kind))
            .map(|m| m.triangles.len())
            .sum::<usize>();
        summary.frames += 1;
        on_progress(k + 1, total, *n);
    }
    Ok(summary)
}

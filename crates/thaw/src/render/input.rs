//! What the renderer reads from a run directory: the frame files, the particles of a
//! frame, and what `DIR/scene.toml` says about spacing, ground and camera. Also the
//! parsers of the renderer's command-line values (`--size`, `--frames`).

use super::RenderError;
use crate::materials::Phase;
use crate::output::ply::{PlyTable, read_ply};
use crate::scene::{RenderSpec, SceneFile};
use glam::Vec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Melting point assumed when the scene does not override it, K.
pub const DEFAULT_MELTING_POINT: f64 = 273.15;

/// One frame file of a run: `DIR/frames/particles_NNNNN.ply`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FrameFile {
    /// Frame number `NNNNN`.
    pub number: u64,
    /// Path of the file.
    pub path: PathBuf,
}

/// The particles of one frame, as far as pictures need them.
#[derive(Clone, Debug, Default)]
pub struct ParticleFrame {
    /// Frame number.
    pub number: u64,
    /// Simulated (mechanical) time of the frame, s, when the file records it.
    pub time: Option<f64>,
    /// Thermal time of the frame (the thermal clock, `S_f` times faster), s.
    pub thermal_time: Option<f64>,
    /// Particle centres, m.
    pub position: Vec<Vec3>,
    /// Phase codes: 0 ice, 1 snow, 2 water, 3 rigid.
    pub phase: Vec<u8>,
    /// Temperatures, K.
    pub temperature: Vec<f32>,
    /// Index of the scene object each particle came from (the order of `[[object]]`);
    /// empty when the file does not say.
    pub object: Vec<i32>,
}

impl ParticleFrame {
    /// The frame in a PLY table with at least `x`, `y`, `z`; `phase` defaults to ice and
    /// `temperature` to the melting point where the table lacks them.
    pub fn from_table(table: &PlyTable, number: u64) -> Result<ParticleFrame, String> {
        let col = |name: &str| {
            table
                .get(name)
                .ok_or_else(|| format!("no '{name}' property in the vertex element"))
        };
        let (x, y, z) = (col("x")?, col("y")?, col("z")?);
        let position = (0..table.count)
            .map(|i| Vec3::new(x[i] as f32, y[i] as f32, z[i] as f32))
            .collect();
        let phase = match table.get("phase") {
            Some(p) => p.iter().map(|&v| v.clamp(0.0, 255.0) as u8).collect(),
            None => vec![0; table.count],
        };
        let temperature = match table.get("temperature") {
            Some(t) => t.iter().map(|&v| v as f32).collect(),
            None => vec![DEFAULT_MELTING_POINT as f32; table.count],
        };
        let object = match table.get("object") {
            Some(o) => o
                .iter()
                .map(|&v| {
                    if v.is_finite() {
                        v.clamp(-1.0, i32::MAX as f64) as i32
                    } else {
                        -1
                    }
                })
                .collect(),
            None => Vec::new(),
        };
        let (time, thermal_time) = times_in_comments(&table.comments);
        Ok(ParticleFrame {
            number,
            time,
            thermal_time,
            position,
            phase,
            temperature,
            object,
        })
    }

    /// Whether particle `i` belongs to one of the objects `see_through` marks (indexed by
    /// object): a rigid particle of a fixed rigid object, drawn see-through.
    pub fn is_see_through(&self, i: usize, see_through: &[bool]) -> bool {
        self.phase.get(i) == Some(&(Phase::Rigid as u8))
            && self
                .object
                .get(i)
                .and_then(|&o| usize::try_from(o).ok())
                .and_then(|o| see_through.get(o))
                .copied()
                .unwrap_or(false)
    }

    /// Smallest boxes holding the finite particle centres that are not see-through and
    /// those that are (see [`ParticleFrame::is_see_through`]), m; `None` for an empty set.
    pub fn split_bounds(&self, see_through: &[bool]) -> [Option<(Vec3, Vec3)>; 2] {
        let mut lo = [Vec3::splat(f32::INFINITY); 2];
        let mut hi = [Vec3::splat(f32::NEG_INFINITY); 2];
        for (i, p) in self.position.iter().enumerate() {
            if p.is_finite() {
                let k = self.is_see_through(i, see_through) as usize;
                lo[k] = lo[k].min(*p);
                hi[k] = hi[k].max(*p);
            }
        }
        [0, 1].map(|k| lo[k].is_finite().then_some((lo[k], hi[k])))
    }

    /// Read a frame file.
    pub fn read(file: &FrameFile) -> Result<ParticleFrame, RenderError> {
        let table = read_ply(&file.path).map_err(RenderError::Frame)?;
        ParticleFrame::from_table(&table, file.number)
            .map_err(|message| RenderError::Input(format!("{}: {message}", file.path.display())))
    }

    /// Smallest box holding every finite particle centre, m; `None` for no particles.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for p in self.position.iter().filter(|p| p.is_finite()) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        lo.is_finite().then_some((lo, hi))
    }

    /// Coldest and hottest finite temperature, K.
    pub fn temperature_range(&self) -> Option<(f64, f64)> {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for &t in self.temperature.iter().filter(|t| t.is_finite()) {
            lo = lo.min(t as f64);
            hi = hi.max(t as f64);
        }
        lo.is_finite().then_some((lo, hi))
    }
}

/// The `time` and `thermal_time` values (s) that thaw writes into a frame's PLY comment.
fn times_in_comments(comments: &[String]) -> (Option<f64>, Option<f64>) {
    let mut time = None;
    let mut thermal = None;
    for c in comments {
        let words: Vec<&str> = c.split_whitespace().collect();
        for w in words.windows(2) {
            match w[0] {
                "time" => time = w[1].parse().ok().or(time),
                "thermal_time" => thermal = w[1].parse().ok().or(thermal),
                _ => {}
            }
        }
    }
    (time, thermal)
}

/// The frame files of run directory `dir`, in frame order.
pub fn list_frames(dir: &Path) -> Result<Vec<FrameFile>, RenderError> {
    if !dir.is_dir() {
        return Err(RenderError::Input(format!(
            "{} is not a directory; give the output directory of `thaw run` (e.g. out/ice-cube)",
            dir.display()
        )));
    }
    let frames_dir = dir.join("frames");
    let entries = std::fs::read_dir(&frames_dir).map_err(|e| {
        RenderError::Input(format!(
            "cannot read {}: {e}; is {} the output directory of `thaw run`?",
            frames_dir.display(),
            dir.display()
        ))
    })?;
    let mut frames: Vec<FrameFile> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let number = name
                .strip_prefix("particles_")?
                .strip_suffix(".ply")?
                .parse()
                .ok()?;
            Some(FrameFile {
                number,
                path: e.path(),
            })
        })
        .collect();
    frames.sort_by_key(|f| f.number);
    if frames.is_empty() {
        return Err(RenderError::Input(format!(
            "no frames in {} (expected particles_NNNNN.ply files written by `thaw run`)",
            frames_dir.display()
        )));
    }
    Ok(frames)
}

/// What the renderer takes from a run's `scene.toml`. Absent or unreadable, everything
/// is `None` and the renderer estimates what it needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunInfo {
    /// `[simulation] particle_spacing`, m.
    pub particle_spacing: Option<f64>,
    /// `[ground] height`, m, when the scene has a ground.
    pub ground: Option<f64>,
    /// The `[render]` camera table.
    pub render: Option<RenderSpec>,
    /// Frames per simulated second, 1/s.
    pub frame_rate: Option<f64>,
    /// Melting point of ice, K.
    pub melting_point: f64,
    /// For each scene object (in the order of `[[object]]`, the particles' `object`
    /// property): whether it is a fixed rigid object, which the pictures draw see-through
    /// where it hides the rest. Empty when `scene.toml` is missing.
    pub see_through: Vec<bool>,
    /// Problems met reading `scene.toml` (the picture is still drawn, without its help).
    pub warnings: Vec<String>,
}

impl RunInfo {
    /// What a scene file says.
    pub fn from_scene(file: &SceneFile) -> RunInfo {
        RunInfo {
            particle_spacing: Some(file.simulation.particle_spacing)
                .filter(|d| d.is_finite() && *d > 0.0),
            ground: file.ground.as_ref().map(|g| g.height),
            render: file.render.clone(),
            frame_rate: Some(file.simulation.frame_rate).filter(|r| r.is_finite() && *r > 0.0),
            melting_point: file
                .materials
                .ice
                .as_ref()
                .and_then(|m| m.melting_point)
                .unwrap_or(DEFAULT_MELTING_POINT),
            see_through: file
                .objects
                .iter()
                .map(|o| o.fixed && o.material == Phase::Rigid)
                .collect(),
            warnings: Vec::new(),
        }
    }

    /// Read `dir/scene.toml`. A missing or unparsable file gives empty information and a
    /// warning, never an error: the frames alone are enough to draw.
    pub fn read(dir: &Path) -> RunInfo {
        let path = dir.join("scene.toml");
        let empty = |warning: String| RunInfo {
            melting_point: DEFAULT_MELTING_POINT,
            warnings: vec![warning],
            ..RunInfo::default()
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) => {
                return empty(format!(
                    "cannot read {}: {e}; estimating the particle spacing, drawing no ground",
                    path.display()
                ));
            }
        };
        match toml::from_str::<SceneFile>(&text) {
            Ok(file) => RunInfo::from_scene(&file),
            Err(e) => empty(format!(
                "{}: {}; estimating the particle spacing, drawing no ground",
                path.display(),
                e.message()
            )),
        }
    }
}

/// Median distance from a sample of particles to their nearest neighbour, m: the particle
/// spacing of a voxelised scene. `None` with fewer than two distinct positions.
pub fn estimate_spacing(position: &[Vec3]) -> Option<f32> {
    let n = position.len();
    if n < 2 {
        return None;
    }
    let samples = n.min(256);
    let mut nearest: Vec<f32> = (0..samples)
        .into_par_iter()
        .filter_map(|s| {
            let i = s * n / samples;
            let p = position[i];
            position
                .iter()
                .map(|q| q.distance_squared(p))
                .filter(|&d| d > 0.0 && d.is_finite())
                .min_by(f32::total_cmp)
        })
        .collect();
    if nearest.is_empty() {
        return None;
    }
    nearest.sort_by(f32::total_cmp);
    Some(nearest[nearest.len() / 2].sqrt())
}

/// A range of frame numbers, both ends included; an absent end is open.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameRange {
    /// First frame drawn.
    pub first: Option<u64>,
    /// Last frame drawn.
    pub last: Option<u64>,
}

impl FrameRange {
    /// Whether frame `n` is in the range.
    pub fn contains(&self, n: u64) -> bool {
        self.first.is_none_or(|a| n >= a) && self.last.is_none_or(|b| n <= b)
    }
}

impl std::str::FromStr for FrameRange {
    type Err = RenderError;

    /// `A..B` (A to B, both included), `A..`, `..B`, or a single frame `N`.
    fn from_str(s: &str) -> Result<FrameRange, RenderError> {
        let bad = || {
            RenderError::Input(format!(
                "--frames '{s}': expected A..B (frames A to B, both included), A.., ..B or N"
            ))
        };
        let num = |t: &str| -> Result<Option<u64>, RenderError> {
            let t = t.trim();
            if t.is_empty() {
                Ok(None)
            } else {
                t.parse().map(Some).map_err(|_| bad())
            }
        };
        let range = match s.split_once("..") {
            Some((a, b)) => {
                let b = b.strip_prefix('=').unwrap_or(b);
                FrameRange {
                    first: num(a)?,
                    last: num(b)?,
                }
            }
            None => {
                let n = num(s)?.ok_or_else(bad)?;
                FrameRange {
                    first: Some(n),
                    last: Some(n),
                }
            }
        };
        if let (Some(a), Some(b)) = (range.first, range.last)
            && a > b
        {
            return Err(RenderError::Input(format!(
                "--frames '{s}': the first frame {a} is after the last {b}"
            )));
        }
        Ok(range)
    }
}

/// Largest picture side accepted, pixels.
pub const MAX_SIDE: u32 = 8192;

/// Parse a picture size `WxH` in pixels, each side 16..=8192.
pub fn parse_size(s: &str) -> Result<(u32, u32), RenderError> {
    let bad = |why: &str| RenderError::Input(format!("--size '{s}': {why}"));
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| bad("expected WIDTHxHEIGHT in pixels, e.g. 1280x720"))?;
    let side = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| bad("expected WIDTHxHEIGHT in pixels, e.g. 1280x720"))
    };
    let (w, h) = (side(w)?, side(h)?);
    if !(16..=MAX_SIDE).contains(&w) || !(16..=MAX_SIDE).contains(&h) {
        return Err(bad(&format!("each side must be 16 to {MAX_SIDE} pixels")));
    }
    Ok((w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_say_why() {
        assert_eq!(parse_size("800x600").ok(), Some((800, 600)));
        assert_eq!(parse_size("64X48").ok(), Some((64, 48)));
        for bad in [
            "800",
            "x600",
            "800x",
            "0x10",
            "10x10",
            "99999x100",
            "axb",
            "-5x20",
        ] {
            let e = parse_size(bad)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains("--size"), "{bad}: {e}");
        }
    }

    #[test]
    fn frame_ranges_include_both_ends() {
        let r: FrameRange = "3..5".parse().unwrap_or_default();
        assert!(!r.contains(2) && r.contains(3) && r.contains(5) && !r.contains(6));
        let r: FrameRange = "..=2".parse().unwrap_or_default();
        assert!(r.contains(0) && r.contains(2) && !r.contains(3));
        let r: FrameRange = "7".parse().unwrap_or_default();
        assert!(r.contains(7) && !r.contains(8));
        let r: FrameRange = "4..".parse().unwrap_or_default();
        assert!(r.contains(1000) && !r.contains(3));
        for bad in ["5..3", "a..b", "", "1..2..3"] {
            assert!(bad.parse::<FrameRange>().is_err(), "{bad}");
        }
    }

    #[test]
    fn spacing_is_estimated_from_a_lattice() {
        let d = 0.0025;
        let mut p = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                for k in 0..8 {
                    p.push(Vec3::new(i as f32, j as f32, k as f32) * d);
                }
            }
        }
        let e = estimate_spacing(&p).unwrap_or(0.0);
        assert!((e - d).abs() < 1e-6, "{e}");
        assert_eq!(estimate_spacing(&p[..1]), None);
    }

    #[test]
    fn times_come_from_the_frame_comment() {
        let c = vec!["thaw 0.1.0 frame 3 time 3e-1 s thermal_time 3e2 s".to_string()];
        assert_eq!(times_in_comments(&c), (Some(0.3), Some(300.0)));
        assert_eq!(times_in_comments(&[]), (None, None));
    }
}

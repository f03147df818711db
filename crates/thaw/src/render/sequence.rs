//! Rendering a whole run directory: survey the frames (bounds, temperatures, phases),
//! set up one [`Renderer`] for all of them, then draw frames in parallel and write PNG
//! files, a GIF and an MP4 in frame order. Also the preview `thaw run` leaves behind.

use super::RenderError;
use super::animation::{GifFrame, GifWriter, Mp4Writer, check_ffmpeg, encode_png, write_png};
use super::camera::Camera;
use super::colormap::{ColorMode, TemperatureScale};
use super::input::{FrameFile, FrameRange, ParticleFrame, RunInfo, estimate_spacing, list_frames};
use super::raster::{Coloring, Renderer};
use crate::materials::Phase;
use crate::output::atomic::{create_dir, write_atomic};
use glam::Vec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Frame rate assumed when `scene.toml` gives none, 1/s.
const FALLBACK_FRAME_RATE: f64 = 10.0;
/// Spacing assumed when neither `scene.toml` nor the particles tell, m.
const FALLBACK_SPACING: f32 = 0.005;

/// What all frames of a run together look like.
#[derive(Clone, Debug, PartialEq)]
pub struct Survey {
    /// Box the camera frames, m: the particles of the run's first frame, the scene as
    /// set up. (Later frames are not used: a few particles of spray would shrink
    /// everything else to a dot.)
    pub bounds: Option<(Vec3, Vec3)>,
    /// Box of the first frame's particles that are not see-through (water, ice, snow,
    /// rigid bodies that move), m; `None` when there are none.
    pub moving: Option<(Vec3, Vec3)>,
    /// Box of the first frame's see-through particles (fixed rigid objects; see
    /// [`RunInfo::see_through`]), m; `None` when there are none.
    pub fixed: Option<(Vec3, Vec3)>,
    /// Coldest and hottest temperature, K.
    pub temperature: Option<(f64, f64)>,
    /// Which phase codes 0..=3 occur.
    pub phases: [bool; 4],
    /// Particle spacing, m: from the scene, else estimated from the first frame.
    pub spacing: f32,
}

impl Survey {
    /// Read `frames` (in parallel) and sum them up; the camera frames `first`, the first
    /// frame of the run.
    pub fn of(
        frames: &[FrameFile],
        first: &FrameFile,
        info: &RunInfo,
    ) -> Result<Survey, RenderError> {
        struct One {
            temperature: Option<(f64, f64)>,
            phases: [bool; 4],
        }
        let each: Vec<One> = frames
            .par_iter()
            .map(|f| {
                let p = ParticleFrame::read(f)?;
                let mut phases = [false; 4];
                for &c in &p.phase {
                    if let Some(slot) = phases.get_mut(c as usize) {
                        *slot = true;
                    }
                }
                Ok(One {
                    temperature: p.temperature_range(),
                    phases,
                })
            })
            .collect::<Result<_, RenderError>>()?;
        let first = ParticleFrame::read(first)?;
        let [moving, fixed] = first.split_bounds(&info.see_through);
        let mut s = Survey {
            bounds: first.bounds(),
            moving,
            fixed,
            temperature: None,
            phases: [false; 4],
            spacing: FALLBACK_SPACING,
        };
        for o in each {
            s.temperature = match (s.temperature, o.temperature) {
                (Some((a, b)), Some((c, d))) => Some((a.min(c), b.max(d))),
                (x, y) => x.or(y),
            };
            for k in 0..4 {
                s.phases[k] |= o.phases[k];
            }
        }
        s.spacing = match info.particle_spacing {
            Some(d) => d as f32,
            None => estimate_spacing(&first.position).unwrap_or(FALLBACK_SPACING),
        };
        Ok(s)
    }

    /// A renderer for pictures of `width`×`height` pixels of these frames. Its camera is
    /// the `[render]` table's where it has one; the automatic one frames the scene or,
    /// with fixed rigid objects in it, the particles that move among them, looking into
    /// the fixed ones where they hold the rest ([`Camera::framing_into`]). Fixed rigid
    /// objects are drawn see-through where they hide the rest.
    pub fn renderer(&self, info: &RunInfo, color: ColorMode, width: u32, height: u32) -> Renderer {
        let radius = 0.5 * self.spacing;
        let (mut lo, mut hi) = self
            .bounds
            .unwrap_or((Vec3::new(-0.05, 0.0, -0.05), Vec3::new(0.05, 0.1, 0.05)));
        lo -= Vec3::splat(radius);
        hi += Vec3::splat(radius);
        let ground = info.ground.map(|g| g as f32);
        if let Some(g) = ground {
            lo.y = lo.y.min(g);
            hi.y = hi.y.max(g);
        }
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        let mut r = Renderer::new(width, height, radius, (lo, hi));
        r.camera = Camera::from_spec_or(info.render.as_ref(), |fov| {
            match (self.moving, self.fixed) {
                (Some((mut mlo, mut mhi)), Some((flo, fhi))) => {
                    mlo -= Vec3::splat(radius);
                    mhi += Vec3::splat(radius);
                    if let Some(g) = ground {
                        mlo.y = mlo.y.min(g);
                    }
                    let fixed = (flo - Vec3::splat(radius), fhi + Vec3::splat(radius));
                    Camera::framing_into((mlo, mhi), fixed, aspect, fov)
                }
                _ => Camera::framing(lo, hi, aspect, fov),
            }
        });
        r.see_through = info.see_through.clone();
        r.ground = ground;
        r.coloring = match color {
            ColorMode::Phase => Coloring::Phase,
            ColorMode::Temperature => {
                let (a, b) = self
                    .temperature
                    .unwrap_or((info.melting_point, info.melting_point));
                Coloring::Temperature(
                    TemperatureScale::covering(a, b, info.melting_point).rounded(),
                )
            }
        };
        r.key = Phase::ALL
            .into_iter()
            .filter(|p| self.phases[*p as usize])
            .collect();
        r
    }
}

/// Options of [`render_dir`] (`thaw render`).
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Picture width, pixels.
    pub width: u32,
    /// Picture height, pixels.
    pub height: u32,
    /// How particles are coloured.
    pub color: ColorMode,
    /// Which frames to draw.
    pub frames: FrameRange,
    /// Write `DIR/render/frame_NNNNN.png`.
    pub png: bool,
    /// Also write an animated GIF here.
    pub gif: Option<PathBuf>,
    /// Also write an MP4 here (needs `ffmpeg`).
    pub mp4: Option<PathBuf>,
    /// Samples per pixel along each axis, 1..=4.
    pub supersample: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 1280,
            height: 720,
            color: ColorMode::Phase,
            frames: FrameRange::default(),
            png: true,
            gif: None,
            mp4: None,
            supersample: 2,
        }
    }
}

/// What [`render_dir`] wrote.
#[derive(Clone, Debug, Default)]
pub struct RenderSummary {
    /// Frames drawn.
    pub frames: usize,
    /// Directory of the PNG frames, when written.
    pub png_dir: Option<PathBuf>,
    /// The GIF, when written.
    pub gif: Option<PathBuf>,
    /// The MP4, when written.
    pub mp4: Option<PathBuf>,
    /// Problems that did not stop the rendering.
    pub warnings: Vec<String>,
}

/// File name of the picture of frame `n` in `DIR/render/`.
pub fn render_file_name(n: u64) -> String {
    format!("frame_{n:05}.png")
}

/// One drawn frame, encoded for each output that wants it.
struct Drawn {
    number: u64,
    png: Option<Vec<u8>>,
    gif: Option<GifFrame>,
}

/// Draw the frames of run directory `dir` as `options` say. `progress(done, total)` is
/// called after each frame is written.
pub fn render_dir(
    dir: &Path,
    options: &RenderOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<RenderSummary, RenderError> {
    if options.mp4.is_some() {
        check_ffmpeg()?;
    }
    let all = list_frames(dir)?;
    let (first, last) = (all[0].number, all[all.len() - 1].number);
    let frames: Vec<FrameFile> = all
        .iter()
        .filter(|f| options.frames.contains(f.number))
        .cloned()
        .collect();
    if frames.is_empty() {
        return Err(RenderError::Input(format!(
            "no frames of {} in the range asked for; it has frames {first} to {last}",
            dir.display()
        )));
    }
    let info = RunInfo::read(dir);
    let survey = Survey::of(&frames, &all[0], &info)?;
    let mut renderer = survey.renderer(&info, options.color, options.width, options.height);
    renderer.supersample = options.supersample;
    let rate = info.frame_rate.unwrap_or(FALLBACK_FRAME_RATE);
    let png_dir = options.png.then(|| dir.join("render"));
    if let Some(d) = &png_dir {
        create_dir(d).map_err(RenderError::Output)?;
    }
    let mut gif = match &options.gif {
        Some(p) => Some(GifWriter::new(
            p,
            options.width,
            options.height,
            1.0 / rate,
        )?),
        None => None,
    };
    let mut mp4 = match &options.mp4 {
        Some(p) => Some(Mp4Writer::start(p, rate)?),
        None => None,
    };
    let want_png = options.png || options.mp4.is_some();
    let want_gif = gif.is_some();
    let chunk = 2 * rayon::current_num_threads().max(1);
    let mut done = 0;
    for group in frames.chunks(chunk) {
        let drawn: Vec<Drawn> = group
            .par_iter()
            .map(|f| {
                let img = renderer.render(&ParticleFrame::read(f)?);
                Ok(Drawn {
                    number: f.number,
                    png: if want_png {
                        Some(encode_png(&img)?)
                    } else {
                        None
                    },
                    gif: if want_gif {
                        Some(GifFrame::quantize(&img)?)
                    } else {
                        None
                    },
                })
            })
            .collect::<Result<_, RenderError>>()?;
        for d in drawn {
            if let (Some(dir), Some(png)) = (&png_dir, &d.png) {
                write_atomic(&dir.join(render_file_name(d.number)), png)
                    .map_err(RenderError::Output)?;
            }
            if let (Some(m), Some(png)) = (mp4.as_mut(), &d.png) {
                m.push(png)?;
            }
            if let (Some(g), Some(frame)) = (gif.as_mut(), d.gif) {
                g.push(frame)?;
            }
            done += 1;
            progress(done, frames.len());
        }
    }
    Ok(RenderSummary {
        frames: frames.len(),
        png_dir,
        gif: gif.map(GifWriter::finish).transpose()?,
        mp4: mp4.map(Mp4Writer::finish).transpose()?,
        warnings: info.warnings,
    })
}

/// Options of [`write_preview`].
#[derive(Clone, Debug)]
pub struct PreviewOptions {
    /// Size of `preview.gif`, pixels.
    pub gif_size: (u32, u32),
    /// Size of `preview.png`, pixels.
    pub png_size: (u32, u32),
    /// Most frames in the GIF; longer runs are subsampled evenly.
    pub max_frames: usize,
    /// Samples per pixel along each axis, 1..=4.
    pub supersample: u32,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            gif_size: (480, 360),
            png_size: (800, 600),
            max_frames: 60,
            supersample: 2,
        }
    }
}

/// What [`write_preview`] wrote.
#[derive(Clone, Debug)]
pub struct Preview {
    /// `DIR/preview.gif`.
    pub gif: PathBuf,
    /// `DIR/preview.png`: the last frame.
    pub png: PathBuf,
    /// Frames in the GIF.
    pub frames: usize,
    /// Problems that did not stop the preview.
    pub warnings: Vec<String>,
}

/// At most `max` items of `items`, evenly spaced, first and last included.
pub fn subsample<T: Clone>(items: &[T], max: usize) -> Vec<T> {
    let n = items.len();
    let k = max.max(2).min(n);
    if k == n {
        return items.to_vec();
    }
    (0..k)
        .map(|i| items[(i * (n - 1) + (k - 1) / 2) / (k - 1)].clone())
        .collect()
}

/// Write `dir/preview.gif` (every frame, subsampled to at most `max_frames`) and
/// `dir/preview.png` (the last frame), coloured by phase.
pub fn write_preview(dir: &Path, options: &PreviewOptions) -> Result<Preview, RenderError> {
    let all = list_frames(dir)?;
    let picked = subsample(&all, options.max_frames);
    let info = RunInfo::read(dir);
    let survey = Survey::of(&picked, &all[0], &info)?;
    let (gw, gh) = options.gif_size;
    let mut small = survey.renderer(&info, ColorMode::Phase, gw, gh);
    small.supersample = options.supersample;
    let (pw, ph) = options.png_size;
    let mut large = survey.renderer(&info, ColorMode::Phase, pw, ph);
    large.supersample = options.supersample;
    let rate = info.frame_rate.unwrap_or(FALLBACK_FRAME_RATE);
    let span = (all[all.len() - 1].number - all[0].number) as f64;
    let step = span / (picked.len().max(2) - 1) as f64;
    let gif_path = dir.join("preview.gif");
    let mut gif = GifWriter::new(&gif_path, gw, gh, step.max(1.0) / rate)?;
    let frames: Vec<GifFrame> = picked
        .par_iter()
        .map(|f| GifFrame::quantize(&small.render(&ParticleFrame::read(f)?)))
        .collect::<Result<_, RenderError>>()?;
    let count = frames.len();
    for f in frames {
        gif.push(f)?;
    }
    gif.finish()?;
    let png_path = dir.join("preview.png");
    let last = &all[all.len() - 1];
    write_png(&png_path, &large.render(&ParticleFrame::read(last)?))?;
    Ok(Preview {
        gif: gif_path,
        png: png_path,
        frames: count,
        warnings: info.warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsampling_is_even_and_keeps_both_ends() {
        let v: Vec<u32> = (0..101).collect();
        let s = subsample(&v, 60);
        assert_eq!(s.len(), 60);
        assert_eq!((s[0], s[59]), (0, 100));
        assert!(s.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] <= 2));
        assert_eq!(subsample(&v[..5], 60), vec![0, 1, 2, 3, 4]);
        assert_eq!(subsample(&v[..1], 60), vec![0]);
        assert_eq!(subsample(&v, 2), vec![0, 100]);
    }
}

//! Pictures to files: PNG encoding, animated GIF (palettes quantised per frame with the
//! `gif` crate's NeuQuant), and MP4 through an `ffmpeg` process fed PNG frames on its
//! standard input. Every file appears under its final name only when complete.

use super::RenderError;
use crate::output::atomic::write_atomic;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageEncoder, RgbImage};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// Encode a picture as PNG bytes.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, RenderError> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| RenderError::Encode(format!("PNG: {e}")))?;
    Ok(out)
}

/// Write a picture as a PNG file, atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<(), RenderError> {
    write_atomic(path, &encode_png(img)?).map_err(RenderError::Output)
}

/// One GIF frame, its colours already reduced to a palette of 256.
pub struct GifFrame(gif::Frame<'static>);

impl GifFrame {
    /// Quantise a picture. Frames can be quantised in parallel, then added in order.
    pub fn quantize(img: &RgbImage) -> Result<GifFrame, RenderError> {
        let (w, h) = gif_size(img.width(), img.height())?;
        Ok(GifFrame(gif::Frame::from_rgb_speed(w, h, img.as_raw(), 10)))
    }
}

fn gif_size(width: u32, height: u32) -> Result<(u16, u16), RenderError> {
    match (u16::try_from(width), u16::try_from(height)) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(RenderError::Input(format!(
            "a GIF is at most 65535 pixels on a side, not {width}x{height}"
        ))),
    }
}

/// An animated GIF being built in memory, looping forever.
pub struct GifWriter {
    encoder: gif::Encoder<Vec<u8>>,
    path: PathBuf,
    width: u32,
    height: u32,
    delay: u16,
    frames: usize,
}

impl GifWriter {
    /// A GIF of `width`×`height` pixels to be written to `path`, showing each frame for
    /// `frame_seconds` s (rounded to GIF's hundredths, at least 0.02 s).
    pub fn new(
        path: &Path,
        width: u32,
        height: u32,
        frame_seconds: f64,
    ) -> Result<GifWriter, RenderError> {
        let (w, h) = gif_size(width, height)?;
        let gif_err = |e: gif::EncodingError| RenderError::Encode(format!("GIF: {e}"));
        let mut encoder = gif::Encoder::new(Vec::new(), w, h, &[]).map_err(gif_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        let cs = (frame_seconds * 100.0).round();
        let delay = if cs.is_finite() {
            cs.clamp(2.0, 6000.0) as u16
        } else {
            10
        };
        Ok(GifWriter {
            encoder,
            path: path.to_path_buf(),
            width,
            height,
            delay,
            frames: 0,
        })
    }

    /// Delay between frames, hundredths of a second.
    pub fn delay(&self) -> u16 {
        self.delay
    }

    /// Append a frame, which must have the GIF's size.
    pub fn push(&mut self, frame: GifFrame) -> Result<(), RenderError> {
        let mut f = frame.0;
        if (f.width as u32, f.height as u32) != (self.width, self.height) {
            return Err(RenderError::Encode(format!(
                "GIF frame of {}x{} in a {}x{} GIF",
                f.width, f.height, self.width, self.height
            )));
        }
        f.delay = self.delay;
        self.encoder
            .write_frame(&f)
            .map_err(|e| RenderError::Encode(format!("GIF: {e}")))?;
        self.frames += 1;
        Ok(())
    }

    /// Write the file (atomically); returns its path.
    pub fn finish(self) -> Result<PathBuf, RenderError> {
        let bytes = self
            .encoder
            .into_inner()
            .map_err(|e| RenderError::Encode(format!("GIF: {e}")))?;
        write_atomic(&self.path, &bytes).map_err(RenderError::Output)?;
        Ok(self.path)
    }
}

/// How to get `ffmpeg`, for messages.
pub const FFMPEG_HINT: &str = "install it (Debian/Ubuntu: sudo apt-get install ffmpeg; macOS: brew install ffmpeg) \
     or leave out --mp4 and use --gif";

/// Check that `ffmpeg` can be started.
pub fn check_ffmpeg() -> Result<(), RenderError> {
    match Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
    {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => Err(RenderError::MissingTool(format!(
            "--mp4 needs ffmpeg, but `ffmpeg -version` failed ({s}); {FFMPEG_HINT}"
        ))),
        Err(e) => Err(RenderError::MissingTool(format!(
            "--mp4 needs ffmpeg, which is not on PATH ({e}); {FFMPEG_HINT}"
        ))),
    }
}

/// An MP4 being encoded by an `ffmpeg` child process from PNG frames.
pub struct Mp4Writer {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    errors: Option<std::thread::JoinHandle<String>>,
    temp: PathBuf,
    path: PathBuf,
}

impl Mp4Writer {
    /// Start `ffmpeg` writing `path` at `fps` frames per second (H.264 where the build has
    /// it, yuv420p so that players accept it).
    pub fn start(path: &Path, fps: f64) -> Result<Mp4Writer, RenderError> {
        check_ffmpeg()?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "video.mp4".into());
        let temp = path.with_file_name(format!(".{name}.tmp{}.mp4", std::process::id()));
        let fps = if fps.is_finite() && fps > 0.0 {
            fps
        } else {
            30.0
        };
        let mut child = Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "image2pipe",
                "-c:v",
                "png",
            ])
            .arg("-framerate")
            .arg(format!("{fps}"))
            .args(["-i", "-", "-pix_fmt", "yuv420p"])
            .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4"])
            .arg(&temp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                RenderError::MissingTool(format!("cannot start ffmpeg: {e}; {FFMPEG_HINT}"))
            })?;
        let stdin = child.stdin.take();
        let errors = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = s.read_to_string(&mut text);
                text
            })
        });
        Ok(Mp4Writer {
            child: Some(child),
            stdin,
            errors,
            temp,
            path: path.to_path_buf(),
        })
    }

    /// Send one frame, PNG bytes.
    pub fn push(&mut self, png: &[u8]) -> Result<(), RenderError> {
        let result = match self.stdin.as_mut() {
            Some(s) => s.write_all(png),
            None => Err(std::io::Error::other("ffmpeg's input is closed")),
        };
        if let Err(e) = result {
            let detail = self.stop();
            return Err(RenderError::Encode(format!(
                "ffmpeg stopped taking frames ({e}): {detail}"
            )));
        }
        Ok(())
    }

    /// Close ffmpeg's input, wait for it, and return what it said on stderr.
    fn stop(&mut self) -> String {
        drop(self.stdin.take());
        let status = self.child.take().map(|mut c| c.wait());
        let said = self
            .errors
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        match status {
            Some(Ok(s)) if s.success() => String::new(),
            Some(Ok(s)) => format!("ffmpeg exited with {s}: {}", said.trim()),
            Some(Err(e)) => format!("cannot wait for ffmpeg: {e}"),
            None => said,
        }
    }

    /// Finish the video and move it to its final name; returns its path.
    pub fn finish(mut self) -> Result<PathBuf, RenderError> {
        let detail = self.stop();
        if !detail.is_empty() {
            let _ = std::fs::remove_file(&self.temp);
            return Err(RenderError::Encode(format!(
                "{}: {detail}",
                self.path.display()
            )));
        }
        std::fs::rename(&self.temp, &self.path).map_err(|source| {
            RenderError::Output(crate::error::OutputError::Write {
                path: self.path.clone(),
                source,
            })
        })?;
        Ok(self.path.clone())
    }
}

impl Drop for Mp4Writer {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            drop(self.stdin.take());
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trips() {
        let mut img = RgbImage::new(20, 10);
        img.put_pixel(3, 4, image::Rgb([10, 200, 30]));
        let bytes = encode_png(&img).unwrap_or_default();
        let back = image::load_from_memory(&bytes).map(|i| i.to_rgb8());
        assert_eq!(back.ok(), Some(img));
    }

    #[test]
    fn gif_delay_is_clamped_and_sizes_are_checked() {
        let p = Path::new("/nonexistent/x.gif");
        let g = GifWriter::new(p, 10, 10, 0.001).map(|g| g.delay());
        assert_eq!(g.ok(), Some(2));
        let g = GifWriter::new(p, 10, 10, 0.1).map(|g| g.delay());
        assert_eq!(g.ok(), Some(10));
        assert!(GifWriter::new(p, 70000, 10, 0.1).is_err());
        let mut g = match GifWriter::new(p, 10, 10, 0.1) {
            Ok(g) => g,
            Err(e) => panic!("{e}"),
        };
        let wrong = GifFrame::quantize(&RgbImage::new(5, 5));
        assert!(wrong.is_ok_and(|f| g.push(f).is_err()));
    }
}

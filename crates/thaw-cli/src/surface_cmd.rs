//! `thaw surface DIR [--frames A..B]` and the surfaces of `thaw run --surface`: triangle
//! meshes of each frame's water and ice, written to `DIR/surfaces/` by the library.

use crate::InputError;
use std::io::IsTerminal;
use std::ops::RangeInclusive;
use std::path::Path;
use thaw::surface::{SurfaceError, reconstruct_run};

/// Parse `--frames`: `A..B` (frames A to B, both included, like `thaw render`), `A..`,
/// `..B` or a single frame `N`.
pub fn parse_frames(s: &str) -> Result<RangeInclusive<u64>, InputError> {
    let bad = || {
        InputError(format!(
            "--frames '{s}': expected A..B (frames A to B, both included), A.., ..B or N"
        ))
    };
    let num = |t: &str, open: u64| -> Result<u64, InputError> {
        let t = t.trim();
        if t.is_empty() {
            Ok(open)
        } else {
            t.parse().map_err(|_| bad())
        }
    };
    let (a, b) = match s.split_once("..") {
        Some((a, b)) => (num(a, 0)?, num(b.strip_prefix('=').unwrap_or(b), u64::MAX)?),
        None if !s.trim().is_empty() => {
            let n = num(s, 0)?;
            (n, n)
        }
        None => return Err(bad()),
    };
    if a > b {
        return Err(InputError(format!(
            "--frames '{s}': the first frame {a} is after the last {b}"
        )));
    }
    Ok(a..=b)
}

/// Reconstruct the surfaces of run directory `dir` (the frames in `frames`, all if `None`),
/// with a progress bar on a terminal unless `quiet`, and a summary line unless `quiet`.
pub fn surface(dir: &Path, frames: Option<&str>, quiet: bool) -> anyhow::Result<()> {
    let range = frames.map(parse_frames).transpose()?;
    let bar = if !quiet && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} surfaces {pos}/{len}  frame {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let started = std::time::Instant::now();
    let result = reconstruct_run(dir, range, |done, total, frame| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
            b.set_message(frame.to_string());
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let summary = result.map_err(|e| match e {
        SurfaceError::Input(m) => anyhow::Error::new(InputError(m)),
        other => anyhow::Error::new(other),
    })?;
    if !quiet {
        eprintln!(
            "surfaces of {} frames in {:.1} s: {} files, {} triangles -> {}",
            summary.frames,
            started.elapsed().as_secs_f64(),
            summary.files,
            summary.triangles,
            summary.dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_ranges_parse_like_render() {
        assert_eq!(parse_frames("3..5").ok(), Some(3..=5));
        assert_eq!(parse_frames("..=2").ok(), Some(0..=2));
        assert_eq!(parse_frames("7").ok(), Some(7..=7));
        assert_eq!(parse_frames("4..").ok(), Some(4..=u64::MAX));
        for bad in ["", "a..b", "5..3", "1..2..3", "-1"] {
            assert!(parse_frames(bad).is_err(), "{bad}");
        }
    }
}

//! Checkpoints: the full state of a run at a frame, to resume it with `thaw run --resume`.
//!
//! `DIR/checkpoint.bin` is written atomically ([`super::atomic`]) after every
//! `checkpoint_every` frames. Layout, integers little-endian:
//!
//! | bytes | content |
//! | --- | --- |
//! | 16 | magic `THAW-CHECKPOINT\n` |
//! | 4 | format version ([`FORMAT_VERSION`]) |
//! | 8 | scene hash ([`scene_hash`]: the scene and the thaw version) |
//! | 4 + n | length and UTF-8 text of the thaw version that wrote it |
//! | 8 | payload length in bytes |
//! | 8 | FNV-1a 64 checksum of the payload |
//! | rest | payload: [`CheckpointState`] serialised with `postcard` |
//!
//! A resumed run continues bitwise identically: the payload holds every value the next
//! step reads, and everything else (neighbour lists, material caches, stability rates) is a
//! pure function of it.

use crate::bodies::BodiesState;
use crate::particles::Particles;
use crate::scene::Scene;
use crate::thermal::HeatTotals;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the checkpoint inside a run's output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// Version of the checkpoint layout; a different one is refused.
pub const FORMAT_VERSION: u32 = 9;
const MAGIC: &[u8; 16] = b"THAW-CHECKPOINT\n";

/// Everything a run needs to continue from a frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// The particle arrays, in their current (Morton) order.
    pub particles: Particles,
    /// Simulated (mechanical) time, s.
    pub time: f64,
    /// Steps taken since t = 0.
    pub steps: u64,
    /// Thermal sub-steps taken since t = 0.
    pub thermal_substeps: u64,
    /// Mechanical time since the last heat stage, s (the next one covers it).
    pub heat_pending: f64,
    /// Cumulative heat from air, ground and sources, J.
    pub heat_totals: HeatTotals,
    /// Length of the water's previous step, s (its warm starts scale by `dt / dt_prev`).
    pub fluid_dt_prev: f64,
    /// The water's largest non-pressure acceleration in its last step, m/s^2 (a step limit).
    pub fluid_max_acceleration: f64,
    /// The rigid bodies and their particles' lattice cells.
    pub bodies: BodiesState,
    /// What the Verlet neighbour list was built from (it is rebuilt from this, and the
    /// next rebuild is due when a particle has moved far enough from its positions).
    pub verlet: crate::simulation::VerletState,
    /// The particles that left the domain so far.
    pub retired: crate::domain::Retired,
    /// The writer's state after the last frame.
    pub writer: WriterState,
}

/// [`CheckpointState`] borrowed from a running simulation, serialised exactly as it is
/// (the same fields in the same order), so writing a checkpoint copies no particle array.
#[derive(Serialize)]
pub struct CheckpointView<'a> {
    pub particles: &'a Particles,
    pub time: f64,
    pub steps: u64,
    pub thermal_substeps: u64,
    pub heat_pending: f64,
    pub heat_totals: HeatTotals,
    pub fluid_dt_prev: f64,
    pub fluid_max_acceleration: f64,
    pub bodies: &'a BodiesState,
    pub verlet: &'a crate::simulation::VerletState,
    pub retired: &'a crate::domain::Retired,
    pub writer: &'a WriterState,
}

/// What [`super::RunWriter`] has accumulated: frames written, the text of `stats.csv` and
/// the entries of `particles.pvd`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WriterState {
    /// Frames written (the next frame's number).
    pub frames: u64,
    /// Full text of `stats.csv` so far, header included.
    pub csv: String,
    /// `(time in s, file name)` of each VTK frame so far.
    pub pvd: Vec<(f64, String)>,
}

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// No checkpoint file in the directory.
    #[error("no checkpoint at {path}; nothing to resume (run without --resume to start over)")]
    Missing { path: PathBuf },
    /// The file could not be read.
    #[error("cannot read checkpoint {path}: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file is not a thaw checkpoint, is truncated or its checksum does not match.
    #[error("checkpoint {path} is damaged: {reason}; run without --resume to start over")]
    Corrupt { path: PathBuf, reason: String },
    /// Written with another layout version or another thaw version.
    #[error(
        "checkpoint {path} was written by {found}, this is thaw {} (checkpoint format {}); \
         it cannot be resumed by this version; run without --resume to start over",
        crate::VERSION,
        FORMAT_VERSION
    )]
    Version { path: PathBuf, found: String },
    /// Written by a run of another scene.
    #[error(
        "checkpoint {path} belongs to a run of a different scene (or different scene \
         values) than {origin}; resume with the scene that started it, or run without \
         --resume (and --force) to start over"
    )]
    OtherScene { path: PathBuf, origin: String },
    /// The state does not fit the particles the scene makes.
    #[error("the checkpoint does not fit the scene: {0}; run without --resume to start over")]
    Inconsistent(String),
}

/// 64-bit FNV-1a hash of `bytes`.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Hash identifying a scene's run: the scene as TOML with every default written out (less
/// `checkpoint_every`, which does not change results) and the thaw version.
pub fn scene_hash(scene: &Scene) -> u64 {
    let mut file = scene.file.clone();
    file.simulation.checkpoint_every = 1;
    let text = toml::to_string_pretty(&file).unwrap_or_default();
    fnv1a64(format!("thaw {}\n{text}", crate::VERSION).as_bytes())
}

/// FNV-1a 64 and length of what is written into it.
struct HashSink {
    hash: u64,
    len: u64,
}

impl std::io::Write for HashSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        for &b in buf {
            self.hash ^= u64::from(b);
            self.hash = self.hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.len += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Write a checkpoint of `state` ([`CheckpointState`] or [`CheckpointView`]) for `scene`
/// into `w`. The payload is serialised twice, once for its length and checksum (which
/// come first) and once into `w`, so it is never held in memory.
pub fn write_to<T: Serialize>(
    scene: &Scene,
    state: &T,
    w: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let sink = HashSink {
        hash: 0xcbf2_9ce4_8422_2325,
        len: 0,
    };
    let sink = postcard::to_io(state, sink).map_err(std::io::Error::other)?;
    let version = format!("thaw {}", crate::VERSION);
    w.write_all(MAGIC)?;
    w.write_all(&FORMAT_VERSION.to_le_bytes())?;
    w.write_all(&scene_hash(scene).to_le_bytes())?;
    w.write_all(&(version.len() as u32).to_le_bytes())?;
    w.write_all(version.as_bytes())?;
    w.write_all(&sink.len.to_le_bytes())?;
    w.write_all(&sink.hash.to_le_bytes())?;
    // postcard reports a failed write as its own error: keep the writer's (a full disk,
    // say) to report instead.
    let mut keep = KeepError {
        inner: w,
        error: None,
    };
    match postcard::to_io(state, &mut keep) {
        Ok(_) => Ok(()),
        Err(e) => Err(keep
            .error
            .take()
            .unwrap_or_else(|| std::io::Error::other(e))),
    }
}

/// A writer that remembers the first error of the one it wraps.
struct KeepError<'a> {
    inner: &'a mut dyn std::io::Write,
    error: Option<std::io::Error>,
}

impl std::io::Write for KeepError<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf).inspect_err(|e| {
            if self.error.is_none() {
                self.error = Some(std::io::Error::new(e.kind(), e.to_string()));
            }
        })
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.inner.write_all(buf).inspect_err(|e| {
            if self.error.is_none() {
                self.error = Some(std::io::Error::new(e.kind(), e.to_string()));
            }
        })
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush().inspect_err(|e| {
            if self.error.is_none() {
                self.error = Some(std::io::Error::new(e.kind(), e.to_string()));
            }
        })
    }
}

/// Encode a checkpoint of `state` for `scene` ([`write_to`] into memory).
pub fn encode<T: Serialize>(scene: &Scene, state: &T) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    write_to(scene, state, &mut out).map_err(|e| e.to_string())?;
    Ok(out)
}

/// A cursor over the header bytes that reports truncation.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!(
                "truncated: the file ends ({} bytes) inside the {what}",
                self.bytes.len()
            ));
        };
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
}

/// Decode and check a checkpoint read from `path` for `scene`.
pub fn decode(
    path: &Path,
    scene: &Scene,
    bytes: &[u8],
) -> Result<CheckpointState, CheckpointError> {
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let mut r = Reader { bytes, at: 0 };
    let magic = r.take(MAGIC.len(), "header").map_err(corrupt)?;
    if magic != MAGIC {
        return Err(corrupt(
            "it is not a thaw checkpoint (wrong magic bytes)".into(),
        ));
    }
    let format = r.u32("header").map_err(corrupt)?;
    let hash = r.u64("header").map_err(corrupt)?;
    let len = r.u32("header").map_err(corrupt)? as usize;
    let version = r.take(len, "version text").map_err(corrupt)?;
    let version = String::from_utf8_lossy(version).into_owned();
    if format != FORMAT_VERSION || version != format!("thaw {}", crate::VERSION) {
        return Err(CheckpointError::Version {
            path: path.to_path_buf(),
            found: format!("{version} (checkpoint format {format})"),
        });
    }
    if hash != scene_hash(scene) {
        return Err(CheckpointError::OtherScene {
            path: path.to_path_buf(),
            origin: scene.origin.clone(),
        });
    }
    let payload_len = r.u64("header").map_err(corrupt)?;
    let checksum = r.u64("header").map_err(corrupt)?;
    let rest = &bytes[r.at..];
    if rest.len() as u64 != payload_len {
        return Err(corrupt(format!(
            "truncated or padded: the payload has {} bytes, the header says {payload_len}",
            rest.len()
        )));
    }
    if fnv1a64(rest) != checksum {
        return Err(corrupt("checksum mismatch".into()));
    }
    postcard::from_bytes(rest).map_err(|e| corrupt(format!("cannot decode the state: {e}")))
}

/// Read and check `dir/checkpoint.bin` for `scene`.
pub fn read(dir: &Path, scene: &Scene) -> Result<CheckpointState, CheckpointError> {
    let path = dir.join(CHECKPOINT_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(CheckpointError::Missing { path });
        }
        Err(source) => return Err(CheckpointError::Read { path, source }),
    };
    decode(&path, scene, &bytes)
}

#[cfg(test)]
mod tests {
    /// Accepts `left` bytes, then fails as a full disk.
    struct Full {
        left: usize,
    }

    impl std::io::Write for Full {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.left == 0 {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::StorageFull,
                    "no space left on device",
                ));
            }
            let n = buf.len().min(self.left);
            self.left -= n;
            Ok(n)
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failed_write_reports_the_writers_error() {
        let scene = crate::scene::builtin_scene("ice-cube").unwrap();
        let state: Vec<u64> = (0..10_000).collect();
        for left in [0, 10, 100, 5000] {
            let e = super::write_to(&scene, &state, &mut Full { left }).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{e}");
            // Buffered, the failure may come only at postcard's final flush.
            let mut w = std::io::BufWriter::with_capacity(1 << 20, Full { left });
            let e = super::write_to(&scene, &state, &mut w).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{e}");
        }
    }
}

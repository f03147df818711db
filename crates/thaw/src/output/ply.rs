//! Particle frames as binary little-endian PLY (`frames/particles_NNNNN.ply`), and a reader
//! for them (used by `thaw render` and the tests).
//!
//! One `vertex` element with, in order: `float x y z vx vy vz temperature beta`,
//! `uchar phase` (0 ice, 1 snow, 2 water, 3 rigid), `int body` (-1 for none),
//! `float mass density`, `uint id`, `int object`.

use crate::error::OutputError;
use crate::particles::Particles;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

/// Property names and PLY types of a particle frame, in file order.
pub const PLY_PROPERTIES: &[(&str, &str)] = &[
    ("x", "float"),
    ("y", "float"),
    ("z", "float"),
    ("vx", "float"),
    ("vy", "float"),
    ("vz", "float"),
    ("temperature", "float"),
    ("beta", "float"),
    ("phase", "uchar"),
    ("body", "int"),
    ("mass", "float"),
    ("density", "float"),
    ("id", "uint"),
    ("object", "int"),
];

/// Encode a frame of particles as PLY bytes. `comment` goes in the header.
pub fn encode_particles(p: &Particles, comment: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(header(p, comment).len() + RECORD * p.len());
    // Writing to a vector cannot fail.
    let _ = write_particles(&mut out, p, comment);
    out
}

/// Bytes of a particle's record.
const RECORD: usize = 8 * 4 + 1 + 4 + 2 * 4 + 4 + 4;

/// Particles per batch of records that [`write_particles`] encodes before writing it.
const RECORD_BATCH: usize = 1024;

/// The header of a frame of `p`'s particles.
fn header(p: &Particles, comment: &str) -> String {
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines() {
        header.push_str(&format!("comment {line}\n"));
    }
    header.push_str(&format!("element vertex {}\n", p.len()));
    for (name, ty) in PLY_PROPERTIES {
        header.push_str(&format!("property {ty} {name}\n"));
    }
    header.push_str("end_header\n");
    header
}

/// [`encode_particles`] into a writer, a batch of records at a time, so that the frame is
/// never held in memory whole (53 bytes a particle).
pub fn write_particles(w: &mut dyn Write, p: &Particles, comment: &str) -> std::io::Result<()> {
    w.write_all(header(p, comment).as_bytes())?;
    let mut out = Vec::with_capacity(RECORD * RECORD_BATCH.min(p.len()));
    for start in (0..p.len()).step_by(RECORD_BATCH) {
        out.clear();
        for i in start..(start + RECORD_BATCH).min(p.len()) {
            let x = p.position[i];
            let v = p.velocity[i];
            for f in [x.x, x.y, x.z, v.x, v.y, v.z, p.temperature[i], p.beta[i]] {
                out.extend_from_slice(&(f as f32).to_le_bytes());
            }
            out.push(p.phase[i] as u8);
            out.extend_from_slice(&p.body[i].to_le_bytes());
            out.extend_from_slice(&(p.mass[i] as f32).to_le_bytes());
            out.extend_from_slice(&(p.density[i] as f32).to_le_bytes());
            out.extend_from_slice(&p.id[i].to_le_bytes());
            out.extend_from_slice(&(p.object[i] as i32).to_le_bytes());
        }
        w.write_all(&out)?;
    }
    Ok(())
}

/// A PLY vertex table read back: every property as `f64`, by name.
#[derive(Clone, Debug, Default)]
pub struct PlyTable {
    pub count: usize,
    pub columns: HashMap<String, Vec<f64>>,
    pub comments: Vec<String>,
}

impl PlyTable {
    /// A column by name.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.columns.get(name).map(Vec::as_slice)
    }
}

fn type_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

fn decode(ty: &str, b: &[u8]) -> f64 {
    match ty {
        "char" | "int8" => b[0] as i8 as f64,
        "uchar" | "uint8" => b[0] as f64,
        "short" | "int16" => i16::from_le_bytes([b[0], b[1]]) as f64,
        "ushort" | "uint16" => u16::from_le_bytes([b[0], b[1]]) as f64,
        "int" | "int32" => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        "uint" | "uint32" => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        "float" | "float32" => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        _ => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
    }
}

/// Read a PLY file: its bytes, the length of its header (up to and including
/// `end_header`), and the header text, checked to start with `ply`.
pub(crate) fn read_header(path: &Path) -> Result<(Vec<u8>, usize, String), OutputError> {
    let bytes = std::fs::read(path).map_err(|source| OutputError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |m: &str| OutputError::Format {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    let end = b"end_header\n";
    let hdr_end = bytes
        .windows(end.len())
        .position(|w| w == end)
        .ok_or_else(|| bad("no end_header line: not a PLY file"))?
        + end.len();
    let header = std::str::from_utf8(&bytes[..hdr_end])
        .map_err(|_| bad("header is not text"))?
        .to_string();
    if header.lines().next() != Some("ply") {
        return Err(bad("does not start with 'ply'"));
    }
    Ok((bytes, hdr_end, header))
}

/// Read the `vertex` element of a binary little-endian PLY file with scalar properties.
pub fn read_ply(path: &Path) -> Result<PlyTable, OutputError> {
    let (bytes, hdr_end, header) = read_header(path)?;
    let bad = |m: &str| OutputError::Format {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    let lines = header.lines().skip(1);
    let mut table = PlyTable::default();
    let mut props: Vec<(String, String)> = Vec::new();
    let mut in_vertex = false;
    let mut seen_vertex = false;
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "binary_little_endian", _] => {}
            ["format", other, _] => {
                return Err(bad(&format!(
                    "format '{other}' is not supported; expected binary_little_endian"
                )));
            }
            ["comment", ..] => {
                // The text after the keyword and one separator (any Unicode whitespace).
                let rest = line.trim_start().strip_prefix("comment").unwrap_or("");
                let mut chars = rest.chars();
                chars.next();
                table.comments.push(chars.as_str().to_string());
            }
            ["element", "vertex", n] => {
                table.count = n.parse().map_err(|_| bad("vertex count is not a number"))?;
                in_vertex = true;
                seen_vertex = true;
            }
            ["element", ..] => {
                if seen_vertex {
                    // Later elements are ignored; they follow the vertices.
                    in_vertex = false;
                } else {
                    return Err(bad("the vertex element must come first"));
                }
            }
            ["property", "list", ..] if in_vertex => {
                return Err(bad(
                    "list properties in the vertex element are not supported",
                ));
            }
            ["property", ty, name] if in_vertex => {
                type_size(ty).ok_or_else(|| bad(&format!("unknown property type '{ty}'")))?;
                props.push((ty.to_string(), name.to_string()));
            }
            _ => {}
        }
    }
    let record: usize = props.iter().map(|(t, _)| type_size(t).unwrap_or(0)).sum();
    let body = &bytes[hdr_end..];
    let needed = record
        .checked_mul(table.count)
        .ok_or_else(|| bad("vertex count too large"))?;
    if body.len() < needed {
        return Err(bad(&format!(
            "truncated: {} bytes of vertex data, {needed} expected",
            body.len()
        )));
    }
    let mut cols: Vec<Vec<f64>> = props
        .iter()
        .map(|_| Vec::with_capacity(table.count))
        .collect();
    for r in 0..table.count {
        let mut off = r * record;
        for (k, (ty, _)) in props.iter().enumerate() {
            let s = type_size(ty).unwrap_or(0);
            cols[k].push(decode(ty, &body[off..off + s]));
            off += s;
        }
    }
    for ((_, name), col) in props.into_iter().zip(cols) {
        table.columns.insert(name, col);
    }
    Ok(table)
}

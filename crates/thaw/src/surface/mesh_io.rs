//! Surface meshes as binary little-endian PLY, and a reader for them.
//!
//! Header of a file written here:
//!
//! ```text
//! ply
//! format binary_little_endian 1.0
//! comment ...
//! element vertex V
//! property float x            (m)
//! property float y
//! property float z
//! property float nx           (unit normal, out of the material)
//! property float ny
//! property float nz
//! property float temperature  (K)
//! element face F
//! property list uchar int vertex_indices
//! end_header
//! ```

use super::SurfaceMesh;
use crate::error::OutputError;
use crate::output::ply::read_header;
use std::path::Path;

/// Vertex property names, in file order; all `float`.
pub const VERTEX_PROPERTIES: &[&str] = &["x", "y", "z", "nx", "ny", "nz", "temperature"];

/// Encode a mesh as PLY bytes. `comment` goes in the header.
pub fn encode_surface(mesh: &SurfaceMesh, comment: &str) -> Vec<u8> {
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines() {
        header.push_str(&format!("comment {line}\n"));
    }
    header.push_str(&format!("element vertex {}\n", mesh.vertices.len()));
    for name in VERTEX_PROPERTIES {
        header.push_str(&format!("property float {name}\n"));
    }
    header.push_str(&format!("element face {}\n", mesh.triangles.len()));
    header.push_str("property list uchar int vertex_indices\nend_header\n");
    let mut out =
        Vec::with_capacity(header.len() + 28 * mesh.vertices.len() + 13 * mesh.triangles.len());
    out.extend_from_slice(header.as_bytes());
    for i in 0..mesh.vertices.len() {
        let n = mesh.normals.get(i).copied().unwrap_or([0.0; 3]);
        let t = mesh.temperature.get(i).copied().unwrap_or(0.0);
        for f in mesh.vertices[i].into_iter().chain(n).chain([t]) {
            out.extend_from_slice(&f.to_le_bytes());
        }
    }
    for tri in &mesh.triangles {
        out.push(3);
        for &i in tri {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

/// Read a surface mesh written by [`encode_surface`] (the vertex properties of
/// [`VERTEX_PROPERTIES`], all `float`, and triangles as `list uchar int`).
pub fn read_surface(path: &Path) -> Result<SurfaceMesh, OutputError> {
    let (bytes, hdr_end, header) = read_header(path)?;
    let bad = |m: &str| OutputError::Format {
        path: path.to_path_buf(),
        message: m.to_string(),
    };
    let lines = header.lines().skip(1);
    let (mut nv, mut nf) = (None, None);
    let mut props = Vec::new();
    let mut face_list = None;
    let mut element = "";
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "binary_little_endian", _] => {}
            ["format", other, _] => {
                return Err(bad(&format!(
                    "format '{other}' is not supported; expected binary_little_endian"
                )));
            }
            ["element", "vertex", n] => {
                nv = Some(n.parse::<usize>().map_err(|_| bad("bad vertex count"))?);
                element = "vertex";
            }
            ["element", "face", n] => {
                nf = Some(n.parse::<usize>().map_err(|_| bad("bad face count"))?);
                element = "face";
            }
            ["element", other, _] => return Err(bad(&format!("unexpected element '{other}'"))),
            ["property", "float", name] if element == "vertex" => props.push(name.to_string()),
            ["property", "list", count, index, _] if element == "face" => {
                face_list = Some((count.to_string(), index.to_string()));
            }
            ["property", ..] => return Err(bad(&format!("unsupported property line '{line}'"))),
            _ => {}
        }
    }
    if props != VERTEX_PROPERTIES {
        return Err(bad(&format!(
            "vertex properties {props:?}, expected {VERTEX_PROPERTIES:?}"
        )));
    }
    if face_list
        .as_ref()
        .is_some_and(|(c, i)| c != "uchar" || (i != "int" && i != "uint"))
    {
        return Err(bad("faces must be 'list uchar int'"));
    }
    let nv = nv.ok_or_else(|| bad("no vertex element"))?;
    let nf = nf.unwrap_or(0);
    let body = &bytes[hdr_end..];
    let vbytes = nv
        .checked_mul(4 * VERTEX_PROPERTIES.len())
        .ok_or_else(|| bad("vertex count too large"))?;
    let fbytes = nf
        .checked_mul(13)
        .ok_or_else(|| bad("face count too large"))?;
    if body.len() != vbytes + fbytes {
        return Err(bad(&format!(
            "{} bytes of data, {} expected for {nv} vertices and {nf} triangles",
            body.len(),
            vbytes + fbytes
        )));
    }
    let f32_at = |o: usize| f32::from_le_bytes([body[o], body[o + 1], body[o + 2], body[o + 3]]);
    let mut mesh = SurfaceMesh::default();
    for i in 0..nv {
        let o = i * 28;
        let f = |k: usize| f32_at(o + 4 * k);
        mesh.vertices.push([f(0), f(1), f(2)]);
        mesh.normals.push([f(3), f(4), f(5)]);
        mesh.temperature.push(f(6));
    }
    for k in 0..nf {
        let o = vbytes + 13 * k;
        if body[o] != 3 {
            return Err(bad(&format!("face {k} has {} vertices, not 3", body[o])));
        }
        let idx = |m: usize| {
            let p = o + 1 + 4 * m;
            i32::from_le_bytes([body[p], body[p + 1], body[p + 2], body[p + 3]])
        };
        let mut tri = [0u32; 3];
        for (m, slot) in tri.iter_mut().enumerate() {
            let i = idx(m);
            if i < 0 || i as usize >= nv {
                return Err(bad(&format!("face {k} names vertex {i} of {nv}")));
            }
            *slot = i as u32;
        }
        mesh.triangles.push(tri);
    }
    Ok(mesh)
}

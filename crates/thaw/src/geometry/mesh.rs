//! Triangle meshes read from OBJ (tobj) and STL (stl_io) files.

use super::Aabb;
use glam::{DAffine3, DVec3};
use std::path::Path;

/// An indexed triangle mesh, m.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    pub vertices: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// The largest mesh file read, bytes (a guard against a path to something enormous).
pub const MAX_MESH_BYTES: u64 = 2 << 30;

impl TriMesh {
    /// Read an `.obj` or `.stl` file. The message of the error says what is wrong with the
    /// file; the caller adds the path and the scene key.
    pub fn load(path: &Path) -> Result<TriMesh, String> {
        let meta = std::fs::metadata(path).map_err(|e| format!("cannot open: {e}"))?;
        if !meta.is_file() {
            return Err("not a regular file".into());
        }
        if meta.len() == 0 {
            return Err("the file is empty".into());
        }
        if meta.len() > MAX_MESH_BYTES {
            return Err(format!(
                "{} bytes is larger than the {} byte limit for mesh files",
                meta.len(),
                MAX_MESH_BYTES
            ));
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        let mesh = match ext.as_str() {
            "obj" => Self::load_obj(path)?,
            "stl" => Self::load_stl(path)?,
            other => {
                return Err(format!(
                    "unsupported mesh extension '.{other}'; expected .obj or .stl"
                ));
            }
        };
        mesh.check()?;
        Ok(mesh)
    }

    fn load_obj(path: &Path) -> Result<TriMesh, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
        // Only positions, faces and object/group names matter here. Texture coordinates,
        // normals and material libraries are dropped before parsing, so that neither their
        // defects nor missing .mtl files can stop (or crash) reading the shape.
        let text = String::from_utf8_lossy(&bytes);
        let mut kept = String::with_capacity(text.len());
        for line in text.lines() {
            let keyword = line.split_whitespace().next().unwrap_or("");
            if matches!(keyword, "v" | "f" | "o" | "g") {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: false,
            ignore_points: true,
            ignore_lines: true,
        };
        let (models, _materials) = tobj::load_obj_buf(&mut kept.as_bytes(), &opts, |_| {
            Err(tobj::LoadError::OpenFileFailed)
        })
        .map_err(|e| format!("not a readable OBJ file: {e}"))?;
        let mut mesh = TriMesh::default();
        for model in models {
            let m = model.mesh;
            if m.positions.len() % 3 != 0 {
                return Err("vertex positions are not triples".into());
            }
            let base = mesh.vertices.len() as u64;
            for p in m.positions.chunks_exact(3) {
                mesh.vertices
                    .push(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            }
            let nv = (m.positions.len() / 3) as u64;
            for t in m.indices.chunks_exact(3) {
                let mut tri = [0u32; 3];
                for k in 0..3 {
                    let idx = t[k] as u64;
                    if idx >= nv {
                        return Err(format!(
                            "a face refers to vertex {} but the object has {nv} vertices",
                            idx + 1
                        ));
                    }
                    tri[k] = u32::try_from(base + idx)
                        .map_err(|_| "more than 4 billion vertices".to_string())?;
                }
                mesh.triangles.push(tri);
            }
        }
        if mesh.triangles.is_empty() {
            return Err(if mesh.vertices.is_empty() {
                "no vertices and no faces: empty, or not an OBJ file".to_string()
            } else {
                format!("{} vertices but no faces", mesh.vertices.len())
            });
        }
        Ok(mesh)
    }

    fn load_stl(path: &Path) -> Result<TriMesh, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
        // A binary STL is an 80-byte header, a triangle count and 50 bytes per triangle.
        // Decide by the size first: binary files may start with "solid" too.
        let declared = bytes
            .get(80..84)
            .and_then(|c| <[u8; 4]>::try_from(c).ok())
            .map(u32::from_le_bytes);
        let binary_size = declared.map(|n| 84 + 50 * u64::from(n));
        let exact_binary = binary_size == Some(bytes.len() as u64);
        if !exact_binary && bytes.starts_with(b"solid") {
            let stl = stl_io::read_stl(&mut std::io::Cursor::new(&bytes))
                .map_err(|e| format!("not a readable ASCII STL file: {e}"))?;
            let vertices = stl
                .vertices
                .iter()
                .map(|v| DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64))
                .collect::<Vec<_>>();
            let nv = vertices.len();
            let mut triangles = Vec::with_capacity(stl.faces.len());
            for f in &stl.faces {
                let tri = f.vertices;
                if tri.iter().any(|&i| i >= nv) {
                    return Err("a facet refers to a vertex that does not exist".into());
                }
                triangles.push([tri[0] as u32, tri[1] as u32, tri[2] as u32]);
            }
            return Ok(TriMesh {
                vertices,
                triangles,
            });
        }
        let (Some(n), Some(need)) = (declared, binary_size) else {
            return Err(format!(
                "not a readable STL file: {} bytes is too short for a binary STL (an 84-byte \
                 header) and it does not start with `solid` (ASCII STL)",
                bytes.len()
            ));
        };
        if !exact_binary {
            return Err(format!(
                "not a readable STL file: its binary header declares {n} triangles, which take \
                 {need} bytes, but the file has {} bytes (truncated, or not an STL file)",
                bytes.len()
            ));
        }
        // Shared corners are merged by their exact bit patterns (as stl_io does).
        let mut index = std::collections::HashMap::new();
        let mut vertices = Vec::new();
        let mut triangles = Vec::with_capacity(n as usize);
        for record in bytes[84..].chunks_exact(50) {
            let f = |k: usize| {
                let at = 12 + 4 * k;
                f32::from_le_bytes([record[at], record[at + 1], record[at + 2], record[at + 3]])
            };
            let mut tri = [0u32; 3];
            for (c, slot) in tri.iter_mut().enumerate() {
                let v = [f(3 * c), f(3 * c + 1), f(3 * c + 2)];
                let next = u32::try_from(vertices.len())
                    .map_err(|_| "more than 4 billion vertices".to_string())?;
                *slot = *index.entry(v.map(f32::to_bits)).or_insert_with(|| {
                    vertices.push(DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64));
                    next
                });
            }
            triangles.push(tri);
        }
        Ok(TriMesh {
            vertices,
            triangles,
        })
    }

    /// Reject meshes that cannot bound a solid: no triangles, a triangle naming a vertex
    /// that does not exist, non-finite coordinates, no extent.
    pub fn check(&self) -> Result<(), String> {
        if self.triangles.is_empty() {
            return Err("contains no triangles".into());
        }
        let nv = self.vertices.len();
        if let Some((t, &i)) = self
            .triangles
            .iter()
            .enumerate()
            .find_map(|(t, tri)| tri.iter().find(|&&i| i as usize >= nv).map(|i| (t, i)))
        {
            return Err(format!(
                "triangle {} refers to vertex {} but there are {nv} vertices",
                t + 1,
                i as u64 + 1
            ));
        }
        if let Some(i) = self.vertices.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "vertex {} has a non-finite coordinate {:?}",
                i + 1,
                self.vertices[i]
            ));
        }
        let b = self.bounds();
        if b.size().max_element() <= 0.0 {
            return Err("all vertices coincide: the mesh has no extent".into());
        }
        Ok(())
    }

    /// Scale about the origin, then translate.
    pub fn transformed(mut self, scale: f64, translation: DVec3) -> TriMesh {
        for v in &mut self.vertices {
            *v = *v * scale + translation;
        }
        self
    }

    /// Bounding box of the vertices that triangles use.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for t in &self.triangles {
            for &i in t {
                b.include(self.vertices[i as usize]);
            }
        }
        b
    }

    /// Signed volume enclosed (divergence theorem); positive for outward-facing triangles.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// A closed axis-aligned box as 12 outward-facing triangles (for tests and examples).
    pub fn cuboid(min: DVec3, max: DVec3) -> TriMesh {
        let v = |x: bool, y: bool, z: bool| {
            DVec3::new(
                if x { max.x } else { min.x },
                if y { max.y } else { min.y },
                if z { max.z } else { min.z },
            )
        };
        let vertices = vec![
            v(false, false, false),
            v(true, false, false),
            v(true, true, false),
            v(false, true, false),
            v(false, false, true),
            v(true, false, true),
            v(true, true, true),
            v(false, true, true),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [3, 6, 2],
            [3, 7, 6],
            [0, 4, 7],
            [0, 7, 3],
            [1, 2, 6],
            [1, 6, 5],
        ];
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// The same surface facing the other way (every triangle's winding reversed).
    pub fn inverted(mut self) -> TriMesh {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
        self
    }

    /// Add another mesh's triangles (as a separate shell) to this one.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }

    /// A closed UV sphere of the unit ball mapped by `transform` (an ellipsoid for a
    /// general affine map; m), with `segments` vertices around each of its `rings - 1`
    /// circles of latitude and a vertex at each pole, facing outwards. `segments >= 3` and
    /// `rings >= 2` (smaller values are raised to these).
    pub fn uv_ellipsoid(transform: DAffine3, segments: u32, rings: u32) -> TriMesh {
        let (segments, rings) = (segments.max(3), rings.max(2));
        let mut vertices = Vec::with_capacity((segments * (rings - 1) + 2) as usize);
        vertices.push(DVec3::Y);
        for r in 1..rings {
            let phi = std::f64::consts::PI * r as f64 / rings as f64;
            for s in 0..segments {
                let theta = std::f64::consts::TAU * s as f64 / segments as f64;
                vertices.push(DVec3::new(
                    phi.sin() * theta.cos(),
                    phi.cos(),
                    phi.sin() * theta.sin(),
                ));
            }
        }
        vertices.push(-DVec3::Y);
        let ring = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
        let south = segments * (rings - 1) + 1;
        let mut triangles = Vec::with_capacity((2 * segments * (rings - 1)) as usize);
        for s in 0..segments {
            triangles.push([0, ring(1, s + 1), ring(1, s)]);
            for r in 1..rings - 1 {
                let (a, b) = (ring(r, s), ring(r, s + 1));
                let (c, d) = (ring(r + 1, s), ring(r + 1, s + 1));
                triangles.push([a, b, d]);
                triangles.push([a, d, c]);
            }
            triangles.push([south, ring(rings - 1, s), ring(rings - 1, s + 1)]);
        }
        let mut mesh = TriMesh {
            vertices: vertices
                .into_iter()
                .map(|p| transform.transform_point3(p))
                .collect(),
            triangles,
        };
        // A mirroring transform turns the surface inside out; turn it back.
        if mesh.signed_volume() < 0.0 {
            mesh = mesh.inverted();
        }
        mesh
    }

    /// A closed UV sphere of `radius` about `center`, m (see [`TriMesh::uv_ellipsoid`]).
    pub fn uv_sphere(center: DVec3, radius: f64, segments: u32, rings: u32) -> TriMesh {
        TriMesh::uv_ellipsoid(
            DAffine3::from_scale_rotation_translation(
                DVec3::splat(radius),
                glam::DQuat::IDENTITY,
                center,
            ),
            segments,
            rings,
        )
    }

    /// Write as ASCII OBJ text (for tests, examples and generated assets).
    pub fn to_obj_string(&self) -> String {
        let mut s = String::new();
        for v in &self.vertices {
            s.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
        }
        for t in &self.triangles {
            s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
        }
        s
    }
}

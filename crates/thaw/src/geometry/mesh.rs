//! Triangle meshes read from OBJ (tobj) and STL (stl_io) files.

use super::Aabb;
use glam::DVec3;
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
        let opts = tobj::LoadOptions {
            triangulate: true,
            single_index: false,
            ignore_points: true,
            ignore_lines: true,
        };
        let (models, _materials) =
            tobj::load_obj(path, &opts).map_err(|e| format!("not a readable OBJ file: {e}"))?;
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
        Ok(mesh)
    }

    fn load_stl(path: &Path) -> Result<TriMesh, String> {
        let mut file = std::fs::File::open(path).map_err(|e| format!("cannot open: {e}"))?;
        let stl =
            stl_io::read_stl(&mut file).map_err(|e| format!("not a readable STL file: {e}"))?;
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
        Ok(TriMesh {
            vertices,
            triangles,
        })
    }

    /// Reject meshes that cannot bound a solid: no triangles, non-finite coordinates.
    pub fn check(&self) -> Result<(), String> {
        if self.triangles.is_empty() {
            return Err("contains no triangles".into());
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

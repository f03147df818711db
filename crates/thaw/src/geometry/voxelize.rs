//! The voxeliser: a particle at the centre of every voxel of edge `d` inside a shape, on a
//! grid aligned with the world origin (voxel `k` has its centre at `(k + 1/2) d`).
//!
//! Primitives use their exact inside test. Meshes are voxelised by ray voting: along each
//! of the three axes, a ray through every column of voxel centres collects its crossings
//! with the triangles; a column with an even number of crossings votes inside/outside by
//! parity, a column with an odd number (it passed through a hole) abstains, and a voxel is
//! inside when most of its non-abstaining columns say so. A small hole thus spoils at most
//! the columns through it along one axis, which the other two axes outvote.

use super::{Aabb, Shape, TriMesh};
use glam::DVec3;
use rayon::prelude::*;

/// Tolerance, in voxel edges, for centres that lie exactly on a shape's surface.
const SURFACE_TOLERANCE: f64 = 1e-9;

/// The world-aligned voxel grid of edge `spacing`, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VoxelGrid {
    pub spacing: f64,
}

impl VoxelGrid {
    /// Centre of voxel `k`, m.
    pub fn center(&self, k: [i64; 3]) -> DVec3 {
        DVec3::new(
            (k[0] as f64 + 0.5) * self.spacing,
            (k[1] as f64 + 0.5) * self.spacing,
            (k[2] as f64 + 0.5) * self.spacing,
        )
    }

    /// Indices of the voxels whose centres lie in `[lo, hi]` along one axis (inclusive).
    pub fn index_range(&self, lo: f64, hi: f64) -> std::ops::RangeInclusive<i64> {
        let a = (lo / self.spacing - 0.5 - SURFACE_TOLERANCE).ceil() as i64;
        let b = (hi / self.spacing - 0.5 + SURFACE_TOLERANCE).floor() as i64;
        a..=b
    }

    /// Number of voxel centres inside a box (an upper bound for any shape within it).
    pub fn count_in(&self, b: &Aabb) -> u64 {
        if b.is_empty() {
            return 0;
        }
        (0..3)
            .map(|k| {
                let r = self.index_range(b.min[k], b.max[k]);
                (*r.end() - *r.start() + 1).max(0) as u64
            })
            .product()
    }
}

/// The voxel indices of the cells a shape fills, sorted.
pub fn voxelize_shape(shape: &Shape, grid: VoxelGrid) -> Vec<[i64; 3]> {
    let mut cells = match shape {
        Shape::Mesh(mesh) => voxelize_mesh(mesh, grid),
        _ => voxelize_primitive(shape, grid),
    };
    cells.par_sort_unstable();
    cells
}

fn voxelize_primitive(shape: &Shape, grid: VoxelGrid) -> Vec<[i64; 3]> {
    let b = shape.bounds();
    let [rx, ry, rz] = [0, 1, 2].map(|k| grid.index_range(b.min[k], b.max[k]));
    let tol = SURFACE_TOLERANCE * grid.spacing;
    rx.into_par_iter()
        .flat_map_iter(|i| {
            let (ry, rz) = (ry.clone(), rz.clone());
            ry.flat_map(move |j| rz.clone().map(move |k| [i, j, k]))
                .filter(|&c| shape.contains(grid.center(c), tol) == Some(true))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// One ray's crossing of the mesh: the column it belongs to and the depth of the hit.
#[derive(Clone, Copy)]
struct Crossing {
    column: usize,
    depth: f64,
}

fn voxelize_mesh(mesh: &TriMesh, grid: VoxelGrid) -> Vec<[i64; 3]> {
    let b = mesh.bounds();
    let ranges = [0, 1, 2].map(|k| grid.index_range(b.min[k], b.max[k]));
    let lo = ranges.clone().map(|r| *r.start());
    let n = ranges.map(|r| (*r.end() - *r.start() + 1).max(0) as usize);
    let total = n[0] * n[1] * n[2];
    if total == 0 {
        return Vec::new();
    }
    // Per voxel: votes for inside, and votes cast (columns that did not abstain).
    let mut inside = vec![0u8; total];
    let mut cast = vec![0u8; total];
    let flat = |i: usize, j: usize, k: usize| (i * n[1] + j) * n[2] + k;
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let crossings = column_crossings(mesh, grid, axis, lo, n);
        // Walk the crossings column by column.
        let mut start = 0;
        while start < crossings.len() {
            let col = crossings[start].column;
            let mut end = start;
            while end < crossings.len() && crossings[end].column == col {
                end += 1;
            }
            let hits = &crossings[start..end];
            let (ju, jv) = (col / n[v], col % n[v]);
            let even = hits.len() % 2 == 0;
            for ia in 0..n[axis] {
                let depth = (lo[axis] + ia as i64) as f64 * grid.spacing + 0.5 * grid.spacing;
                let mut idx = [0usize; 3];
                idx[axis] = ia;
                idx[u] = ju;
                idx[v] = jv;
                let f = flat(idx[0], idx[1], idx[2]);
                if even {
                    let below = hits.partition_point(|h| h.depth < depth);
                    cast[f] += 1;
                    inside[f] += (below % 2) as u8;
                }
            }
            start = end;
        }
        // Columns without any crossing vote "outside" everywhere.
        let mut has_hits = vec![false; n[u] * n[v]];
        for c in &crossings {
            has_hits[c.column] = true;
        }
        for ju in 0..n[u] {
            for jv in 0..n[v] {
                if has_hits[ju * n[v] + jv] {
                    continue;
                }
                for ia in 0..n[axis] {
                    let mut idx = [0usize; 3];
                    idx[axis] = ia;
                    idx[u] = ju;
                    idx[v] = jv;
                    cast[flat(idx[0], idx[1], idx[2])] += 1;
                }
            }
        }
    }
    let mut cells = Vec::new();
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let f = flat(i, j, k);
                if cast[f] > 0 && 2 * inside[f] > cast[f] {
                    cells.push([lo[0] + i as i64, lo[1] + j as i64, lo[2] + k as i64]);
                }
            }
        }
    }
    cells
}

/// All crossings of rays along `axis` through the voxel-centre columns, sorted by column
/// then depth. Edges and vertices shared by two triangles are counted once by a top-left
/// fill rule on the projected triangles.
fn column_crossings(
    mesh: &TriMesh,
    grid: VoxelGrid,
    axis: usize,
    lo: [i64; 3],
    n: [usize; 3],
) -> Vec<Crossing> {
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let d = grid.spacing;
    let mut crossings: Vec<Crossing> = mesh
        .triangles
        .par_iter()
        .flat_map_iter(|t| {
            let mut out = Vec::new();
            let p = t.map(|i| mesh.vertices[i as usize]);
            let mut q = p.map(|x| [x[u], x[v]]);
            let mut depth = p.map(|x| x[axis]);
            let area = (q[1][0] - q[0][0]) * (q[2][1] - q[0][1])
                - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
            if area == 0.0 || !area.is_finite() {
                return out;
            }
            if area < 0.0 {
                q.swap(1, 2);
                depth.swap(1, 2);
            }
            let area = area.abs();
            let umin = q.iter().map(|x| x[0]).fold(f64::INFINITY, f64::min);
            let umax = q.iter().map(|x| x[0]).fold(f64::NEG_INFINITY, f64::max);
            let vmin = q.iter().map(|x| x[1]).fold(f64::INFINITY, f64::min);
            let vmax = q.iter().map(|x| x[1]).fold(f64::NEG_INFINITY, f64::max);
            for ju in grid.index_range(umin, umax) {
                let cu = ju - lo[u];
                if cu < 0 || cu as usize >= n[u] {
                    continue;
                }
                for jv in grid.index_range(vmin, vmax) {
                    let cv = jv - lo[v];
                    if cv < 0 || cv as usize >= n[v] {
                        continue;
                    }
                    let pt = [(ju as f64 + 0.5) * d, (jv as f64 + 0.5) * d];
                    let mut w = [0.0; 3];
                    let mut ok = true;
                    for e in 0..3 {
                        let a = q[(e + 1) % 3];
                        let b = q[(e + 2) % 3];
                        let ex = b[0] - a[0];
                        let ey = b[1] - a[1];
                        let f = ex * (pt[1] - a[1]) - ey * (pt[0] - a[0]);
                        // Top-left rule: a point exactly on an edge belongs to the
                        // triangle only if the edge is a left or top edge.
                        let owns = ey < 0.0 || (ey == 0.0 && ex > 0.0);
                        if f < 0.0 || (f == 0.0 && !owns) {
                            ok = false;
                            break;
                        }
                        w[e] = f;
                    }
                    if ok {
                        let hit = (w[0] * depth[0] + w[1] * depth[1] + w[2] * depth[2]) / area;
                        out.push(Crossing {
                            column: cu as usize * n[v] + cv as usize,
                            depth: hit,
                        });
                    }
                }
            }
            out
        })
        .collect();
    crossings
        .par_sort_unstable_by(|a, b| a.column.cmp(&b.column).then(a.depth.total_cmp(&b.depth)));
    crossings
}

/// The particles of a whole scene before they get their properties: one voxel per
/// particle, and the object that owns it.
#[derive(Clone, Debug, Default)]
pub struct Voxelization {
    /// Voxel indices, sorted.
    pub cells: Vec<[i64; 3]>,
    /// Owning object of each cell (index into the scene's objects).
    pub object: Vec<u32>,
    /// Particles per object.
    pub per_object: Vec<u64>,
    /// `(earlier object, later object, voxels)`: voxels the later object took over.
    pub overlaps: Vec<(usize, usize, u64)>,
}

/// Voxelise every shape (index = object index) and merge them: where two objects claim a
/// voxel, the later one wins and the overlap is recorded.
pub fn voxelize_scene(shapes: &[Shape], grid: VoxelGrid) -> Voxelization {
    let mut all: Vec<([i64; 3], u32)> = Vec::new();
    for (i, s) in shapes.iter().enumerate() {
        all.extend(voxelize_shape(s, grid).into_iter().map(|c| (c, i as u32)));
    }
    all.par_sort_unstable();
    let mut out = Voxelization {
        per_object: vec![0; shapes.len()],
        ..Default::default()
    };
    let mut overlap_counts = std::collections::BTreeMap::<(usize, usize), u64>::new();
    let mut i = 0;
    while i < all.len() {
        let mut j = i + 1;
        while j < all.len() && all[j].0 == all[i].0 {
            j += 1;
        }
        let (cell, winner) = all[j - 1];
        for &(_, loser) in &all[i..j - 1] {
            if loser != winner {
                *overlap_counts
                    .entry((loser as usize, winner as usize))
                    .or_default() += 1;
            }
        }
        out.cells.push(cell);
        out.object.push(winner);
        out.per_object[winner as usize] += 1;
        i = j;
    }
    out.overlaps = overlap_counts
        .into_iter()
        .map(|((a, b), n)| (a, b, n))
        .collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_range_is_world_aligned() {
        let g = VoxelGrid { spacing: 0.01 };
        assert_eq!(g.index_range(0.0, 0.1), 0..=9);
        assert_eq!(g.index_range(-0.02, 0.02), -2..=1);
    }

    #[test]
    fn cuboid_mesh_matches_box() {
        let g = VoxelGrid { spacing: 0.01 };
        let min = DVec3::new(0.0, 0.0, 0.0);
        let max = DVec3::new(0.1, 0.05, 0.08);
        let a = voxelize_shape(&Shape::Box { min, max }, g);
        let b = voxelize_shape(&Shape::Mesh(TriMesh::cuboid(min, max)), g);
        assert_eq!(a.len(), 400);
        assert_eq!(a, b);
    }
}

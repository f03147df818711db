//! The voxeliser: a particle at the centre of every voxel of edge `d` inside a shape, on a
//! grid aligned with the world origin (voxel `k` has its centre at `(k + 1/2) d`).
//!
//! Primitives use their exact inside test. Meshes are voxelised by ray voting: along each
//! of the three axes, a ray through every column of voxel centres collects its crossings
//! with the triangles, each signed +1 where the ray enters the surface and -1 where it
//! leaves (by the sign of the triangle's normal along the ray, i.e. of its projected
//! area). A column decides each of its voxels by one of three rules:
//!
//! - **winding**: the signed crossings sum to zero along the whole column (the surface is
//!   closed and consistently oriented where the column meets it); a voxel is inside where
//!   the running sum before it is non-zero (the ray winding number). This fills the union
//!   of several overlapping closed shells, where parity would cut out their overlap.
//! - **parity**: the sum is not zero (the column passed a hole, or triangles are flipped)
//!   but the number of crossings is even; a voxel is inside after an odd number of them.
//! - **abstain**: otherwise (an odd number of crossings: the column went through a hole).
//!
//! A column without crossings says "outside" everywhere. A voxel is inside when most of
//! the columns through it that did not abstain say so. A small hole thus spoils at most
//! the columns through it along one axis, which the other two axes outvote. Meshes whose
//! triangles all face inwards are read with their orientation reversed, so they voxelise
//! like the outward-facing original.
//!
//! Voxel centres exactly on a mesh's surface are decided like a rasteriser's pixels: a
//! top-left rule on the projected triangles and "entering counts" along the ray make an
//! axis-aligned box mesh half-open (its -x, -y, -z faces inside, its +x, +y, +z faces
//! not), so that two meshes sharing a face never both claim its centres. Primitives count
//! their whole surface as inside.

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
                (i128::from(*r.end()) - i128::from(*r.start()) + 1).clamp(0, i128::from(u64::MAX))
                    as u64
            })
            .fold(1u64, u64::saturating_mul)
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

/// One ray's crossing of the mesh: the column it belongs to, the depth of the hit along
/// the ray, m, and +1 where the ray enters the solid, -1 where it leaves.
#[derive(Clone, Copy, Debug)]
struct Crossing {
    column: usize,
    depth: f64,
    sign: i8,
}

/// A column's verdict on one voxel.
const VOTE_OUTSIDE: u8 = 0;
const VOTE_INSIDE: u8 = 1;
const VOTE_ABSTAIN: u8 = 2;

fn voxelize_mesh(mesh: &TriMesh, grid: VoxelGrid) -> Vec<[i64; 3]> {
    let b = mesh.bounds();
    if b.is_empty() {
        return Vec::new();
    }
    let ranges = [0, 1, 2].map(|k| grid.index_range(b.min[k], b.max[k]));
    let lo = ranges.clone().map(|r| *r.start());
    let n = ranges.map(|r| (*r.end() - *r.start() + 1).max(0) as usize);
    let total = n[0] * n[1] * n[2];
    if total == 0 {
        return Vec::new();
    }
    // An inside-out mesh (negative enclosed volume) is read with its orientation reversed,
    // so that +1 means "entering" for the surface-tie rule below.
    let orientation = if mesh.signed_volume() < 0.0 { -1 } else { 1 };
    // votes[axis][column * n[axis] + ia]: that axis's column through the voxel says...
    let votes: Vec<Vec<u8>> = (0..3)
        .map(|axis| axis_votes(mesh, grid, axis, lo, n, orientation))
        .collect();
    let (n0, n1, n2) = (n[0], n[1], n[2]);
    (0..n0)
        .into_par_iter()
        .flat_map_iter(|i| {
            let votes = &votes;
            (0..n1).flat_map(move |j| {
                (0..n2).filter_map(move |k| {
                    // Axis x: columns (y, z); axis y: columns (z, x); axis z: (x, y).
                    let v = [
                        votes[0][(j * n2 + k) * n0 + i],
                        votes[1][(k * n0 + i) * n1 + j],
                        votes[2][(i * n1 + j) * n2 + k],
                    ];
                    let cast = v.iter().filter(|&&x| x != VOTE_ABSTAIN).count();
                    let inside = v.iter().filter(|&&x| x == VOTE_INSIDE).count();
                    (cast > 0 && 2 * inside > cast)
                        .then(|| [lo[0] + i as i64, lo[1] + j as i64, lo[2] + k as i64])
                })
            })
        })
        .collect()
}

/// The votes of every column along `axis`, laid out column by column (`column = cu * n[v]
/// + cv` with `(u, v)` the other two axes in cyclic order), `n[axis]` voxels each.
fn axis_votes(
    mesh: &TriMesh,
    grid: VoxelGrid,
    axis: usize,
    lo: [i64; 3],
    n: [usize; 3],
    orientation: i8,
) -> Vec<u8> {
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let columns = n[u] * n[v];
    let crossings = column_crossings(mesh, grid, axis, lo, n, orientation);
    // Start of each column's run of crossings (they are sorted by column).
    let mut start = vec![0usize; columns + 1];
    for c in &crossings {
        start[c.column + 1] += 1;
    }
    for c in 0..columns {
        start[c + 1] += start[c];
    }
    let d = grid.spacing;
    // Centres on the surface count as inside, as for the primitives.
    let tol = SURFACE_TOLERANCE * d;
    let mut votes = vec![VOTE_OUTSIDE; columns * n[axis]];
    votes
        .par_chunks_mut(n[axis])
        .enumerate()
        .for_each(|(col, out)| {
            let hits = &crossings[start[col]..start[col + 1]];
            if hits.is_empty() {
                return;
            }
            let sum: i64 = hits.iter().map(|h| i64::from(h.sign)).sum();
            let winding = sum == 0;
            if !winding && hits.len() % 2 == 1 {
                out.fill(VOTE_ABSTAIN);
                return;
            }
            // Crossings strictly before the current centre: count and signed sum.
            let (mut passed, mut wind) = (0usize, 0i64);
            for (ia, vote) in out.iter_mut().enumerate() {
                let depth = ((lo[axis] + ia as i64) as f64 + 0.5) * d;
                while passed < hits.len() && hits[passed].depth < depth - tol {
                    wind += i64::from(hits[passed].sign);
                    passed += 1;
                }
                let inside = if winding {
                    // A crossing within the tolerance of the centre counts when it enters.
                    let entering: i64 = hits[passed..]
                        .iter()
                        .take_while(|h| h.depth <= depth + tol)
                        .filter(|h| h.sign > 0)
                        .map(|h| i64::from(h.sign))
                        .sum();
                    wind + entering != 0
                } else {
                    passed % 2 == 1
                };
                *vote = if inside { VOTE_INSIDE } else { VOTE_OUTSIDE };
            }
        });
    votes
}

/// The edge function of the directed 2-D edge `a -> b` at `p`: twice the signed area of
/// the triangle `(a, b, p)`, positive when `p` lies to the left. It is evaluated from the
/// lexicographically smaller endpoint, so that `edge(a, b, p) == -edge(b, a, p)` exactly
/// and two triangles sharing an edge agree on which side of it a ray passes.
#[inline]
fn edge_function(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let f =
        |a: [f64; 2], b: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    if (a[0], a[1]) <= (b[0], b[1]) {
        f(a, b)
    } else {
        -f(b, a)
    }
}

/// All crossings of rays along `axis` through the voxel-centre columns, sorted by column
/// then depth. Edges and vertices shared by two triangles are counted once by a top-left
/// fill rule on the projected triangles. `orientation` (+1 or -1) multiplies every sign.
fn column_crossings(
    mesh: &TriMesh,
    grid: VoxelGrid,
    axis: usize,
    lo: [i64; 3],
    n: [usize; 3],
    orientation: i8,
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
            // Twice the projected area = twice the normal's component along the axis.
            let area = (q[1][0] - q[0][0]) * (q[2][1] - q[0][1])
                - (q[2][0] - q[0][0]) * (q[1][1] - q[0][1]);
            if area == 0.0 || !area.is_finite() {
                return out;
            }
            // A normal along +axis means the ray leaves an outward-facing surface here.
            let sign = if area > 0.0 {
                -orientation
            } else {
                orientation
            };
            if area < 0.0 {
                q.swap(1, 2);
                depth.swap(1, 2);
            }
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
                        let f = edge_function(a, b, pt);
                        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                        // Top-left rule: a point exactly on an edge belongs to the
                        // triangle only if the edge is a left or top edge.
                        let owns = ey < 0.0 || (ey == 0.0 && ex > 0.0);
                        if f < 0.0 || (f == 0.0 && !owns) {
                            ok = false;
                            break;
                        }
                        w[e] = f;
                    }
                    let wsum = w[0] + w[1] + w[2];
                    if ok && wsum > 0.0 {
                        let hit = (w[0] * depth[0] + w[1] * depth[1] + w[2] * depth[2]) / wsum;
                        out.push(Crossing {
                            column: cu as usize * n[v] + cv as usize,
                            depth: hit,
                            sign,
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

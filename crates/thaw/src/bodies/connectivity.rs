//! Connectivity of a body's particles (SPEC §3.3, issue 28): two particles of a body are
//! bonded when their places in the body's own frame lie closer than the bond radius
//! [`BOND_RADIUS`] `d`. Bodies keep those places fixed, so connectivity after any rigid
//! motion is that of the places, never of drifting world positions.
//!
//! On the voxel lattice the bond radius lies between a face neighbour (`d`) and an edge
//! neighbour (`sqrt 2 d`), so voxelised particles bond exactly through shared faces (the
//! 6-neighbourhood). Water that freezes sits where the liquid left it, off any lattice,
//! and freezes where conduction draws its heat, which reaches across the heat kernel's
//! support (3 d by default): water next to an ice sheet lies 0.9 d to 2.3 d from its
//! nearest ice particle (measured under a freezing pond, 1st to 90th percentile), with
//! the boundary's gap between them. A pair of which one particle froze from water
//! ([`crate::particles::flags::FROZEN`]) therefore bonds within [`FROZEN_BOND_RADIUS`].

use glam::DVec3;
use std::collections::HashMap;

/// Bond radius, in particle spacings: between 1 (face neighbours) and `sqrt 2` (edge
/// neighbours) of the voxel lattice.
pub const BOND_RADIUS: f64 = 1.3;

/// Bond radius of a pair of which one particle froze from water, in particle spacings.
pub const FROZEN_BOND_RADIUS: f64 = 2.5;

/// Label the connected components of points (m) bonded within `radius` (m), or within
/// `frozen_radius` (m, at least `radius`) for a pair of which one point is `frozen`; as
/// [`components`] otherwise.
pub fn components_mixed(
    points: &[DVec3],
    frozen: &[bool],
    radius: f64,
    frozen_radius: f64,
) -> (Vec<u32>, u32) {
    if !frozen.iter().any(|&f| f) {
        return components_with(points, radius, |_, _| radius);
    }
    components_with(points, frozen_radius.max(radius), |a, b| {
        if frozen[a] || frozen[b] {
            frozen_radius
        } else {
            radius
        }
    })
}

/// Label the connected components of points (m) bonded within `radius` (m):
/// `labels[k]` is the component of `points[k]`, components numbered from 0 in the order of
/// their first point. Points that coincide share a component. A uniform grid of cells of
/// edge `radius` holds the points; each point's bonds are looked up in its 27 cells.
pub fn components(points: &[DVec3], radius: f64) -> (Vec<u32>, u32) {
    components_with(points, radius, |_, _| radius)
}

/// Components of points bonded within `pair(a, b)` (m, at most `reach`), on a grid of
/// cells of edge `reach`.
fn components_with(
    points: &[DVec3],
    reach: f64,
    pair: impl Fn(usize, usize) -> f64,
) -> (Vec<u32>, u32) {
    let radius = reach;
    const NONE: u32 = u32::MAX;
    let n = points.len();
    let mut labels = vec![NONE; n];
    if n == 0 {
        return (labels, 0);
    }
    let key = |x: DVec3| -> [i64; 3] {
        let c = (x / radius).floor();
        [c.x as i64, c.y as i64, c.z as i64]
    };
    // Points sorted by cell; each cell's range in that order.
    let keys: Vec<[i64; 3]> = points.iter().map(|&x| key(x)).collect();
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_unstable_by_key(|&k| keys[k as usize]);
    let mut cells: HashMap<[i64; 3], (u32, u32)> = HashMap::with_capacity(n);
    let mut s = 0;
    while s < n {
        let c = keys[order[s] as usize];
        let mut e = s + 1;
        while e < n && keys[order[e] as usize] == c {
            e += 1;
        }
        cells.insert(c, (s as u32, e as u32));
        s = e;
    }
    let mut next = 0u32;
    let mut stack = Vec::new();
    for start in 0..n {
        if labels[start] != NONE {
            continue;
        }
        labels[start] = next;
        stack.push(start as u32);
        while let Some(k) = stack.pop() {
            let x = points[k as usize];
            let c = keys[k as usize];
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(&(s, e)) = cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                            continue;
                        };
                        for &j in &order[s as usize..e as usize] {
                            let r = pair(k as usize, j as usize);
                            if labels[j as usize] == NONE
                                && points[j as usize].distance_squared(x) < r * r
                            {
                                labels[j as usize] = next;
                                stack.push(j);
                            }
                        }
                    }
                }
            }
        }
        next += 1;
    }
    (labels, next)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(cells: &[[i32; 3]], d: f64) -> Vec<DVec3> {
        cells
            .iter()
            .map(|c| (DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) + 0.5) * d)
            .collect()
    }

    #[test]
    fn on_the_lattice_edges_and_corners_do_not_bond() {
        let cells = [
            [0, 0, 0],
            [1, 0, 0],
            [2, 1, 0],
            [3, 1, 1],
            [2, 2, 0],
            [2, 2, 0],
        ];
        let d = 0.0025;
        let (labels, n) = components(&lattice(&cells, d), BOND_RADIUS * d);
        assert_eq!(n, 3);
        assert_eq!(labels, vec![0, 0, 1, 2, 1, 1]);
    }

    /// Far from the origin (where a cell key is a large integer) and at negative
    /// coordinates, a chain of points 1.25 d apart bonds; one 1.35 d further does not.
    #[test]
    fn points_off_the_lattice_bond_within_the_radius() {
        let d = 0.004;
        for origin in [DVec3::ZERO, DVec3::new(-3.7, 1.0e3, 12.0)] {
            let mut pts: Vec<DVec3> = (0..5)
                .map(|k| origin + DVec3::new(1.25 * d * k as f64, 0.1 * d * k as f64, 0.0))
                .collect();
            let last = *pts.last().unwrap_or(&origin);
            pts.push(last + DVec3::new(0.0, -1.35 * d, 0.0));
            pts.insert(0, last + DVec3::new(0.0, 0.0, 0.5 * d));
            let (labels, n) = components(&pts, BOND_RADIUS * d);
            assert_eq!(n, 2, "{labels:?}");
            assert_eq!(labels, vec![0, 0, 0, 0, 0, 0, 1]);
        }
    }

    /// A frozen point bonds within the longer radius, to frozen and lattice points alike;
    /// two lattice points do not.
    #[test]
    fn frozen_points_bond_within_their_radius() {
        let d = 0.004;
        let pts = [
            DVec3::ZERO,
            DVec3::new(2.0 * d, 0.0, 0.0),
            DVec3::new(4.0 * d, 0.0, 0.0),
            DVec3::new(6.0 * d, 0.0, 0.0),
        ];
        let r = (BOND_RADIUS * d, FROZEN_BOND_RADIUS * d);
        let (labels, n) = components_mixed(&pts, &[false, true, false, false], r.0, r.1);
        assert_eq!((labels, n), (vec![0, 0, 0, 1], 2));
        let (_, n) = components_mixed(&pts, &[false; 4], r.0, r.1);
        assert_eq!(n, 4);
    }

    /// Against a plain O(n^2) labelling on random points.
    #[test]
    fn grid_agrees_with_all_pairs() {
        let mut state = 0x2545f4914f6cdd1du64;
        let mut rnd = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<DVec3> = (0..400)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()) * 0.05 - 0.02)
            .collect();
        let r = 0.0045;
        let (labels, n) = components(&pts, r);
        // Plain: union-find over all pairs, numbered by first point.
        let mut parent: Vec<usize> = (0..pts.len()).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for i in 0..pts.len() {
            for j in 0..i {
                if pts[i].distance_squared(pts[j]) < r * r {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
        let mut names = HashMap::new();
        let plain: Vec<u32> = (0..pts.len())
            .map(|i| {
                let root = find(&mut parent, i);
                let next = names.len() as u32;
                *names.entry(root).or_insert(next)
            })
            .collect();
        assert!(n > 20 && (n as usize) < pts.len(), "{n} components");
        assert_eq!(n as usize, names.len());
        assert_eq!(labels, plain);
    }
}

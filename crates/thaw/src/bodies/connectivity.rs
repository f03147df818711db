//! Face connectivity on the voxel lattice (SPEC §3.3): two particles of a body touch when
//! their lattice cells share a face (6-neighbourhood). Bodies keep their particles'
//! lattice cells in the body's own frame, so connectivity after any rigid motion is exact
//! integer arithmetic, never a distance test.

use std::collections::{HashMap, VecDeque};

/// The six face neighbours of a lattice cell.
pub const FACES: [[i32; 3]; 6] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
];

/// Label the face-connected components of a set of cells: `labels[k]` is the component of
/// `cells[k]`, components numbered from 0 in the order of their first cell. Cells that
/// appear twice share a component.
pub fn components(cells: &[[i32; 3]]) -> (Vec<u32>, u32) {
    let mut index: HashMap<[i32; 3], Vec<usize>> = HashMap::with_capacity(cells.len());
    for (k, c) in cells.iter().enumerate() {
        index.entry(*c).or_default().push(k);
    }
    const NONE: u32 = u32::MAX;
    let mut labels = vec![NONE; cells.len()];
    let mut next = 0u32;
    let mut queue = VecDeque::new();
    for start in 0..cells.len() {
        if labels[start] != NONE {
            continue;
        }
        labels[start] = next;
        queue.push_back(start);
        while let Some(k) = queue.pop_front() {
            let c = cells[k];
            let same = index.get(&c).into_iter().flatten();
            let faces = FACES
                .iter()
                .filter_map(|f| index.get(&[c[0] + f[0], c[1] + f[1], c[2] + f[2]]));
            for &j in same.chain(faces.flatten()) {
                if labels[j] == NONE {
                    labels[j] = next;
                    queue.push_back(j);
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

    #[test]
    fn edges_and_corners_do_not_connect() {
        let cells = [[0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 1, 1], [2, 2, 0]];
        let (labels, n) = components(&cells);
        assert_eq!(n, 3);
        assert_eq!(labels, vec![0, 0, 1, 2, 1]);
    }
}

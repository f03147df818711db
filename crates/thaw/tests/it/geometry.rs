//! Voxeliser and mesh reading: particle counts of primitives and meshes, robustness of the
//! mesh inside test (holes, overlapping shells, inverted meshes), broken mesh files, and
//! the scenes of `examples/`.

use glam::{DAffine3, DVec3};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use thaw::geometry::voxelize::voxelize_shape;
use thaw::geometry::{Shape, TriMesh, VoxelGrid, voxelize_scene};
use thaw::scene::{parse_scene_file, parse_scene_str};
use thaw::{SetupOptions, Simulation};

/// A fresh, empty folder for one test's files.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-geometry-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn count(shape: &Shape, d: f64) -> usize {
    voxelize_shape(shape, VoxelGrid { spacing: d }).len()
}

fn mesh_count(mesh: &TriMesh, d: f64) -> usize {
    count(&Shape::Mesh(mesh.clone()), d)
}

/// Relative difference `|a / b - 1|`.
fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// Volume of the union of two balls of radius `r` whose centres are `c` apart (`c < 2r`):
/// twice a ball less the lens they share.
fn two_ball_union(r: f64, c: f64) -> f64 {
    let lens = PI * (4.0 * r + c) * (2.0 * r - c).powi(2) / 12.0;
    2.0 * 4.0 / 3.0 * PI * r.powi(3) - lens
}

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

#[test]
fn box_gives_exact_count() {
    let b = Shape::Box {
        min: DVec3::ZERO,
        max: DVec3::new(0.1, 0.05, 0.08),
    };
    let cells = voxelize_shape(&b, VoxelGrid { spacing: 0.01 });
    assert_eq!(cells.len(), 400);
    // Centres at (k + 1/2) d: the first is at 5 mm, the last at 95 mm along x.
    assert_eq!(cells.first(), Some(&[0, 0, 0]));
    assert_eq!(cells.last(), Some(&[9, 4, 7]));
    // Off the origin, on negative coordinates too: 8 x 8 x 8.
    let c = Shape::Box {
        min: DVec3::new(-0.02, 0.0, -0.02),
        max: DVec3::new(0.02, 0.04, 0.02),
    };
    assert_eq!(count(&c, 0.005), 512);
}

#[test]
fn sphere_count_matches_volume() {
    for (center, r) in [
        (DVec3::ZERO, 1.0),
        (DVec3::new(0.1, 0.05, 0.0), 0.03),
        (DVec3::new(-0.37, 1.21, 0.08), 0.5),
    ] {
        let n = count(&Shape::Sphere { center, radius: r }, r / 10.0) as f64;
        let expected = 4.0 / 3.0 * PI * 1000.0;
        let e = rel(n, expected);
        println!(
            "sphere r = {r} at {center}: {n} particles, {:.2} % off",
            100.0 * e
        );
        assert!(e < 0.03, "sphere: {n} vs {expected:.1}");
    }
}

#[test]
fn cylinder_count_matches_volume() {
    let r = 0.02;
    let d = r / 10.0;
    for (base, top) in [
        (DVec3::new(-0.1, 0.0, 0.0), DVec3::new(-0.1, 0.06, 0.0)),
        (DVec3::new(0.0, 0.0, 0.0), DVec3::new(0.1, 0.0, 0.0)),
        (DVec3::new(0.01, 0.02, -0.03), DVec3::new(0.07, 0.09, 0.02)),
    ] {
        let len = (top - base).length();
        let n = count(
            &Shape::Cylinder {
                base,
                top,
                radius: r,
                inner_radius: 0.0,
            },
            d,
        ) as f64;
        let expected = PI * r * r * len / d.powi(3);
        let e = rel(n, expected);
        println!(
            "cylinder {base} -> {top}: {n} particles, {:.2} % off",
            100.0 * e
        );
        assert!(e < 0.03, "cylinder: {n} vs {expected:.1}");
    }
}

/// A tube (`inner_radius`, a glass's wall) holds the annulus's volume, and no particle lies
/// inside its hole.
#[test]
fn tube_count_matches_the_annulus_and_its_hole_is_empty() {
    let (r, ri) = (0.03, 0.024);
    let d = 0.001;
    let (base, top) = (DVec3::new(0.0, 0.0, 0.0), DVec3::new(0.0, 0.05, 0.0));
    let shape = Shape::Cylinder {
        base,
        top,
        radius: r,
        inner_radius: ri,
    };
    let n = count(&shape, d) as f64;
    let expected = PI * (r * r - ri * ri) * 0.05 / d.powi(3);
    let e = rel(n, expected);
    println!("tube: {n} particles, {:.2} % off", 100.0 * e);
    assert!(e < 0.03, "tube: {n} vs {expected:.1}");
    let inside = |x: DVec3| shape.contains(x, 0.0) == Some(true);
    assert!(!inside(DVec3::new(0.0, 0.025, 0.0)), "the axis is hollow");
    assert!(!inside(DVec3::new(0.02, 0.025, 0.0)), "inside the hole");
    assert!(inside(DVec3::new(0.027, 0.025, 0.0)), "in the wall");
    assert!(!inside(DVec3::new(0.031, 0.025, 0.0)), "outside the wall");
}

#[test]
fn obj_and_stl_cubes_match_the_box() {
    let dir = scratch("cubes");
    let (min, max) = (DVec3::ZERO, DVec3::new(0.1, 0.05, 0.08));
    let d = 0.01;
    let cube = TriMesh::cuboid(min, max);
    let reference = voxelize_shape(&Shape::Box { min, max }, VoxelGrid { spacing: d });
    assert_eq!(reference.len(), 400);

    let obj = dir.join("cube.obj");
    std::fs::write(&obj, cube.to_obj_string()).unwrap();
    let stl_triangles: Vec<stl_io::Triangle> = cube
        .triangles
        .iter()
        .map(|t| {
            let p = t.map(|i| cube.vertices[i as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
            stl_io::Triangle {
                normal: stl_io::Normal::new(n.as_vec3().to_array()),
                vertices: p.map(|v| stl_io::Vertex::new(v.as_vec3().to_array())),
            }
        })
        .collect();
    let binary = dir.join("cube.stl");
    let mut f = std::fs::File::create(&binary).unwrap();
    stl_io::write_stl(&mut f, stl_triangles.iter()).unwrap();
    drop(f);
    let mut ascii = String::from("solid cube\n");
    for t in &stl_triangles {
        let n = t.normal;
        ascii.push_str(&format!(
            "facet normal {} {} {}\n outer loop\n",
            n[0], n[1], n[2]
        ));
        for v in &t.vertices {
            ascii.push_str(&format!("  vertex {} {} {}\n", v[0], v[1], v[2]));
        }
        ascii.push_str(" endloop\nendfacet\n");
    }
    ascii.push_str("endsolid cube\n");
    let ascii_path = dir.join("cube_ascii.STL");
    std::fs::write(&ascii_path, ascii).unwrap();

    for path in [&obj, &binary, &ascii_path] {
        let mesh = TriMesh::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(mesh.triangles.len(), 12, "{}", path.display());
        let cells = voxelize_shape(&Shape::Mesh(mesh), VoxelGrid { spacing: d });
        assert_eq!(cells, reference, "{}", path.display());
    }
}

#[test]
fn cube_mesh_with_faces_on_voxel_centres_is_half_open() {
    // Faces at half-integer multiples of d pass through voxel centres. The mesh voxeliser
    // decides such ties like a rasteriser: centres on the faces facing -x, -y, -z are
    // inside, those on the faces facing +x, +y, +z are not, for the mesh and its inverse
    // alike; a half-open box, so that two meshes sharing a face never both claim it.
    let d = 0.01;
    let (min, max) = (DVec3::splat(0.005), DVec3::new(0.095, 0.045, 0.075));
    let grid = VoxelGrid { spacing: d };
    let closed = voxelize_shape(&Shape::Box { min, max }, grid);
    assert_eq!(closed.len(), 10 * 5 * 8);
    let half_open = voxelize_shape(
        &Shape::Box {
            min,
            max: max - DVec3::splat(0.5 * d),
        },
        grid,
    );
    assert_eq!(half_open.len(), 9 * 4 * 7);
    let cube = TriMesh::cuboid(min, max);
    for mesh in [cube.clone(), cube.inverted()] {
        assert_eq!(voxelize_shape(&Shape::Mesh(mesh), grid), half_open);
    }
    // Two cubes sharing the face x = 0.045: every centre on it goes to exactly one.
    let left = TriMesh::cuboid(min, DVec3::new(0.045, max.y, max.z));
    let right = TriMesh::cuboid(DVec3::new(0.045, min.y, min.z), max);
    let v = voxelize_scene(&[Shape::Mesh(left), Shape::Mesh(right)], grid);
    assert!(v.overlaps.is_empty(), "{:?}", v.overlaps);
    assert_eq!(v.cells, half_open);
}

#[test]
fn uv_sphere_mesh_is_closed_and_outward() {
    let m = TriMesh::uv_sphere(DVec3::new(1.0, 2.0, 3.0), 2.0, 48, 24);
    assert!(m.check().is_ok());
    let v = m.signed_volume();
    let ball = 4.0 / 3.0 * PI * 8.0;
    assert!(v > 0.0 && rel(v, ball) < 0.01, "{v} vs {ball}");
    // Every edge is shared by exactly two triangles, in opposite directions.
    let mut edges = std::collections::HashMap::new();
    for t in &m.triangles {
        for e in 0..3 {
            *edges.entry((t[e], t[(e + 1) % 3])).or_insert(0) += 1;
        }
    }
    for (&(a, b), &k) in &edges {
        assert_eq!(k, 1, "edge {a}-{b} used {k} times in one direction");
        assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} has no twin");
    }
    // A mirroring transform still gives an outward surface.
    let mirrored = TriMesh::uv_ellipsoid(DAffine3::from_scale(DVec3::new(-1.0, 1.0, 1.0)), 16, 8);
    assert!(mirrored.signed_volume() > 0.0);
}

#[test]
fn mesh_sphere_matches_the_primitive() {
    let r = 1.0;
    let d = r / 10.0;
    let center = DVec3::new(0.013, -0.021, 0.007);
    let mesh = TriMesh::uv_sphere(center, r, 96, 48);
    let n = mesh_count(&mesh, d) as f64;
    let exact = 4.0 / 3.0 * PI * 1000.0;
    let e = rel(n, exact);
    println!(
        "mesh sphere: {n} particles, {:.2} % off the ball",
        100.0 * e
    );
    assert!(e < 0.03, "{n} vs {exact:.1}");
}

#[test]
fn mesh_with_holes_matches_the_closed_one() {
    let r = 1.0;
    let d = r / 12.0;
    let center = DVec3::new(0.011, 0.003, -0.017);
    let closed = TriMesh::uv_sphere(center, r, 64, 32);
    let n_closed = mesh_count(&closed, d);
    // One triangle away; then a patch of eight near the equator; then one at each pole
    // (so some columns pass through two holes and see no crossing at all).
    let without = |drop: &[usize]| {
        let mut m = closed.clone();
        let mut drop = drop.to_vec();
        drop.sort_unstable();
        for &i in drop.iter().rev() {
            m.triangles.remove(i);
        }
        m
    };
    let ntri = closed.triangles.len();
    // uv_sphere's triangles go segment by segment, 2 (rings - 1) each, from the north
    // cap down to the south cap.
    let seg = 2 * 31;
    let pole_n = 0;
    let pole_s = seg - 1;
    let equator = 1 + 2 * 15;
    let cases: Vec<(&str, Vec<usize>)> = vec![
        ("one triangle", vec![equator]),
        (
            "eight triangles",
            vec![
                equator,
                equator + 1,
                equator + seg,
                equator + seg + 1,
                equator + 2 * seg,
                equator + 2 * seg + 1,
                equator + 3 * seg,
                equator + 3 * seg + 1,
            ],
        ),
        (
            "both poles",
            vec![pole_n, pole_s, pole_n + seg, pole_s + seg],
        ),
    ];
    for (what, drop) in cases {
        assert!(drop.iter().all(|&i| i < ntri));
        let holed = without(&drop);
        let n = mesh_count(&holed, d);
        let e = rel(n as f64, n_closed as f64);
        println!(
            "sphere with {what} removed: {n} vs {n_closed} closed, {:.3} % off",
            100.0 * e
        );
        assert!(e < 0.03, "{what}: {n} vs {n_closed}");
        // The hole costs at most a few voxels, not whole columns.
        assert!(
            n_closed.abs_diff(n) < n_closed / 100,
            "{what}: {n} vs {n_closed}"
        );
    }
}

#[test]
fn overlapping_shells_give_the_union() {
    let r = 1.0;
    let d = r / 12.0;
    for c in [0.6, 1.0, 1.5] {
        let mut m = TriMesh::uv_sphere(DVec3::new(0.003, 0.001, -0.002), r, 64, 32);
        m.append(&TriMesh::uv_sphere(
            DVec3::new(0.003 + c * 0.8, 0.001 + c * 0.6, -0.002),
            r,
            64,
            32,
        ));
        let n = mesh_count(&m, d) as f64;
        let expected = two_ball_union(r, c) / d.powi(3);
        let e = rel(n, expected);
        println!(
            "two shells {c} apart: {n} particles vs union {expected:.1}, {:.2} % off",
            100.0 * e
        );
        assert!(e < 0.03, "centres {c} apart: {n} vs {expected:.1}");
    }
    // A shell entirely inside another (winding number 2) is still inside.
    let mut nested = TriMesh::uv_sphere(DVec3::ZERO, r, 48, 24);
    nested.append(&TriMesh::uv_sphere(
        DVec3::new(0.1, 0.0, 0.0),
        0.5 * r,
        32,
        16,
    ));
    let outer = mesh_count(&TriMesh::uv_sphere(DVec3::ZERO, r, 48, 24), d);
    assert_eq!(mesh_count(&nested, d), outer);
}

#[test]
fn overlapping_shells_with_a_hole_still_voxelise() {
    let r = 1.0;
    let d = r / 12.0;
    let a = TriMesh::uv_sphere(DVec3::new(0.01, 0.0, 0.0), r, 64, 32);
    let mut b = TriMesh::uv_sphere(DVec3::new(1.01, 0.0, 0.0), r, 64, 32);
    // A hole in the second shell, on the far side from the first.
    b.triangles.remove(1 + 2 * 15);
    let mut m = a.clone();
    m.append(&b);
    let n = mesh_count(&m, d) as f64;
    let expected = two_ball_union(r, 1.0) / d.powi(3);
    let e = rel(n, expected);
    println!("holed union: {n} vs {expected:.1}, {:.2} % off", 100.0 * e);
    assert!(e < 0.03);
}

#[test]
fn inside_out_meshes_voxelise_the_same() {
    let d = 0.1;
    let sphere = TriMesh::uv_sphere(DVec3::new(0.02, 0.01, 0.0), 1.0, 48, 24);
    let mut two = sphere.clone();
    two.append(&TriMesh::uv_sphere(DVec3::new(0.9, 0.3, 0.0), 0.7, 48, 24));
    for m in [sphere, two, TriMesh::cuboid(DVec3::ZERO, DVec3::splat(0.7))] {
        let normal = voxelize_shape(&Shape::Mesh(m.clone()), VoxelGrid { spacing: d });
        assert!(!normal.is_empty());
        let inverted = voxelize_shape(&Shape::Mesh(m.inverted()), VoxelGrid { spacing: d });
        assert_eq!(normal, inverted);
    }
}

#[test]
fn inconsistently_oriented_mesh_voxelises() {
    // Every other triangle flipped: winding sums are broken, parity still holds.
    let d = 0.1;
    let sphere = TriMesh::uv_sphere(DVec3::new(0.02, 0.01, 0.0), 1.0, 48, 24);
    let reference = mesh_count(&sphere, d);
    let mut messy = sphere.clone();
    for t in messy.triangles.iter_mut().step_by(2) {
        t.swap(1, 2);
    }
    let n = mesh_count(&messy, d);
    assert!(rel(n as f64, reference as f64) < 0.01, "{n} vs {reference}");
}

#[test]
fn voxelising_a_fine_mesh_is_fast() {
    // 1.2 million voxels in the box, 20 000 triangles: well under a second in release.
    let m = TriMesh::uv_sphere(DVec3::ZERO, 1.0, 200, 100);
    let t0 = std::time::Instant::now();
    let n = mesh_count(&m, 0.019);
    let dt = t0.elapsed().as_secs_f64();
    println!("fine sphere: {n} voxels in {dt:.3} s");
    let exact = 4.0 / 3.0 * PI / 0.019f64.powi(3);
    assert!(rel(n as f64, exact) < 0.01);
    assert!(dt < 5.0, "{dt} s");
}

// ---- broken mesh files -------------------------------------------------------------

fn load_err(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    match TriMesh::load(&path) {
        Ok(m) => panic!(
            "{name}: loaded {} triangles from a broken file",
            m.triangles.len()
        ),
        Err(e) => {
            println!("{name}: {e}");
            assert!(!e.trim().is_empty(), "{name}: empty message");
            e
        }
    }
}

/// Bytes that are neither text nor a well-formed binary STL (a fixed pseudo-random
/// sequence, with a triangle count that does not match the size).
fn garbage(len: usize) -> Vec<u8> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn broken_mesh_files_are_errors() {
    let dir = scratch("broken");
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    assert!(load_err(&dir, "empty.obj", b"").contains("empty"));
    assert!(load_err(&dir, "empty.stl", b"").contains("empty"));
    let junk = garbage(1000);
    load_err(&dir, "garbage.obj", &junk);
    load_err(&dir, "garbage.stl", &junk);
    load_err(&dir, "text.stl", b"this is not a mesh\n");
    assert!(load_err(&dir, "notes.obj", b"# only a comment\nhello world\n").contains("no"));
    let e = load_err(
        &dir,
        "nan.obj",
        format!("{tri}v nan 0 1\nf 1 2 3\nf 1 2 4\n").as_bytes(),
    );
    assert!(e.contains("non-finite"), "{e}");
    let e = load_err(
        &dir,
        "inf.obj",
        format!("{tri}v 1e60 0 1\nf 1 2 4\n").as_bytes(),
    );
    assert!(e.contains("non-finite"), "{e}");
    let e = load_err(&dir, "range.obj", format!("{tri}f 1 2 7\n").as_bytes());
    assert!(e.contains("index") || e.contains("vertex"), "{e}");
    load_err(&dir, "zero.obj", format!("{tri}f 0 1 2\n").as_bytes());
    let e = load_err(
        &dir,
        "coincident.obj",
        b"v 1 2 3\nv 1 2 3\nv 1 2 3\nv 1 2 3\nf 1 2 3\nf 1 3 4\n",
    );
    assert!(e.contains("coincide"), "{e}");
    let e = load_err(&dir, "points.obj", tri.as_bytes());
    assert!(e.contains("no faces"), "{e}");
    let e = load_err(&dir, "cube.ply", b"ply\n");
    assert!(e.contains("extension"), "{e}");
    // A binary STL whose triangles run past the end of the file.
    let mut short = vec![0u8; 80];
    short.extend_from_slice(&5u32.to_le_bytes());
    short.extend_from_slice(&[0u8; 120]);
    load_err(&dir, "short.stl", &short);
    // Texture coordinate and normal indices that do not exist are ignored, not fatal.
    let path = dir.join("uv.obj");
    std::fs::write(
        &path,
        "mtllib missing.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nusemtl x\n\
         f 1/0/9 2/5/0 3/1/1\n",
    )
    .unwrap();
    assert_eq!(TriMesh::load(&path).unwrap().triangles.len(), 1);
    // A triangle pointing outside a hand-built mesh is caught by the check.
    let m = TriMesh {
        vertices: vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        triangles: vec![[0, 1, 3]],
    };
    assert!(m.check().unwrap_err().contains("vertex 4"));
}

#[test]
fn open_sheet_voxelises_to_nothing_and_the_scene_says_so() {
    let dir = scratch("sheet");
    let sheet = "v -0.05 -0.04 -0.03\nv 0.06 0.0 0.02\nv 0.0 0.07 0.05\nf 1 2 3\n";
    std::fs::write(dir.join("sheet.obj"), sheet).unwrap();
    let mesh = TriMesh::load(&dir.join("sheet.obj")).unwrap();
    assert_eq!(mesh_count(&mesh, 0.005), 0);
    // A few unconnected flat quads (an open, non-manifold surface) give nothing either.
    let mut plates = TriMesh::default();
    for k in 0..3 {
        let z = 0.0123 + 0.02 * k as f64;
        let mut plate = TriMesh::cuboid(DVec3::new(0.0, 0.0, z), DVec3::new(0.1, 0.1, z));
        plate.triangles.truncate(2);
        plates.append(&plate);
    }
    assert_eq!(mesh_count(&plates, 0.005), 0);

    let src = r#"
format = 1
[simulation]
particle_spacing = 0.005
duration = 0.1
[air]
temperature = 293.15
[[object]]
name = "sheet"
shape = "mesh"
path = "sheet.obj"
material = "ice"
temperature = 263.15
"#;
    let scene = parse_scene_str(src, "sheet.toml", &dir).unwrap();
    let err = match Simulation::new(scene, &SetupOptions::default()) {
        Ok(sim) => panic!("an open sheet gave {} particles", sim.particles.len()),
        Err(e) => e.to_string(),
    };
    println!("{err}");
    assert!(err.contains("sheet"), "{err}");
    assert!(err.contains("no voxel"), "{err}");
    assert!(err.contains("closed"), "{err}");
}

// ---- the example scenes ------------------------------------------------------------

#[test]
fn bunny_is_a_small_unit_size_mesh() {
    let path = Path::new(ROOT).join("examples/bunny.obj");
    let bytes = std::fs::metadata(&path).unwrap().len();
    assert!(bytes < 300_000, "{bytes} bytes");
    let m = TriMesh::load(&path).unwrap();
    let b = m.bounds();
    let size = b.size();
    println!("bunny: {} triangles, {size} m", m.triangles.len());
    assert!(b.min.y.abs() < 1e-4, "sits on y = 0: min y = {}", b.min.y);
    assert!(size.max_element() > 0.9 && size.max_element() < 1.1);
    // Its shells overlap: the union is clearly less than the sum of the shells' volumes.
    let d = 0.02;
    let n = mesh_count(&m, d) as f64;
    let shell_sum = m.signed_volume() / d.powi(3);
    println!("bunny: {n} voxels at d = {d}, shells add up to {shell_sum:.0}");
    assert!(
        n > 0.5 * shell_sum && n < 0.97 * shell_sum,
        "{n} vs {shell_sum}"
    );
}

#[test]
fn issue_example_scene_parses_and_voxelises() {
    let path = Path::new(ROOT).join("examples/issue-example.toml");
    let scene = parse_scene_file(&path).unwrap();
    let names: Vec<String> = (0..scene.file.objects.len())
        .map(|i| scene.object_name(i))
        .collect();
    assert_eq!(names.len(), 4);
    let sim = Simulation::new(scene, &SetupOptions::default()).unwrap();
    for (name, n) in names.iter().zip(&sim.per_object) {
        println!("{name}: {n} particles");
        assert!(*n > 0, "{name} is empty");
    }
    assert_eq!(sim.per_object[0], 512, "the 4 cm cube at d = 5 mm");
    assert_eq!(
        sim.per_object.iter().sum::<u64>() as usize,
        sim.particles.len()
    );
    assert!(sim.warnings.is_empty(), "{:?}", sim.warnings);
}

/// A duration that is not a whole number of frames is cut to the last frame, and one
/// shorter than a frame simulates nothing: both say so when the simulation is set up.
#[test]
fn a_duration_between_frames_warns_where_the_run_ends() {
    use thaw::simulation::duration_warning;
    for (duration, rate) in [(1.0, 10.0), (0.3, 10.0), (10.0, 24.0), (1.0 / 3.0, 3.0)] {
        assert_eq!(
            duration_warning(duration, rate),
            None,
            "{duration} s at {rate}"
        );
    }
    let w = duration_warning(0.15, 10.0).unwrap();
    assert!(
        w.contains("0.15 s") && w.contains("frame 1 at t = 0.1 s"),
        "{w}"
    );
    let w = duration_warning(0.05, 10.0).unwrap();
    assert!(
        w.contains("simulates nothing") && w.contains("at least 0.1 s"),
        "{w}"
    );
    let src = |duration: f64| {
        format!(
            "format = 1\n[simulation]\nparticle_spacing = 0.01\nduration = {duration}\n\
             [air]\ntemperature = 293.15\n[[object]]\nname = \"ice\"\nshape = \"box\"\n\
             min = [0.0, 0.0, 0.0]\nmax = [0.05, 0.05, 0.05]\nmaterial = \"ice\"\n\
             temperature = 263.15\n"
        )
    };
    for (duration, warned) in [(0.2, false), (0.25, true)] {
        let scene = parse_scene_str(&src(duration), "d.toml", Path::new(".")).unwrap();
        let sim = Simulation::new(scene, &SetupOptions::default()).unwrap();
        assert_eq!(
            sim.warnings.len(),
            usize::from(warned),
            "{:?}",
            sim.warnings
        );
    }
}

#[test]
fn overlapping_objects_warn_and_the_later_wins() {
    let src = r#"
format = 1
[simulation]
particle_spacing = 0.01
duration = 0.1
[air]
temperature = 293.15
[[object]]
name = "first"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
material = "ice"
temperature = 263.15
[[object]]
name = "second"
shape = "box"
min = [0.05, 0.0, 0.0]
max = [0.15, 0.1, 0.1]
material = "snow"
temperature = 268.15
"#;
    let scene = parse_scene_str(src, "overlap.toml", Path::new(".")).unwrap();
    let sim = Simulation::new(scene, &SetupOptions::default()).unwrap();
    assert_eq!(sim.per_object, vec![500, 1000]);
    assert_eq!(sim.particles.len(), 1500);
    let p = &sim.particles;
    for i in 0..p.len() {
        let x = p.position[i].x;
        assert_eq!(p.object[i], u32::from(x > 0.05), "particle at x = {x}");
    }
    assert_eq!(sim.warnings.len(), 1, "{:?}", sim.warnings);
    let w = &sim.warnings[0];
    println!("{w}");
    assert!(
        w.contains("first") && w.contains("second") && w.contains("500"),
        "{w}"
    );

    // The same at the level of the voxeliser.
    let a = Shape::Box {
        min: DVec3::ZERO,
        max: DVec3::splat(0.1),
    };
    let b = Shape::Sphere {
        center: DVec3::splat(0.1),
        radius: 0.05,
    };
    let v = voxelize_scene(&[a, b], VoxelGrid { spacing: 0.01 });
    let both = v.overlaps.iter().map(|o| o.2).sum::<u64>();
    assert!(both > 0);
    assert_eq!(v.overlaps, vec![(0, 1, both)]);
    assert_eq!(v.per_object[0] + both, 1000);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// Wherever a mesh sphere sits relative to the grid (including its poles and ring
    /// vertices exactly on columns of voxel centres), it gives about the ball's count.
    #[test]
    fn mesh_sphere_anywhere_on_the_grid(
        cx in -2i32..3, cy in -2i32..3, cz in -2i32..3,
        fx in proptest::sample::select(vec![0.0, 0.5, 0.25, 0.123]),
        fz in proptest::sample::select(vec![0.0, 0.5, 0.37]),
        inverted in proptest::bool::ANY,
    ) {
        let d = 0.1;
        let center = DVec3::new(
            (f64::from(cx) + fx) * d,
            f64::from(cy) * d + 0.5 * d,
            (f64::from(cz) + fz) * d,
        );
        let mut mesh = TriMesh::uv_sphere(center, 1.0, 64, 32);
        if inverted {
            mesh = mesh.inverted();
        }
        let n = mesh_count(&mesh, d) as f64;
        let ball = count(&Shape::Sphere { center, radius: 1.0 }, d) as f64;
        proptest::prop_assert!(rel(n, ball) < 0.02, "{} vs {}", n, ball);
    }
}

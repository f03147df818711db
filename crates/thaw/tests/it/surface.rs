//! Integration tests: surface reconstruction.

use glam::DVec3;
use std::collections::HashMap;
use thaw::geometry::Shape;
use thaw::geometry::VoxelGrid;
use thaw::geometry::voxelize::voxelize_shape;
use thaw::surface::mesh_io::{encode_surface, read_surface};
use thaw::surface::{SurfaceMesh, SurfaceParams, interpolate, reconstruct};

const D: f64 = 0.01;

/// Particles of a voxelised sphere of radius `10 d` about a point off the lattice.
fn sphere_particles() -> Vec<DVec3> {
    let grid = VoxelGrid { spacing: D };
    let shape = Shape::Sphere {
        center: DVec3::new(0.3, 0.5, -0.2),
        radius: 10.0 * D,
    };
    voxelize_shape(&shape, grid)
        .into_iter()
        .map(|k| grid.center(k))
        .collect()
}

/// Edge use counts of a triangle mesh, by undirected edge, and the number of directed
/// edges used twice (an orientation error).
fn edges(mesh: &SurfaceMesh) -> (HashMap<(u32, u32), u32>, usize) {
    let mut undirected = HashMap::new();
    let mut directed = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *undirected.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            *directed.entry((a, b)).or_insert(0u32) += 1;
        }
    }
    let flipped = directed.values().filter(|&&n| n > 1).count();
    (undirected, flipped)
}

#[test]
fn sphere_surface_is_closed_with_euler_characteristic_two_and_the_particles_volume() {
    let pos = sphere_particles();
    let n = pos.len();
    assert!(n > 4000, "{n} particles");
    let temp: Vec<f64> = pos.iter().map(|p| 260.0 + 100.0 * (p.y - 0.5)).collect();
    let params = SurfaceParams::from_spacing(D);
    let mesh = reconstruct(&pos, &temp, &params)
        .expect("reconstruction")
        .expect("a non-empty mesh");
    let (edge_uses, flipped) = edges(&mesh);
    let open = edge_uses.values().filter(|&&u| u != 2).count();
    assert_eq!(open, 0, "{open} edges not shared by exactly two faces");
    assert_eq!(flipped, 0, "{flipped} directed edges used twice");
    let (v, e, f) = (
        mesh.vertices.len() as i64,
        edge_uses.len() as i64,
        mesh.triangles.len() as i64,
    );
    let chi = v - e + f;
    assert_eq!(chi, 2, "V - E + F = {v} - {e} + {f} = {chi}");
    let particles_volume = n as f64 * D.powi(3);
    let volume = mesh.volume();
    let err = (volume - particles_volume) / particles_volume;
    eprintln!(
        "sphere: {n} particles, V {v} E {e} F {f}, chi {chi}, volume {volume:.6e} m^3 vs \
         N d^3 {particles_volume:.6e} m^3 ({:+.2} %)",
        100.0 * err
    );
    assert!(err.abs() < 0.05, "volume error {:+.2} %", 100.0 * err);
    // Normals point outwards and temperatures follow the particles'.
    let c = DVec3::new(0.3, 0.5, -0.2);
    for (i, p) in mesh.vertices.iter().enumerate() {
        let x = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let nrm = mesh.normals[i];
        let out = DVec3::new(nrm[0] as f64, nrm[1] as f64, nrm[2] as f64).dot(x - c);
        assert!(out > 0.0, "vertex {i}: normal {nrm:?} points inwards");
        // Within the gradient times the kernel support (one-sided neighbourhoods bias it).
        let expect = 260.0 + 100.0 * (x.y - 0.5);
        assert!(
            (mesh.temperature[i] as f64 - expect).abs() < 100.0 * params.compact_support_radius,
            "vertex {i} at y = {}: temperature {} K, expected about {expect} K",
            x.y,
            mesh.temperature[i]
        );
    }
}

#[test]
fn written_surface_reads_back_with_its_counts() {
    let pos = sphere_particles();
    let temp = vec![271.0; pos.len()];
    let mesh = reconstruct(&pos, &temp, &SurfaceParams::from_spacing(D))
        .expect("reconstruction")
        .expect("a non-empty mesh");
    let dir = std::env::temp_dir().join(format!("thaw-it-surface-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("water_00000.ply");
    std::fs::write(&path, encode_surface(&mesh, "test")).expect("write");
    let back = read_surface(&path).expect("read back");
    assert_eq!(back.vertices.len(), mesh.vertices.len());
    assert_eq!(back.triangles.len(), mesh.triangles.len());
    assert_eq!(back, mesh);
    // The particle-frame reader agrees on the vertex count and reads the temperature.
    let table = thaw::output::ply::read_ply(&path).expect("read_ply");
    assert_eq!(table.count, mesh.vertices.len());
    assert!(
        table
            .get("temperature")
            .is_some_and(|t| t.iter().all(|&x| (x - 271.0).abs() < 1e-3))
    );
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

#[test]
fn no_particles_no_mesh() {
    let mesh = reconstruct(&[], &[], &SurfaceParams::from_spacing(D)).expect("empty input");
    assert!(mesh.is_none());
}

#[test]
fn interpolation_reproduces_a_linear_field_inside_and_a_constant_everywhere() {
    let pos = sphere_particles();
    let lin: Vec<f64> = pos.iter().map(|p| 3.0 * p.x).collect();
    let at = [DVec3::new(0.3, 0.5, -0.2), DVec3::new(0.33, 0.52, -0.21)];
    let got = interpolate(&pos, &lin, &at, 2.0 * D);
    for (x, g) in at.iter().zip(got) {
        assert!((g - 3.0 * x.x).abs() < 1e-9, "{g} vs {}", 3.0 * x.x);
    }
    let far = [DVec3::new(5.0, 5.0, 5.0)];
    let got = interpolate(&pos, &vec![7.0; pos.len()], &far, 2.0 * D);
    assert_eq!(got, vec![7.0]);
}

//! PLY particle frames: written by `encode_particles`, read back by `read_ply`.

use glam::DVec3;
use std::path::PathBuf;
use thaw::materials::Phase;
use thaw::output::ply::{PLY_PROPERTIES, encode_particles, read_ply};
use thaw::particles::Particles;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-output-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `n` particles whose every attribute differs from particle to particle.
fn sample(n: usize) -> Particles {
    let phases = [Phase::Ice, Phase::Snow, Phase::Water, Phase::Rigid];
    let mut p = Particles::default();
    for k in 0..n {
        let f = k as f64;
        p.position.push(DVec3::new(
            0.001 * f - 0.05,
            0.1 + 1e-4 * f,
            -0.3 + 0.0123 * f,
        ));
        p.velocity
            .push(DVec3::new(0.5 - f * 0.01, -9.81 * f, 1e-6 * f));
        p.mass.push(1.146e-4 * (1.0 + 0.01 * f));
        p.volume.push(1.25e-7);
        p.density.push(917.0 - f);
        p.enthalpy.push(-1000.0 * f);
        p.temperature.push(258.15 + 0.37 * f);
        p.beta.push((f / n as f64).min(1.0));
        p.phase.push(phases[k % 4]);
        p.snow_content.push(0.0);
        p.body.push(if k % 3 == 0 { -1 } else { k as i32 / 3 });
        p.object.push((k % 5) as u32);
        p.flags.push(0);
        p.id.push(1000 + k as u32);
        p.warm_density.push(0.0);
        p.warm_divergence.push(0.0);
    }
    p
}

#[test]
fn ply_frame_round_trips() {
    let dir = scratch("roundtrip");
    // More than two of the writer's batches of records (1,024 particles), the last short.
    let n = 2 * 1024 + 257;
    let p = sample(n);
    let path = dir.join("particles_00000.ply");
    std::fs::write(&path, encode_particles(&p, "thaw test\nframe 0, t = 0 s")).unwrap();
    let t = read_ply(&path).unwrap();
    assert_eq!(t.count, n);
    assert_eq!(t.comments, vec!["thaw test", "frame 0, t = 0 s"]);
    // The header lists exactly the promised properties, in order, with their types.
    let bytes = std::fs::read(&path).unwrap();
    let header_end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap();
    let header = std::str::from_utf8(&bytes[..header_end]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"));
    assert!(header.contains(&format!("element vertex {n}\n")));
    let props: Vec<(&str, &str)> = header
        .lines()
        .filter_map(|l| l.strip_prefix("property "))
        .map(|l| l.split_once(' ').map(|(ty, name)| (name, ty)).unwrap())
        .collect();
    assert_eq!(props, PLY_PROPERTIES.to_vec());
    for required in [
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
    ] {
        assert!(props.contains(&required), "{required:?} missing");
    }
    assert_eq!(
        bytes.len() - header_end - 11,
        n * 53,
        "53 bytes per particle"
    );
    let mut names: Vec<&String> = t.columns.keys().collect();
    names.sort();
    assert_eq!(names.len(), PLY_PROPERTIES.len());

    let f32s = |v: f64| v as f32 as f64;
    let col = |name: &str| t.get(name).unwrap_or_else(|| panic!("no column {name}"));
    for i in 0..n {
        let x = p.position[i];
        let v = p.velocity[i];
        let floats = [
            ("x", x.x),
            ("y", x.y),
            ("z", x.z),
            ("vx", v.x),
            ("vy", v.y),
            ("vz", v.z),
            ("temperature", p.temperature[i]),
            ("beta", p.beta[i]),
            ("mass", p.mass[i]),
            ("density", p.density[i]),
        ];
        for (name, value) in floats {
            let got = col(name)[i];
            assert_eq!(got, f32s(value), "{name} of particle {i}");
            assert!(
                (got - value).abs() <= 1e-6 * value.abs().max(1e-30),
                "{name}"
            );
        }
        assert_eq!(col("phase")[i], p.phase[i] as u8 as f64);
        assert_eq!(col("body")[i], p.body[i] as f64);
        assert_eq!(col("id")[i], p.id[i] as f64);
        assert_eq!(col("object")[i], p.object[i] as f64);
    }
    assert_eq!(col("phase")[..4], [0.0, 1.0, 2.0, 3.0]);
    assert_eq!(col("body")[0], -1.0);
}

#[test]
fn empty_frame_round_trips() {
    let dir = scratch("empty");
    let path = dir.join("empty.ply");
    std::fs::write(&path, encode_particles(&Particles::default(), "")).unwrap();
    let t = read_ply(&path).unwrap();
    assert_eq!(t.count, 0);
    assert_eq!(t.get("x"), Some(&[][..]));
}

#[test]
fn broken_ply_files_are_rejected_with_a_message() {
    let dir = scratch("broken");
    let good = encode_particles(&sample(10), "c");
    let header_len = good.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let cases: Vec<(&str, Vec<u8>, &str)> =
        vec![
        ("truncated", good[..good.len() - 1].to_vec(), "truncated"),
        ("header only", good[..header_len].to_vec(), "truncated"),
        ("cut in the header", good[..header_len / 2].to_vec(), "end_header"),
        ("empty", Vec::new(), "end_header"),
        ("not ply", b"hello\nend_header\n".to_vec(), "ply"),
        (
            "ascii",
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n".to_vec(),
            "ascii",
        ),
        (
            "bad count",
            b"ply\nformat binary_little_endian 1.0\nelement vertex lots\nend_header\n".to_vec(),
            "count",
        ),
        (
            "huge count",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999999\n\
              property double x\nproperty double y\nend_header\n"
                .to_vec(),
            "",
        ),
        (
            "unknown type",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty quad x\n\
              end_header\n"
                .to_vec(),
            "quad",
        ),
        (
            "odd comment",
            "ply\ncomment\u{a0}\u{e9}\n \u{2003}comment\u{a0}x\nformat binary_little_endian 1.0\n\
             element vertex 2\nproperty float x\nend_header\n\0\0"
                .as_bytes()
                .to_vec(),
            "truncated",
        ),
    ];
    for (what, bytes, needle) in cases {
        let path = dir.join("frame.ply");
        std::fs::write(&path, &bytes).unwrap();
        let err = match read_ply(&path) {
            Ok(t) => panic!("{what}: read {} vertices", t.count),
            Err(e) => e.to_string(),
        };
        println!("{what}: {err}");
        assert!(err.contains("frame.ply"), "{what}: {err}");
        assert!(err.contains(needle), "{what}: {err}");
    }
    let missing = read_ply(&dir.join("missing.ply")).unwrap_err().to_string();
    assert!(missing.contains("missing.ply"), "{missing}");
}

/// Frames are written by the writer thread: each is whole on disk once the writer has been
/// flushed, and a write that fails (a full disk) is reported by the writer's next call,
/// naming the frame's file, with nothing more written after it.
#[test]
fn frames_written_in_the_background_are_whole_and_their_errors_name_the_file() {
    use thaw::output::atomic::DiskSpace;
    use thaw::output::{OutputOptions, RunWriter};
    let src = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
[air]
temperature = 293.15
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "ice"
temperature = 263.15
"#;
    let scene = thaw::scene::parse_scene_str(src, "bg.toml", std::path::Path::new("."))
        .expect("the test scene is valid");
    let s = thaw::Simulation::new(scene, &thaw::SetupOptions::default()).unwrap();
    let dir = scratch("background");
    let mut w = RunWriter::create(&dir, &s, OutputOptions::default()).unwrap();
    for k in 0..3 {
        w.write_frame(&s, &s.stats(k)).unwrap();
    }
    w.flush().unwrap();
    assert_eq!(w.frames(), 3);
    let want = encode_particles(&s.particles, "");
    for k in 0..3 {
        let path = dir.join("frames").join(format!("particles_{k:05}.ply"));
        let t = read_ply(&path).unwrap();
        assert_eq!(t.count, s.particles.len());
        assert_eq!(t.get("x").map(|x| x.len()), Some(s.particles.len()));
        // The records streamed to the file, batch by batch, are those encoded in memory
        // (the headers differ in their comment only).
        let bytes = std::fs::read(&path).unwrap();
        let body = 53 * s.particles.len();
        assert_eq!(bytes[bytes.len() - body..], want[want.len() - body..]);
    }
    let stats = std::fs::read_to_string(dir.join("stats.csv")).unwrap();
    assert_eq!(stats.lines().count(), 4, "{stats}");

    // A disk that fills up in the middle of the first frame's PLY, which is streamed to
    // its temporary file by the call itself: that call fails, naming the file, and
    // leaves nothing behind.
    let ply_len = std::fs::metadata(dir.join("frames").join("particles_00000.ply"))
        .unwrap()
        .len();
    let dir = scratch("background-full");
    let scene_len = {
        let w = RunWriter::create(&dir, &s, OutputOptions::default()).unwrap();
        drop(w);
        std::fs::metadata(dir.join("scene.toml")).unwrap().len()
    };
    let frame_dir = dir.clone();
    let full_disk = |budget: u64| {
        let _ = std::fs::remove_dir_all(&frame_dir);
        let options = OutputOptions {
            space: DiskSpace::bytes(scene_len + budget),
            ..OutputOptions::default()
        };
        RunWriter::create(&frame_dir, &s, options).unwrap()
    };
    let left_in_frames = || -> Vec<String> {
        std::fs::read_dir(dir.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    };
    let mut w = full_disk(ply_len / 2);
    let e = w
        .write_frame(&s, &s.stats(0))
        .expect_err("the disk is full")
        .to_string();
    assert!(e.contains("particles_00000.ply"), "{e}");
    assert!(e.contains("no space left on device"), "{e}");
    assert_eq!(w.frames(), 0);
    assert!(
        left_in_frames().is_empty(),
        "left in frames/: {:?}",
        left_in_frames()
    );
    assert!(!dir.join("stats.csv").exists());

    // Room for the PLY but not for stats.csv, which the writer thread writes: the failure
    // is reported by the next call, naming stats.csv, and the frame is not counted.
    let mut w = full_disk(ply_len + 10);
    w.write_frame(&s, &s.stats(0)).unwrap();
    let e = w
        .write_frame(&s, &s.stats(1))
        .expect_err("the disk is full")
        .to_string();
    assert!(e.contains("stats.csv"), "{e}");
    assert!(e.contains("no space left on device"), "{e}");
    assert_eq!(w.frames(), 0);
    assert!(!dir.join("stats.csv").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

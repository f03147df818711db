//! Output formats checked against the tools themselves: a tiny scene is run with `--vtk
//! --surface`, then `tests/vtk_check.py` opens its frames (`.vtp` and `.ply`), `particles.pvd`
//! and surface meshes with the VTK Python package, and what VTK reads is compared with what
//! thaw wrote. Without the `vtk` package the test fails and says how to install it, unless
//! `THAW_SKIP_VTK=1`. Also `thaw surface` on a run, and its input errors (exit code 2).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use thaw::output::ply::read_ply;
use thaw::surface::mesh_io::read_surface;

mod common;
use common::TempDir;

const THAW: &str = env!("CARGO_BIN_EXE_thaw");

/// A 6x6x6 ice box beside a 4x4x4 water box, 0.2 s at 10 frames/s: frames 0, 1, 2.
const TINY_SCENE: &str = r#"format = 1

[simulation]
particle_spacing = 0.005
duration = 0.2
frame_rate = 10

[ground]
height = 0.0
temperature = 283.15

[[object]]
name = "ice"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.03, 0.03, 0.03]
material = "ice"
temperature = 263.15

[[object]]
name = "water"
shape = "box"
min = [0.05, 0.0, 0.0]
max = [0.07, 0.02, 0.02]
material = "water"
temperature = 283.15
"#;

fn thaw(args: &[&str]) -> Output {
    Command::new(THAW)
        .args(args)
        .output()
        .expect("run the thaw executable")
}

fn text(o: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Run the tiny scene into `tmp/out` with extra arguments; returns the output directory.
fn run_tiny(tmp: &Path, extra: &[&str]) -> PathBuf {
    let scene = tmp.join("scene.toml");
    std::fs::write(&scene, TINY_SCENE).expect("write the scene");
    let out = tmp.join("out");
    let (s, o) = (scene.to_string_lossy(), out.to_string_lossy());
    let mut args = vec!["run", &s, "-o", &o, "--quiet"];
    args.extend_from_slice(extra);
    let r = thaw(&args);
    assert!(r.status.success(), "thaw run failed:\n{}", text(&r));
    out
}

/// `stats.csv` as (frame, time, ice + snow, water) rows.
fn stats_rows(dir: &Path) -> Vec<(u64, f64, u64, u64)> {
    let csv = std::fs::read_to_string(dir.join("stats.csv")).expect("stats.csv");
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).expect(name);
    let (f, t, ice, snow, water) = (
        col("frame"),
        col("time"),
        col("ice"),
        col("snow"),
        col("water"),
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let u = |k: usize| v[k].parse::<u64>().expect("integer column");
            (
                u(f),
                v[t].parse().expect("time"),
                u(ice) + u(snow),
                u(water),
            )
        })
        .collect()
}

/// Python with the `vtk` package, or why not.
fn vtk_python() -> Result<(), String> {
    let probe = Command::new("python3")
        .args(["-c", "import vtk"])
        .output()
        .map_err(|e| format!("cannot run python3 ({e})"))?;
    if probe.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import vtk: {}",
            String::from_utf8_lossy(&probe.stderr)
                .lines()
                .last()
                .unwrap_or("no message")
        ))
    }
}

#[test]
fn vtk_reads_the_frames_the_collection_and_the_surfaces_as_written() {
    if std::env::var("THAW_SKIP_VTK").is_ok_and(|v| v == "1") {
        eprintln!("THAW_SKIP_VTK=1: VTK format check skipped");
        return;
    }
    if let Err(why) = vtk_python() {
        panic!(
            "{why}. This test opens thaw's files with VTK itself: install it with \
             `python3 -m pip install vtk` (.ci/run does), or set THAW_SKIP_VTK=1 to skip it"
        );
    }
    let tmp = TempDir::new("vtk");
    let out = run_tiny(tmp.path(), &["--vtk", "--surface"]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/vtk_check.py");
    let check = Command::new("python3")
        .arg(&script)
        .arg(&out)
        .output()
        .expect("run vtk_check.py");
    assert!(
        check.status.success(),
        "vtk_check.py failed:\n{}",
        text(&check)
    );
    let report: serde_json::Value =
        serde_json::from_slice(&check.stdout).expect("vtk_check.py prints JSON");

    let stats = stats_rows(&out);
    assert_eq!(stats.len(), 3, "frames 0, 1, 2");
    let frames = report["frames"].as_array().expect("frames");
    assert_eq!(frames.len(), stats.len());
    for (f, &(n, time, _, _)) in frames.iter().zip(&stats) {
        let name = format!("particles_{n:05}.vtp");
        assert_eq!(f["file"], name.as_str());
        let ply = read_ply(&out.join("frames").join(name.replace(".vtp", ".ply")))
            .expect("thaw reads its PLY");
        for key in ["vtp_points", "vtp_verts", "ply_points"] {
            assert_eq!(f[key].as_u64(), Some(ply.count as u64), "{name}: {key}");
        }
        let as_f64 = |key: &str| -> Vec<f64> {
            f[key]
                .as_array()
                .expect(key)
                .iter()
                .filter_map(serde_json::Value::as_f64)
                .collect()
        };
        assert_eq!(
            as_f64("temperature").as_slice(),
            ply.get("temperature").expect("temperature"),
            "{name}: the temperature VTK reads differs from the one in thaw's PLY"
        );
        assert_eq!(
            as_f64("phase").as_slice(),
            ply.get("phase").expect("phase"),
            "{name}: phase"
        );
        let t = f["time"].as_f64().expect("TimeValue");
        assert!(
            (t - time).abs() <= 1e-12 * time.abs().max(1.0),
            "{name}: time {t} vs {time}"
        );
    }

    let pvd = report["pvd"].as_array().expect("pvd");
    assert_eq!(pvd.len(), stats.len(), "particles.pvd lists every frame");
    for (d, &(n, time, _, _)) in pvd.iter().zip(&stats) {
        assert_eq!(d["file"], format!("frames/particles_{n:05}.vtp").as_str());
        let t = d["time"].as_f64().expect("timestep");
        assert!(
            (t - time).abs() <= 1e-12 * time.abs().max(1.0),
            "pvd time {t} vs {time}"
        );
        assert_eq!(d["points"].as_u64(), frames[0]["vtp_points"].as_u64());
    }

    let mut expected = BTreeSet::new();
    for &(n, _, solid, water) in &stats {
        if solid > 0 {
            expected.insert(format!("ice_{n:05}.ply"));
        }
        if water > 0 {
            expected.insert(format!("water_{n:05}.ply"));
        }
    }
    assert_eq!(
        expected.len(),
        6,
        "the scene has ice and water in every frame"
    );
    let surfaces = report["surfaces"].as_array().expect("surfaces");
    let seen: BTreeSet<String> = surfaces
        .iter()
        .filter_map(|s| s["file"].as_str().map(String::from))
        .collect();
    assert_eq!(seen, expected);
    for s in surfaces {
        let name = s["file"].as_str().unwrap_or_default();
        let mesh = read_surface(&out.join("surfaces").join(name)).expect("thaw reads its mesh");
        assert!(!mesh.triangles.is_empty(), "{name} is empty");
        assert_eq!(
            s["points"].as_u64(),
            Some(mesh.vertices.len() as u64),
            "{name}"
        );
        assert_eq!(
            s["polys"].as_u64(),
            Some(mesh.triangles.len() as u64),
            "{name}"
        );
        assert_eq!(s["has_normals"], true, "{name}: VTK sees no normals");
    }
}

#[test]
fn surface_command_meshes_the_chosen_frames_and_rejects_bad_input_with_code_2() {
    let tmp = TempDir::new("surface");
    let out = run_tiny(tmp.path(), &[]);
    let o = out.to_string_lossy();
    assert!(
        !out.join("surfaces").exists(),
        "no surfaces without --surface"
    );

    let r = thaw(&["surface", &o, "--frames", "1..", "--quiet"]);
    assert!(r.status.success(), "{}", text(&r));
    let names: BTreeSet<String> = std::fs::read_dir(out.join("surfaces"))
        .expect("DIR/surfaces")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let want: BTreeSet<String> = [
        "ice_00001.ply",
        "ice_00002.ply",
        "water_00001.ply",
        "water_00002.ply",
    ]
    .map(String::from)
    .into();
    assert_eq!(names, want);

    let missing = tmp.path().join("no-such-run");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(empty.join("frames")).expect("empty run dir");
    let cases: [(Vec<String>, &str); 4] = [
        (
            vec![missing.to_string_lossy().into_owned()],
            "is not a directory",
        ),
        (
            vec![empty.to_string_lossy().into_owned()],
            "has no particle frames",
        ),
        (
            vec![o.to_string(), "--frames".into(), "7..9".into()],
            "it has frames 0 to 2",
        ),
        (
            vec![o.to_string(), "--frames".into(), "2..1".into()],
            "is after the last",
        ),
    ];
    for (args, message) in cases {
        let mut a = vec!["surface"];
        a.extend(args.iter().map(String::as_str));
        let r = thaw(&a);
        assert_eq!(r.status.code(), Some(2), "thaw {a:?}:\n{}", text(&r));
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            err.contains(message),
            "thaw {a:?}: expected '{message}' in:\n{err}"
        );
    }
}

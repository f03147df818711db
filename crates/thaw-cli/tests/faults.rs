//! Runs that fail (issue 7, items 4 and 6), through the `thaw` executable: a scene that
//! becomes unstable exits 1 naming the frame, the quantity, a particle and the likely cause,
//! and keeps the frames written before it; an output directory that cannot be created
//! exits 1 naming the file in its way. (A full disk is tested in the library, with a
//! fault-injecting writer: `tests/it/instability.rs`.)

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::TempDir;

const THAW: &str = env!("CARGO_BIN_EXE_thaw");

fn thaw(args: &[&str]) -> Output {
    Command::new(THAW)
        .args(args)
        .current_dir(std::env::temp_dir())
        .env_remove("RUST_LOG")
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("start the thaw executable")
}

fn show(args: &[&str], o: &Output) -> String {
    format!(
        "thaw {}\nexit: {:?}\n--- stdout\n{}--- stderr\n{}",
        args.join(" "),
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Ice at its melting point in 2000 K air, one-second steps and the thermal clock 10 000
/// times faster, with water's conductivity overridden to 30 W/(m K) (valid: up to 1e4):
/// the heat stage sizes its sub-steps for the ice, the block melts within the first step,
/// and its water then conducts about 21 times faster than the ice did, so the rest of that
/// step is far beyond the stable sub-step and the temperatures oscillate out of bounds
/// (the water is held still, `[fluid] flow = false`, so that only the heat stage sets the
/// step). Every value passes validation; the time step is simply far too large for what
/// happens within it.
///
/// This relies on the heat stage keeping the sub-step it chose at the start of a step when
/// particles change phase during it, which it bounds only for water that may freeze (the
/// freezing case this test used before now runs through). Should melting be bounded too,
/// this test must find another way to make a run unstable from the scene file.
const UNSTABLE_SCENE: &str = r#"format = 1
[fluid]
flow = false
[simulation]
particle_spacing = 0.01
duration = 3.0
frame_rate = 1
thermal_time_scale = 1e4
max_time_step = 1.0
checkpoint_every = 1
[air]
temperature = 2000.0
[materials.water]
conductivity = 30.0
[[object]]
name = "block"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.06]
material = "ice"
temperature = 273.15
"#;

#[test]
fn an_unstable_run_exits_1_naming_frame_quantity_particle_and_cause_and_keeps_earlier_frames() {
    let dir = TempDir::new("unstable");
    let scene = dir.path().join("pond.toml");
    std::fs::write(&scene, UNSTABLE_SCENE).expect("write the scene");
    let out = dir.path().join("out");
    let (scene_arg, out_arg) = (scene.to_string_lossy(), out.to_string_lossy());
    let check = ["check", scene_arg.as_ref()];
    let o = thaw(&check);
    assert_eq!(
        o.status.code(),
        Some(0),
        "the scene is valid: {}",
        show(&check, &o)
    );

    let args = ["run", scene_arg.as_ref(), "-o", out_arg.as_ref(), "--quiet"];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(1), "{}", show(&args, &o));
    let err = String::from_utf8_lossy(&o.stderr);
    for want in [
        "error: run of",
        "pond.toml",
        "unstable while computing frame 1",
        "the temperature of particle ",
        "(water of object 'block'",
        "outside the",
        "likely cause",
        "216 melted",
        "lower max_time_step or thermal_time_scale",
        "Frames 0 to 0",
    ] {
        assert!(err.contains(want), "{want:?} missing: {}", show(&args, &o));
    }
    assert!(!err.contains("panicked"), "{}", show(&args, &o));

    // Frame 0 is whole and readable, stats.csv has its row and no other, and nothing of
    // frame 1 (or a temporary file) was left.
    let frames = out.join("frames");
    let ply = thaw::output::ply::read_ply(&frames.join("particles_00000.ply"))
        .unwrap_or_else(|e| panic!("frame 0 does not read back: {e}"));
    assert_eq!(ply.count, 216);
    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("read stats.csv");
    let rows: Vec<&str> = stats.lines().collect();
    assert_eq!(rows.len(), 2, "header and frame 0:\n{stats}");
    assert!(rows[1].starts_with("0,"), "{stats}");
    assert_eq!(
        rows[0].split(',').count(),
        rows[1].split(',').count(),
        "{stats}"
    );
    for d in [out.as_path(), frames.as_path()] {
        for e in std::fs::read_dir(d).expect("list the output") {
            let name = e
                .expect("an entry")
                .file_name()
                .to_string_lossy()
                .into_owned();
            assert!(
                !name.starts_with('.'),
                "temporary file {name} left in {}",
                d.display()
            );
            assert!(
                !name.starts_with("particles_00001"),
                "frame 1 was written: {name}"
            );
        }
    }
    assert!(
        !out.join("run.json").exists(),
        "an unstable run is not complete"
    );
}

#[test]
fn an_output_directory_that_is_or_lies_below_a_file_exits_1_naming_the_file() {
    let dir = TempDir::new("outfile");
    let file = dir.path().join("taken.txt");
    std::fs::write(&file, b"keep me").expect("write a file");
    for out in [file.clone(), file.join("run"), file.join("a/b")] {
        let out_arg = out.to_string_lossy().into_owned();
        let args = [
            "run",
            "ice-cube",
            "-o",
            out_arg.as_str(),
            "--quiet",
            "--no-preview",
        ];
        let o = thaw(&args);
        assert_eq!(o.status.code(), Some(1), "{}", show(&args, &o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("taken.txt exists and is not a directory"),
            "{}",
            show(&args, &o)
        );
        assert!(err.contains(&out_arg), "{}", show(&args, &o));
        assert!(!err.contains("panicked"), "{}", show(&args, &o));
    }
    assert_eq!(std::fs::read(&file).expect("read the file"), b"keep me");
}

/// `/dev/full` (a device that fails every write as a full disk would) is not a directory
/// either: as the output directory it is refused, named, and nothing is written.
#[test]
fn dev_full_as_the_output_directory_is_refused_without_writing() {
    if !Path::new("/dev/full").exists() {
        return;
    }
    let args = [
        "run",
        "ice-cube",
        "-o",
        "/dev/full",
        "--quiet",
        "--no-preview",
    ];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(1), "{}", show(&args, &o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("/dev/full exists and is not a directory"),
        "{}",
        show(&args, &o)
    );
    assert!(!err.contains("panicked"), "{}", show(&args, &o));
}

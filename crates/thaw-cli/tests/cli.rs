//! Tests of the `thaw` executable: the corpus of broken scenes in `tests/bad-scenes/`, the
//! `scenes` and `check` commands, argument errors, and the README's first command.
//!
//! Every file of the corpus starts with one or more `# expect: TEXT` lines; `thaw check` and
//! `thaw run` on it must exit with code 2 and print an error that contains each TEXT.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::TempDir;

const THAW: &str = env!("CARGO_BIN_EXE_thaw");

/// The columns issue 2 requires in `stats.csv`.
const STATS_COLUMNS: [&str; 18] = [
    "frame",
    "time",
    "thermal_time",
    "steps",
    "particles",
    "ice",
    "snow",
    "water",
    "rigid",
    "bodies",
    "water_mass",
    "min_temperature",
    "mean_temperature",
    "max_temperature",
    "energy",
    "heat_air",
    "heat_ground",
    "heat_sources",
];

/// Run `thaw` with `args` in the working directory `cwd`.
fn thaw_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(THAW)
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_LOG")
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("start the thaw executable")
}

fn thaw(args: &[&str]) -> Output {
    thaw_in(&std::env::temp_dir(), args)
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Describe a finished command for assertion messages.
fn show(args: &[&str], o: &Output) -> String {
    format!(
        "thaw {}\nexit: {:?}\n--- stdout\n{}--- stderr\n{}",
        args.join(" "),
        o.status.code(),
        stdout(o),
        stderr(o)
    )
}

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("bad-scenes")
}

/// The `# expect:` texts at the top of a corpus file.
fn expectations(source: &str) -> Vec<String> {
    source
        .lines()
        .take_while(|l| l.starts_with('#'))
        .filter_map(|l| l.strip_prefix("# expect:"))
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .collect()
}

/// What is wrong with the outcome of a command that must reject a scene, if anything.
fn rejection_problems(o: &Output, expected: &[String]) -> Vec<String> {
    let err = stderr(o);
    let mut problems = Vec::new();
    if o.status.code() != Some(2) {
        problems.push(format!("exit code {:?}, expected 2", o.status.code()));
    }
    if !err.contains("error") {
        problems.push("stderr does not contain \"error\"".into());
    }
    for bad in ["panicked", "RUST_BACKTRACE"] {
        if err.contains(bad) {
            problems.push(format!("stderr contains \"{bad}\""));
        }
    }
    for e in expected {
        if !err.contains(e.as_str()) {
            problems.push(format!("stderr does not contain {e:?}"));
        }
    }
    problems
}

#[test]
fn every_broken_scene_is_rejected_with_a_message_that_names_the_problem() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(corpus_dir())
        .expect("read tests/bad-scenes")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 20,
        "the corpus has {} scenes, expected at least 20",
        files.len()
    );
    let mut failures = Vec::new();
    for file in &files {
        let source = std::fs::read_to_string(file).expect("read a corpus scene");
        let expected = expectations(&source);
        let name = file.file_name().map(|n| n.to_string_lossy().into_owned());
        let name = name.unwrap_or_default();
        if expected.is_empty() {
            failures.push(format!("{name}: no `# expect:` line at the top"));
            continue;
        }
        let scene = file.to_string_lossy().into_owned();
        let out = TempDir::new("corpus");
        let out_dir = out.path().join("out");
        let out_arg = out_dir.to_string_lossy().into_owned();
        let commands: [Vec<&str>; 2] = [
            vec!["check", &scene],
            vec!["run", &scene, "-o", &out_arg, "--quiet"],
        ];
        for args in &commands {
            let o = thaw(args);
            let problems = rejection_problems(&o, &expected);
            if !problems.is_empty() {
                failures.push(format!(
                    "{name}: {}\n{}",
                    problems.join("; "),
                    show(args, &o)
                ));
            }
        }
        if out_dir.join("frames").exists() {
            failures.push(format!(
                "{name}: `thaw run` wrote frames of a rejected scene"
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} corpus runs went wrong:\n\n{}",
        failures.len(),
        2 * files.len(),
        failures.join("\n\n")
    );
}

#[test]
fn corpus_expectations_are_read_from_the_leading_comments() {
    let src = "# expect: first\n# expect:  second \n# a note\nformat = 1\n# expect: late\n";
    assert_eq!(expectations(src), ["first", "second"]);
    assert!(expectations("format = 1\n").is_empty());
}

/// A small valid scene: a box of 2 x 2 x 2 particles, three frames.
const SMALL_SCENE: &str = r#"format = 1

[simulation]
particle_spacing = 0.01
duration = 0.2
frame_rate = 10

[[object]]
name = "block"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.02, 0.02]
material = "ice"
temperature = 263.15
"#;

#[test]
fn a_small_valid_scene_runs_and_writes_every_output() {
    let dir = TempDir::new("small");
    let scene = dir.path().join("small.toml");
    std::fs::write(&scene, SMALL_SCENE).expect("write the scene");
    let out = dir.path().join("result");
    let args = [
        "run",
        scene.to_str().expect("utf-8 temp path"),
        "-o",
        out.to_str().expect("utf-8 temp path"),
        "--quiet",
    ];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    for k in 0..3 {
        let frame = out.join(format!("frames/particles_{k:05}.ply"));
        assert!(frame.is_file(), "missing {}", frame.display());
    }
    assert!(!out.join("frames/particles_00003.ply").exists());
    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("read stats.csv");
    assert_eq!(stats.lines().count(), 4, "header and 3 rows:\n{stats}");
    let row: Vec<&str> = stats
        .lines()
        .nth(1)
        .unwrap_or_default()
        .split(',')
        .collect();
    let header: Vec<&str> = stats
        .lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .collect();
    let particles = header.iter().position(|&c| c == "particles");
    assert_eq!(particles.map(|i| row[i]), Some("8"), "{stats}");
}

#[test]
fn mesh_paths_start_at_the_scene_files_folder() {
    let dir = TempDir::new("mesh");
    let mesh_src = corpus_dir().join("meshes").join("tiny-cube.obj");
    std::fs::create_dir_all(dir.path().join("scenes/meshes")).expect("create folders");
    std::fs::copy(&mesh_src, dir.path().join("scenes/meshes/cube.obj")).expect("copy mesh");
    let scene = r#"format = 1

[simulation]
particle_spacing = 0.01

[[object]]
name = "meshed"
shape = "mesh"
path = "meshes/cube.obj"
scale = 0.04
translation = [0.1, 0.0, 0.0]
material = "ice"
temperature = 263.15
"#;
    std::fs::write(dir.path().join("scenes/cube.toml"), scene).expect("write the scene");
    // Run from the temporary root, not the scene's folder.
    let args = ["check", "scenes/cube.toml"];
    let o = thaw_in(dir.path(), &args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    let line = stdout(&o)
        .lines()
        .find(|l| l.contains("object 'meshed'"))
        .map(str::to_string);
    let count = line.as_deref().and_then(|l| l.split_whitespace().nth(2));
    assert_eq!(count, Some("64"), "{}", show(&args, &o));
}

#[test]
fn scenes_lists_the_built_in_scenes() {
    let o = thaw(&["scenes"]);
    assert_eq!(o.status.code(), Some(0), "{}", show(&["scenes"], &o));
    let text = stdout(&o);
    for name in ["ice-cube", "hot-plate", "snowman"] {
        assert!(
            text.lines().any(|l| l.starts_with(name)),
            "no line for {name}:\n{text}"
        );
    }
}

#[test]
fn scenes_name_prints_toml_that_parses_back() {
    for name in ["ice-cube", "hot-plate", "snowman"] {
        let o = thaw(&["scenes", name]);
        assert_eq!(o.status.code(), Some(0), "{}", show(&["scenes", name], &o));
        let text = stdout(&o);
        let scene = thaw::scene::parse_scene_str(&text, name, Path::new("."))
            .unwrap_or_else(|e| panic!("`thaw scenes {name}` does not parse back: {e}"));
        assert!(!scene.file.objects.is_empty());
        assert_eq!(
            text,
            thaw::scene::builtin_scene_source(name).unwrap_or_default()
        );
    }
}

#[test]
fn scenes_with_an_unknown_name_exits_2_naming_the_known_scenes() {
    let args = ["scenes", "nope"];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(2), "{}", show(&args, &o));
    let err = stderr(&o);
    assert!(err.contains("error") && err.contains("nope"), "{err}");
    for name in ["ice-cube", "hot-plate", "snowman"] {
        assert!(err.contains(name), "{name} not named:\n{err}");
    }
}

#[test]
fn check_of_a_built_in_scene_prints_particles_per_object() {
    let args = ["check", "ice-cube"];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    let text = stdout(&o);
    assert!(text.contains("particles per object"), "{text}");
    // The 4 cm cube at 2.5 mm spacing: 16^3 particles.
    let cube = text.lines().find(|l| l.contains("object 'cube'"));
    let fields: Vec<&str> = cube
        .map(|l| l.split_whitespace().collect())
        .unwrap_or_default();
    assert_eq!(fields.get(2), Some(&"4096"), "{text}");
    assert_eq!(fields.get(3), Some(&"ice"), "{text}");
    assert!(text.contains("time step"), "{text}");
}

#[test]
fn bad_arguments_exit_2() {
    let cases: [&[&str]; 5] = [
        &["run", "ice-cube", "--threads", "0", "--quiet"],
        &["run", "--no-such-flag"],
        &["run", "--threads", "many"],
        &["check"],
        &["frobnicate"],
    ];
    for args in cases {
        let o = thaw(args);
        assert_eq!(o.status.code(), Some(2), "{}", show(args, &o));
        let err = stderr(&o);
        assert!(err.contains("error"), "{}", show(args, &o));
        assert!(!err.contains("panicked"), "{}", show(args, &o));
    }
    let o = thaw(&["run", "ice-cube", "--threads", "0", "--quiet"]);
    assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
}

#[test]
fn max_particles_refuses_a_scene_before_voxelising_it() {
    let args = ["check", "ice-cube", "--max-particles", "1000"];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(2), "{}", show(&args, &o));
    let err = stderr(&o);
    assert!(err.contains("limit of 1000"), "{err}");
    // The spacing it suggests must fit the limit: (0.04 m / d)^3 <= 1000.
    let suggested = err
        .split("particle_spacing of ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok());
    let d = suggested.unwrap_or_else(|| panic!("no suggested spacing in: {err}"));
    assert!((0.04 / d).powi(3) <= 1000.0, "{d} m does not fit: {err}");
    assert!(d < 0.04, "{d} m is coarser than needed: {err}");
}

#[test]
fn a_missing_scene_file_is_named_once() {
    let dir = TempDir::new("missing");
    let path = dir.path().join("absent.toml");
    let arg = path.to_string_lossy().into_owned();
    let args = ["check", arg.as_str()];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(2), "{}", show(&args, &o));
    let err = stderr(&o);
    assert!(err.contains("absent.toml"), "{err}");
    // The operating system's reason appears once, not repeated by the cause chain.
    assert_eq!(err.matches("os error").count(), 1, "{err}");
}

/// The README's first command: `thaw` without arguments in a fresh folder.
#[test]
fn run_without_arguments_writes_the_default_scene() {
    let dir = TempDir::new("default");
    let no_args: [&str; 0] = [];
    let o = thaw_in(dir.path(), &no_args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&no_args, &o));
    let out = dir.path().join("out").join("ice-cube");
    let png = std::fs::read(out.join("preview.png")).expect("read preview.png");
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n"),
        "preview.png is not a PNG"
    );
    let gif = std::fs::read(out.join("preview.gif")).expect("read preview.gif");
    assert!(gif.starts_with(b"GIF89a"), "preview.gif is not a GIF");
    let frames = 101;
    for k in 0..frames {
        let f = out.join(format!("frames/particles_{k:05}.ply"));
        assert!(f.is_file(), "missing {}", f.display());
    }
    assert!(
        !out.join(format!("frames/particles_{frames:05}.ply"))
            .exists()
    );

    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("read stats.csv");
    let header: Vec<&str> = stats
        .lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .collect();
    for col in STATS_COLUMNS {
        assert!(header.contains(&col), "stats.csv lacks {col}: {header:?}");
    }
    assert_eq!(
        stats.lines().count(),
        frames + 1,
        "header plus one row per frame"
    );
    for (i, line) in stats.lines().enumerate().skip(1) {
        assert_eq!(line.split(',').count(), header.len(), "row {i}: {line}");
    }

    let scene_toml = out.join("scene.toml");
    assert!(scene_toml.is_file(), "missing scene.toml");
    let scene_arg = scene_toml.to_string_lossy().into_owned();
    let args = ["check", scene_arg.as_str()];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));

    let json = std::fs::read_to_string(out.join("run.json")).expect("read run.json");
    let info: serde_json::Value = serde_json::from_str(&json).expect("run.json is JSON");
    assert_eq!(info["complete"], serde_json::Value::Bool(true), "{json}");
    assert_eq!(info["frames"].as_u64(), Some(frames as u64), "{json}");
}

/// The example of `docs/scene-format.md` is a valid scene (with a mesh beside it).
#[test]
fn the_scene_format_example_checks() {
    let doc_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/scene-format.md");
    let doc = std::fs::read_to_string(&doc_path).expect("read docs/scene-format.md");
    let example = doc
        .split("```toml\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("a ```toml block in docs/scene-format.md");
    let dir = TempDir::new("doc");
    std::fs::write(dir.path().join("example.toml"), example).expect("write the example");
    std::fs::copy(
        corpus_dir().join("meshes").join("tiny-cube.obj"),
        dir.path().join("cube.obj"),
    )
    .expect("copy the mesh");
    let args = ["check", "example.toml"];
    let o = thaw_in(dir.path(), &args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    assert!(!stdout(&o).contains("warning"), "{}", show(&args, &o));
}

/// An open container without ground and a blob of water fired over its rim.
const SPLASH_SCENE: &str = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.5
frame_rate = 10
[container]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
[[object]]
name = "pool"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.03, 0.1]
material = "water"
temperature = 293.15
[[object]]
name = "blob"
shape = "box"
min = [0.04, 0.06, 0.04]
max = [0.06, 0.08, 0.06]
material = "water"
temperature = 293.15
velocity = [2.0, 1.5, 0.0]
"#;

#[test]
fn particles_that_leave_the_domain_are_reported_once_and_in_run_json() {
    let dir = TempDir::new("splash");
    let scene = dir.path().join("splash.toml");
    std::fs::write(&scene, SPLASH_SCENE).expect("write the scene");
    let out = dir.path().join("result");
    let args = [
        "run",
        scene.to_str().expect("utf-8 temp path"),
        "-o",
        out.to_str().expect("utf-8 temp path"),
        "--quiet",
        "--no-preview",
    ];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    let err = stderr(&o);
    let first: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("warning: at frame"))
        .collect();
    assert_eq!(first.len(), 1, "one warning at the first loss:\n{err}");
    assert!(
        first[0].contains("of object 'blob'") && first[0].contains("left the simulation domain"),
        "{err}"
    );
    assert!(
        err.contains("warning: in all, 8 particles (8 of object 'blob'"),
        "a summary at the end:\n{err}"
    );
    let json = std::fs::read_to_string(out.join("run.json")).expect("read run.json");
    let info: serde_json::Value = serde_json::from_str(&json).expect("run.json is JSON");
    assert_eq!(info["lost_particles"].as_u64(), Some(8), "{json}");
    assert_eq!(
        info["lost_particles_per_object"][1].as_u64(),
        Some(8),
        "{json}"
    );
    assert!(info["domain"]["max"][0].as_f64().is_some(), "{json}");
    let args = ["check", scene.to_str().expect("utf-8 temp path")];
    let o = thaw(&args);
    assert!(
        stdout(&o).contains(
            "domain: [-0.1000, -0.1000, -0.1000] to [0.2000, 0.3000, 0.2000] m (default)"
        ),
        "{}",
        show(&args, &o)
    );
}

/// A folder named like a built-in scene (an earlier `-o dam-break`) does not hide it.
#[test]
fn a_folder_named_like_a_built_in_scene_runs_the_built_in() {
    let dir = TempDir::new("shadow");
    std::fs::create_dir_all(dir.path().join("dam-break")).expect("make the folder");
    let args = ["check", "dam-break"];
    let o = thaw_in(dir.path(), &args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    assert!(
        stdout(&o).contains("scene builtin:dam-break"),
        "{}",
        show(&args, &o)
    );
    assert!(
        stderr(&o).contains("both a folder here and a built-in scene"),
        "says which was meant: {}",
        show(&args, &o)
    );
}

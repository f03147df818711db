//! Runs that survive: `thaw run` killed (SIGKILL) or interrupted (SIGINT) mid-run and
//! continued with `--resume` writes the same bytes as an uninterrupted run; damaged,
//! truncated and foreign checkpoints are refused; a directory holding another scene's run
//! is refused without `--force`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::TempDir;

const THAW: &str = env!("CARGO_BIN_EXE_thaw");

/// 512 ice particles melting in warm air over 41 frames (20 000 steps, a few seconds), with
/// a checkpoint every 5 frames.
const SCENE: &str = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 2.0
frame_rate = 20
thermal_time_scale = 10000
max_time_step = 0.0001
checkpoint_every = 5

# The meltwater flows (its warm starts are part of the checkpoint); the cube is held in
# place and adhesion is off: at this coarse spacing a moving cube of a few particles, or
# meltwater held to a corner by adhesion, is unstable (see the notes of issues 4 and 5).
[fluid]
adhesion = 0.0

[air]
temperature = 300.0

[ground]
temperature = 290.0

[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.08, 0.08, 0.08]
material = "ice"
temperature = 268.0
fixed = true
"#;

/// Frames [`SCENE`] writes.
const FRAMES: usize = 41;

/// Write `text` as `name` in `dir` and return its path.
fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write the scene");
    path
}

/// Arguments of `thaw run SCENE -o OUT` with the test's fixed flags, plus `extra`.
fn run_args(scene: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = ["run"].iter().map(|s| s.to_string()).collect();
    args.push(scene.display().to_string());
    args.push("-o".into());
    args.push(out.display().to_string());
    for a in ["--no-preview", "--quiet", "--threads", "2"]
        .iter()
        .chain(extra)
    {
        args.push(a.to_string());
    }
    args
}

fn thaw(args: &[String]) -> Output {
    Command::new(THAW).args(args).output().expect("run thaw")
}

fn show(args: &[String], o: &Output) -> String {
    format!(
        "thaw {}\nexit {:?}\nstdout:\n{}\nstderr:\n{}",
        args.join(" "),
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Run to the end and check it succeeded.
fn run_ok(scene: &Path, out: &Path, extra: &[&str]) {
    let args = run_args(scene, out, extra);
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
}

/// Run and expect exit code 2 with every one of `expect` in the error output.
fn run_refused(scene: &Path, out: &Path, extra: &[&str], expect: &[&str]) {
    let args = run_args(scene, out, extra);
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(2), "{}", show(&args, &o));
    let err = String::from_utf8_lossy(&o.stderr);
    for e in expect {
        assert!(
            err.contains(e),
            "expected '{e}' in the error\n{}",
            show(&args, &o)
        );
    }
}

/// Start a run in the background and wait until it has written frame `frame`.
fn start_until_frame(scene: &Path, out: &Path, frame: usize) -> Child {
    let args = run_args(scene, out, &[]);
    let mut child = Command::new(THAW)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start thaw");
    let file = out.join(format!("frames/particles_{frame:05}.ply"));
    let started = Instant::now();
    while !file.exists() {
        if let Ok(Some(status)) = child.try_wait() {
            panic!("thaw ended ({status}) before writing frame {frame}");
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "frame {frame} not written in 300 s"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child
}

/// Names of the files in `dir`, sorted.
fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("list a directory")
        .map(|e| e.expect("read a directory entry").file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// Every frame file and `stats.csv` of `got` equal those of `want`, byte for byte.
fn assert_same_output(want: &Path, got: &Path, what: &str) {
    let names = file_names(&want.join("frames"));
    assert_eq!(names.len(), FRAMES, "frames of the uninterrupted run");
    assert_eq!(
        file_names(&got.join("frames")),
        names,
        "{what}: frame files"
    );
    for n in &names {
        let a = std::fs::read(want.join("frames").join(n)).expect("read a frame");
        let b = std::fs::read(got.join("frames").join(n)).expect("read a frame");
        assert!(
            a == b,
            "{what}: frames/{n} differs from the uninterrupted run"
        );
    }
    let a = std::fs::read_to_string(want.join("stats.csv")).expect("read stats.csv");
    let b = std::fs::read_to_string(got.join("stats.csv")).expect("read stats.csv");
    assert_eq!(a.lines().count(), FRAMES + 1, "rows of stats.csv");
    assert!(a == b, "{what}: stats.csv differs\nwant:\n{a}\ngot:\n{b}");
}

#[test]
fn killed_or_interrupted_runs_resume_to_identical_output() {
    let tmp = TempDir::new("kill");
    let scene = write_scene(tmp.path(), "melt.toml", SCENE);
    let reference = tmp.path().join("reference");
    run_ok(&scene, &reference, &[]);

    for frame in [7, 16, 28] {
        let out = tmp.path().join(format!("killed-{frame}"));
        let mut child = start_until_frame(&scene, &out, frame);
        child.kill().expect("kill thaw");
        let status = child.wait().expect("wait for thaw");
        assert_ne!(status.code(), Some(0), "thaw finished before it was killed");
        assert!(
            !out.join("run.json").exists(),
            "killed at frame {frame}: the run was already complete"
        );
        // What a kill in the middle of an atomic write leaves: resuming removes it.
        std::fs::write(out.join("frames/.particles_00030.ply.tmp99999"), b"partial")
            .expect("write a stale temporary file");
        run_ok(&scene, &out, &["--resume"]);
        assert_same_output(&reference, &out, &format!("killed after frame {frame}"));
    }

    // Ctrl-C: the step finishes, a checkpoint is written, the message says how to resume.
    let out = tmp.path().join("interrupted");
    let child = start_until_frame(&scene, &out, 12);
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("run kill -INT");
    assert!(kill.success(), "kill -INT failed");
    let o = child.wait_with_output().expect("wait for thaw");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "exit code after SIGINT\n{err}");
    assert!(
        err.contains("thaw run") && err.contains("--resume") && err.contains("checkpoint.bin"),
        "the message says how to resume:\n{err}"
    );
    assert!(
        !out.join("run.json").exists(),
        "interrupted run is incomplete"
    );
    run_ok(&scene, &out, &["--resume"]);
    assert_same_output(&reference, &out, "interrupted by SIGINT");
}

/// A short run of [`SCENE`] (6 frames), leaving its checkpoint in `out`.
fn short_run(dir: &Path, out: &Path) -> PathBuf {
    let text = SCENE.replace("duration = 2.0", "duration = 0.25");
    let scene = write_scene(dir, "short.toml", &text);
    run_ok(&scene, out, &[]);
    assert!(
        out.join("checkpoint.bin").exists(),
        "the run wrote a checkpoint"
    );
    scene
}

#[test]
fn damaged_truncated_foreign_and_missing_checkpoints_are_refused() {
    let tmp = TempDir::new("damaged");
    let out = tmp.path().join("out");
    let scene = short_run(tmp.path(), &out);
    let ckpt = out.join("checkpoint.bin");
    let good = std::fs::read(&ckpt).expect("read the checkpoint");

    // The intact checkpoint resumes (the run is complete, so nothing is left to do).
    run_ok(&scene, &out, &["--resume"]);

    let mut flipped = good.clone();
    let at = good.len() - 100;
    flipped[at] ^= 0x40;
    std::fs::write(&ckpt, &flipped).expect("write a damaged checkpoint");
    run_refused(&scene, &out, &["--resume"], &["damaged", "checksum"]);

    std::fs::write(&ckpt, &good[..good.len() / 2]).expect("write a truncated checkpoint");
    run_refused(&scene, &out, &["--resume"], &["damaged", "truncated"]);

    std::fs::write(&ckpt, &good[..10]).expect("write a truncated checkpoint");
    run_refused(&scene, &out, &["--resume"], &["damaged", "truncated"]);

    std::fs::write(&ckpt, b"not a checkpoint at all, just some text").expect("write garbage");
    run_refused(&scene, &out, &["--resume"], &["not a thaw checkpoint"]);

    std::fs::write(&ckpt, &good).expect("restore the checkpoint");
    let text = std::fs::read_to_string(&scene).expect("read the scene");
    let other = write_scene(
        tmp.path(),
        "other.toml",
        &text.replace("temperature = 268.0", "temperature = 265.0"),
    );
    run_refused(
        &other,
        &out,
        &["--resume"],
        &["different scene", "other.toml"],
    );

    std::fs::remove_file(&ckpt).expect("remove the checkpoint");
    run_refused(&scene, &out, &["--resume"], &["no checkpoint"]);
}

#[test]
fn another_scenes_output_directory_needs_force() {
    let tmp = TempDir::new("force");
    let out = tmp.path().join("out");
    let scene = short_run(tmp.path(), &out);
    // The same scene may run again into its own directory.
    run_ok(&scene, &out, &[]);

    let text = std::fs::read_to_string(&scene).expect("read the scene");
    let other = write_scene(
        tmp.path(),
        "other.toml",
        &text.replace("temperature = 300.0", "temperature = 310.0"),
    );
    let before = std::fs::read(out.join("stats.csv")).expect("read stats.csv");
    run_refused(&other, &out, &[], &["another run", "short.toml", "--force"]);
    assert_eq!(
        std::fs::read(out.join("stats.csv")).expect("read stats.csv"),
        before,
        "a refused run leaves the directory alone"
    );
    run_ok(&other, &out, &["--force"]);
    let toml = std::fs::read_to_string(out.join("scene.toml")).expect("read scene.toml");
    assert!(
        toml.contains("other.toml"),
        "scene.toml is the new scene's:\n{toml}"
    );
    // The checkpoint interval is not part of the scene's identity.
    let every = write_scene(
        tmp.path(),
        "other.toml",
        &text
            .replace("temperature = 300.0", "temperature = 310.0")
            .replace("checkpoint_every = 5", "checkpoint_every = 3"),
    );
    run_ok(&every, &out, &["--checkpoint-every", "2"]);
}

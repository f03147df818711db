//! `thaw` in pipes: every command whose standard output or standard error is closed by its
//! reader (`thaw check scene.toml | head -3`) ends quietly with exit code 0, without a panic
//! or a backtrace; a failed command still exits with its own code.

use std::io::Read;
use std::path::Path;
use std::process::{Child, ChildStderr, ChildStdout, Command, Stdio};

mod common;
use common::TempDir;

const THAW: &str = env!("CARGO_BIN_EXE_thaw");

/// A box of 2 x 2 x 2 particles, three frames.
const TINY_SCENE: &str = r#"format = 1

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

/// Which of thaw's streams the reader closes.
#[derive(Clone, Copy, Debug)]
enum Stream {
    Stdout,
    Stderr,
}

/// When the reader closes it.
#[derive(Clone, Copy, Debug)]
enum Close {
    /// Before thaw writes anything: its first write to the stream fails.
    AtOnce,
    /// After reading this many bytes (or all there are), as `head -c` does.
    After(usize),
}

fn spawn(cwd: &Path, args: &[&str]) -> Child {
    Command::new(THAW)
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_LOG")
        // A panic would print its backtrace.
        .env("RUST_BACKTRACE", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the thaw executable")
}

/// Read up to `n` bytes from `r`, stopping at its end.
fn read_some(r: &mut impl Read, n: usize) {
    let mut buf = vec![0u8; n];
    let mut got = 0;
    while got < n {
        match r.read(&mut buf[got..]) {
            Ok(0) | Err(_) => break,
            Ok(k) => got += k,
        }
    }
}

fn read_all(r: Option<impl Read>) -> String {
    let mut s = String::new();
    if let Some(mut r) = r {
        let _ = r.read_to_string(&mut s);
    }
    s
}

/// Run thaw with `args`, close `stream` as `close` says, and return its exit code and what
/// it wrote to the other stream.
fn run_closing(cwd: &Path, args: &[&str], stream: Stream, close: Close) -> (Option<i32>, String) {
    let mut child = spawn(cwd, args);
    let out: Option<ChildStdout> = child.stdout.take();
    let err: Option<ChildStderr> = child.stderr.take();
    let other = match stream {
        Stream::Stdout => {
            if let (Close::After(n), Some(mut o)) = (close, out) {
                read_some(&mut o, n);
            }
            read_all(err)
        }
        Stream::Stderr => {
            if let (Close::After(n), Some(mut e)) = (close, err) {
                read_some(&mut e, n);
            }
            read_all(out)
        }
    };
    let status = child.wait().expect("wait for thaw");
    (status.code(), other)
}

/// What is wrong with a command that had `stream` closed: its exit code, or a panic or
/// backtrace on the stream still open.
fn problems(
    args: &[&str],
    stream: Stream,
    close: Close,
    code: Option<i32>,
    other: &str,
) -> Vec<String> {
    let mut p = Vec::new();
    let what = format!("thaw {} with {stream:?} closed {close:?}", args.join(" "));
    if code != Some(0) {
        p.push(format!("{what}: exit {code:?}, expected 0\n{other}"));
    }
    for sign in ["panicked", "Broken pipe", "backtrace", "failed printing"] {
        if other.contains(sign) {
            p.push(format!("{what}: `{sign}` on the other stream:\n{other}"));
        }
    }
    p
}

#[test]
fn every_command_ends_quietly_when_its_reader_closes_early() {
    let dir = TempDir::new("pipes");
    let scene = dir.path().join("tiny.toml");
    std::fs::write(&scene, TINY_SCENE).expect("write the scene");
    let scene = scene.to_str().expect("utf-8 temp path").to_string();
    // A finished run for `render` and `surface`.
    let done = dir.path().join("done");
    let done = done.to_str().expect("utf-8 temp path").to_string();
    let o = Command::new(THAW)
        .args(["run", &scene, "-o", &done, "--quiet", "--no-preview"])
        .output()
        .expect("start the thaw executable");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let run_dir = dir.path().join("run").to_str().expect("utf-8").to_string();
    let commands: Vec<Vec<&str>> = vec![
        vec!["scenes"],
        vec!["scenes", "ice-cube"],
        vec!["check", &scene],
        vec!["check", "ice-cube"],
        vec!["--help"],
        vec!["run", "--help"],
        vec!["--version"],
        vec!["run", &scene, "-o", &run_dir, "--force"],
        vec!["render", &done, "--size", "64x48"],
        vec!["surface", &done],
    ];
    let mut all = Vec::new();
    for args in &commands {
        for stream in [Stream::Stdout, Stream::Stderr] {
            for close in [Close::AtOnce, Close::After(16)] {
                let (code, other) = run_closing(dir.path(), args, stream, close);
                all.extend(problems(args, stream, close, code, &other));
            }
        }
    }
    assert!(all.is_empty(), "{}", all.join("\n\n"));
}

#[test]
fn a_failed_command_keeps_its_exit_code_when_no_one_reads_its_message() {
    let dir = TempDir::new("pipes-fail");
    for close in [Close::AtOnce, Close::After(4)] {
        let (code, _) = run_closing(
            dir.path(),
            &["check", "no-such-scene.toml"],
            Stream::Stderr,
            close,
        );
        assert_eq!(code, Some(2), "{close:?}");
    }
}

#[test]
fn output_cut_short_by_a_reader_is_what_thaw_wrote() {
    // The first bytes are the ones thaw prints when no one closes anything.
    let dir = TempDir::new("pipes-head");
    let full = Command::new(THAW)
        .args(["scenes"])
        .output()
        .expect("start the thaw executable");
    let mut child = spawn(dir.path(), &["scenes"]);
    let mut head = Vec::new();
    if let Some(out) = child.stdout.take() {
        let _ = out.take(10).read_to_end(&mut head);
    }
    let err = read_all(child.stderr.take());
    let status = child.wait().expect("wait for thaw");
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(full.stdout.starts_with(&head), "{head:?}");
    assert!(err.is_empty(), "{err}");
}

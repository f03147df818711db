//! Instability detection: a run whose state blows up stops with a message naming the frame,
//! the quantity, a particle and the likely cause, and keeps the frames and the checkpoint
//! written before.

use std::path::{Path, PathBuf};
use thaw::output::{OutputOptions, RunWriter};
use thaw::run::{RunControl, RunError, run_to_end};
use thaw::scene::parse_scene_str;
use thaw::{SetupOptions, SimError, Simulation};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-unstable-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sim(duration: f64) -> Simulation {
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.01
duration = {duration}
frame_rate = 20
thermal_time_scale = 100
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.05, 0.05, 0.05]
material = "ice"
temperature = 263.15
"#
    );
    let scene = parse_scene_str(&src, "unstable.toml", Path::new(".")).unwrap();
    Simulation::new(scene, &SetupOptions::default()).unwrap()
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// Run 5 frames (checkpoints at 2 and 4), then corrupt one particle with `inject` and go on:
/// the run must stop at frame 5 and leave frames 0 to 4, `stats.csv` and the checkpoint.
fn blow_up(name: &str, inject: impl FnOnce(&mut Simulation, usize)) -> String {
    let dir = scratch(name);
    let mut s = sim(0.2);
    let mut w = RunWriter::create(&dir, &s, OutputOptions::default()).unwrap();
    let control = RunControl {
        checkpoint_every: 2,
        stop: None,
    };
    run_to_end(&mut s, &mut w, &control, |_, _| {}).unwrap();
    let frames = files(&dir.join("frames"));
    assert_eq!(frames.len(), 5);
    let stats = std::fs::read(dir.join("stats.csv")).unwrap();
    let checkpoint = std::fs::read(dir.join("checkpoint.bin")).unwrap();

    let i = s.particles.len() / 2;
    inject(&mut s, i);
    s.scene.file.simulation.duration = 0.5;
    let e = match run_to_end(&mut s, &mut w, &control, |_, _| {}) {
        Err(RunError::Sim(e @ SimError::Unstable(_))) => e.to_string(),
        other => panic!("expected an instability, got {other:?}"),
    };
    assert_eq!(
        files(&dir.join("frames")),
        frames,
        "frames before are intact"
    );
    assert_eq!(std::fs::read(dir.join("stats.csv")).unwrap(), stats);
    assert_eq!(
        std::fs::read(dir.join("checkpoint.bin")).unwrap(),
        checkpoint
    );
    for want in [
        "frame 5",
        "Frames 0 to 4",
        "checkpoint.bin (t = 0.2 s) is kept",
        "particle ",
        "of object 'cube'",
        "likely cause",
        "thermal_time_scale",
    ] {
        assert!(e.contains(want), "'{want}' missing from: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    e
}

#[test]
fn a_nan_enthalpy_stops_the_run_naming_frame_quantity_and_particle() {
    let e = blow_up("nan", |s, i| s.particles.enthalpy[i] = f64::NAN);
    assert!(e.contains("specific enthalpy"), "{e}");
    assert!(e.contains("NaN"), "{e}");
}

#[test]
fn an_exploding_temperature_stops_the_run_naming_the_bound() {
    // A particle 1000 K hotter than the ice: heat exchange with 293 K air cannot do that.
    let e = blow_up("hot", |s, i| {
        s.particles.enthalpy[i] += 4.2e6;
        s.particles.temperature[i] += 1000.0;
    });
    assert!(e.contains("temperature"), "{e}");
    assert!(e.contains("outside the"), "{e}");
}

#[test]
fn bounds_come_from_the_scene_temperatures() {
    let s = sim(0.1);
    let (lo, hi) = s.temperature_bounds();
    // Ice at 263.15 K, air at the default 293.15 K: 300 K on each side, not below 0 K.
    assert_eq!(lo, 0.0);
    assert!((hi - 593.15).abs() < 1e-9, "{hi}");
}

// ---- disk faults (issue 7, item 6) ----------------------------------------------------

/// Files of `dir` and `dir/frames`, by relative name.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = files_named(dir, "");
    if dir.join("frames").is_dir() {
        v.extend(files_named(&dir.join("frames"), "frames/"));
    }
    v.sort();
    v
}

fn files_named(dir: &Path, prefix: &str) -> Vec<(String, Vec<u8>)> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let e = e.unwrap();
            e.path().is_file().then(|| {
                (
                    format!("{prefix}{}", e.file_name().to_string_lossy()),
                    std::fs::read(e.path()).unwrap(),
                )
            })
        })
        .collect()
}

/// A disk that fills up at every byte count in turn (scene.toml, a frame, stats.csv, a
/// checkpoint): the run stops with an error naming the file and the full disk, leaves no
/// temporary file, and every file under a final name is whole: the frames are those of an
/// uninterrupted run byte for byte, stats.csv holds a prefix of its rows, and the
/// checkpoint reads back.
#[test]
fn a_full_disk_stops_the_run_naming_the_file_and_leaves_only_whole_files() {
    use thaw::output::atomic::DiskSpace;
    let control = RunControl {
        checkpoint_every: 2,
        stop: None,
    };
    let reference = scratch("disk-reference");
    let mut s = sim(0.2);
    let mut w = RunWriter::create(&reference, &s, OutputOptions::default()).unwrap();
    run_to_end(&mut s, &mut w, &control, |_, _| {}).unwrap();
    let whole = tree(&reference);
    let total: u64 = whole.iter().map(|(_, b)| b.len() as u64).sum();
    let ref_stats = String::from_utf8(std::fs::read(reference.join("stats.csv")).unwrap()).unwrap();

    let mut failed_at = std::collections::BTreeSet::new();
    // Budgets from nothing to almost everything the run writes (several files are written
    // more than once, so the run needs more than `total`).
    // Budgets that run out inside the first stats.csv and the first checkpoint, from the
    // sizes of the reference files (written in the order scene.toml, frame 0, stats.csv,
    // frame 1, stats.csv, frame 2, stats.csv, checkpoint.bin, ...).
    let size = |name: &str| {
        whole
            .iter()
            .find(|(n, _)| n == name)
            .map_or(0, |(_, b)| b.len() as u64)
    };
    let rows = |k: usize| -> u64 { ref_stats.lines().take(k).map(|l| l.len() as u64 + 1).sum() };
    let (scene, ply) = (size("scene.toml"), size("frames/particles_00000.ply"));
    let in_stats = scene + ply + rows(2) / 2;
    let in_checkpoint = scene + 3 * ply + rows(2) + rows(3) + rows(4) + size("checkpoint.bin") / 2;
    let budgets = (0..30u64)
        .map(|k| total * k / 20)
        .chain([in_stats, in_checkpoint]);
    for budget in budgets {
        let dir = scratch("disk-full");
        let options = OutputOptions {
            space: DiskSpace::bytes(budget),
            ..OutputOptions::default()
        };
        let mut s = sim(0.2);
        let result = RunWriter::create(&dir, &s, options)
            .map_err(RunError::from)
            .and_then(|mut w| run_to_end(&mut s, &mut w, &control, |_, _| {}));
        let Err(e) = result else {
            continue;
        };
        let m = e.to_string();
        assert!(matches!(e, RunError::Output(_)), "{m}");
        assert!(m.contains("no space left on device"), "{m}");
        assert!(
            m.contains(dir.to_str().unwrap()),
            "the file is not named: {m}"
        );
        let file = m
            .split_once("cannot write ")
            .and_then(|(_, rest)| rest.split(':').next())
            .map(|f| f.rsplit('/').next().unwrap_or(f).to_string());
        failed_at.insert(file.clone().unwrap_or_default());
        for (name, bytes) in tree(&dir) {
            assert!(
                !name.rsplit('/').next().unwrap_or(&name).starts_with('.'),
                "budget {budget}: a temporary file {name} is left"
            );
            match name.as_str() {
                "stats.csv" => {
                    let text = String::from_utf8(bytes).unwrap();
                    assert!(
                        ref_stats.starts_with(&text),
                        "budget {budget}: stats.csv:\n{text}"
                    );
                    assert!(text.ends_with('\n'));
                }
                "checkpoint.bin" => {
                    thaw::output::checkpoint::read(&dir, &s.scene)
                        .unwrap_or_else(|e| panic!("budget {budget}: {e}"));
                }
                _ => {
                    let want = whole.iter().find(|(n, _)| *n == name);
                    assert_eq!(
                        want.map(|(_, b)| b),
                        Some(&bytes),
                        "budget {budget}: {name} is not whole"
                    );
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    // The budgets hit the disk being full in each kind of file.
    for kind in ["scene.toml", "stats.csv", "checkpoint.bin"] {
        assert!(
            failed_at.contains(kind),
            "never failed at {kind}: {failed_at:?}"
        );
    }
    assert!(
        failed_at.iter().any(|f| f.ends_with(".ply")),
        "never failed at a frame: {failed_at:?}"
    );
    let _ = std::fs::remove_dir_all(&reference);
}

/// An output directory that cannot exist (a file is in its way) is refused naming it.
#[test]
fn an_output_directory_below_a_file_is_refused_naming_the_file() {
    let dir = scratch("below-file");
    let file = dir.join("plain.txt");
    std::fs::write(&file, b"not a directory").unwrap();
    let s = sim(0.1);
    for out in [file.clone(), file.join("run")] {
        thaw::output::check_output_dir(&out, &s.scene).unwrap();
        let e = match RunWriter::create(&out, &s, OutputOptions::default()) {
            Ok(_) => panic!("{} was accepted as an output directory", out.display()),
            Err(e) => e.to_string(),
        };
        assert!(e.contains("plain.txt exists and is not a directory"), "{e}");
    }
    assert_eq!(std::fs::read(&file).unwrap(), b"not a directory");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sliver of a step asked of flowing water (the clock a rounding error short of a frame
/// time) is refused with a message saying what to do, and changes nothing; a step of a
/// microsecond goes on. (Before, the pressure solve took it and flung the water apart at
/// 2e10 m/s, which the instability check then blamed on max_time_step.)
#[test]
fn a_sliver_of_a_step_of_water_is_refused() {
    let src = r#"format = 1
[simulation]
particle_spacing = 0.02
duration = 1.0
[container]
min = [0.0, 0.0, 0.0]
max = [0.2, 0.2, 0.2]
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.1]
material = "water"
temperature = 293.15
"#;
    let scene = parse_scene_str(src, "sliver.toml", Path::new(".")).unwrap();
    let mut s = Simulation::new(scene, &SetupOptions::default()).unwrap();
    s.step(1e-3).unwrap();
    let before = s.particles.clone();
    for dt in [5.55e-17, 0.0, -1e-3, f64::NAN] {
        match s.step(dt) {
            Err(SimError::TimeStep(m)) => {
                assert!(m.contains("sliver.toml") && m.contains("frame time"), "{m}");
            }
            other => panic!("a step of {dt} s: {other:?}"),
        }
    }
    assert_eq!(s.time, 1e-3);
    assert_eq!(s.particles.position, before.position);
    assert_eq!(s.particles.velocity, before.velocity);
    let r = s.step(1e-6).unwrap();
    assert_eq!(r.dt, 1e-6);
}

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

//! Checkpoints: a simulation restored from one continues bitwise identically, and damaged
//! checkpoints are refused without panicking.

use std::path::Path;
use thaw::output::checkpoint::{self, CheckpointError, CheckpointState, WriterState};
use thaw::scene::{Scene, parse_scene_str};
use thaw::{SetupOptions, Simulation};

/// 216 ice particles that start melting within a few hundred steps.
fn melt_scene(air: f64) -> Scene {
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 1.0
thermal_time_scale = 10000
max_time_step = 0.005
[air]
temperature = {air}
[ground]
temperature = 290.0
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.06, 0.06, 0.06]
material = "ice"
temperature = 271.0
"#
    );
    parse_scene_str(&src, "melt.toml", Path::new(".")).expect("the test scene is valid")
}

fn state_bytes(sim: &Simulation) -> Vec<u8> {
    checkpoint::encode(&sim.scene, &sim.checkpoint_view(&WriterState::default()))
        .expect("encode a checkpoint")
}

#[test]
fn the_borrowed_view_decodes_into_the_owned_state_and_back() {
    let mut sim = Simulation::new(melt_scene(330.0), &SetupOptions::default()).unwrap();
    for _ in 0..5 {
        sim.step(5e-3).unwrap();
    }
    let writer = WriterState {
        frames: 3,
        csv: "time\n0\n".into(),
        pvd: vec![(0.1, "frames/particles_00001.ply".into())],
    };
    let view = checkpoint::encode(&sim.scene, &sim.checkpoint_view(&writer)).unwrap();
    let back = checkpoint::decode(Path::new("x"), &sim.scene, &view).unwrap();
    // The owned state has the view's layout: it encodes to the very same bytes.
    assert_eq!(checkpoint::encode(&sim.scene, &back).unwrap(), view);
    assert_eq!(back.particles, sim.particles);
    assert_eq!((back.time, back.steps), (sim.time, sim.steps));
    assert_eq!(&back.bodies, sim.bodies.state());
    assert_eq!(back.writer, writer);
}

#[test]
fn a_restored_simulation_continues_bitwise_identically() {
    let scene = melt_scene(330.0);
    let mut a = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    for _ in 0..30 {
        a.step(5e-3).unwrap();
    }
    let writer = WriterState {
        frames: 7,
        csv: "frame\n0\n".into(),
        pvd: vec![(0.0, "frames/particles_00000.vtp".into())],
    };
    let bytes = checkpoint::encode(&a.scene, &a.checkpoint_view(&writer)).unwrap();
    let state = checkpoint::decode(Path::new("c.bin"), &scene, &bytes).unwrap();
    assert_eq!(state.particles, a.particles, "round trip");

    let mut b = Simulation::new(scene, &SetupOptions::default()).unwrap();
    let ids = state.particles.id.clone();
    assert_eq!(b.restore(state).unwrap(), writer);
    assert_eq!(
        b.particles.id, ids,
        "reloading sorted particles keeps their order"
    );
    assert_eq!(state_bytes(&a), state_bytes(&b), "restored state");

    let mut melted = 0;
    for _ in 0..60 {
        let ra = a.step(5e-3).unwrap();
        let rb = b.step(5e-3).unwrap();
        assert_eq!(ra.thermal_substeps, rb.thermal_substeps);
        assert_eq!(ra.dt.to_bits(), rb.dt.to_bits());
        melted += ra.phase_changes.melted;
    }
    assert!(melted > 0, "the test exercises phase changes");
    assert_eq!(state_bytes(&a), state_bytes(&b), "after 2000 more steps");
    assert_eq!(a.stats(3), b.stats(3));
}

/// A checkpoint taken after any step, phase changes in its last thermal sub-step included,
/// gives the same next step.
#[test]
fn a_checkpoint_after_any_step_gives_the_same_next_step() {
    let scene = melt_scene(330.0);
    let mut a = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    let mut b = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    let mut melted = 0;
    for k in 0..120 {
        let bytes = state_bytes(&a);
        let state = checkpoint::decode(Path::new("c.bin"), &scene, &bytes).unwrap();
        b.restore(state).unwrap();
        let ra = a.step(5e-3).unwrap();
        let rb = b.step(5e-3).unwrap();
        assert_eq!(ra.thermal_substeps, rb.thermal_substeps, "step {k}");
        assert!(state_bytes(&a) == state_bytes(&b), "state after step {k}");
        melted += ra.phase_changes.melted;
    }
    assert!(melted > 0, "the test exercises phase changes");
}

#[test]
fn every_damaged_byte_and_every_truncation_is_refused() {
    let scene = melt_scene(330.0);
    let sim = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    let good = state_bytes(&sim);
    let path = Path::new("c.bin");
    assert!(checkpoint::decode(path, &scene, &good).is_ok());
    let step = (good.len() / 500).max(1);
    for at in (0..good.len()).step_by(step).chain(0..80) {
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        assert!(
            checkpoint::decode(path, &scene, &bad).is_err(),
            "flipped byte {at} accepted"
        );
    }
    for len in (0..good.len()).step_by(step).chain(0..80) {
        let e = checkpoint::decode(path, &scene, &good[..len]);
        assert!(
            matches!(e, Err(CheckpointError::Corrupt { .. })),
            "truncated to {len} bytes: {e:?}"
        );
    }
}

#[test]
fn another_scenes_checkpoint_is_refused_naming_the_scene() {
    let sim = Simulation::new(melt_scene(330.0), &SetupOptions::default()).unwrap();
    let bytes = state_bytes(&sim);
    let other = melt_scene(331.0);
    let e: Result<CheckpointState, _> = checkpoint::decode(Path::new("c.bin"), &other, &bytes);
    match e {
        Err(e @ CheckpointError::OtherScene { .. }) => {
            assert!(e.to_string().contains("melt.toml"), "{e}");
        }
        other => panic!("expected OtherScene, got {other:?}"),
    }
}

#[test]
fn a_checkpoint_of_another_thaw_version_or_format_is_refused_naming_it() {
    let scene = melt_scene(330.0);
    let sim = Simulation::new(scene.clone(), &SetupOptions::default()).unwrap();
    let good = state_bytes(&sim);
    // Header: 16 bytes of magic, the format (u32), the scene hash (u64), the length of the
    // version text (u32), then "thaw X.Y.Z".
    let mut other_version = good.clone();
    other_version[32 + "thaw ".len()] = b'9';
    let mut other_format = good.clone();
    other_format[16] = other_format[16].wrapping_add(1);
    for (bytes, want) in [
        (other_version, "thaw 9"),
        (other_format, "checkpoint format"),
    ] {
        match checkpoint::decode(Path::new("c.bin"), &scene, &bytes) {
            Err(e @ CheckpointError::Version { .. }) => {
                let text = e.to_string();
                assert!(text.contains(want), "{text}");
                assert!(text.contains(thaw::VERSION), "{text}");
            }
            other => panic!("expected Version, got {other:?}"),
        }
    }
}

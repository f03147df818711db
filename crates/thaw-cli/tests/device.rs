//! `thaw run --device` and what `thaw check` says of the devices. The tests that run on a
//! GPU adapter need one (in CI, Mesa's software Vulkan driver lavapipe) and fail, naming
//! the missing driver, without it.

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

/// 8 ice particles in sunlight.
const ICE: &str = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.1
frame_rate = 10
[sun]
elevation = 45.0
[[object]]
name = "block"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.02, 0.02, 0.02]
material = "ice"
temperature = 263.15
"#;

/// 4 x 4 x 4 water particles in a small tank, two frames.
#[cfg(feature = "gpu")]
const WATER: &str = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.1
frame_rate = 10
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [0.08, 0.08, 0.04]
[[object]]
name = "column"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "water"
temperature = 293.15
"#;

fn write_scene(dir: &Path, name: &str, src: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, src).expect("write the scene");
    p.to_string_lossy().into_owned()
}

fn run_json(out: &Path) -> serde_json::Value {
    let json = std::fs::read_to_string(out.join("run.json")).expect("read run.json");
    serde_json::from_str(&json).expect("run.json is JSON")
}

/// Sunlit ice runs on the device (radiation is on the GPU backend): two runs byte for
/// byte the same, the sunlight booked as on the CPU.
#[cfg(feature = "gpu")]
#[test]
fn device_gpu_runs_a_scene_with_sunlit_ice_as_the_cpu_and_repeats_byte_for_byte() {
    let dir = TempDir::new("gpu-ice");
    let out = gpu_runs_repeat(&dir, ICE);
    let info = run_json(&out);
    assert!(info["device_note"].is_null(), "{info}");
    let scene = write_scene(dir.path(), "ice.toml", ICE);
    let cpu = dir.path().join("cpu");
    let cpu_s = cpu.to_string_lossy().into_owned();
    let args = [
        "run",
        &scene,
        "-o",
        &cpu_s,
        "-q",
        "--no-preview",
        "--device",
        "cpu",
    ];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    let (g, c) = (
        last_value(&out, "heat_radiation"),
        last_value(&cpu, "heat_radiation"),
    );
    assert!(c > 0.0, "the sun gave the ice no heat on the CPU: {c} J");
    assert!(
        (g - c).abs() <= 1e-4 * c,
        "sunlight {g} J on the device, {c} J on the CPU"
    );
}

/// `column` of the last row of `out`'s stats.csv.
#[cfg(feature = "gpu")]
fn last_value(out: &Path, column: &str) -> f64 {
    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("read stats.csv");
    let mut lines = stats.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let last: Vec<&str> = lines.last().unwrap_or_default().split(',').collect();
    let k = header
        .iter()
        .position(|&h| h == column)
        .unwrap_or_else(|| panic!("no {column} in stats.csv: {header:?}"));
    last.get(k)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{column} of the last row: {last:?}"))
}

/// `--device cpu` runs on the CPU; `--device auto` on a hardware GPU adapter if there is
/// one, else on the CPU, saying so (lavapipe, a software adapter, is not one).
#[test]
fn device_auto_and_cpu_run_a_scene_with_sunlit_ice() {
    let dir = TempDir::new("auto-ice");
    let scene = write_scene(dir.path(), "ice.toml", ICE);
    for device in ["auto", "cpu"] {
        let out = dir.path().join(device);
        let out_s = out.to_string_lossy().into_owned();
        let args = [
            "run",
            &scene,
            "-o",
            &out_s,
            "--no-preview",
            "--device",
            device,
        ];
        let o = thaw(&args);
        assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
        let info = run_json(&out);
        let err = String::from_utf8_lossy(&o.stderr);
        if device == "cpu" || !cfg!(feature = "gpu") {
            assert_eq!(info["device"], "cpu", "{}", show(&args, &o));
        } else if info["device"] == "cpu" {
            assert!(
                err.contains("device: cpu (no hardware GPU adapter)"),
                "{}",
                show(&args, &o)
            );
        } else {
            assert_ne!(info["device"]["type"], "Cpu", "{}", show(&args, &o));
        }
        assert!(info["device_note"].is_null(), "{info}");
    }
}

#[test]
fn an_unknown_device_exits_2() {
    let args = ["run", "ice-cube", "--device", "tpu"];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(2), "{}", show(&args, &o));
}

#[test]
fn check_says_what_device_auto_picks() {
    let dir = TempDir::new("check-device");
    let scene = write_scene(dir.path(), "ice.toml", ICE);
    let args = ["check", &scene];
    let o = thaw(&args);
    assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.lines()
            .any(|l| l.starts_with("device: --device auto runs on")),
        "{}",
        show(&args, &o)
    );
}

/// Fails, naming the driver, where there is no adapter.
#[cfg(feature = "gpu")]
fn require_adapter(o: &Output, args: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("no GPU adapter found"),
        "this test needs a GPU adapter; install the Vulkan driver (apt-get install \
         mesa-vulkan-drivers, lavapipe):\n{}",
        show(args, o)
    );
}

#[cfg(feature = "gpu")]
#[test]
fn device_gpu_runs_a_water_scene_records_the_adapter_and_repeats_byte_for_byte() {
    gpu_runs_repeat(&TempDir::new("gpu-water"), WATER);
}

/// An ice cube (2 x 2 x 2 particles, a rigid body) let go above warm water, melting fast:
/// the body moves coupled to the water's step on the device, and its melted particles
/// join the water.
#[cfg(feature = "gpu")]
#[test]
fn device_gpu_runs_a_melting_ice_cube_that_moves_and_repeats_byte_for_byte() {
    let scene = WATER
        .replace(
            "material = \"water\"\ntemperature = 293.15",
            "material = \"water\"\ntemperature = 323.15",
        )
        .replace(
            "duration = 0.1",
            "duration = 0.1\nthermal_time_scale = 3000.0",
        );
    let scene = format!(
        "{scene}[[object]]\nname = \"cube\"\nshape = \"box\"\nmin = [0.01, 0.05, 0.01]\n\
         max = [0.03, 0.07, 0.03]\nmaterial = \"ice\"\ntemperature = 273.15\n"
    );
    assert!(scene.contains("323.15") && scene.contains("3000.0"));
    let dir = TempDir::new("gpu-moving-ice");
    let out = gpu_runs_repeat(&dir, &scene);
    let info = run_json(&out);
    assert!(info["device_note"].is_null(), "{info}");
}

/// Warm water in cold air, in a tank whose walls are colder still: the heat stage runs on
/// the device.
#[cfg(feature = "gpu")]
#[test]
fn device_gpu_runs_warm_water_in_cold_air_books_its_heat_and_repeats_byte_for_byte() {
    let warm = WATER
        .replace("[air]\ntemperature = 293.15", "[air]\ntemperature = 278.15")
        .replace(
            "max = [0.08, 0.08, 0.04]",
            "max = [0.08, 0.08, 0.04]\ntemperature = 283.15",
        )
        .replace(
            "material = \"water\"\ntemperature = 293.15",
            "material = \"water\"\ntemperature = 313.15",
        )
        .replace(
            "duration = 0.1",
            "duration = 0.1\nthermal_time_scale = 100.0",
        );
    assert!(warm.contains("313.15") && warm.contains("278.15") && warm.contains("283.15"));
    let dir = TempDir::new("gpu-warm");
    let out = gpu_runs_repeat(&dir, &warm);
    let info = run_json(&out);
    assert!(info["device_note"].is_null(), "{info}");
    // The last row's heat from the air and the container: both cooled the water.
    let stats = std::fs::read_to_string(out.join("stats.csv")).expect("read stats.csv");
    let mut lines = stats.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let last: Vec<&str> = lines.last().unwrap_or_default().split(',').collect();
    for column in ["heat_air", "heat_container"] {
        let k = header
            .iter()
            .position(|&h| h == column)
            .unwrap_or_else(|| panic!("no {column} in stats.csv: {header:?}"));
        let v: f64 = last
            .get(k)
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{column} of the last row: {last:?}"));
        assert!(v < 0.0, "{column} = {v} J: the water did not cool");
    }
}

/// Run `src` twice with `--device gpu` in `dir`; the outputs are byte for byte the same.
/// Returns the first run's directory.
#[cfg(feature = "gpu")]
fn gpu_runs_repeat(dir: &TempDir, src: &str) -> std::path::PathBuf {
    let scene = write_scene(dir.path(), "water.toml", src);
    let mut outs = Vec::new();
    for k in 0..2 {
        let out = dir.path().join(format!("run{k}"));
        let out_s = out.to_string_lossy().into_owned();
        let args = [
            "run",
            &scene,
            "-o",
            &out_s,
            "--no-preview",
            "--device",
            "gpu",
        ];
        let o = thaw(&args);
        require_adapter(&o, &args);
        assert_eq!(o.status.code(), Some(0), "{}", show(&args, &o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("device: "), "{}", show(&args, &o));
        let info = run_json(&out);
        let dev = &info["device"];
        for key in ["name", "backend", "driver"] {
            assert!(
                dev[key].as_str().is_some_and(|s| !s.is_empty()),
                "device.{key} in run.json: {dev}"
            );
        }
        outs.push(out);
    }
    for name in [
        "stats.csv",
        "frames/particles_00000.ply",
        "frames/particles_00001.ply",
    ] {
        let a = std::fs::read(outs[0].join(name)).expect("read the first run's output");
        let b = std::fs::read(outs[1].join(name)).expect("read the second run's output");
        assert!(a == b, "{name} differs between two GPU runs");
    }
    outs.swap_remove(0)
}

//! The resting water column of the test `hydrostatic_column_settles` (a 5 cm square column
//! 10 cm deep at spacing 5 mm, 2,000 particles, in a container 20 cm tall), run for longer
//! and sampled at every instant of a fixed interval: the fastest particle at each, how many
//! instants exceed 1 and 0.5 cm/s, and where the fastest particle was at those above 1 cm/s.
//! The resting-column figures of docs/validation.md come from this.
//!
//! ```sh
//! cargo run --release -p thaw --example resting_column -- [--every S] [--from S] [--to S] [--walk S]
//! ```
//!
//! - `--every`: sampling interval, s (default 0.05): the run stops at every multiple of it,
//!   as a run loop stops at frames;
//! - `--from`: first instant counted, s (default 3);
//! - `--to`: end, s (default 8);
//! - `--walk`: go to this time in one call first, then sample (default 0: sample from the
//!   start). `--walk 2.9 --from 2.9 --every 0.01 --to 3.1` is a caller who shortens the
//!   step at 2.9 s.

use std::path::Path;
use thaw::scene::parse_scene_str;
use thaw::simulation::{SetupOptions, Simulation};

/// The command line's value of `--name`, or `default`.
fn arg(args: &[String], name: &str, default: f64) -> Result<f64, String> {
    match args.iter().position(|a| a == name) {
        None => Ok(default),
        Some(i) => args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| format!("{name} needs a non-negative number of seconds")),
    }
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("resting_column: {e}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    for a in args.iter().filter(|a| a.starts_with("--")) {
        if !["--every", "--from", "--to", "--walk"].contains(&a.as_str()) {
            return Err(format!(
                "unknown option {a}: the options are --every, --from, --to and --walk (seconds)"
            ));
        }
    }
    let every = arg(&args, "--every", 0.05)?;
    let from = arg(&args, "--from", 3.0)?;
    let to = arg(&args, "--to", 8.0)?;
    let walk = arg(&args, "--walk", 0.0)?;
    if every <= 0.0 || to <= from {
        return Err("--every must be positive and --to after --from".into());
    }
    let (d, w, h) = (0.005, 0.05, 0.1);
    let src = format!(
        r#"format = 1
[simulation]
particle_spacing = {d}
duration = {to}
[air]
temperature = 293.15
[container]
min = [0.0, 0.0, 0.0]
max = [{w}, 0.2, {w}]
[[object]]
shape = "box"
min = [0.0, 0.0, 0.0]
max = [{w}, {h}, {w}]
material = "water"
temperature = 293.15
"#
    );
    let scene =
        parse_scene_str(&src, "resting-column", Path::new(".")).map_err(|e| e.to_string())?;
    let mut s = Simulation::new(scene, &SetupOptions::default()).map_err(|e| e.to_string())?;
    println!(
        "resting column, {} particles, sampled every {every} s from {from} to {to} s{}",
        s.particles.len(),
        if walk > 0.0 {
            format!(" after one call to {walk} s")
        } else {
            String::new()
        }
    );
    let (mut count, mut over, mut half) = (0usize, 0usize, 0usize);
    let (mut worst, mut sum) = (0.0f64, 0.0);
    let (mut steps, mut iterations) = (0u64, 0u64);
    // Instants `walk + k every`: the first, `walk`, in one call.
    for k in 0.. {
        let t = walk + k as f64 * every;
        if t > to + 1e-9 {
            break;
        }
        while s.time < t - 1e-12 {
            s.step(t - s.time).map_err(|e| e.to_string())?;
            if s.time > from {
                steps += 1;
                iterations += u64::from(s.fluid.last.density_iterations);
            }
        }
        if s.time < from - 1e-9 {
            continue;
        }
        let p = &s.particles;
        let (mut vmax, mut fastest) = (0.0, 0);
        for i in 0..p.len() {
            let v = p.velocity[i].length();
            if v > vmax {
                (vmax, fastest) = (v, i);
            }
        }
        count += 1;
        sum += vmax;
        worst = worst.max(vmax);
        half += usize::from(vmax > 0.005);
        if vmax > 0.01 {
            over += 1;
            let (x, v) = (p.position[fastest], p.velocity[fastest]);
            println!(
                "t = {:.3} s: {:.2} cm/s, particle {} at ({:.4}, {:.4}, {:.4}) m moving \
                 ({:.2}, {:.2}, {:.2}) cm/s",
                s.time,
                vmax * 100.0,
                p.id[fastest],
                x.x,
                x.y,
                x.z,
                v.x * 100.0,
                v.y * 100.0,
                v.z * 100.0
            );
        }
    }
    let top = s.particles.position.iter().map(|x| x.y).fold(0.0, f64::max) + 0.5 * d;
    println!(
        "{over} of {count} instants above 1 cm/s, {half} above 0.5 cm/s; fastest particle: \
         mean {:.2} cm/s, worst {:.2} cm/s; {:.1} density iterations a step; density error \
         {:.3} %; surface at {top:.4} m",
        sum / count.max(1) as f64 * 100.0,
        worst * 100.0,
        iterations as f64 / steps.max(1) as f64,
        s.fluid.last.density_error * 100.0
    );
    Ok(())
}

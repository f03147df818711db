//! `thaw`: the command-line interface. Parses arguments, loads scenes, and calls the
//! library; every bit of simulation lives in the `thaw` crate.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use thaw::OutputError;
use thaw::materials::Phase;
use thaw::output::checkpoint::{self, CheckpointError};
use thaw::output::{self, OutputOptions, RunWriter};
use thaw::render::{self, RenderError};
use thaw::run::{RunControl, RunEnd, RunError, frame_count, run_to_end_with};
use thaw::scene::{self, BUILTIN_SCENES, DEFAULT_SCENE, Scene};
use thaw::simulation::DEFAULT_MAX_PARTICLES;
use thaw::{SceneError, SetupOptions, SimError, Simulation};

// First: its `println!`, `print!` and `eprintln!` replace the standard ones in this crate,
// so that a closed pipe ends thaw quietly (see `pipe.rs`).
#[macro_use]
mod pipe;
mod device;
mod surface_cmd;

use device::DeviceArg;

#[derive(Parser)]
#[command(
    name = "thaw",
    version,
    about = "Simulate ice and snow melting into water"
)]
struct Cli {
    /// Without a command, `thaw` runs the built-in default scene (`thaw run`).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write frames, statistics and pictures.
    Run {
        /// Scene file, or the name of a built-in scene (default: ice-cube).
        scene: Option<String>,
        /// Output directory (default: out/NAME).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Also write VTK XML frames and particles.pvd for ParaView.
        #[arg(long)]
        vtk: bool,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
        /// Refuse scenes with more particles than this.
        #[arg(long, default_value_t = DEFAULT_MAX_PARTICLES)]
        max_particles: u64,
        /// Do not write DIR/preview.gif and DIR/preview.png at the end.
        #[arg(long)]
        no_preview: bool,
        /// Also reconstruct water and ice surface meshes into DIR/surfaces/ (as `thaw surface`).
        #[arg(long)]
        surface: bool,
        /// Write DIR/checkpoint.bin every N frames (default: the scene's
        /// simulation.checkpoint_every, 10).
        #[arg(long, value_name = "N")]
        checkpoint_every: Option<u64>,
        /// Continue the run in DIR from its last checkpoint.
        #[arg(long)]
        resume: bool,
        /// Write into DIR even if it holds the output of another scene's run.
        #[arg(long)]
        force: bool,
        /// Where the water's step runs: cpu, gpu (any adapter, software ones too; exit 2
        /// without one or for a scene the GPU backend does not run yet) or auto (a
        /// hardware GPU if there is one and the scene runs there, else the CPU).
        #[arg(long, value_enum, default_value_t = DeviceArg::Auto)]
        device: DeviceArg,
    },
    /// Draw the frames of a run as pictures: DIR/render/frame_NNNNN.png, and a GIF or MP4.
    Render {
        /// Output directory of `thaw run` (holding frames/ and scene.toml).
        dir: PathBuf,
        /// Colour particles by phase (ice, snow, water, rigid) or by temperature.
        #[arg(long, value_enum, default_value_t = ColorArg::Phase)]
        color: ColorArg,
        /// Picture size in pixels, WIDTHxHEIGHT.
        #[arg(long, default_value = "1280x720")]
        size: String,
        /// Frames to draw: A..B (both included), A.., ..B or N (default: all).
        #[arg(long)]
        frames: Option<String>,
        /// Also write an animated GIF to this file.
        #[arg(long)]
        gif: Option<PathBuf>,
        /// Also write an MP4 video to this file (needs ffmpeg on PATH).
        #[arg(long)]
        mp4: Option<PathBuf>,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Reconstruct triangle meshes of each frame's water and ice: DIR/surfaces/*.ply.
    Surface {
        /// Output directory of `thaw run` (holding frames/ and scene.toml).
        dir: PathBuf,
        /// Frames to mesh: A..B (both included), A.., ..B or N (default: all).
        #[arg(long)]
        frames: Option<String>,
        /// No progress bar or summary.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Parse and voxelise a scene; print particle counts, memory and time-step estimates.
    Check {
        /// Scene file, or the name of a built-in scene.
        scene: String,
        #[arg(long, default_value_t = DEFAULT_MAX_PARTICLES)]
        max_particles: u64,
    },
    /// List the built-in scenes, or print one as TOML.
    Scenes {
        /// Name of a built-in scene to print.
        name: Option<String>,
    },
}

/// How `thaw render` colours particles.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ColorArg {
    /// By material state: ice, snow, water, rigid.
    Phase,
    /// By temperature, with a legend in °C.
    Temperature,
}

/// Exit code for invalid input (scene, mesh, arguments).
const EXIT_INPUT: u8 = 2;
/// Exit code for a failure during a run.
const EXIT_RUN: u8 = 1;
/// Exit code of a run stopped by Ctrl-C (128 + SIGINT).
const EXIT_INTERRUPTED: u8 = 130;

/// Set by the Ctrl-C handler; the run stops after the current step.
static STOP: AtomicBool = AtomicBool::new(false);
/// True while frames are being computed; Ctrl-C at other times stops at once.
static STEPPING: AtomicBool = AtomicBool::new(false);

/// Flags of `thaw run` about checkpoints and the output directory.
#[derive(Clone, Copy, Debug, Default)]
struct RunFlags {
    /// Overrides the scene's `checkpoint_every`.
    checkpoint_every: Option<u64>,
    /// Continue from DIR/checkpoint.bin.
    resume: bool,
    /// Write into a directory holding another scene's run.
    force: bool,
    /// Where the water's step runs.
    device: Option<DeviceArg>,
}

/// A run stopped by Ctrl-C after writing a checkpoint; the text says how to resume.
#[derive(Debug)]
struct Interrupted(String);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Interrupted {}

/// `s` quoted for a POSIX shell when it holds anything but plain characters.
fn shell_word(s: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_./:=+,@".contains(c);
    if !s.is_empty() && s.chars().all(plain) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Large buffers (at least this many bytes) are mapped from the system and given back when
/// freed. glibc's default threshold rises to the size of each large buffer freed, after
/// which such buffers come from the heap, whose freed pages it keeps: fixing it at 256 KiB
/// measured 98.1 -> 93.4 MB of peak memory for the 97,336-particle melt (`bench/melt.py`).
/// At 16 KiB the water's per-block pair buffers (60 to 120 KiB, regrown at every step) are
/// mapped too: the reference dam break's peak 42.3 -> 36.7 MB (two runs each, 1,454 ->
/// 1,261 bytes a particle), within the run-to-run noise in time.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 16 * 1024;

/// Keep large freed buffers from staying in the process (see [`MMAP_THRESHOLD`]).
fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
    }
}

fn main() -> ExitCode {
    tune_allocator();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(|| pipe::LogWriter)
        .init();
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Whether or not anyone reads the message, the exit code says what happened.
            if let Some(i) = e.downcast_ref::<Interrupted>() {
                pipe::stderr_last(format_args!("{i}\n"));
                return ExitCode::from(EXIT_INTERRUPTED);
            }
            pipe::stderr_last(format_args!("error: {}\n", describe(&e)));
            ExitCode::from(exit_code(&e))
        }
    }
}

/// The error and its causes, `: `-separated, leaving out a cause whose text the message
/// already contains (errors that print their source as well as returning it).
fn describe(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

/// Input errors exit 2, everything else 1.
fn exit_code(e: &anyhow::Error) -> u8 {
    let sim_code = |s: &SimError| match s {
        SimError::Scene(_) | SimError::TooManyParticles { .. } | SimError::TimeStep(_) => {
            EXIT_INPUT
        }
        SimError::Unstable(_) => EXIT_RUN,
    };
    for cause in e.chain() {
        if cause.downcast_ref::<SceneError>().is_some() {
            return EXIT_INPUT;
        }
        if let Some(s) = cause.downcast_ref::<SimError>() {
            return sim_code(s);
        }
        if let Some(RunError::Sim(s)) = cause.downcast_ref::<RunError>() {
            return sim_code(s);
        }
        if cause.downcast_ref::<InputError>().is_some()
            || cause.downcast_ref::<CheckpointError>().is_some()
        {
            return EXIT_INPUT;
        }
        if let Some(r) = cause.downcast_ref::<RenderError>() {
            return if r.is_input() { EXIT_INPUT } else { EXIT_RUN };
        }
    }
    EXIT_RUN
}

/// A bad command-line value.
#[derive(Debug)]
struct InputError(String);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    let Some(command) = cli.command else {
        return run(
            None,
            None,
            None,
            false,
            false,
            DEFAULT_MAX_PARTICLES,
            true,
            false,
            RunFlags::default(),
        );
    };
    match command {
        Command::Run {
            scene,
            output,
            threads,
            vtk,
            quiet,
            max_particles,
            no_preview,
            surface,
            checkpoint_every,
            resume,
            force,
            device,
        } => run(
            scene,
            output,
            threads,
            vtk,
            quiet,
            max_particles,
            !no_preview,
            surface,
            RunFlags {
                checkpoint_every,
                resume,
                force,
                device: Some(device),
            },
        ),
        Command::Surface { dir, frames, quiet } => {
            surface_cmd::surface(&dir, frames.as_deref(), quiet)
        }
        Command::Render {
            dir,
            color,
            size,
            frames,
            gif,
            mp4,
            quiet,
        } => render(&dir, color, &size, frames.as_deref(), gif, mp4, quiet),
        Command::Check {
            scene,
            max_particles,
        } => check(&scene, max_particles),
        Command::Scenes { name } => scenes(name),
    }
}

/// Load a scene by path, or by built-in name when no such file exists.
fn load_scene(arg: &str) -> Result<(Scene, String), SceneError> {
    let path = Path::new(arg);
    let builtin = BUILTIN_SCENES.iter().any(|(n, _, _)| *n == arg);
    // A folder named like a built-in scene (the output of an earlier `-o NAME`, say) is not
    // a scene file: the name means the built-in.
    if builtin && path.is_dir() {
        eprintln!(
            "note: '{arg}' is both a folder here and a built-in scene; running the built-in \
             scene '{arg}' (to run a scene file, name the .toml file)"
        );
        return Ok((scene::builtin_scene(arg)?, arg.to_string()));
    }
    if path.exists() || arg.ends_with(".toml") || arg.contains('/') {
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scene".into());
        return Ok((scene::parse_scene_file(path)?, name));
    }
    Ok((scene::builtin_scene(arg)?, arg.to_string()))
}

#[allow(clippy::too_many_arguments)]
fn run(
    scene_arg: Option<String>,
    output: Option<PathBuf>,
    threads: Option<usize>,
    vtk: bool,
    quiet: bool,
    max_particles: u64,
    preview: bool,
    surface: bool,
    flags: RunFlags,
) -> anyhow::Result<()> {
    if threads == Some(0) {
        return Err(InputError("--threads must be at least 1".into()).into());
    }
    if let Some(n) = threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("cannot start the thread pool")?;
    }
    let arg = scene_arg.unwrap_or_else(|| DEFAULT_SCENE.to_string());
    let (scene, name) = load_scene(&arg)?;
    let dir = output.unwrap_or_else(|| PathBuf::from("out").join(&name));
    let started = std::time::Instant::now();
    let mut sim = Simulation::new(scene, &SetupOptions { max_particles })?;
    // Once each, also with --quiet (which hides progress, not warnings).
    for w in &sim.warnings {
        eprintln!("warning: {w}");
    }
    sim.check_time_step()?;
    let device_line =
        device::choose(&mut sim, flags.device.unwrap_or(DeviceArg::Auto)).map_err(InputError)?;
    let s = &sim.scene.file.simulation;
    let frames = frame_count(s.duration, s.frame_rate);
    let checkpoint_every = flags.checkpoint_every.unwrap_or(s.checkpoint_every);
    if checkpoint_every == 0 {
        return Err(InputError("--checkpoint-every must be at least 1".into()).into());
    }
    if !quiet {
        eprintln!(
            "thaw {}: {} ({} particles, {} frames over {} s) -> {}",
            thaw::VERSION,
            sim.scene.origin,
            sim.particles.len(),
            frames,
            s.duration,
            dir.display()
        );
        eprintln!("{device_line}");
    } else if let Some(note) = &sim.device_note {
        eprintln!("note: {note}");
    }
    let options = OutputOptions {
        vtk,
        ..OutputOptions::default()
    };
    let water_count = |sim: &Simulation| {
        sim.particles
            .phase
            .iter()
            .filter(|&&p| p == Phase::Water)
            .count()
    };
    let mut writer = if flags.resume {
        let state = checkpoint::read(&dir, &sim.scene)?;
        let writer_state = sim.restore(state)?;
        // Frame 0 always enters particles.pvd when VTK output is on: keep the run's choice.
        let vtk_before = !writer_state.pvd.is_empty();
        if vtk_before != vtk {
            eprintln!(
                "warning: the run in {} was started {} --vtk; resuming it the same way",
                dir.display(),
                if vtk_before { "with" } else { "without" }
            );
        }
        let options = OutputOptions {
            vtk: vtk_before,
            ..OutputOptions::default()
        };
        let writer = RunWriter::resume(&dir, options, writer_state)?;
        if !quiet {
            eprintln!(
                "resuming from the checkpoint at t = {} s ({} frames written)",
                sim.time,
                writer.frames()
            );
        }
        writer
    } else {
        if !flags.force {
            output::check_output_dir(&dir, &sim.scene).map_err(|e| match e {
                OutputError::Format { .. } => anyhow::Error::from(InputError(e.to_string())),
                e => e.into(),
            })?;
        }
        let stale = dir.join(checkpoint::CHECKPOINT_FILE);
        match std::fs::remove_file(&stale) {
            // NotADirectory: a file is in the way of DIR, which creating DIR reports.
            Err(e)
                if !matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
                ) =>
            {
                return Err(anyhow::Error::from(e)
                    .context(format!("cannot remove the old {}", stale.display())));
            }
            _ => {}
        }
        RunWriter::create(&dir, &sim, options)?
    };
    let water_at_start = water_count(&sim);
    if let Err(e) = ctrlc::set_handler(|| {
        // Outside the time loop, or a second Ctrl-C while the step finishes: stop at once.
        if !STEPPING.load(Ordering::SeqCst) || STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(i32::from(EXIT_INTERRUPTED));
        }
    }) {
        tracing::warn!("no Ctrl-C handler, Ctrl-C will not write a checkpoint: {e}");
    }
    let control = RunControl {
        checkpoint_every,
        stop: Some(&STOP),
    };
    let bar = if !quiet && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(frames);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} frame {pos}/{len}  t = {msg}  [{elapsed} elapsed, ETA {eta}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    STEPPING.store(true, Ordering::SeqCst);
    // One warning at the first loss (a resumed run that had lost some already said so).
    let mut lost_reported = sim.retired.count();
    let result = run_to_end_with(&mut sim, &mut writer, &control, |sim, st, _| {
        if lost_reported == 0 && st.lost_particles > 0 {
            lost_reported = st.lost_particles;
            if let Some(m) = sim
                .retired
                .describe(&sim.domain, |o| sim.scene.object_name(o))
            {
                let line = format!(
                    "warning: at frame {}: {m}; stats.csv counts them in lost_particles, \
                     lost_mass and lost_energy",
                    st.frame
                );
                match &bar {
                    Some(b) => b.suspend(|| eprintln!("{line}")),
                    None => eprintln!("{line}"),
                }
            }
        }
        if let Some(b) = &bar {
            b.set_position(st.frame + 1);
            b.set_message(format!("{:.3} s, {} water", st.time, st.water));
        }
    });
    STEPPING.store(false, Ordering::SeqCst);
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let end = match result {
        Ok(end) => end,
        Err(e) => {
            let mut m = format!("run of {} stopped", sim.scene.origin);
            // An output file could not be written (a full disk, say): the frames before
            // and the last checkpoint are intact, so the run can go on once that is fixed.
            if let (RunError::Output(_), Some(t)) = (&e, writer.checkpoint_time()) {
                m.push_str(&format!(
                    " ({} frames are complete and {} holds the state at t = {t} s; once the \
                     files can be written, continue with: thaw run {} -o {} --resume)",
                    writer.frames(),
                    dir.join(checkpoint::CHECKPOINT_FILE).display(),
                    shell_word(&arg),
                    shell_word(&dir.display().to_string()),
                ));
            }
            return Err(anyhow::Error::from(e).context(m));
        }
    };
    if let RunEnd::Stopped { frames } = end {
        return Err(Interrupted(format!(
            "interrupted at t = {} s after {frames} frames; the state is saved in {}.\n\
             Continue with: thaw run {} -o {} --resume",
            sim.time,
            dir.join(checkpoint::CHECKPOINT_FILE).display(),
            shell_word(&arg),
            shell_word(&dir.display().to_string()),
        ))
        .into());
    }
    let wall = started.elapsed().as_secs_f64();
    let info = thaw::run::run_info(&sim, writer.frames(), wall, rayon::current_num_threads());
    writer.finish(&info)?;
    // The summary of the losses, also with --quiet (a warning, like the first one).
    if let Some(m) = sim
        .retired
        .describe(&sim.domain, |o| sim.scene.object_name(o))
    {
        eprintln!("warning: in all, {m}");
    }
    if !quiet {
        let last = sim.stats(writer.frames().saturating_sub(1));
        eprintln!(
            "done in {wall:.1} s: {} steps, {} of {} particles are water ({} {}); open \
             {}/frames/*.ply, {}/stats.csv",
            sim.steps,
            last.water,
            last.particles,
            water_at_start,
            if flags.resume {
                "when this run resumed"
            } else {
                "at the start"
            },
            dir.display(),
            dir.display()
        );
    }
    if surface {
        surface_cmd::surface(&dir, None, quiet)?;
    }
    if preview {
        let started = std::time::Instant::now();
        match render::write_preview(&dir, &render::PreviewOptions::default()) {
            Ok(p) => {
                for w in &p.warnings {
                    eprintln!("warning: {w}");
                }
                if !quiet {
                    eprintln!(
                        "pictures: {} (last frame), {} ({} frames) in {:.1} s",
                        p.png.display(),
                        p.gif.display(),
                        p.frames,
                        started.elapsed().as_secs_f64()
                    );
                }
            }
            // The run's data is complete; a missing picture is worth a warning, not a
            // failed run.
            Err(e) => eprintln!("warning: no preview pictures: {e}"),
        }
    }
    Ok(())
}

fn render(
    dir: &Path,
    color: ColorArg,
    size: &str,
    frames: Option<&str>,
    gif: Option<PathBuf>,
    mp4: Option<PathBuf>,
    quiet: bool,
) -> anyhow::Result<()> {
    let (width, height) = render::parse_size(size)?;
    let frames = match frames {
        Some(f) => f.parse::<render::FrameRange>()?,
        None => render::FrameRange::default(),
    };
    let options = render::RenderOptions {
        width,
        height,
        color: match color {
            ColorArg::Phase => render::ColorMode::Phase,
            ColorArg::Temperature => render::ColorMode::Temperature,
        },
        frames,
        png: true,
        gif,
        mp4,
        ..render::RenderOptions::default()
    };
    let started = std::time::Instant::now();
    let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} frame {pos}/{len}  [{elapsed} elapsed, ETA {eta}]",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    });
    let result = render::render_dir(dir, &options, |done, total| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let summary = result.with_context(|| format!("cannot render {}", dir.display()))?;
    for w in &summary.warnings {
        eprintln!("warning: {w}");
    }
    if !quiet {
        let mut wrote = Vec::new();
        if let Some(d) = &summary.png_dir {
            wrote.push(format!("{}/frame_*.png", d.display()));
        }
        for p in [&summary.gif, &summary.mp4].into_iter().flatten() {
            wrote.push(p.display().to_string());
        }
        eprintln!(
            "rendered {} frames in {:.1} s: {}",
            summary.frames,
            started.elapsed().as_secs_f64(),
            wrote.join(", ")
        );
    }
    Ok(())
}

fn check(arg: &str, max_particles: u64) -> anyhow::Result<()> {
    let (scene, _) = load_scene(arg)?;
    let sim = Simulation::new(scene, &SetupOptions { max_particles })?;
    let s = &sim.scene.file.simulation;
    println!("scene {}: format 1, OK", sim.scene.origin);
    println!(
        "particle spacing {} m, preset {:?}, heat formulation {:?}, thermal_time_scale {}",
        s.particle_spacing, s.preset, s.heat_formulation, s.thermal_time_scale
    );
    println!("particles per object:");
    for (i, o) in sim.scene.file.objects.iter().enumerate() {
        println!(
            "  {:<24} {:>10}  {}",
            sim.scene.object_name(i),
            sim.per_object[i],
            o.material.name()
        );
    }
    println!("particles per material:");
    for ph in Phase::ALL {
        let n = sim.particles.phase.iter().filter(|&&p| p == ph).count();
        if n > 0 {
            println!("  {:<24} {:>10}", ph.name(), n);
        }
    }
    println!("  {:<24} {:>10}", "total", sim.particles.len());
    let dom = &sim.domain;
    let given = s.domain_min.is_some() || s.domain_max.is_some();
    if thaw::domain::is_unbounded(dom) {
        println!(
            "domain: unbounded (nothing holds the particles: no ground, container or fixed object)"
        );
    } else {
        println!(
            "domain: [{:.4}, {:.4}, {:.4}] to [{:.4}, {:.4}, {:.4}] m ({}); particles that leave it are retired",
            dom.min.x,
            dom.min.y,
            dom.min.z,
            dom.max.x,
            dom.max.y,
            dom.max.z,
            if given { "from the scene" } else { "default" }
        );
    }
    let n = sim.particles.len() as f64;
    let nb = sim.neighbors.total() as f64;
    let bytes = n * thaw::particles::Particles::BYTES_PER_PARTICLE as f64 + nb * 4.0 + n * 200.0;
    println!(
        "memory: about {:.1} MiB ({:.0} B per particle, {:.0} neighbours each)",
        bytes / 1048576.0,
        bytes / n.max(1.0),
        nb / n.max(1.0)
    );
    let lim = sim.heat.time_step_limit();
    let mech = s.max_time_step.min(1.0 / s.frame_rate);
    let sub = (mech / lim.dt).ceil().max(1.0);
    println!(
        "time step: {mech:.3e} s mechanical; thermal limit {:.3e} s ({} thermal sub-steps per step)",
        lim.dt, sub
    );
    println!("  thermal limit set by {}", lim.cause);
    println!(
        "estimated: {:.0} steps, {:.0} thermal sub-steps for {} s ({} frames)",
        (s.duration / mech).ceil(),
        (s.duration / mech).ceil() * sub,
        s.duration,
        frame_count(s.duration, s.frame_rate)
    );
    for line in device::check_lines(&sim) {
        println!("{line}");
    }
    for w in &sim.warnings {
        println!("warning: {w}");
    }
    sim.check_time_step()?;
    Ok(())
}

fn scenes(name: Option<String>) -> anyhow::Result<()> {
    match name {
        Some(n) => print!("{}", scene::builtin_scene_source(&n)?),
        None => {
            for (n, desc, _) in BUILTIN_SCENES {
                let mark = if *n == DEFAULT_SCENE {
                    " (default)"
                } else {
                    ""
                };
                println!("{n:<12} {desc}{mark}");
            }
        }
    }
    Ok(())
}

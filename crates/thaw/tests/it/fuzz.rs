//! Hostile input (issue 7, item 5): random and mutated scene files and mesh files, fed
//! through parsing, validation, set-up and a few steps. No input may panic or hang, and every
//! error must say something and name the scene (or, for a mesh, what is wrong with it).
//!
//! The harness is deterministic: a fixed seed drives a small xorshift generator, so a
//! failure names its case number and input and reproduces on every machine. It is bounded
//! twice, by a case count and by a wall-clock budget measured inside the test, whichever
//! comes first:
//!
//! | test | cases | budget |
//! | --- | --- | --- |
//! | `mutated_scenes_never_panic_and_every_error_names_the_scene` | 25 000 | 45 s |
//! | `hostile_mesh_files_never_panic_and_every_error_says_what_is_wrong` | 20 000 | 25 s |
//!
//! In release mode on two shared cores the two run side by side and finish every case in
//! 20 to 40 s each (about 22 s of wall time for both when run alone); on a slower machine
//! the budgets stop them at 45 s. `THAW_FUZZ_SECONDS=N` sets both budgets to N seconds
//! (the case counts still cap them) and `THAW_FUZZ_SEED` picks another seed, for local
//! sessions; neither is needed in CI. Each case runs on
//! a thread of its own and must finish within [`CASE_LIMIT`], or the test fails naming it
//! (a hang). Scenes that set up are limited to [`MAX_PARTICLES`] particles and stepped with
//! at most two thermal sub-steps per step, so a valid-but-slow scene cannot stall the run.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use thaw::geometry::TriMesh;
use thaw::scene::{BUILTIN_SCENES, parse_scene_str};
use thaw::{SetupOptions, SimError, Simulation};

/// Particle limit of the scenes the harness sets up.
const MAX_PARTICLES: u64 = 20_000;
/// Cases of each test (the wall-clock budgets may stop them sooner).
const MAX_SCENE_CASES: usize = 25_000;
const MAX_MESH_CASES: usize = 20_000;
/// Longest a single case may take before it counts as a hang.
const CASE_LIMIT: Duration = Duration::from_secs(60);

/// xorshift64*: small, fast and the same everywhere.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed.max(1))
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
    fn chance(&mut self, percent: u64) -> bool {
        self.next() % 100 < percent
    }
}

fn seed() -> u64 {
    std::env::var("THAW_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x7ea5_e7ba_11ed_0007)
}

fn budget(default_s: u64) -> Duration {
    let s = std::env::var("THAW_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .unwrap_or(default_s);
    Duration::from_secs(s)
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-fuzz-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create a scratch directory");
    dir
}

/// Run `case` on its own thread: `Err` with the panic message if it panicked, or a note if
/// it did not finish within [`CASE_LIMIT`].
fn guarded<T: Send + 'static>(case: impl FnOnce() -> T + Send + 'static) -> Result<T, String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let r = catch_unwind(AssertUnwindSafe(case)).map_err(|p| {
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "a panic without a message".into())
        });
        let _ = tx.send(r);
    });
    match rx.recv_timeout(CASE_LIMIT) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(m)) => Err(format!("panicked: {m}")),
        Err(_) => Err(format!("did not finish within {CASE_LIMIT:?} (a hang)")),
    }
}

// ---- scenes ---------------------------------------------------------------------------

/// A scene to start mutating from, with the folder its mesh paths start at.
struct SeedScene {
    name: String,
    text: String,
    base: PathBuf,
}

fn seed_scenes() -> Vec<SeedScene> {
    let mut seeds: Vec<SeedScene> = BUILTIN_SCENES
        .iter()
        .map(|(name, _, text)| SeedScene {
            name: format!("builtin:{name}"),
            text: text.to_string(),
            base: repo().join("crates/thaw/scenes"),
        })
        .collect();
    for dir in [
        repo().join("examples"),
        repo().join("crates/thaw-cli/tests/bad-scenes"),
    ] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("read {}: {e}", dir.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        for f in files {
            seeds.push(SeedScene {
                name: f.display().to_string(),
                text: std::fs::read_to_string(&f).expect("read a seed scene"),
                base: dir.clone(),
            });
        }
    }
    // One valid scene with every table and shape, small enough to step quickly.
    seeds.push(SeedScene {
        name: "every-table".into(),
        text: EVERY_TABLE.into(),
        base: repo().join("crates/thaw-cli/tests/bad-scenes"),
    });
    seeds
}

/// A valid scene using every table, shape and material (64 + 27 + ... particles).
const EVERY_TABLE: &str = r#"format = 1
[simulation]
particle_spacing = 0.01
duration = 0.5
frame_rate = 10
gravity = [0.0, -9.81, 0.0]
thermal_time_scale = 100.0
heat_formulation = "seed"
preset = "physical"
freezing = true
heat_support = 3.0
max_time_step = 0.01
min_time_step = 1e-6
checkpoint_every = 2
[air]
temperature = 293.15
heat_transfer_coefficient = 10.0
[ground]
height = 0.0
temperature = 283.15
heat_transfer_coefficient = 100.0
[container]
min = [-0.2, 0.0, -0.2]
max = [0.2, 0.3, 0.2]
[[object]]
name = "cube"
shape = "box"
min = [0.0, 0.0, 0.0]
max = [0.04, 0.04, 0.04]
material = "ice"
temperature = 263.15
velocity = [0.0, 0.0, 0.0]
[[object]]
name = "ball"
shape = "sphere"
center = [0.1, 0.03, 0.0]
radius = 0.03
material = "snow"
snow_content = 0.8
temperature = 268.15
[[object]]
name = "post"
shape = "cylinder"
base = [-0.1, 0.0, 0.0]
top = [-0.1, 0.05, 0.0]
radius = 0.02
material = "rigid"
temperature = 330.0
fixed = true
fixed_temperature = true
[[object]]
name = "puddle"
shape = "box"
min = [0.0, 0.0, 0.1]
max = [0.03, 0.02, 0.13]
material = "water"
temperature = 280.0
[[object]]
name = "model"
shape = "mesh"
path = "meshes/tiny-cube.obj"
scale = 0.03
translation = [0.0, 0.1, 0.0]
material = "ice"
temperature = 258.15
[materials.ice]
density = 917.0
specific_heat = 2050.0
conductivity = 2.22
heat_transfer_coefficient = 10.0
latent_heat = 333550.0
melting_point = 273.15
[materials.snow]
density = 300.0
[materials.water]
thermal_diffusivity = 1.4e-7
[materials.rigid]
conductivity = 200.0
[render]
position = [0.3, 0.3, 0.3]
target = [0.0, 0.0, 0.0]
field_of_view = 40.0
"#;

/// Values a mutation writes in place of a key's value.
const HOSTILE_VALUES: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "1e300",
    "-1e300",
    "1e-300",
    "1e38",
    "-1",
    "0",
    "0.0",
    "-0.0",
    "1",
    "1e6",
    "1e12",
    "-273.15",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "4294967296",
    "\"text\"",
    "\"\"",
    "true",
    "[]",
    "[1.0]",
    "[1.0, 2.0]",
    "[0.0, 0.0, 0.0]",
    "[1.0, 2.0, 3.0, 4.0]",
    "[nan, 0.0, 0.0]",
    "[1e300, 1e300, 1e300]",
    "[-1e300, 0.0, 1e300]",
    "[\"a\", \"b\", \"c\"]",
    "{ x = 1 }",
    "\"box\"",
    "\"sphere\"",
    "\"cylinder\"",
    "\"mesh\"",
    "\"ice\"",
    "\"snow\"",
    "\"water\"",
    "\"rigid\"",
    "\"seed\"",
    "\"meshes/garbage.stl\"",
    "\"meshes/tiny-cube.obj\"",
    "\"bunny.obj\"",
    "\"/dev/null\"",
    "\"/\"",
    "\"../../../../../../nonexistent\"",
    "1979-05-27T07:32:00Z",
];

/// Keys that mutations insert, known and unknown.
const KEYS: &[&str] = &[
    "particle_spacing",
    "duration",
    "frame_rate",
    "gravity",
    "thermal_time_scale",
    "heat_formulation",
    "preset",
    "freezing",
    "heat_support",
    "max_time_step",
    "min_time_step",
    "checkpoint_every",
    "temperature",
    "heat_transfer_coefficient",
    "height",
    "min",
    "max",
    "name",
    "shape",
    "center",
    "radius",
    "base",
    "top",
    "path",
    "scale",
    "translation",
    "material",
    "snow_content",
    "fixed",
    "fixed_temperature",
    "velocity",
    "density",
    "specific_heat",
    "conductivity",
    "latent_heat",
    "melting_point",
    "thermal_diffusivity",
    "position",
    "target",
    "field_of_view",
    "format",
    "colour",
    "particle_spacin",
    "\"quoted key\"",
    "a.b.c",
];

const HEADERS: &[&str] = &[
    "[simulation]",
    "[air]",
    "[ground]",
    "[container]",
    "[[object]]",
    "[materials.ice]",
    "[materials.snow]",
    "[materials.water]",
    "[materials.rigid]",
    "[materials.stone]",
    "[render]",
    "[object]",
    "[[simulation]]",
    "[unknown]",
];

/// Apply one random mutation to scene text.
fn mutate_scene(text: &mut Vec<u8>, rng: &mut Rng) {
    let as_lines =
        |t: &[u8]| -> Vec<Vec<u8>> { t.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect() };
    let join = |lines: Vec<Vec<u8>>| lines.join(&b'\n');
    match rng.below(11) {
        // Flip a bit, or replace a byte.
        0 if !text.is_empty() => {
            let i = rng.below(text.len());
            if rng.chance(50) {
                text[i] ^= 1 << rng.below(8);
            } else {
                text[i] = *rng.pick(b"=[]{}\"'#.,-+0123456789eE \n\t\\\x00\xff");
            }
        }
        // Delete a line.
        1 => {
            let mut lines = as_lines(text);
            if lines.len() > 1 {
                let i = rng.below(lines.len());
                lines.remove(i);
            }
            *text = join(lines);
        }
        // Duplicate a line (a duplicate key or table).
        2 => {
            let mut lines = as_lines(text);
            let i = rng.below(lines.len());
            let l = lines[i].clone();
            lines.insert(rng.below(lines.len() + 1), l);
            *text = join(lines);
        }
        // Truncate.
        3 if !text.is_empty() => {
            let n = rng.below(text.len());
            text.truncate(n);
        }
        // Insert a table header.
        4 => {
            let mut lines = as_lines(text);
            let at = rng.below(lines.len() + 1);
            lines.insert(at, rng.pick(HEADERS).as_bytes().to_vec());
            *text = join(lines);
        }
        // Insert a key with a hostile value.
        5 => {
            let mut lines = as_lines(text);
            let at = rng.below(lines.len() + 1);
            let line = format!("{} = {}", rng.pick(KEYS), rng.pick(HOSTILE_VALUES));
            lines.insert(at, line.into_bytes());
            *text = join(lines);
        }
        // Scale a number by a power of ten, or negate it: values that stay plausible
        // enough to reach set-up and the steps.
        6 | 7 => {
            let mut lines = as_lines(text);
            let i = rng.below(lines.len());
            let line = String::from_utf8_lossy(&lines[i]).into_owned();
            let factor = *rng.pick(&[1e-3, 1e-2, 0.1, 0.5, 2.0, 10.0, 100.0, 1e3, -1.0]);
            let scaled: Vec<String> = line
                .split_inclusive([' ', ',', '[', ']'])
                .map(|w| {
                    let (num, tail) = w.split_at(w.trim_end_matches([' ', ',', '[', ']']).len());
                    match num.parse::<f64>() {
                        Ok(v) if rng.chance(60) => format!("{:?}{tail}", v * factor),
                        _ => w.to_string(),
                    }
                })
                .collect();
            lines[i] = scaled.concat().into_bytes();
            *text = join(lines);
        }
        // Replace the value of an existing `key = value` (most likely to pass the parser
        // and reach validation, set-up and the steps).
        _ => {
            let mut lines = as_lines(text);
            let keyed: Vec<usize> = (0..lines.len())
                .filter(|&i| {
                    let l = &lines[i];
                    l.contains(&b'=') && !l.starts_with(b"#") && !l.starts_with(b"format")
                })
                .collect();
            if keyed.is_empty() {
                return;
            }
            let i = *rng.pick(&keyed);
            let eq = lines[i].iter().position(|&b| b == b'=').unwrap_or(0);
            let mut l = lines[i][..=eq].to_vec();
            l.push(b' ');
            l.extend_from_slice(rng.pick(HOSTILE_VALUES).as_bytes());
            lines[i] = l;
            *text = join(lines);
        }
    }
}

/// A hostile TOML value: one of [`HOSTILE_VALUES`], or `old` scaled by a power of ten.
fn hostile_value(old: Option<&toml::Value>, rng: &mut Rng) -> toml::Value {
    let factor = *rng.pick(&[1e-300, 1e-9, 1e-3, 0.1, 10.0, 1e3, 1e9, 1e300, -1.0, 0.0]);
    match old {
        Some(toml::Value::Float(v)) if rng.chance(40) => toml::Value::Float(v * factor),
        Some(toml::Value::Integer(v)) if rng.chance(40) => toml::Value::Float(*v as f64 * factor),
        Some(toml::Value::Array(a)) if rng.chance(40) && !a.is_empty() => {
            let mut a = a.clone();
            let k = rng.below(a.len());
            a[k] = hostile_value(a.get(k), rng);
            toml::Value::Array(a)
        }
        _ => {
            let text = format!("x = {}", rng.pick(HOSTILE_VALUES));
            toml::from_str::<toml::Table>(&text)
                .ok()
                .and_then(|mut t| t.remove("x"))
                .unwrap_or(toml::Value::Float(f64::NAN))
        }
    }
}

/// Replace or add one value somewhere in the parsed scene, then write it out again: the
/// mutation that most often gets past the parser to validation, set-up and the steps.
fn mutate_structure(text: &str, rng: &mut Rng) -> Option<String> {
    let mut root: toml::Table = toml::from_str(text).ok()?;
    mutate_table(&mut root, 0, rng);
    toml::to_string(&root).ok()
}

/// Walk down into a random table or array of tables (most times), then replace a value
/// or add a key there.
fn mutate_table(table: &mut toml::Table, depth: usize, rng: &mut Rng) {
    let children: Vec<String> = table
        .iter()
        .filter(|(_, v)| {
            v.is_table()
                || v.as_array()
                    .is_some_and(|a| a.iter().any(toml::Value::is_table))
        })
        .map(|(k, _)| k.clone())
        .collect();
    if depth < 3 && !children.is_empty() && !rng.chance(25) {
        let key = rng.pick(&children).clone();
        match table.get_mut(&key) {
            Some(toml::Value::Table(t)) => return mutate_table(t, depth + 1, rng),
            Some(toml::Value::Array(a)) => {
                let tables: Vec<usize> = (0..a.len()).filter(|&i| a[i].is_table()).collect();
                let i = *rng.pick(&tables);
                if let Some(toml::Value::Table(t)) = a.get_mut(i) {
                    return mutate_table(t, depth + 1, rng);
                }
            }
            _ => {}
        }
    }
    let keys: Vec<String> = table.keys().cloned().collect();
    if !keys.is_empty() && rng.chance(70) {
        let key = rng.pick(&keys).clone();
        let v = hostile_value(table.get(&key), rng);
        table.insert(key, v);
    } else {
        let key = rng.pick(KEYS).trim_matches('"').to_string();
        let v = hostile_value(None, rng);
        table.insert(key, v);
    }
}

/// What became of one scene case.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Outcome {
    /// Rejected while parsing (TOML syntax, unknown key, wrong type, format version).
    Rejected,
    /// Rejected by validation, at this key (the last part of its name).
    Invalid(String),
    /// Valid, but refused while setting up (meshes, particle limit, time step).
    Refused,
    /// Set up and stepped.
    Ran,
}

/// Parse, validate, set up and step one scene; `Err` if an error message is empty or does
/// not name what it should.
fn scene_case(text: String, origin: String, base: PathBuf) -> Result<Outcome, String> {
    let check = |what: &str, message: String, names: &[&str]| -> Result<(), String> {
        if message.trim().is_empty() {
            return Err(format!("{what}: an empty error message"));
        }
        if !names.iter().any(|n| message.contains(n)) {
            return Err(format!(
                "{what}: the message names none of {names:?}: {message}"
            ));
        }
        Ok(())
    };
    let scene = match parse_scene_str(&text, &origin, &base) {
        Ok(s) => s,
        Err(e) => {
            check("parse_scene_str", e.to_string(), &[origin.as_str()])?;
            if let thaw::SceneError::Invalid { key, .. } | thaw::SceneError::Mesh { key, .. } = &e {
                // `object 'cube'.radius` and `object #2.radius` are the same key.
                let key = key.rsplit('.').next().unwrap_or(key).to_string();
                return Ok(Outcome::Invalid(key));
            }
            return Ok(Outcome::Rejected);
        }
    };
    // A valid scene serialises to TOML that parses back to the same scene.
    let again = parse_scene_str(&scene.to_toml(), &origin, &base)
        .map_err(|e| format!("the scene as written does not parse back: {e}"))?;
    if again.file != scene.file {
        return Err("the scene as written parses back to another scene".into());
    }
    let options = SetupOptions {
        max_particles: MAX_PARTICLES,
    };
    let mut sim = match Simulation::new(scene, &options) {
        Ok(s) => s,
        Err(e) => {
            let names: &[&str] = match &e {
                SimError::TooManyParticles { .. } => &["particle_spacing"],
                _ => &[origin.as_str()],
            };
            check("Simulation::new", e.to_string(), names)?;
            return Ok(Outcome::Refused);
        }
    };
    let dt_th = match sim.check_time_step() {
        Ok(dt) => dt,
        Err(e) => {
            check("check_time_step", e.to_string(), &[origin.as_str()])?;
            return Ok(Outcome::Refused);
        }
    };
    let _ = sim.stats(0);
    for _ in 0..3 {
        // At most two thermal sub-steps per step, whatever the scene's time steps.
        let dt = (2.0 * dt_th).min(sim.max_step());
        if let Err(e) = sim.step(dt) {
            check("step", e.to_string(), &["particle", "time step"])?;
            // Validation and set-up exist to refuse what cannot run: a scene they let
            // through must not blow up within its first steps.
            return Err(format!("a valid scene became unstable at once: {e}"));
        }
    }
    let st = sim.stats(1);
    if st.particles as usize != sim.particles.len() {
        return Err(format!(
            "stats count {} particles of {}",
            st.particles,
            sim.particles.len()
        ));
    }
    let _ = thaw::output::ply::encode_particles(&sim.particles, "fuzz");
    Ok(Outcome::Ran)
}

#[test]
fn mutated_scenes_never_panic_and_every_error_names_the_scene() {
    let seeds = seed_scenes();
    assert!(seeds.len() >= 40, "only {} seed scenes", seeds.len());
    let valid: Vec<usize> = (0..seeds.len())
        .filter(|&i| parse_scene_str(&seeds[i].text, "seed.toml", &seeds[i].base).is_ok())
        .collect();
    assert!(valid.len() >= 5, "only {} valid seed scenes", valid.len());
    let mut rng = Rng::new(seed());
    let (max_cases, budget) = (MAX_SCENE_CASES, budget(45));
    let started = Instant::now();
    let mut outcomes = std::collections::BTreeMap::<Outcome, usize>::new();
    let mut invalid_keys = std::collections::BTreeMap::<String, usize>::new();
    let mut failures = Vec::new();
    let mut cases = 0;
    while cases < max_cases && started.elapsed() < budget {
        // The seeds themselves first (unmutated), then 1 to 4 mutations of a random one.
        // Valid seeds three times in four: mutations of them reach further.
        let (s, mutations) = match seeds.get(cases) {
            Some(s) => (s, 0),
            None if rng.chance(75) => (&seeds[*rng.pick(&valid)], 1 + rng.below(2)),
            None => (rng.pick(&seeds), 1 + rng.below(4)),
        };
        let mut bytes = s.text.clone().into_bytes();
        for _ in 0..mutations {
            // Half the mutations edit the parsed structure, half the raw text.
            let structured = rng
                .chance(50)
                .then(|| mutate_structure(&String::from_utf8_lossy(&bytes), &mut rng))
                .flatten();
            match structured {
                Some(t) => bytes = t.into_bytes(),
                None => mutate_scene(&mut bytes, &mut rng),
            }
        }
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let origin = format!("fuzz-case-{cases}.toml");
        let (t, o, b) = (text.clone(), origin.clone(), s.base.clone());
        let case_started = Instant::now();
        match guarded(move || scene_case(t, o, b)) {
            Ok(Ok(Outcome::Invalid(key))) => *invalid_keys.entry(key).or_default() += 1,
            Ok(Ok(outcome)) => *outcomes.entry(outcome).or_default() += 1,
            Ok(Err(m)) | Err(m) => failures.push(format!(
                "case {cases} (from {}, {mutations} mutations, {:.1} s): {m}\n--- scene\n{text}\n---",
                s.name,
                case_started.elapsed().as_secs_f64()
            )),
        }
        cases += 1;
    }
    let elapsed = started.elapsed().as_secs_f64();
    println!(
        "{cases} scene cases in {elapsed:.1} s: {outcomes:?}; refused by validation at \
         {} keys: {invalid_keys:?}",
        invalid_keys.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {cases} scene cases failed:\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
    assert!(cases >= 200, "only {cases} cases ran in {elapsed:.1} s");
    // The harness must reach every stage, not only the parser.
    for o in [Outcome::Rejected, Outcome::Refused, Outcome::Ran] {
        assert!(
            outcomes.get(&o).copied().unwrap_or(0) > 0,
            "no case ended {o:?}: {outcomes:?}"
        );
    }
    // ... and validation of most keys.
    assert!(
        invalid_keys.len() >= 30,
        "validation refused values of only {} keys: {invalid_keys:?}",
        invalid_keys.len()
    );
}

// ---- meshes ---------------------------------------------------------------------------

/// A binary STL of the given triangles (normals zero).
fn binary_stl(triangles: &[[[f32; 3]; 3]], declared: Option<u32>) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b[..5].copy_from_slice(b"thaw ");
    let n = declared.unwrap_or(triangles.len() as u32);
    b.extend_from_slice(&n.to_le_bytes());
    for t in triangles {
        b.extend_from_slice(&[0u8; 12]);
        for v in t {
            for c in v {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

fn cube_triangles(size: f32) -> Vec<[[f32; 3]; 3]> {
    let m = TriMesh::cuboid(glam::DVec3::ZERO, glam::DVec3::splat(size as f64));
    m.triangles
        .iter()
        .map(|t| t.map(|i| m.vertices[i as usize].as_vec3().to_array()))
        .collect()
}

fn ascii_stl(triangles: &[[[f32; 3]; 3]], number: impl Fn(f32) -> String) -> Vec<u8> {
    let mut s = String::from("solid fuzz\n");
    for t in triangles {
        s.push_str("facet normal 0 0 0\nouter loop\n");
        for v in t {
            s.push_str(&format!(
                "vertex {} {} {}\n",
                number(v[0]),
                number(v[1]),
                number(v[2])
            ));
        }
        s.push_str("endloop\nendfacet\n");
    }
    s.push_str("endsolid fuzz\n");
    s.into_bytes()
}

/// The fixed hostile mesh files: name (its extension picks the reader) and bytes.
fn fixed_meshes() -> Vec<(String, Vec<u8>)> {
    let cube = cube_triangles(1.0);
    let cube_obj = TriMesh::cuboid(glam::DVec3::ZERO, glam::DVec3::ONE).to_obj_string();
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let mut v: Vec<(String, Vec<u8>)> = vec![
        ("empty.obj".into(), vec![]),
        ("empty.stl".into(), vec![]),
        ("newline.obj".into(), b"\n".to_vec()),
        ("solid-only.stl".into(), b"solid x\n".to_vec()),
        ("solid-empty.stl".into(), b"solid x\nendsolid x\n".to_vec()),
        ("nul.obj".into(), vec![0u8; 4096]),
        ("nul.stl".into(), vec![0u8; 4096]),
        ("header-only.stl".into(), binary_stl(&[], Some(0))),
        // 4 billion triangles claimed by an 84-byte file (and by one holding 12).
        ("four-billion.stl".into(), binary_stl(&[], Some(u32::MAX))),
        (
            "four-billion-12.stl".into(),
            binary_stl(&cube, Some(u32::MAX)),
        ),
        ("claims-too-few.stl".into(), binary_stl(&cube, Some(3))),
        ("cube.stl".into(), binary_stl(&cube, None)),
        ("cube-ascii.stl".into(), ascii_stl(&cube, |x| x.to_string())),
        (
            "nan-ascii.stl".into(),
            ascii_stl(
                &cube,
                |x| if x > 0.5 { "nan".into() } else { x.to_string() },
            ),
        ),
        (
            "inf-ascii.stl".into(),
            ascii_stl(
                &cube,
                |x| if x > 0.5 { "inf".into() } else { x.to_string() },
            ),
        ),
        (
            "huge-ascii.stl".into(),
            ascii_stl(&cube, |x| format!("{}", x * 3e38)),
        ),
        (
            "nan-binary.stl".into(),
            binary_stl(
                &cube
                    .iter()
                    .map(|t| t.map(|v| v.map(|c| if c > 0.5 { f32::NAN } else { c })))
                    .collect::<Vec<_>>(),
                None,
            ),
        ),
        (
            "inf-binary.stl".into(),
            binary_stl(
                &cube
                    .iter()
                    .map(|t| t.map(|v| v.map(|c| c * f32::INFINITY)))
                    .collect::<Vec<_>>(),
                None,
            ),
        ),
        (
            "huge-binary.stl".into(),
            binary_stl(
                &cube
                    .iter()
                    .map(|t| t.map(|v| v.map(|c| c * 3e38)))
                    .collect::<Vec<_>>(),
                None,
            ),
        ),
        ("binary-named-solid.stl".into(), {
            let mut b = binary_stl(&cube, None);
            b[..6].copy_from_slice(b"solid ");
            b
        }),
        (
            "nan.obj".into(),
            format!("{tri}v nan 0 1\nf 1 2 3\nf 1 2 4\n").into_bytes(),
        ),
        (
            "inf.obj".into(),
            format!("{tri}v inf 0 1\nf 1 2 4\n").into_bytes(),
        ),
        (
            "huge.obj".into(),
            b"v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nv 0 0 1e30\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
                .to_vec(),
        ),
        (
            "huge-f64.obj".into(),
            b"v 0 0 0\nv 1e300 0 0\nv 0 1 0\nf 1 2 3\n".to_vec(),
        ),
        (
            "missing-vertex.obj".into(),
            format!("{tri}f 1 2 99\n").into_bytes(),
        ),
        (
            "zero-index.obj".into(),
            format!("{tri}f 0 1 2\n").into_bytes(),
        ),
        (
            "negative-index.obj".into(),
            format!("{tri}f -1 -2 -9\n").into_bytes(),
        ),
        (
            "huge-index.obj".into(),
            format!("{tri}f 1 2 18446744073709551616\n").into_bytes(),
        ),
        (
            "index-u32.obj".into(),
            format!("{tri}f 1 2 4294967296\n").into_bytes(),
        ),
        (
            "text-index.obj".into(),
            format!("{tri}f 1 2 x\n").into_bytes(),
        ),
        ("two-index.obj".into(), format!("{tri}f 1 2\n").into_bytes()),
        ("points.obj".into(), tri.as_bytes().to_vec()),
        ("faces-only.obj".into(), b"f 1 2 3\n".to_vec()),
        (
            "coincident.obj".into(),
            b"v 1 2 3\nv 1 2 3\nv 1 2 3\nf 1 2 3\n".to_vec(),
        ),
        (
            "collinear.obj".into(),
            b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n".to_vec(),
        ),
        (
            "one-triangle.obj".into(),
            format!("{tri}f 1 2 3\n").into_bytes(),
        ),
        // Non-manifold: two cubes sharing an edge; a face repeated; an open box; a cube
        // with every face doubled and flipped.
        ("edge-shared.obj".into(), {
            let mut m = TriMesh::cuboid(glam::DVec3::ZERO, glam::DVec3::ONE);
            m.append(&TriMesh::cuboid(glam::DVec3::ONE, glam::DVec3::splat(2.0)));
            m.to_obj_string().into_bytes()
        }),
        (
            "repeated-face.obj".into(),
            format!("{cube_obj}f 1 3 2\nf 1 3 2\nf 1 2 3\n").into_bytes(),
        ),
        (
            "open-box.obj".into(),
            cube_obj
                .lines()
                .take(8 + 10)
                .collect::<Vec<_>>()
                .join("\n")
                .into_bytes(),
        ),
        ("doubled.obj".into(), {
            let m = TriMesh::cuboid(glam::DVec3::ZERO, glam::DVec3::ONE);
            let mut d = m.clone();
            d.append(&m.inverted());
            d.to_obj_string().into_bytes()
        }),
        (
            "polygon.obj".into(),
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4 5 1 2 3\n".to_vec(),
        ),
        (
            "long-line.obj".into(),
            format!("v {}\n", "1".repeat(1 << 20)).into_bytes(),
        ),
        (
            "utf8.obj".into(),
            "v 0 0 0\nv 1 0 0 \u{fffd}\nv 0 1 0\nf 1 2 3\no ❄\n"
                .as_bytes()
                .to_vec(),
        ),
        (
            "crlf.obj".into(),
            cube_obj.replace('\n', "\r\n").into_bytes(),
        ),
        (
            "mtllib.obj".into(),
            format!("mtllib /etc/shadow\nusemtl x\n{cube_obj}").into_bytes(),
        ),
        ("cube.obj".into(), cube_obj.clone().into_bytes()),
        ("mesh.ply".into(), b"ply\nformat ascii 1.0\n".to_vec()),
        ("noext".into(), cube_obj.clone().into_bytes()),
    ];
    // A soup of many random triangles (a large but legal file).
    let mut rng = Rng::new(99);
    let mut r = || (rng.next() % 10_000) as f32 / 10_000.0;
    let soup: Vec<[[f32; 3]; 3]> = (0..60_000)
        .map(|_| [[r(), r(), r()], [r(), r(), r()], [r(), r(), r()]])
        .collect();
    v.push(("soup.stl".into(), binary_stl(&soup, None)));
    v
}

/// Mutate mesh bytes: text edits for OBJ and ASCII STL, byte edits for anything.
fn mutate_mesh(bytes: &mut Vec<u8>, rng: &mut Rng) {
    const NUMBERS: &[&str] = &[
        "nan",
        "inf",
        "-inf",
        "1e38",
        "-1e38",
        "1e300",
        "0",
        "-0",
        "1e-45",
        "x",
        "",
        "0 0 0 0",
        "99",
        "-99",
        "0",
        "4294967295",
        "18446744073709551615",
    ];
    let text_like = bytes
        .iter()
        .take(512)
        .all(|&b| b == b'\n' || b == b'\r' || b == b'\t' || (32..127).contains(&b));
    match rng.below(6) {
        0 if !bytes.is_empty() => {
            let i = rng.below(bytes.len());
            bytes[i] ^= 1 << rng.below(8);
        }
        1 if !bytes.is_empty() => {
            let n = rng.below(bytes.len());
            bytes.truncate(n);
        }
        2 if !bytes.is_empty() && !text_like => {
            // Overwrite a 4-byte word (a coordinate or the triangle count).
            let i = rng.below(bytes.len().saturating_sub(4).max(1));
            let word: u32 = *rng.pick(&[
                0,
                1,
                u32::MAX,
                0x7fc0_0000,
                0x7f80_0000,
                0xff80_0000,
                0x7f7f_ffff,
            ]);
            for (k, b) in word.to_le_bytes().iter().enumerate() {
                if let Some(x) = bytes.get_mut(i + k) {
                    *x = *b;
                }
            }
        }
        _ => {
            // Replace a number, delete or duplicate a line.
            let mut lines: Vec<Vec<u8>> =
                bytes.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect();
            let i = rng.below(lines.len());
            match rng.below(3) {
                0 => {
                    lines.remove(i);
                }
                1 => {
                    let l = lines[i].clone();
                    lines.insert(rng.below(lines.len() + 1), l);
                }
                _ => {
                    let mut words: Vec<Vec<u8>> =
                        lines[i].split(|&b| b == b' ').map(<[u8]>::to_vec).collect();
                    if words.len() > 1 {
                        let w = 1 + rng.below(words.len() - 1);
                        words[w] = rng.pick(NUMBERS).as_bytes().to_vec();
                    }
                    lines[i] = words.join(&b' ');
                }
            }
            *bytes = lines.join(&b'\n');
        }
    }
}

/// Load one mesh file; when it loads, voxelise it in a scene (coarsely) and step once.
/// `Err` for an empty message, or a scene error that does not name the mesh.
fn mesh_case(path: PathBuf) -> Result<bool, String> {
    let mesh = match TriMesh::load(&path) {
        Ok(m) => m,
        Err(e) => {
            return if e.trim().is_empty() {
                Err("TriMesh::load: an empty error message".into())
            } else {
                Ok(false)
            };
        }
    };
    if mesh.triangles.is_empty() || mesh.vertices.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "loaded a mesh of {} triangles with non-finite vertices or no triangles",
            mesh.triangles.len()
        ));
    }
    // A scene with the mesh scaled to about 4 cm (or left as it is, to try huge ones).
    let extent = mesh.bounds().size().max_element();
    let scale = if extent > 0.0 && extent.is_finite() {
        (0.04 / extent).clamp(1e-9, 1e9)
    } else {
        1.0
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = format!(
        "format = 1\n[simulation]\nparticle_spacing = 0.004\n[[object]]\nname = \"m\"\n\
         shape = \"mesh\"\npath = \"{name}\"\nscale = {scale:e}\nmaterial = \"ice\"\n\
         temperature = 263.15\n"
    );
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let origin = "fuzz-mesh.toml";
    let scene = parse_scene_str(&text, origin, &base).map_err(|e| format!("{e}\n{text}"))?;
    let options = SetupOptions {
        max_particles: MAX_PARTICLES,
    };
    match Simulation::new(scene, &options) {
        Ok(mut sim) => {
            if let Ok(dt) = sim.check_time_step() {
                sim.step(dt).map_err(|e| format!("step: {e}"))?;
            }
            Ok(true)
        }
        Err(e) => {
            let m = e.to_string();
            if matches!(e, SimError::Scene(_)) && !(m.contains(&name) && m.contains(origin)) {
                return Err(format!(
                    "the error names neither the mesh nor the scene: {m}"
                ));
            }
            Ok(true)
        }
    }
}

#[test]
fn hostile_mesh_files_never_panic_and_every_error_says_what_is_wrong() {
    let dir = scratch("meshes");
    let mut seeds = fixed_meshes();
    seeds.push((
        "bunny.obj".into(),
        std::fs::read(repo().join("examples/bunny.obj")).expect("read examples/bunny.obj"),
    ));
    for f in [
        "tiny-cube.obj",
        "garbage.stl",
        "garbage.obj",
        "bad-index.obj",
    ] {
        let p = repo()
            .join("crates/thaw-cli/tests/bad-scenes/meshes")
            .join(f);
        seeds.push((f.into(), std::fs::read(&p).expect("read a corpus mesh")));
    }
    let mut rng = Rng::new(seed() ^ 0x6d65_7368);
    let (max_cases, budget) = (MAX_MESH_CASES, budget(25));
    let started = Instant::now();
    let mut failures = Vec::new();
    let (mut cases, mut loaded) = (0, 0);
    while cases < max_cases && started.elapsed() < budget {
        let (name, mut bytes) = if cases < seeds.len() {
            seeds[cases].clone()
        } else {
            let (n, b) = rng.pick(&seeds).clone();
            // The large soup is slow to mutate and reload; mutate the small ones.
            if b.len() > 200_000 {
                cases += 1;
                continue;
            }
            (n, b)
        };
        if cases >= seeds.len() {
            for _ in 0..1 + rng.below(3) {
                mutate_mesh(&mut bytes, &mut rng);
            }
        }
        let path = dir.join(format!("{cases}-{name}"));
        std::fs::write(&path, &bytes).expect("write a mesh case");
        let p = path.clone();
        match guarded(move || mesh_case(p)) {
            Ok(Ok(l)) => loaded += usize::from(l),
            Ok(Err(m)) | Err(m) => failures.push(format!(
                "case {cases} ({name}, {} bytes): {m}\n--- first bytes\n{}",
                bytes.len(),
                String::from_utf8_lossy(&bytes[..bytes.len().min(400)])
            )),
        }
        let _ = std::fs::remove_file(&path);
        cases += 1;
    }
    // A file over the size limit (sparse: it takes no disk space) is refused unread.
    let big = dir.join("enormous.stl");
    let f = std::fs::File::create(&big).expect("create a sparse file");
    f.set_len(thaw::geometry::mesh::MAX_MESH_BYTES + 1)
        .expect("make a sparse file");
    drop(f);
    let t = Instant::now();
    match TriMesh::load(&big) {
        Ok(_) => failures.push("a file over MAX_MESH_BYTES loaded".into()),
        Err(e) => assert!(e.contains("limit"), "{e}"),
    }
    assert!(
        t.elapsed() < Duration::from_secs(1),
        "the size check read the file"
    );
    let elapsed = started.elapsed().as_secs_f64();
    println!("{cases} mesh cases in {elapsed:.1} s, {loaded} loaded");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        failures.is_empty(),
        "{} of {cases} mesh cases failed:\n\n{}",
        failures.len(),
        failures.join("\n\n")
    );
    assert!(cases >= 100, "only {cases} cases ran in {elapsed:.1} s");
    assert!(
        loaded > 0,
        "no case loaded: the harness never reached the voxeliser"
    );
}

/// The specific promises of the loader, checked on their own (the fuzz loop above only
/// asks for no panic and a message).
#[test]
fn binary_stl_sizes_are_checked_before_reading_triangles() {
    let dir = scratch("stl");
    let load = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).expect("write");
        TriMesh::load(&p)
    };
    let cube = cube_triangles(1.0);
    let e = load("claims.stl", &binary_stl(&cube, Some(u32::MAX))).unwrap_err();
    assert!(e.contains("4294967295 triangles"), "{e}");
    assert!(e.contains(&format!("{} bytes", 84 + 50 * 12)), "{e}");
    let mut cut = binary_stl(&cube, None);
    cut.truncate(cut.len() - 7);
    let e = load("cut.stl", &cut).unwrap_err();
    assert!(e.contains("truncated"), "{e}");
    let e = load("short.stl", b"\x01\x02").unwrap_err();
    assert!(e.contains("too short"), "{e}");
    // A binary file whose header happens to start with "solid" is still read as binary.
    let mut b = binary_stl(&cube, None);
    b[..6].copy_from_slice(b"solid ");
    let m = load("solid.stl", &b).expect("a binary STL starting with `solid`");
    assert_eq!(m.triangles.len(), 12);
    assert_eq!(m.vertices.len(), 8, "shared corners are merged");
    assert!((m.signed_volume() - 1.0).abs() < 1e-9);
    let _ = std::fs::remove_dir_all(&dir);
}

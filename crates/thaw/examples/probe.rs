use std::path::Path;
use std::time::Instant;
use thaw::neighbors::{NeighborList, morton_order};
use thaw::scene::parse_scene_str;
use thaw::{SetupOptions, Simulation};
fn main() {
    let src = std::fs::read_to_string("/tmp/db/dam.toml").unwrap();
    let scene = parse_scene_str(&src, "probe", Path::new(".")).unwrap();
    let mut s = Simulation::new(scene, &SetupOptions::default()).unwrap();
    let t_end: f64 = std::env::args()
        .nth(1)
        .map(|a| a.parse().unwrap())
        .unwrap_or(0.2);
    while s.time < t_end {
        s.step(0.005).unwrap();
    }
    let r = s.list_radius();
    if std::env::args().nth(2).as_deref() == Some("main") {
        let r = 2.0 * s.scene.file.simulation.particle_spacing;
        let mut nl = NeighborList::build(&s.particles.position, r);
        let mut best = f64::INFINITY;
        for _ in 0..300 {
            let t = Instant::now();
            nl.rebuild(&s.particles.position, r);
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "2d rebuild {:.2} ms (best), {} per particle",
            best * 1e3,
            nl.total() as f64 / s.particles.len() as f64
        );
        return;
    }
    if std::env::args().nth(2).as_deref() == Some("rebuild") {
        let mut nl = NeighborList::build(&s.particles.position, r);
        for _ in 0..300 {
            nl.rebuild_split(&s.particles.position, r, r * 2.0 / 3.0);
        }
        return;
    }
    let n = s.particles.len();
    let reps = 20;
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(morton_order(&s.particles.position, r));
    }
    println!(
        "morton {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    let order = morton_order(&s.particles.position, r);
    let t = Instant::now();
    for _ in 0..reps {
        s.particles.permute(&order);
    }
    println!(
        "permute {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    let mut nl = NeighborList::build(&s.particles.position, r);
    let t = Instant::now();
    for _ in 0..reps {
        nl.rebuild(&s.particles.position, r);
    }
    println!(
        "rebuild {:.2} ms ({} pairs, {} per particle, r = {r})",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64,
        nl.total(),
        nl.total() as f64 / n as f64
    );
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        nl.rebuild_split(&s.particles.position, r, r * 2.0 / 3.0);
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("rebuild split {:.2} ms (best)", best * 1e3);
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        nl.rebuild(&s.particles.position, r);
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!("rebuild {:.2} ms (best)", best * 1e3);
    let t = Instant::now();
    for _ in 0..reps {
        s.heat.refresh(&s.particles, &nl);
    }
    println!(
        "heat refresh {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    let t = Instant::now();
    for _ in 0..reps {
        s.heat.moved(&s.particles, &nl);
    }
    println!(
        "heat moved {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    let t = Instant::now();
    let t0 = s.stage_times.0;
    let f0 = s.fluid.times;
    let steps = 40;
    for _ in 0..steps {
        s.step(0.005).unwrap();
    }
    println!(
        "step {:.2} ms",
        t.elapsed().as_secs_f64() * 1e3 / steps as f64
    );
    let t1 = s.stage_times.0;
    for (k, st) in thaw::simulation::Stage::ALL.iter().enumerate() {
        println!(
            "  {} {:.2} ms",
            st.name(),
            (t1[k] - t0[k]) * 1e3 / steps as f64
        );
    }
    let f1 = s.fluid.times;
    println!(
        "  gather {:.2} ms, pressure {:.2}",
        (f1.neighbors - f0.neighbors) * 1e3 / steps as f64,
        (f1.pressure - f0.pressure) * 1e3 / steps as f64
    );
}

use std::time::Instant;
fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or("/tmp/mem/probe.toml".into());
    let t_start: f64 = std::env::args()
        .nth(2)
        .map(|s| s.parse().unwrap())
        .unwrap_or(0.5);
    let nsteps: usize = std::env::args()
        .nth(3)
        .map(|s| s.parse().unwrap())
        .unwrap_or(40);
    let scene = thaw::scene::parse_scene_file(std::path::Path::new(&path)).unwrap();
    let mut sim = thaw::simulation::Simulation::new(scene, &Default::default()).unwrap();
    while sim.time < t_start {
        sim.step(0.005).unwrap();
    }
    let before = sim.stage_times.0;
    let fb = sim.fluid.times;
    let t0 = Instant::now();
    let mut it = 0;
    for _ in 0..nsteps {
        let r = sim.step(0.005).unwrap();
        it += r.fluid.density_iterations + r.fluid.divergence_iterations;
    }
    let el = t0.elapsed().as_secs_f64();
    let names = [
        "neigh", "dens", "heat", "forces", "press", "integ", "bodies",
    ];
    print!(
        "{:.2} ms/step, it/step {:.2}; ",
        el * 1e3 / nsteps as f64,
        it as f64 / nsteps as f64
    );
    for k in 0..7 {
        print!(
            "{} {:.2} ",
            names[k],
            (sim.stage_times.0[k] - before[k]) * 1e3 / nsteps as f64
        );
    }
    let fa = sim.fluid.times;
    println!(
        "| fluid-gather {:.2}",
        (fa.neighbors - fb.neighbors) * 1e3 / nsteps as f64
    );
}

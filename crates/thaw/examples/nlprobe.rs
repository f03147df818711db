use std::time::Instant;
fn main() {
    let path = "/tmp/mem/probe.toml";
    let scene = thaw::scene::parse_scene_file(std::path::Path::new(&path)).unwrap();
    let mut sim = thaw::simulation::Simulation::new(scene, &Default::default()).unwrap();
    while sim.time < 0.5 {
        sim.step(0.005).unwrap();
    }
    let pos = sim.particles.position.clone();
    let d = 0.03125;
    let mut nl = thaw::neighbors::NeighborList::default();
    for (r, inner) in [(2.0 * d, 2.0 * d), (3.0 * d, 2.0 * d), (3.0 * d, 3.0 * d)] {
        nl.rebuild_split(&pos, r, inner);
        let mut best = f64::MAX;
        for _ in 0..30 {
            let t0 = Instant::now();
            nl.rebuild_split(&pos, r, inner);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        println!(
            "unsure {} r {:.1}d inner {:.1}d: {:.2} ms, {} pairs",
            thaw::neighbors::UNSURE.swap(0, std::sync::atomic::Ordering::Relaxed),
            r / d,
            inner / d,
            best * 1e3,
            nl.total()
        );
    }
}

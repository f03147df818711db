//! Per-frame statistics: the rows of `stats.csv`. Computed here (physics side), written by
//! [`crate::output`].

use crate::materials::Phase;
use crate::simulation::Simulation;
use crate::sum::deterministic_sum;

/// The columns of `stats.csv`, in order. Units: s, K, kg, J.
pub const STATS_COLUMNS: &[&str] = &[
    "frame",
    "time",
    "thermal_time",
    "steps",
    "particles",
    "ice",
    "snow",
    "water",
    "rigid",
    "bodies",
    "water_mass",
    "min_temperature",
    "mean_temperature",
    "max_temperature",
    "energy",
    "heat_air",
    "heat_ground",
    "heat_sources",
    "melted_mass",
    "thermal_substeps",
    "max_speed",
    "density_error",
    "lost_particles",
    "lost_mass",
    "lost_energy",
    "heat_container",
    "heat_radiation",
];

/// One row of `stats.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameStats {
    pub frame: u64,
    /// Simulated (mechanical) time, s.
    pub time: f64,
    /// `S_f * time`, s.
    pub thermal_time: f64,
    /// Steps taken since t = 0.
    pub steps: u64,
    pub particles: u64,
    pub ice: u64,
    pub snow: u64,
    pub water: u64,
    pub rigid: u64,
    /// Dynamic solid bodies.
    pub bodies: u64,
    /// Mass of water particles, kg.
    pub water_mass: f64,
    pub min_temperature: f64,
    /// Mass-weighted mean, K.
    pub mean_temperature: f64,
    pub max_temperature: f64,
    /// `sum m e` over particles not held at a fixed temperature, J, relative to solid ice
    /// at the melting point.
    pub energy: f64,
    /// Cumulative heat from air, J.
    pub heat_air: f64,
    /// Cumulative heat from the ground, J.
    pub heat_ground: f64,
    /// Cumulative heat from fixed-temperature sources, J.
    pub heat_sources: f64,
    /// Melted mass: `sum m beta` over water (whose `beta` is 1 unless it is freezing) and
    /// solids that melt, and the melted mass that retired particles carried out of the
    /// domain, kg.
    pub melted_mass: f64,
    /// Thermal sub-steps since t = 0.
    pub thermal_substeps: u64,
    /// Largest particle speed, m/s.
    pub max_speed: f64,
    /// Mean relative density error of the water after the last density solve (0 without
    /// water).
    pub density_error: f64,
    /// Particles retired since t = 0 for leaving the simulation domain ([`crate::domain`]).
    pub lost_particles: u64,
    /// Their mass, kg.
    pub lost_mass: f64,
    /// The thermal energy `sum m e` they carried out (as in `energy`), J: `energy +
    /// lost_energy` changes only by the heat from air, ground, container, sources and
    /// radiation.
    pub lost_energy: f64,
    /// Cumulative heat from the container's walls and floor, J (zero for adiabatic walls).
    pub heat_container: f64,
    /// Cumulative heat from radiation (absorbed sunlight plus net longwave), J.
    pub heat_radiation: f64,
}

impl FrameStats {
    /// Statistics of a simulation's current state.
    pub fn compute(sim: &Simulation, frame: u64) -> FrameStats {
        let p = &sim.particles;
        let n = p.len();
        let mut count = [0u64; 4];
        let mut tmin = f64::INFINITY;
        let mut tmax = f64::NEG_INFINITY;
        for i in 0..n {
            count[p.phase[i] as usize] += 1;
            tmin = tmin.min(p.temperature[i]);
            tmax = tmax.max(p.temperature[i]);
        }
        let mass = deterministic_sum(n, |i| p.mass[i]);
        let mt = deterministic_sum(n, |i| p.mass[i] * p.temperature[i]);
        let water_mass = deterministic_sum(n, |i| {
            if p.phase[i] == Phase::Water {
                p.mass[i]
            } else {
                0.0
            }
        });
        let melted = deterministic_sum(n, |i| match p.phase[i] {
            Phase::Water => p.mass[i] * p.beta[i],
            Phase::Ice | Phase::Snow => p.mass[i] * p.beta[i],
            Phase::Rigid => 0.0,
        });
        FrameStats {
            frame,
            time: sim.time,
            thermal_time: sim.time * sim.scene.file.simulation.thermal_time_scale,
            steps: sim.steps,
            particles: n as u64,
            ice: count[Phase::Ice as usize],
            snow: count[Phase::Snow as usize],
            water: count[Phase::Water as usize],
            rigid: count[Phase::Rigid as usize],
            bodies: sim.bodies.dynamic_count() as u64,
            water_mass,
            min_temperature: tmin,
            mean_temperature: if mass > 0.0 { mt / mass } else { 0.0 },
            max_temperature: tmax,
            energy: sim.heat.energy(p),
            heat_air: sim.heat.totals.air,
            heat_ground: sim.heat.totals.ground,
            heat_sources: sim.heat.totals.sources,
            melted_mass: melted + sim.retired.melted_mass,
            thermal_substeps: sim.thermal_substeps,
            max_speed: p.velocity.iter().map(|v| v.length()).fold(0.0, f64::max),
            density_error: if count[Phase::Water as usize] > 0 {
                sim.fluid.last.density_error
            } else {
                0.0
            },
            lost_particles: sim.retired.count(),
            lost_mass: sim.retired.mass,
            lost_energy: sim.retired.energy,
            heat_container: sim.heat.totals.container,
            heat_radiation: sim.heat.totals.radiation,
        }
    }

    /// The row's values as text, in the order of [`STATS_COLUMNS`]. Floats are written with
    /// enough digits to round-trip.
    pub fn values(&self) -> Vec<String> {
        let f = |x: f64| format!("{x:e}");
        vec![
            self.frame.to_string(),
            f(self.time),
            f(self.thermal_time),
            self.steps.to_string(),
            self.particles.to_string(),
            self.ice.to_string(),
            self.snow.to_string(),
            self.water.to_string(),
            self.rigid.to_string(),
            self.bodies.to_string(),
            f(self.water_mass),
            f(self.min_temperature),
            f(self.mean_temperature),
            f(self.max_temperature),
            f(self.energy),
            f(self.heat_air),
            f(self.heat_ground),
            f(self.heat_sources),
            f(self.melted_mass),
            self.thermal_substeps.to_string(),
            f(self.max_speed),
            f(self.density_error),
            self.lost_particles.to_string(),
            f(self.lost_mass),
            f(self.lost_energy),
            f(self.heat_container),
            f(self.heat_radiation),
        ]
    }
}

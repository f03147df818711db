//! Changing a running simulation from outside, between steps (coupling with other
//! models): the temperatures and velocities of chosen particles, checked as the scene file
//! checks an object's `temperature` and `velocity`.

use crate::error::SceneError;
use crate::materials::Phase;
use crate::particles::flags;
use crate::scene::validate::{check_temperature, check_velocity};
use crate::simulation::Simulation;
use glam::DVec3;

/// Where errors of these setters say they come from.
const ORIGIN: &str = "set_temperature";
const ORIGIN_VELOCITY: &str = "set_velocity";

fn invalid(origin: &str, key: String, message: String) -> SceneError {
    SceneError::Invalid {
        origin: origin.to_string(),
        key,
        message,
    }
}

fn check_index(origin: &str, sim: &Simulation, i: usize) -> Result<(), SceneError> {
    let n = sim.particles.len();
    if i < n {
        Ok(())
    } else {
        Err(invalid(
            origin,
            format!("particle {i}"),
            format!(
                "no such particle; the simulation has {n} (indices 0 to {})",
                n.max(1) - 1
            ),
        ))
    }
}

/// Set the temperature (K) of particle `indices[k]` to `values[k]`, every one or none:
/// each value is checked first, as an object's `temperature` in a scene file (1 to 10,000
/// K; ice and snow at or below the melting point; water at or above it when freezing is
/// on), and particles held at a fixed temperature are refused. The specific enthalpy is set
/// from the temperature (a solid at the melting point keeps its melted fraction).
/// Indices are positions in the particle arrays as they are now (they change when the
/// particles are reordered or retired; [`crate::particles::Particles::id`] does not).
pub fn set_temperatures(
    sim: &mut Simulation,
    indices: &[usize],
    values: &[f64],
) -> Result<(), SceneError> {
    if indices.len() != values.len() {
        return Err(invalid(
            ORIGIN,
            "temperature".into(),
            format!(
                "{} indices but {} values; give one temperature per particle",
                indices.len(),
                values.len()
            ),
        ));
    }
    let tm = sim.scene.materials.melting_point;
    let freezing = sim.scene.file.simulation.freezing;
    for (&i, &t) in indices.iter().zip(values) {
        check_index(ORIGIN, sim, i)?;
        let key = format!("temperature of particle {i}");
        check_temperature(ORIGIN, &key, t)?;
        let p = &sim.particles;
        if p.has(i, flags::FIXED_TEMPERATURE) {
            return Err(invalid(
                ORIGIN,
                key,
                format!(
                    "the particle belongs to {}, which is held at its temperature \
                     (fixed_temperature = true)",
                    sim.scene.object_name(p.object[i] as usize)
                ),
            ));
        }
        match p.phase[i] {
            Phase::Ice | Phase::Snow if t > tm => {
                return Err(invalid(
                    ORIGIN,
                    key,
                    format!(
                        "{t} K is above the melting point {tm} K; {} must be at or below it",
                        p.phase[i].name()
                    ),
                ));
            }
            Phase::Water if freezing && t < tm => {
                return Err(invalid(
                    ORIGIN,
                    key,
                    format!(
                        "{t} K is below the melting point {tm} K and freezing is on; water \
                         must be at or above it"
                    ),
                ));
            }
            _ => {}
        }
    }
    sim.prepare_particle_change()
        .map_err(|e| invalid(ORIGIN, "temperature".into(), e.to_string()))?;
    let p = &mut sim.particles;
    for (&i, &t) in indices.iter().zip(values) {
        let c = sim.heat.curve(p.phase[i], f64::from(p.snow_content[i]));
        p.enthalpy[i] = c.enthalpy(p.phase[i], t, p.beta[i]);
        let (t, b) = c.temperature_beta(p.phase[i], p.enthalpy[i]);
        p.temperature[i] = t;
        p.beta[i] = b;
    }
    Ok(())
}

/// Set the velocity (m/s) of particle `indices[k]` to `values[k]`, every one or none:
/// each is checked as an object's `velocity` in a scene file (finite, at most 1,000 m/s),
/// and particles of fixed objects or of rigid bodies (whose motion sets their velocity)
/// are refused.
pub fn set_velocities(
    sim: &mut Simulation,
    indices: &[usize],
    values: &[[f64; 3]],
) -> Result<(), SceneError> {
    if indices.len() != values.len() {
        return Err(invalid(
            ORIGIN_VELOCITY,
            "velocity".into(),
            format!(
                "{} indices but {} values; give one velocity per particle",
                indices.len(),
                values.len()
            ),
        ));
    }
    for (&i, &v) in indices.iter().zip(values) {
        check_index(ORIGIN_VELOCITY, sim, i)?;
        let key = format!("velocity of particle {i}");
        check_velocity(ORIGIN_VELOCITY, &key, v)?;
        let p = &sim.particles;
        let held = if p.has(i, flags::FIXED) {
            Some(format!(
                "the particle belongs to {}, which is fixed (fixed = true)",
                sim.scene.object_name(p.object[i] as usize)
            ))
        } else if p.body[i] >= 0 {
            Some(format!(
                "the particle ({}) belongs to rigid body {}, whose motion sets its velocity; \
                 only particles outside bodies (water) can be given one",
                p.phase[i].name(),
                p.body[i]
            ))
        } else {
            None
        };
        if let Some(m) = held {
            return Err(invalid(ORIGIN_VELOCITY, key, m));
        }
    }
    sim.prepare_particle_change()
        .map_err(|e| invalid(ORIGIN_VELOCITY, "velocity".into(), e.to_string()))?;
    for (&i, &v) in indices.iter().zip(values) {
        sim.particles.velocity[i] = DVec3::from_array(v);
    }
    Ok(())
}

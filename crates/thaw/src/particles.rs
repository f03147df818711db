//! The particle store: structure-of-arrays, one entry per particle, with reordering along
//! a space-filling curve.

use crate::materials::Phase;
use glam::DVec3;

/// Per-particle flags.
pub mod flags {
    /// The particle belongs to an object with `fixed = true`: it never moves.
    pub const FIXED: u8 = 1 << 0;
    /// The particle is held at its initial temperature (`fixed_temperature = true`).
    pub const FIXED_TEMPERATURE: u8 = 1 << 1;
    /// The particle melted in this step and has not yet been through a fluid step.
    pub const JUST_MELTED: u8 = 1 << 2;
    /// The particle froze from water: its place in its body lies off the voxel lattice,
    /// and it bonds within [`crate::bodies::connectivity::FROZEN_BOND_RADIUS`].
    pub const FROZEN: u8 = 1 << 3;
    /// The particle froze in this step and its water neighbours have not yet been through
    /// a fluid step (their overlap with it is let go, as a melted particle's is).
    pub const JUST_FROZEN: u8 = 1 << 4;
}

/// All particles of a simulation as structure-of-arrays.
///
/// Thermal state is the specific enthalpy `enthalpy` (J/kg); `temperature` and `beta` are
/// derived from it after every thermal step and kept for output and neighbours.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Particles {
    /// Position, m.
    pub position: Vec<DVec3>,
    /// Velocity, m/s.
    pub velocity: Vec<DVec3>,
    /// Mass, kg.
    pub mass: Vec<f64>,
    /// Rest volume `m / rho_0`, m^3.
    pub volume: Vec<f64>,
    /// SPH density, kg/m^3.
    pub density: Vec<f64>,
    /// Specific enthalpy relative to solid ice at the melting point, J/kg.
    pub enthalpy: Vec<f64>,
    /// Temperature, K (derived from `enthalpy`).
    pub temperature: Vec<f64>,
    /// Melted fraction, 0..1 (derived from `enthalpy`).
    pub beta: Vec<f64>,
    /// Material state.
    pub phase: Vec<Phase>,
    /// Snow content `eta` of the material the particle started as (0 unless snow).
    pub snow_content: Vec<f32>,
    /// Rigid body the particle belongs to, -1 for none.
    pub body: Vec<i32>,
    /// Scene object the particle came from.
    pub object: Vec<u32>,
    /// Bit flags, see [`flags`].
    pub flags: Vec<u8>,
    /// Stable identity: the particle's index at creation (survives reordering).
    pub id: Vec<u32>,
    /// Warm start of the water's density solve: the last step's accumulated DFSPH
    /// coefficient (Bender & Koschier 2017), 1/s. Zero for solids.
    pub warm_density: Vec<f64>,
    /// Warm start of the water's divergence solve, 1/s. Zero for solids.
    pub warm_divergence: Vec<f64>,
    /// Water: the part of its normalised density `rho^ - 1` that the density solve leaves
    /// alone, 1, decaying to zero (a freshly melted particle may overlap the water that
    /// crept round it; pushing that out in one step was a shock). Zero otherwise.
    pub rest_excess: Vec<f64>,
}

impl Particles {
    /// Make room for `n` more particles in every array, exactly (a large scene's arrays are
    /// not left up to twice their length by growing).
    pub fn reserve_exact(&mut self, n: usize) {
        self.position.reserve_exact(n);
        self.velocity.reserve_exact(n);
        self.mass.reserve_exact(n);
        self.volume.reserve_exact(n);
        self.density.reserve_exact(n);
        self.enthalpy.reserve_exact(n);
        self.temperature.reserve_exact(n);
        self.beta.reserve_exact(n);
        self.phase.reserve_exact(n);
        self.snow_content.reserve_exact(n);
        self.body.reserve_exact(n);
        self.object.reserve_exact(n);
        self.flags.reserve_exact(n);
        self.id.reserve_exact(n);
        self.warm_density.reserve_exact(n);
        self.warm_divergence.reserve_exact(n);
        self.rest_excess.reserve_exact(n);
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// True if particle `i` has flag `f`.
    pub fn has(&self, i: usize, f: u8) -> bool {
        self.flags[i] & f != 0
    }

    /// Reorder every array so that new index `k` holds old particle `order[k]`. An
    /// `order` shorter than the arrays (distinct indices) keeps only the particles it
    /// names: that is how particles leaving the domain are removed.
    pub fn permute(&mut self, order: &[u32]) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
            let new: Vec<T> = order.iter().map(|&i| v[i as usize]).collect();
            *v = new;
        }
        debug_assert!(order.len() <= self.len());
        apply(&mut self.position, order);
        apply(&mut self.velocity, order);
        apply(&mut self.mass, order);
        apply(&mut self.volume, order);
        apply(&mut self.density, order);
        apply(&mut self.enthalpy, order);
        apply(&mut self.temperature, order);
        apply(&mut self.beta, order);
        apply(&mut self.phase, order);
        apply(&mut self.snow_content, order);
        apply(&mut self.body, order);
        apply(&mut self.object, order);
        apply(&mut self.flags, order);
        apply(&mut self.id, order);
        apply(&mut self.warm_density, order);
        apply(&mut self.warm_divergence, order);
        apply(&mut self.rest_excess, order);
    }

    /// Bytes used per particle by the arrays above.
    pub const BYTES_PER_PARTICLE: usize = 2 * 24 + 9 * 8 + 1 + 4 + 4 + 4 + 1 + 4;
}

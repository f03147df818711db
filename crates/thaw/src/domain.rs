//! The simulation domain and the particles that leave it.
//!
//! A particle that leaves the domain (a splash over a tank's rim in a scene without
//! ground, a bead that glides off across the floor) is *retired*: it is removed from the
//! particle arrays, so it no longer takes part in any stage, step limit, neighbour search
//! or output frame, and a record of it joins the [`Retired`] ledger: where and when it
//! left, its mass, and the thermal energy it carried, so that the energy balance of a run
//! still closes (`energy + lost_energy - energy(0) = heat_air + heat_ground +
//! heat_sources + heat_radiation`). A rigid body is retired whole, once none of its particles is inside.
//!
//! The default domain ([`default_domain`]) is the box of everything that can hold or stop
//! particles: the particles at the start, the container, and the ground's height. It is
//! grown on every side by the margin [`DOMAIN_MARGIN`] times its largest side (at least
//! [`DOMAIN_MARGIN_SPACINGS`] particle spacings), upward by that margin plus
//! [`DOMAIN_HEADROOM`] times its largest side (a splash may rise that high and fall back),
//! and, over a ground, sideways by at least twice the radius a sheet one particle spacing
//! thick of all the scene's movable material would cover (water cannot spread that far on
//! a floor and stay a film: beyond it only isolated beads glide). Below a ground the margin is [`DOMAIN_MARGIN_SPACINGS`] spacings (nothing goes
//! below it). A scene with nothing that can hold or stop particles (no ground, no container
//! and no fixed object: everything in it flies or falls freely together) has no default
//! domain: it is unbounded ([`unbounded`]). `[simulation] domain_min` and `domain_max`
//! override each corner.

use crate::geometry::Aabb;
use crate::materials::Phase;
use crate::particles::{Particles, flags};
use crate::scene::Scene;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Margin of the default domain on every side, as a fraction of the largest side of the
/// box of the particles at the start and the container.
pub const DOMAIN_MARGIN: f64 = 0.5;

/// Smallest margin of the default domain, in particle spacings.
pub const DOMAIN_MARGIN_SPACINGS: f64 = 10.0;

/// Extra room of the default domain above its box, as a multiple of the box's largest
/// side (on top of [`DOMAIN_MARGIN`]).
pub const DOMAIN_HEADROOM: f64 = 1.0;

/// The domain that holds every point: that of a scene with nothing to hold particles.
pub fn unbounded() -> Aabb {
    Aabb {
        min: DVec3::NEG_INFINITY,
        max: DVec3::INFINITY,
    }
}

/// True for [`unbounded`] (in any component).
pub fn is_unbounded(b: &Aabb) -> bool {
    !b.min.is_finite() || !b.max.is_finite()
}

/// Over a ground, the default domain reaches sideways at least this many times the radius
/// of a sheet one particle spacing thick of the scene's movable material.
pub const SHEET_RADII: f64 = 2.0;

/// The default simulation domain of a scene whose particles are `p` at the start (see the
/// module's documentation).
pub fn default_domain(scene: &Scene, p: &Particles) -> Aabb {
    let f = &scene.file;
    let d = f.simulation.particle_spacing;
    let holds =
        f.ground.is_some() || f.container.is_some() || (0..p.len()).any(|i| p.has(i, flags::FIXED));
    if !holds {
        return unbounded();
    }
    let mut b = Aabb::empty();
    for x in &p.position {
        b.include(*x - 0.5 * d);
        b.include(*x + 0.5 * d);
    }
    if let Some(c) = &f.container {
        b.include(DVec3::from_array(c.min));
        b.include(DVec3::from_array(c.max));
    }
    if let Some(g) = &f.ground
        && !b.is_empty()
    {
        b.min.y = b.min.y.min(g.height);
        b.max.y = b.max.y.max(g.height);
    }
    if b.is_empty() {
        // No particles, no container: a box of the margin around the origin.
        b = Aabb {
            min: DVec3::ZERO,
            max: DVec3::ZERO,
        };
    }
    let side = b.size().max_element().max(d);
    let margin = (DOMAIN_MARGIN * side).max(DOMAIN_MARGIN_SPACINGS * d);
    let mut lateral = margin;
    let mut below = margin;
    if let Some(g) = &f.ground {
        // Twice the radius of a sheet one spacing thick of every movable particle's volume.
        let movable: f64 = (0..p.len())
            .filter(|&i| !p.has(i, flags::FIXED))
            .map(|i| p.volume[i])
            .sum();
        lateral = lateral.max(SHEET_RADII * (movable / (std::f64::consts::PI * d)).sqrt());
        if b.min.y >= g.height {
            below = DOMAIN_MARGIN_SPACINGS * d;
        }
    }
    Aabb {
        min: DVec3::new(b.min.x - lateral, b.min.y - below, b.min.z - lateral),
        max: DVec3::new(
            b.max.x + lateral,
            b.max.y + margin + DOMAIN_HEADROOM * side,
            b.max.z + lateral,
        ),
    }
}

/// The domain of a scene: the default ([`default_domain`]) with the scene's
/// `domain_min` / `domain_max` in place of its corners.
pub fn scene_domain(scene: &Scene, p: &Particles) -> Aabb {
    let s = &scene.file.simulation;
    let mut b = default_domain(scene, p);
    if let Some(m) = s.domain_min {
        b.min = DVec3::from_array(m);
    }
    if let Some(m) = s.domain_max {
        b.max = DVec3::from_array(m);
    }
    b
}

/// True when `x` lies inside the closed box `b`.
pub fn inside(b: &Aabb, x: DVec3) -> bool {
    x.cmpge(b.min).all() && x.cmple(b.max).all()
}

/// One retired particle: what it was and where and when it left.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetiredParticle {
    /// The particle's stable id ([`Particles::id`]).
    pub id: u32,
    /// Scene object it came from.
    pub object: u32,
    /// Its phase when it left.
    pub phase: Phase,
    /// Simulated time at the end of the step in which it left, s.
    pub time: f64,
    /// Position, m, and velocity, m/s, when it was retired.
    pub position: DVec3,
    pub velocity: DVec3,
    /// Mass, kg.
    pub mass: f64,
    /// Thermal energy `m e` it carried (zero if held at a fixed temperature, as in the
    /// energy column), J.
    pub energy: f64,
    /// Melted mass it carried: `m beta` (water: its mass, less what froze of it), kg.
    pub melted_mass: f64,
}

/// Every particle retired so far, in the order they left (within a step, by id).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Retired {
    pub particles: Vec<RetiredParticle>,
    /// Sums over `particles`, accumulated in their order: mass, kg; energy, J; melted
    /// mass, kg.
    pub mass: f64,
    pub energy: f64,
    pub melted_mass: f64,
}

impl Retired {
    /// Number of retired particles.
    pub fn count(&self) -> u64 {
        self.particles.len() as u64
    }

    /// Record a particle leaving.
    pub fn push(&mut self, r: RetiredParticle) {
        self.mass += r.mass;
        self.energy += r.energy;
        self.melted_mass += r.melted_mass;
        self.particles.push(r);
    }

    /// Retired particles per scene object (`objects` entries).
    pub fn per_object(&self, objects: usize) -> Vec<u64> {
        let mut n = vec![0u64; objects];
        for r in &self.particles {
            if let Some(c) = n.get_mut(r.object as usize) {
                *c += 1;
            }
        }
        n
    }

    /// One line on particles that left the domain: how many, of which objects, where and
    /// when the first left (`None` if none did). `object_name` names a scene object.
    pub fn describe(&self, domain: &Aabb, object_name: impl Fn(usize) -> String) -> Option<String> {
        let first = self.particles.first()?;
        let objects = self.particles.iter().map(|r| r.object).max().unwrap_or(0) as usize + 1;
        let per: Vec<String> = self
            .per_object(objects)
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(o, n)| format!("{n} of {}", object_name(o)))
            .collect();
        let b = self.exit_bounds();
        let p = first.position;
        Some(format!(
            "{} particles ({}; {:.4e} kg) left the simulation domain (min [{:.4}, {:.4}, {:.4}], \
             max [{:.4}, {:.4}, {:.4}] m) and were retired; the first, {} of {}, at t = {:.4} s at \
             ({:.4}, {:.4}, {:.4}) m moving at {:.3} m/s; they left between ({:.4}, {:.4}, {:.4}) \
             and ({:.4}, {:.4}, {:.4}) m",
            self.count(),
            per.join(", "),
            self.mass,
            domain.min.x,
            domain.min.y,
            domain.min.z,
            domain.max.x,
            domain.max.y,
            domain.max.z,
            first.phase.name(),
            object_name(first.object as usize),
            first.time,
            p.x,
            p.y,
            p.z,
            first.velocity.length(),
            b.min.x,
            b.min.y,
            b.min.z,
            b.max.x,
            b.max.y,
            b.max.z,
        ))
    }

    /// The box of the places where particles left (empty if none did).
    pub fn exit_bounds(&self) -> Aabb {
        let mut b = Aabb::empty();
        for r in &self.particles {
            b.include(r.position);
        }
        b
    }
}

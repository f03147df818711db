//! Rigid bodies (SPEC §4, issue 5): every bonded set of solid particles (ice, snow, rigid)
//! of an object (or of the objects that share a `body` name) moves as one rigid body, feels
//! gravity, external per-particle forces (the water's, Akinci et al. 2012), the ground, the
//! container and other bodies, and splits when melting cuts it through.
//!
//! **State.** A body has a mass `M`, a centre of mass `c`, an orientation `q` (unit
//! quaternion, rotation `R`), a linear velocity `v` and an angular momentum `L` about `c`;
//! its angular velocity is `w = I_w^-1 L` with `I_w = R I_b R^T` (Goldstein 2002, eq. 5.5
//! and §5.3), so torque-free motion conserves `L` exactly. Each particle keeps its place
//! `l_i` in its body's frame: a voxelised particle the centre of its lattice cell, a
//! frozen one where it froze. Particle `i` sits at `x_i = c + R (l_i - c_f)`, with `c_f`
//! the centre of mass in the body's frame, and moves at `v + w x (x_i - c)`. Two particles
//! of a body are bonded when their places lie within [`connectivity::BOND_RADIUS`]
//! spacings: on the lattice exactly the face neighbours.
//!
//! **A step** ([`Bodies::step`]): (1) particles that melted leave their body (taking the
//! body's velocity at their place), particles that froze bond into the bodies they touch
//! (merging bodies they bridge) or start one, and bodies that lost particles are split
//! into their bonded pieces, each keeping its particles' velocity; (2) gravity and external forces change `v` and `L`;
//! (3) contacts are solved by sequential impulses ([`contacts`]); (4) awake bodies are
//! moved (the rotation by the explicit midpoint rule on the rotation group), pushed out of
//! any remaining penetration, and their particles' `position` and `velocity` written.
//!
//! **Rest.** A body whose particles all move slower than [`SLEEP_SPEED`] spacings per
//! second for [`SLEEP_TIME`] falls asleep: its velocity is zeroed and its particles are not
//! moved again, so a body at rest stays bitwise still and neighbour lists need no rebuild.
//! Every step a sleeping body is still solved from rest; it wakes when what the contacts
//! leave of its velocity is more than [`WAKE_FRACTION`] of what the forces gave it (its
//! support melted or moved, or something hit it).

pub mod connectivity;
pub mod contacts;
pub mod mass;

use crate::fluid::CoupledBody;
use crate::materials::Phase;
use crate::neighbors::NeighborList;
use crate::particles::{Particles, flags};
use crate::scene::Scene;
use contacts::{Contact, Plane, SolverBody};
use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Default Coulomb friction coefficient of an object (`friction`).
pub const DEFAULT_FRICTION: f64 = 0.5;
/// Default coefficient of restitution of an object (`restitution`).
pub const DEFAULT_RESTITUTION: f64 = 0.1;
/// Sweeps of the contact solver per step.
pub const SOLVER_ITERATIONS: usize = 20;
/// Time step limit: the fastest particle of a body moves at most this many spacings per
/// step.
pub const MAX_STEP_TRAVEL: f64 = 0.4;
/// A body whose particles are all slower than this many spacings per second ...
pub const SLEEP_SPEED: f64 = 0.2;
/// ... for this long, s, falls asleep.
pub const SLEEP_TIME: f64 = 0.1;
/// A sleeping body wakes when the contacts leave more than this fraction of the point
/// speed the forces gave it in a step.
pub const WAKE_FRACTION: f64 = 0.1;

/// Weight of this step's water force in the force applied to a body (the rest is the
/// force applied in the previous step).
pub const WATER_RELAXATION: f64 = 0.5;

/// Distance between a body particle and a water particle, in spacings, below which the
/// water acts as an obstacle for the body ([`Bodies::step`]'s contacts).
pub const WATER_CONTACT: f64 = 0.6;

/// Reach, in spacings, below a melted particle within which the ground or the container's
/// floor makes it part of a film under its body that must drain ([`Bodies::drain`]): two
/// layers melted in one step leave their upper one this far above the plane.
pub const LOAD_REACH: f64 = 2.5;

/// Least distance, in spacings, from water of the roomiest place a drained particle takes
/// when the walk finds none with [`WATER_CLEARANCE`] ([`Bodies::drain`]).
pub const FALLBACK_CLEARANCE: f64 = 0.6;

/// Most a drained particle of meltwater rises, in spacings ([`Bodies::drain`]): from a
/// sunk bottom layer over a puddle one particle deep.
pub const DRAIN_RISE: f64 = 2.5;

/// Least distance, in spacings, from a solid particle of a place that drained meltwater
/// takes ([`Bodies::drain`]).
pub const SOLID_CLEARANCE: f64 = 0.9;
/// Least distance, in spacings, from a water particle of a place that drained meltwater
/// takes ([`Bodies::drain`]): water a spacing apart is at its rest density.
pub const WATER_CLEARANCE: f64 = 0.9;

/// Passes of the positional correction between bodies per step.
pub const POSITION_PASSES: usize = 4;

/// Parameters of the bodies stage, resolved from a scene.
#[derive(Clone, Debug)]
pub struct BodyParams {
    /// Particle spacing `d`, m.
    pub spacing: f64,
    /// Gravitational acceleration, m/s^2.
    pub gravity: DVec3,
    /// Height of the ground plane `y = height`, m, if any.
    pub ground: Option<f64>,
    /// The container's corners (min, max), m, if any: an open-top box of walls.
    pub container: Option<(DVec3, DVec3)>,
    /// Per object: Coulomb friction coefficient, >= 0.
    pub friction: Vec<f64>,
    /// Per object: coefficient of restitution, 0..=1.
    pub restitution: Vec<f64>,
    /// Per object: its body group (objects of one group form bodies together; the index
    /// of the group's first object).
    pub group: Vec<u32>,
    /// Sweeps of the contact solver per step. Default [`SOLVER_ITERATIONS`].
    pub iterations: usize,
}

impl BodyParams {
    /// The parameters of a scene.
    pub fn from_scene(scene: &Scene) -> BodyParams {
        let f = &scene.file;
        BodyParams {
            spacing: f.simulation.particle_spacing,
            gravity: DVec3::from_array(f.simulation.gravity),
            ground: f.ground.as_ref().map(|g| g.height),
            container: f
                .container
                .as_ref()
                .map(|c| (DVec3::from_array(c.min), DVec3::from_array(c.max))),
            friction: f
                .objects
                .iter()
                .map(|o| o.friction.unwrap_or(DEFAULT_FRICTION))
                .collect(),
            restitution: f
                .objects
                .iter()
                .map(|o| o.restitution.unwrap_or(DEFAULT_RESTITUTION))
                .collect(),
            group: f
                .objects
                .iter()
                .enumerate()
                .map(|(k, o)| {
                    let first = o.body.as_ref().and_then(|name| {
                        f.objects.iter().position(|q| q.body.as_ref() == Some(name))
                    });
                    first.unwrap_or(k) as u32
                })
                .collect(),
            iterations: SOLVER_ITERATIONS,
        }
    }

    fn group_of(&self, object: u32) -> u32 {
        self.group.get(object as usize).copied().unwrap_or(object)
    }

    /// The static planes: the ground, then the container's floor and four walls.
    pub fn planes(&self) -> Vec<Plane> {
        let d = self.spacing;
        let mut planes = Vec::new();
        if let Some(h) = self.ground {
            planes.push(Plane {
                normal: DVec3::Y,
                offset: h,
                region: None,
            });
        }
        if let Some((lo, hi)) = self.container {
            // The walls hold what is inside the box (up to its rim); the margin of d/2
            // lets a particle that penetrates a wall still see it.
            let margin = DVec3::new(0.5 * d, 0.5 * d, 0.5 * d);
            let region = Some((
                lo - margin,
                DVec3::new(hi.x + 0.5 * d, hi.y, hi.z + 0.5 * d),
            ));
            for (normal, offset) in [
                (DVec3::Y, lo.y),
                (DVec3::X, lo.x),
                (-DVec3::X, -hi.x),
                (DVec3::Z, lo.z),
                (-DVec3::Z, -hi.z),
            ] {
                planes.push(Plane {
                    normal,
                    offset,
                    region,
                });
            }
        }
        planes
    }

    fn friction_of(&self, object: u32) -> f64 {
        self.friction
            .get(object as usize)
            .copied()
            .unwrap_or(DEFAULT_FRICTION)
    }

    fn restitution_of(&self, object: u32) -> f64 {
        self.restitution
            .get(object as usize)
            .copied()
            .unwrap_or(DEFAULT_RESTITUTION)
    }
}

/// One rigid body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Body {
    /// The scene object it came from (friction and restitution are the object's).
    pub object: u32,
    /// A static body (`fixed = true`): never moves, still collides.
    pub fixed: bool,
    /// Number of particles.
    pub particles: u32,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the world, m.
    pub com: DVec3,
    /// Orientation: rotation from the body's frame to the world.
    pub orientation: DQuat,
    /// Linear velocity of the centre of mass, m/s.
    pub velocity: DVec3,
    /// Angular momentum about the centre of mass, world frame, kg m^2/s.
    pub angular_momentum: DVec3,
    /// Inertia tensor about the centre of mass in the body's frame, kg m^2.
    pub inertia: DMat3,
    /// Centre of mass in the body's frame, m.
    pub frame_com: DVec3,
    /// Largest distance of a particle's centre from the centre of mass, m.
    pub radius: f64,
    /// Asleep: at rest, not moved (see the module doc).
    pub sleeping: bool,
    /// How long the body has been slow enough to sleep, s.
    pub slow_time: f64,
    /// The water's force on the body applied in the last step (under-relaxed), N.
    pub water_force: DVec3,
    /// The water's torque about the centre of mass applied in the last step, N m.
    pub water_torque: DVec3,
}

impl Body {
    /// Rotation matrix `R`.
    pub fn rotation(&self) -> DMat3 {
        DMat3::from_quat(self.orientation)
    }

    /// World-frame inertia tensor `R I_b R^T`, kg m^2.
    pub fn world_inertia(&self) -> DMat3 {
        let r = self.rotation();
        r * self.inertia * r.transpose()
    }

    /// World-frame inverse inertia tensor, 1/(kg m^2).
    pub fn world_inverse_inertia(&self) -> DMat3 {
        let r = self.rotation();
        r * self.inertia.inverse() * r.transpose()
    }

    /// Angular velocity `I_w^-1 L`, rad/s.
    pub fn angular_velocity(&self) -> DVec3 {
        self.world_inverse_inertia() * self.angular_momentum
    }

    /// Velocity of the body at world point `x`, m/s.
    pub fn velocity_at(&self, x: DVec3) -> DVec3 {
        self.velocity + self.angular_velocity().cross(x - self.com)
    }

    /// Largest speed of a particle centre, m/s.
    pub fn max_point_speed(&self) -> f64 {
        self.velocity.length() + self.angular_velocity().length() * self.radius
    }
}

/// The bodies' state: all a checkpoint needs to continue bitwise identically.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodiesState {
    /// The bodies; `Particles::body` indexes this.
    pub bodies: Vec<Body>,
    /// Per particle id: its place in its body's frame, m (the centre of the lattice cell
    /// it was voxelised in, or where it froze).
    pub local: Vec<DVec3>,
}

/// The water's load on the bodies for [`Bodies::step_with`].
#[derive(Clone, Copy, Debug)]
pub enum WaterLoad<'a> {
    /// The force on each particle, N (the CPU's [`crate::fluid::Fluid::solid_force`]).
    PerParticle(&'a [DVec3]),
    /// Each body's force, N, and torque about its centre of mass, N m, as
    /// [`Bodies::water_sums`] forms them.
    PerBody {
        force: &'a [DVec3],
        torque: &'a [DVec3],
    },
}

/// What the bodies stage finds its contacts from ([`Bodies::step_near`]).
#[derive(Clone, Copy, Debug)]
pub enum Near<'a> {
    /// The neighbour list of every particle's current position (within at least 1.5 d),
    /// the CPU's.
    List(&'a NeighborList),
    /// The water particles within [`Bodies::water_reach`] of a moving body's particle, as
    /// (body particle, water particle, the water particle's position in m), sorted by the
    /// two indices (the GPU backend's `GpuBodies::water_pairs`); the body particles'
    /// neighbours among themselves are searched from their positions. The water
    /// particles' positions in the arrays are not read.
    WaterPairs(&'a [(usize, usize, DVec3)]),
}

/// What membership updates did in a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Membership {
    /// Particles that left a body (melted).
    pub left: usize,
    /// Particles that joined a body or started one (froze).
    pub joined: usize,
    /// Bodies added by splitting or freezing.
    pub created: usize,
    /// Bodies removed (fully melted).
    pub removed: usize,
    /// Melted particles moved out from under their body ([`Bodies::drain`]): their
    /// neighbour lists must be rebuilt before the water moves.
    pub drained: usize,
}

/// What the bodies stage did in a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BodyReport {
    pub membership: Membership,
    /// Particle positions were changed (neighbour lists must be rebuilt).
    pub moved: bool,
    /// Contacts solved.
    pub contacts: usize,
}

/// The rigid bodies of a simulation and the stage that moves them.
#[derive(Clone, Debug)]
pub struct Bodies {
    pub params: BodyParams,
    state: BodiesState,
    planes: Vec<Plane>,
    /// Scratch: particles of body `b` are `members[start[b]..start[b + 1]]`.
    start: Vec<usize>,
    members: Vec<usize>,
}

fn cell_center(c: [i32; 3], d: f64) -> DVec3 {
    (DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) + 0.5) * d
}

/// Contact radius of solid particle `i` against the ground and the container at spacing
/// `d`, m: half a spacing, less the spacing times its melted fraction. A melting particle
/// carries its body's load in proportion to what is left of it: a body resting on its
/// melting layer sinks by that layer's melted fraction of a spacing (its particles into
/// the ground, `-d / 2` when melted through), and comes to rest on the next layer just as
/// the last one melts, where the one-spacing lattice would drop it a spacing onto its own
/// meltwater (and squeeze that out as jets). The meltwater leaves through the hand-over
/// ([`Bodies::drain`]). Between particles of two bodies the contact distance stays one
/// spacing: a shrinking particle would slip between the other body's particles (through
/// a lattice face it needs less than `d / sqrt 2`), and one sunk into another body would
/// conduct heat across an ever shorter distance (the ground's exchange through a face
/// does not depend on it). A body resting on another drops by its melted layer once that
/// has drained.
#[inline]
fn contact_radius(p: &Particles, i: usize, d: f64) -> f64 {
    let beta = if p.phase[i].melts() { p.beta[i] } else { 0.0 };
    (0.5 - beta) * d
}

fn cell_of(x: DVec3, d: f64) -> [i32; 3] {
    let c = (x / d - 0.5).round();
    [c.x as i32, c.y as i32, c.z as i32]
}

impl Bodies {
    /// Make the bodies of freshly voxelised particles: one per bonded (face-connected) set of solid
    /// particles of each object. Sets `p.body`.
    pub fn new(params: BodyParams, p: &mut Particles) -> Bodies {
        let d = params.spacing;
        let n = p.len();
        let mut local = vec![DVec3::ZERO; n];
        for i in 0..n {
            local[p.id[i] as usize] = cell_center(cell_of(p.position[i], d), d);
        }
        let solid: Vec<usize> = (0..n).filter(|&i| p.phase[i] != Phase::Water).collect();
        for &i in &solid {
            p.body[i] = -1;
        }
        let mut bodies = Bodies {
            planes: params.planes(),
            params,
            state: BodiesState {
                bodies: Vec::new(),
                local,
            },
            start: Vec::new(),
            members: Vec::new(),
        };
        let mut groups: Vec<u32> = solid
            .iter()
            .map(|&i| bodies.params.group_of(p.object[i]))
            .collect();
        groups.sort_unstable();
        groups.dedup();
        for group in groups {
            let set: Vec<usize> = solid
                .iter()
                .copied()
                .filter(|&i| bodies.params.group_of(p.object[i]) == group)
                .collect();
            let (labels, count) = bodies.components_of(p, &set);
            for k in 0..count {
                let part: Vec<usize> = set
                    .iter()
                    .zip(&labels)
                    .filter(|(_, l)| **l == k)
                    .map(|(i, _)| *i)
                    .collect();
                let b = bodies.state.bodies.len();
                for &i in &part {
                    p.body[i] = b as i32;
                }
                let fixed = part.iter().any(|&i| p.has(i, flags::FIXED));
                let obj = p.object[part[0]];
                let body = bodies.body_from_particles(p, &part, obj, fixed, DQuat::IDENTITY);
                bodies.state.bodies.push(body);
            }
        }
        bodies
    }

    /// A body of particles `part` (indices) at their current positions and velocities,
    /// with places already set and orientation `q`: its mass properties from the
    /// places, and the momentum of the particles.
    fn body_from_particles(
        &self,
        p: &Particles,
        part: &[usize],
        object: u32,
        fixed: bool,
        q: DQuat,
    ) -> Body {
        let d = self.params.spacing;
        let local = &self.state.local;
        let mp = mass::mass_properties(
            part.iter().map(|&i| (p.mass[i], local[p.id[i] as usize])),
            d,
        );
        let Some(mp) = mp else {
            return Body {
                object,
                fixed,
                particles: 0,
                mass: 0.0,
                com: DVec3::ZERO,
                orientation: q,
                velocity: DVec3::ZERO,
                angular_momentum: DVec3::ZERO,
                inertia: DMat3::IDENTITY,
                frame_com: DVec3::ZERO,
                radius: 0.0,
                sleeping: false,
                water_force: DVec3::ZERO,
                water_torque: DVec3::ZERO,
                slow_time: 0.0,
            };
        };
        let com = part
            .iter()
            .fold(DVec3::ZERO, |s, &i| s + p.mass[i] * p.position[i])
            / mp.mass;
        let mut momentum = DVec3::ZERO;
        let mut angular = DVec3::ZERO;
        if !fixed {
            for &i in part {
                momentum += p.mass[i] * p.velocity[i];
                angular += (p.position[i] - com).cross(p.mass[i] * p.velocity[i]);
            }
        }
        let radius = part
            .iter()
            .map(|&i| (local[p.id[i] as usize] - mp.center).length())
            .fold(0.0, f64::max);
        Body {
            object,
            fixed,
            particles: part.len() as u32,
            mass: mp.mass,
            com,
            orientation: q,
            velocity: momentum / mp.mass,
            angular_momentum: angular,
            inertia: mp.inertia,
            frame_com: mp.center,
            radius,
            sleeping: false,
            water_force: DVec3::ZERO,
            water_torque: DVec3::ZERO,
            slow_time: 0.0,
        }
    }

    /// The bodies.
    pub fn list(&self) -> &[Body] {
        &self.state.bodies
    }

    /// Number of dynamic (not fixed) bodies.
    pub fn dynamic_count(&self) -> usize {
        self.state.bodies.iter().filter(|b| !b.fixed).count()
    }

    /// The state to checkpoint.
    pub fn state(&self) -> &BodiesState {
        &self.state
    }

    /// Continue from a checkpointed state.
    pub fn set_state(&mut self, state: BodiesState) {
        self.state = state;
    }

    /// The place of particle `i` in its body's frame, m.
    pub fn local(&self, p: &Particles, i: usize) -> DVec3 {
        self.state.local[p.id[i] as usize]
    }

    /// The bond radius, m ([`connectivity::BOND_RADIUS`] spacings).
    pub fn bond_radius(&self) -> f64 {
        connectivity::BOND_RADIUS * self.params.spacing
    }

    /// The bond radius of a pair of which one particle froze from water, m
    /// ([`connectivity::FROZEN_BOND_RADIUS`] spacings).
    pub fn frozen_bond_radius(&self) -> f64 {
        connectivity::FROZEN_BOND_RADIUS * self.params.spacing
    }

    /// True when particle `i` holds its body fixed: a particle of a fixed object, or one
    /// that froze from water touching the ground or the container's walls or floor (ice
    /// freezes onto what it touches).
    fn anchored(&self, p: &Particles, i: usize) -> bool {
        if p.has(i, flags::FIXED) {
            return true;
        }
        if !p.has(i, flags::FROZEN) {
            return false;
        }
        let d = self.params.spacing;
        let x = p.position[i];
        self.params
            .ground
            .is_some_and(|g| crate::thermal::exchange::on_ground(x, d, g))
            || self
                .params
                .container
                .is_some_and(|(lo, hi)| crate::thermal::exchange::container_faces(x, d, lo, hi) > 0)
    }

    /// Components of the bonded particles `part` (indices).
    fn components_of(&self, p: &Particles, part: &[usize]) -> (Vec<u32>, u32) {
        let pts: Vec<DVec3> = part
            .iter()
            .map(|&i| self.state.local[p.id[i] as usize])
            .collect();
        let frozen: Vec<bool> = part.iter().map(|&i| p.has(i, flags::FROZEN)).collect();
        connectivity::components_mixed(&pts, &frozen, self.bond_radius(), self.frozen_bond_radius())
    }

    /// Set the motion of dynamic body `b` (waking it): centre-of-mass velocity `v` (m/s)
    /// and angular velocity `w` (rad/s); writes its particles' velocities.
    pub fn set_motion(&mut self, p: &mut Particles, b: usize, v: DVec3, w: DVec3) {
        let Some(body) = self.state.bodies.get_mut(b) else {
            return;
        };
        if body.fixed {
            return;
        }
        body.velocity = v;
        body.angular_momentum = body.world_inertia() * w;
        body.sleeping = false;
        body.slow_time = 0.0;
        let body = body.clone();
        for i in 0..p.len() {
            if p.body[i] == b as i32 {
                p.velocity[i] = body.velocity_at(p.position[i]);
            }
        }
    }

    /// The largest step that keeps every particle of a moving body within
    /// [`MAX_STEP_TRAVEL`] spacings, s (infinite when none moves).
    pub fn time_step_limit(&self) -> f64 {
        let speed = self
            .state
            .bodies
            .iter()
            .filter(|b| !b.fixed && !b.sleeping)
            .map(Body::max_point_speed)
            .fold(0.0, f64::max);
        if speed > 0.0 {
            MAX_STEP_TRAVEL * self.params.spacing / speed
        } else {
            f64::INFINITY
        }
    }

    /// Index the particles of every body (counting sort over `p.body`).
    fn index_members(&mut self, p: &Particles) {
        let nb = self.state.bodies.len();
        self.start.clear();
        self.start.resize(nb + 2, 0);
        for &b in &p.body {
            if b >= 0 && (b as usize) < nb {
                self.start[b as usize + 2] += 1;
            }
        }
        for b in 0..nb {
            self.start[b + 2] += self.start[b + 1];
        }
        self.members.clear();
        self.members.resize(self.start[nb + 1], 0);
        for (i, &b) in p.body.iter().enumerate() {
            if b >= 0 && (b as usize) < nb {
                let slot = &mut self.start[b as usize + 1];
                self.members[*slot] = i;
                *slot += 1;
            }
        }
        self.start.truncate(nb + 1);
    }

    /// Particles of body `b` (valid after `index_members`).
    fn of(&self, b: usize) -> &[usize] {
        &self.members[self.start[b]..self.start[b + 1]]
    }

    /// Recompute mass, centre of mass, inertia and radius of body `b` from its particles
    /// (`members` must be current), keeping its rigid motion: the centre's new velocity is
    /// the body's velocity there and `L = I_w w` with `w` unchanged.
    fn refresh_mass_properties(&mut self, p: &Particles, b: usize) {
        let d = self.params.spacing;
        let part = self.of(b).to_vec();
        let local = &self.state.local;
        let Some(mp) = mass::mass_properties(
            part.iter().map(|&i| (p.mass[i], local[p.id[i] as usize])),
            d,
        ) else {
            self.state.bodies[b].particles = 0;
            return;
        };
        let radius = part
            .iter()
            .map(|&i| (local[p.id[i] as usize] - mp.center).length())
            .fold(0.0, f64::max);
        let body = &mut self.state.bodies[b];
        let w = body.angular_velocity();
        let new_com = body.com + body.rotation() * (mp.center - body.frame_com);
        body.velocity += w.cross(new_com - body.com);
        body.com = new_com;
        body.frame_com = mp.center;
        body.mass = mp.mass;
        body.inertia = mp.inertia;
        body.radius = radius;
        body.particles = part.len() as u32;
        body.angular_momentum = body.world_inertia() * w;
        if body.fixed {
            body.velocity = DVec3::ZERO;
            body.angular_momentum = DVec3::ZERO;
        }
    }

    /// Handle phase changes: melted particles leave their bodies, frozen ones bond into
    /// the bodies they touch or start one ([`Bodies::freeze`]), and bodies that lost
    /// particles are split into their bonded pieces ([`connectivity`]). Cheap (one pass over the
    /// particles' phases) when nothing changed.
    pub fn update_membership(&mut self, p: &mut Particles, nl: &NeighborList) -> Membership {
        let mut report = Membership::default();
        let nb = self.state.bodies.len();
        let mut dirty: Vec<bool> = Vec::new();
        let mut frozen = Vec::new();
        let mut loaded = Vec::new();
        for i in 0..p.len() {
            let b = p.body[i];
            let solid = p.phase[i] != Phase::Water;
            if b >= 0 && !solid {
                if dirty.is_empty() {
                    dirty = vec![false; nb];
                }
                if self.carries_load(p, i) {
                    loaded.push((b as usize, i));
                }
                let body = &self.state.bodies[b as usize];
                // Melting hand-over: the water leaves with the body's velocity there.
                p.velocity[i] = if body.fixed || body.sleeping {
                    DVec3::ZERO
                } else {
                    body.velocity_at(p.position[i])
                };
                p.body[i] = -1;
                // The water's warm starts begin afresh; the fluid measures its overlap.
                p.warm_density[i] = 0.0;
                p.warm_divergence[i] = 0.0;
                p.flags[i] |= flags::JUST_MELTED;
                dirty[b as usize] = true;
                report.left += 1;
            } else if b < 0 && solid {
                p.warm_density[i] = 0.0;
                p.warm_divergence[i] = 0.0;
                frozen.push(i);
            }
        }
        if dirty.is_empty() && frozen.is_empty() {
            return report;
        }
        dirty.resize(nb, false);
        self.index_members(p);
        if !loaded.is_empty() {
            loaded.sort_unstable_by_key(|&(b, i)| (b, p.id[i]));
            report.drained = self.drain(p, nl, &loaded);
        }
        if !frozen.is_empty() {
            self.freeze(p, nl, &frozen, &mut dirty, &mut report);
            self.index_members(p);
        }
        // Split or refresh the bodies that changed.
        for (b, _) in dirty.iter().enumerate().filter(|(_, d)| **d) {
            let part = self.of(b).to_vec();
            let (labels, count) = self.components_of(p, &part);
            if count > 1 {
                let parent = self.state.bodies[b].clone();
                let w = parent.angular_velocity();
                for k in 1..count {
                    let nb = self.state.bodies.len() as i32;
                    for (&i, &l) in part.iter().zip(&labels) {
                        if l == k {
                            p.body[i] = nb;
                        }
                    }
                    self.state.bodies.push(parent.clone());
                    report.created += 1;
                }
                self.index_members(p);
                // Each piece keeps the velocity its particles had: v + w x (c_k - c).
                let first_new = self.state.bodies.len() - (count as usize - 1);
                let pieces: Vec<usize> = std::iter::once(b)
                    .chain(first_new..self.state.bodies.len())
                    .collect();
                for k in pieces {
                    // A piece of a fixed body stays fixed while it holds a particle of a
                    // fixed object or ice frozen onto the ground or the container.
                    let anchored = parent.fixed && self.of(k).iter().any(|&i| self.anchored(p, i));
                    let body = &mut self.state.bodies[k];
                    body.fixed = anchored;
                    body.velocity = parent.velocity;
                    body.angular_momentum = parent.world_inertia() * w;
                    body.inertia = parent.inertia;
                    self.refresh_mass_properties(p, k);
                }
            } else {
                self.refresh_mass_properties(p, b);
            }
        }
        // Remove bodies without particles, keeping the order of the others.
        let empty = self.state.bodies.iter().any(|b| b.particles == 0);
        if empty {
            let mut map = vec![-1i32; self.state.bodies.len()];
            let mut kept = Vec::with_capacity(self.state.bodies.len());
            for (b, body) in std::mem::take(&mut self.state.bodies)
                .into_iter()
                .enumerate()
            {
                if body.particles > 0 {
                    map[b] = kept.len() as i32;
                    kept.push(body);
                } else {
                    report.removed += 1;
                }
            }
            self.state.bodies = kept;
            for b in p.body.iter_mut() {
                if *b >= 0 {
                    *b = map[*b as usize];
                }
            }
        }
        report
    }

    /// Whether solid particle `i` of a body that can move rests, through what is left of
    /// it, on the ground or the container's floor: its centre within [`LOAD_REACH`]
    /// spacings of the plane, or below it as it sinks while melting ([`contact_radius`]).
    /// A body resting on another body drops by its melted layer instead, onto meltwater
    /// that stays where it melted (a known limit: `hot-plate` still squeezes it out).
    fn carries_load(&self, p: &Particles, i: usize) -> bool {
        let Ok(b) = usize::try_from(p.body[i]) else {
            return false;
        };
        if self.state.bodies[b].fixed {
            return false;
        }
        let d = self.params.spacing;
        let x = p.position[i];
        let reach = LOAD_REACH * d;
        self.planes
            .iter()
            .any(|pl| pl.normal.y > 0.5 && pl.gap(x, d).is_some_and(|g| g < reach - 0.5 * d))
    }

    /// Drain the meltwater of particles that melted under their body's load (`loaded`:
    /// body and particle, already out of the body, with ice of the body above them): each
    /// goes to the nearest place outside the body, the first lattice cell of the body's
    /// frame, in a breadth-first walk over the body's cells, the cells under it and the
    /// water around it, that is not below a plane, at most [`DRAIN_RISE`] spacings above
    /// where it melted, and at least [`SOLID_CLEARANCE`] from every solid and
    /// [`WATER_CLEARANCE`] from every water particle (one placed closer would raise its
    /// neighbours' densities at once, and the pressure solve fling them); failing that
    /// (the walk is bounded), the roomiest outside place it saw, at least
    /// [`FALLBACK_CLEARANCE`] from water; it keeps its place if there is none. The film of
    /// meltwater under real ice is microns thick and drains to the rim as it forms; at a
    /// spacing `d` a melted layer would be a film one spacing thick under the body, which
    /// the body's weight squeezes out as jets. Returns how many moved.
    fn drain(&self, p: &mut Particles, nl: &NeighborList, loaded: &[(usize, usize)]) -> usize {
        use std::collections::VecDeque;
        let d = self.params.spacing;
        let mut moved = 0;
        let mut taken: Vec<DVec3> = Vec::new();
        let mut k = 0;
        while k < loaded.len() {
            let b = loaded[k].0;
            let end = k + loaded[k..].iter().take_while(|(c, _)| *c == b).count();
            let body = &self.state.bodies[b];
            let rot = body.rotation();
            let world = |c: [i32; 3]| body.com + rot * (cell_center(c, d) - body.frame_com);
            // The axis of the body's frame nearest the world's up, and its sign.
            let up_body = rot.transpose() * DVec3::Y;
            let up_axis = (0..3)
                .max_by(|&a, &b| up_body[a].abs().total_cmp(&up_body[b].abs()))
                .unwrap_or(1);
            let up_step = if up_body[up_axis] >= 0.0 { 1 } else { -1 };
            let limit = 4 * self.of(b).len() + 1024;
            let mut cells: std::collections::HashSet<[i32; 3]> = self
                .of(b)
                .iter()
                .map(|&j| cell_of(self.state.local[p.id[j] as usize], d))
                .collect();
            let solid = cells.clone();
            for &(_, i) in &loaded[k..end] {
                cells.insert(cell_of(self.state.local[p.id[i] as usize], d));
            }
            let height = (2.0 * body.radius / d).ceil() as i32 + 2;
            // Whether ice of the body lies anywhere above cell `c`.
            let under = |c: [i32; 3]| {
                (1..=height).any(|h| {
                    let mut a = c;
                    a[up_axis] += h * up_step;
                    solid.contains(&a)
                })
            };
            for &(_, i) in &loaded[k..end] {
                let start = cell_of(self.state.local[p.id[i] as usize], d);
                // Only water under its body (ice left above it) is a film to drain.
                if !under(start) {
                    continue;
                }
                // The water leaves sideways, rising at most [`DRAIN_RISE`] spacings (over
                // a puddle): not up through its body, which would give it potential energy.
                let ceiling = world(start).y + DRAIN_RISE * d;
                let mut seen = std::collections::HashSet::from([start]);
                let mut queue = VecDeque::from([start]);
                let mut found = None;
                // The roomiest place the walk saw, should it find none with the clearance.
                let mut best: Option<(f64, DVec3)> = None;
                'walk: while let Some(c) = queue.pop_front() {
                    for (ax, s) in [(0, 1), (0, -1), (2, 1), (2, -1), (1, 1), (1, -1)] {
                        let mut n = c;
                        n[ax] += s;
                        if !seen.insert(n) {
                            continue;
                        }
                        let w = world(n);
                        if cells.contains(&n) {
                            if w.y <= ceiling {
                                queue.push_back(n);
                            }
                            continue;
                        }
                        if seen.len() > limit
                            || w.y > ceiling
                            || self
                                .planes
                                .iter()
                                .any(|pl| pl.gap(w, d).is_some_and(|g| g < -0.25 * d))
                        {
                            continue;
                        }
                        // A cell under the body (ice of it anywhere above: where its
                        // particles melted before, or a hole in it) is still under its
                        // load: walked through, not taken.
                        if under(n) {
                            queue.push_back(n);
                            continue;
                        }
                        // The nearest water and whether a solid is too close.
                        let mut water = f64::INFINITY;
                        let mut solid = false;
                        nl.grid().for_each_candidate(w, |j| {
                            let j = j as usize;
                            if j == i || j >= p.len() {
                                return;
                            }
                            let r2 = p.position[j].distance_squared(w);
                            if p.phase[j] == Phase::Water && p.body[j] < 0 {
                                water = water.min(r2);
                            } else {
                                solid |= r2 < (SOLID_CLEARANCE * d).powi(2);
                            }
                        });
                        if solid {
                            continue;
                        }
                        // Places taken by this call's earlier particles (the lists do not
                        // know them yet).
                        let near_taken = taken
                            .iter()
                            .any(|t| t.distance_squared(w) < (WATER_CLEARANCE * d).powi(2));
                        if !near_taken && water >= (WATER_CLEARANCE * d).powi(2) {
                            found = Some(w);
                            break 'walk;
                        }
                        if !near_taken
                            && water > best.map_or((FALLBACK_CLEARANCE * d).powi(2), |b| b.0)
                        {
                            best = Some((water, w));
                        }
                        // Taken by water: walked over (a puddle around the body).
                        queue.push_back(n);
                    }
                }
                if let Some(w) = found.or(best.map(|b| b.1)) {
                    taken.push(w);
                    p.position[i] = w;
                    p.velocity[i] = if body.sleeping {
                        DVec3::ZERO
                    } else {
                        body.velocity_at(w)
                    };
                    moved += 1;
                }
            }
            k = end;
        }
        moved
    }

    /// Remove the bodies `gone[b]` (their particles have already been removed from `p`)
    /// and renumber the others' particles, keeping the order of the bodies.
    pub fn retire(&mut self, p: &mut Particles, gone: &[bool]) {
        if !gone.iter().any(|&g| g) {
            return;
        }
        let mut map = vec![-1i32; self.state.bodies.len()];
        let mut kept = Vec::with_capacity(self.state.bodies.len());
        for (b, body) in std::mem::take(&mut self.state.bodies)
            .into_iter()
            .enumerate()
        {
            if !gone.get(b).copied().unwrap_or(false) {
                map[b] = kept.len() as i32;
                kept.push(body);
            }
        }
        self.state.bodies = kept;
        for b in p.body.iter_mut() {
            if *b >= 0 {
                *b = map[*b as usize];
            }
        }
    }

    /// Water that froze bonds into ice (issue 28): each frozen particle bonds to every
    /// solid particle and every other frozen particle within the frozen bond radius
    /// ([`connectivity::FROZEN_BOND_RADIUS`]), and each connected set of bodies and frozen
    /// particles becomes one body: the frozen particles join a body they touch where they
    /// are (no snapping to a lattice), bodies they bridge are merged, and those that touch
    /// nothing solid start a body of their own. A body is fixed if one of its parts was or
    /// a frozen particle touches the ground or the container ([`Bodies::anchored`]);
    /// otherwise linear and angular momentum are conserved: the new body's momentum
    /// and its angular momentum about the origin are the sums of its parts'.
    /// `members` must be current; afterwards it is not.
    fn freeze(
        &mut self,
        p: &mut Particles,
        nl: &NeighborList,
        frozen: &[usize],
        dirty: &mut Vec<bool>,
        report: &mut Membership,
    ) {
        let d = self.params.spacing;
        let rb2 = self.frozen_bond_radius().powi(2);
        let nb = self.state.bodies.len();
        for &i in frozen {
            p.flags[i] |= flags::FROZEN | flags::JUST_FROZEN;
        }
        // Union-find over the bodies (nodes 0..nb) and the frozen particles (nb + k).
        let slot: HashMap<usize, usize> = frozen.iter().enumerate().map(|(k, &i)| (i, k)).collect();
        let mut parent: Vec<usize> = (0..nb + frozen.len()).collect();
        fn find(parent: &mut [usize], mut a: usize) -> usize {
            while parent[a] != a {
                parent[a] = parent[parent[a]];
                a = parent[a];
            }
            a
        }
        for (k, &i) in frozen.iter().enumerate() {
            let x = p.position[i];
            for &j in nl.of(i) {
                let j = j as usize;
                if p.phase[j] == Phase::Water || x.distance_squared(p.position[j]) >= rb2 {
                    continue;
                }
                let node = match (p.body[j], slot.get(&j)) {
                    (b, _) if b >= 0 => b as usize,
                    (_, Some(&kj)) => nb + kj,
                    _ => continue,
                };
                let (a, b) = (find(&mut parent, nb + k), find(&mut parent, node));
                // The smaller node is the root: a set's root is its first body, if any.
                parent[a.max(b)] = a.min(b);
            }
        }
        // The sets that hold a frozen particle, by root, in the order of their first one.
        let mut sets: Vec<(usize, Vec<usize>, Vec<usize>)> = Vec::new();
        let mut set_of: HashMap<usize, usize> = HashMap::new();
        for (k, &i) in frozen.iter().enumerate() {
            let root = find(&mut parent, nb + k);
            let s = *set_of.entry(root).or_insert_with(|| {
                sets.push((root, Vec::new(), Vec::new()));
                sets.len() - 1
            });
            sets[s].2.push(i);
        }
        for b in 0..nb {
            let root = find(&mut parent, b);
            if let Some(&s) = set_of.get(&root) {
                sets[s].1.push(b);
            }
        }
        for (_, bodies, ice) in sets {
            report.joined += ice.len();
            let Some(&first) = bodies.first() else {
                // Frozen particles that touch no body: a body of their own, whose frame is
                // the world's (their places are where they are).
                for &i in &ice {
                    self.state.local[p.id[i] as usize] = p.position[i];
                }
                let b = self.state.bodies.len();
                for &i in &ice {
                    p.body[i] = b as i32;
                }
                let fixed = ice.iter().any(|&i| self.anchored(p, i));
                if fixed {
                    for &i in &ice {
                        p.velocity[i] = DVec3::ZERO;
                    }
                }
                let body =
                    self.body_from_particles(p, &ice, p.object[ice[0]], fixed, DQuat::IDENTITY);
                self.state.bodies.push(body);
                dirty.push(false);
                report.created += 1;
                continue;
            };
            // The merged body takes the frame of a fixed part, else of the first.
            let target = bodies
                .iter()
                .copied()
                .find(|&b| self.state.bodies[b].fixed)
                .unwrap_or(first);
            let fixed = bodies.iter().any(|&b| self.state.bodies[b].fixed)
                || ice.iter().any(|&i| self.anchored(p, i));
            // Momentum and angular momentum about the origin of the parts.
            let (mut momentum, mut spin) = (DVec3::ZERO, DVec3::ZERO);
            for &b in &bodies {
                let body = &self.state.bodies[b];
                if !body.fixed {
                    let pb = body.mass * body.velocity;
                    momentum += pb;
                    spin += body.angular_momentum + body.com.cross(pb);
                }
            }
            for &i in &ice {
                let pi = p.mass[i] * p.velocity[i];
                momentum += pi;
                spin += p.position[i].cross(pi);
            }
            // Every particle of the set in the target's frame.
            let (r_t, com_t, frame_t) = {
                let t = &self.state.bodies[target];
                (t.rotation(), t.com, t.frame_com)
            };
            let to_frame = |x: DVec3| r_t.transpose() * (x - com_t) + frame_t;
            let mut members: Vec<usize> = self.of(target).to_vec();
            for &b in bodies.iter().filter(|&&b| b != target) {
                let part = self.members[self.start[b]..self.start[b + 1]].to_vec();
                for i in part {
                    self.state.local[p.id[i] as usize] = to_frame(p.position[i]);
                    p.body[i] = target as i32;
                    members.push(i);
                }
                self.state.bodies[b].particles = 0;
                dirty[target] |= dirty[b];
                dirty[b] = false;
            }
            for &i in &ice {
                self.state.local[p.id[i] as usize] = to_frame(p.position[i]);
                p.body[i] = target as i32;
                members.push(i);
            }
            if fixed {
                for &i in &members {
                    p.velocity[i] = DVec3::ZERO;
                }
            }
            let local = &self.state.local;
            let Some(mp) = mass::mass_properties(
                members
                    .iter()
                    .map(|&i| (p.mass[i], local[p.id[i] as usize])),
                d,
            ) else {
                continue;
            };
            let radius = members
                .iter()
                .map(|&i| (local[p.id[i] as usize] - mp.center).length())
                .fold(0.0, f64::max);
            let body = &mut self.state.bodies[target];
            body.com = com_t + r_t * (mp.center - frame_t);
            body.frame_com = mp.center;
            body.mass = mp.mass;
            body.inertia = mp.inertia;
            body.radius = radius;
            body.particles = members.len() as u32;
            body.fixed = fixed;
            if fixed {
                body.velocity = DVec3::ZERO;
                body.angular_momentum = DVec3::ZERO;
            } else {
                body.velocity = momentum / mp.mass;
                body.angular_momentum = spin - body.com.cross(momentum);
                body.sleeping = false;
                body.slow_time = 0.0;
            }
        }
    }
    /// One step of the bodies stage, after the thermal stage: membership changes, forces
    /// (gravity and `external_forces`), contacts, motion. `external_forces` (N, one per
    /// particle, e.g. the water's pressure and viscous forces on the solid particles,
    /// Akinci et al. 2012) are summed into each body's force and torque; forces on
    /// particles of no body are ignored. `nl` must hold the neighbours (within at least 1.5
    /// d) of the particles' current positions. Afterwards the solid particles' `position`
    /// and `velocity` hold the rigid motion. Fails on a non-finite body state.
    pub fn step(
        &mut self,
        p: &mut Particles,
        nl: &NeighborList,
        dt: f64,
        external_forces: Option<&[DVec3]>,
    ) -> Result<BodyReport, String> {
        self.step_with(p, nl, dt, external_forces.map(WaterLoad::PerParticle), &[])
    }

    /// The bodies as the water's pressure solves see them ([`crate::fluid::Fluid::step_coupled`]),
    /// indexed as [`Particles::body`], into `out`: an awake body that can move, with the
    /// motion it would have at the end of a step of `dt` from gravity and the water's
    /// other forces of the previous step; a fixed or sleeping one does not move in the
    /// solves. Call it after the step's membership changes.
    pub fn coupled(&self, dt: f64, out: &mut Vec<CoupledBody>) {
        out.clear();
        let g = self.params.gravity;
        out.extend(self.state.bodies.iter().map(|body| {
            if body.fixed || body.sleeping {
                return CoupledBody::default();
            }
            let inv_i = body.world_inverse_inertia();
            let w = body.angular_velocity();
            CoupledBody {
                inv_mass: 1.0 / body.mass,
                inv_inertia: inv_i,
                com: body.com,
                placed: (body.velocity, w),
                predicted: (
                    body.velocity + (g + body.water_force / body.mass) * dt,
                    inv_i * (body.angular_momentum + body.water_torque * dt),
                ),
                impulse: (DVec3::ZERO, DVec3::ZERO),
            }
        }));
    }

    /// Each body's sum of the per-particle `forces` (N) and of their torques about its
    /// centre of mass (N m), as [`Bodies::step`] forms them: particle by particle in index
    /// order, from the particles' current positions; forces on particles of no body are
    /// ignored. Call it after the step's membership changes (the body indices and centres
    /// of mass are those the sums are for).
    pub fn water_sums(&self, p: &Particles, forces: &[DVec3]) -> (Vec<DVec3>, Vec<DVec3>) {
        let nb = self.state.bodies.len();
        let mut force = vec![DVec3::ZERO; nb];
        let mut torque = vec![DVec3::ZERO; nb];
        for (i, fi) in forces.iter().enumerate().take(p.len()) {
            let b = p.body[i];
            if b >= 0 {
                let b = b as usize;
                force[b] += *fi;
                torque[b] += (p.position[i] - self.state.bodies[b].com).cross(*fi);
            }
        }
        (force, torque)
    }

    /// The particles of moving bodies that may touch a plane (the ground, a container
    /// wall) in the next bodies step: of a phase that melts (whose contact radius shrinks
    /// with its melted fraction, `contact_radius`) and within the contact margin plus half
    /// a spacing of a plane at the full radius (a step moves no body particle more than
    /// 0.4 spacings, [`Bodies::time_step_limit`]), in increasing index. Their melted
    /// fractions are all the plane contacts read of `p.beta`.
    pub fn plane_candidates(&self, p: &Particles) -> Vec<usize> {
        let d = self.params.spacing;
        let reach = (contacts::CONTACT_MARGIN + 0.5) * d;
        let bodies = &self.state.bodies;
        (0..p.len())
            .filter(|&i| {
                usize::try_from(p.body[i])
                    .ok()
                    .and_then(|b| bodies.get(b))
                    .is_some_and(|b| !b.fixed)
                    && p.phase[i].melts()
                    && self
                        .planes
                        .iter()
                        .any(|pl| pl.gap(p.position[i], d).is_some_and(|g| g < reach))
            })
            .collect()
    }

    /// Distance within which a water particle takes part in a body particle's contacts,
    /// m: [`WATER_CONTACT`] spacings plus the contact margin.
    pub fn water_reach(&self) -> f64 {
        (WATER_CONTACT + contacts::CONTACT_MARGIN) * self.params.spacing
    }

    /// [`Bodies::step`] with the water's load given either per particle or as each body's
    /// force and torque sums ([`WaterLoad::PerBody`], e.g. summed on the GPU); the two give
    /// the same motion for the same sums. Per-body sums are for the bodies after the
    /// step's membership changes: with a membership change in the step, they must be given
    /// per particle. Fails on a non-finite body state, or on per-body sums of another
    /// count than the bodies.
    pub fn step_with(
        &mut self,
        p: &mut Particles,
        nl: &NeighborList,
        dt: f64,
        load: Option<WaterLoad<'_>>,
        coupled: &[CoupledBody],
    ) -> Result<BodyReport, String> {
        self.step_near(p, nl, dt, load, coupled, Near::List(nl))
    }

    /// [`Bodies::step_with`] with the contacts found from `near`: with
    /// [`Near::WaterPairs`] (the GPU backend, whose water positions stay on the device)
    /// the same contacts as from a complete neighbour list. `nl` serves the membership
    /// changes alone (none when the step's phase changes were handed over before).
    pub fn step_near(
        &mut self,
        p: &mut Particles,
        nl: &NeighborList,
        dt: f64,
        load: Option<WaterLoad<'_>>,
        coupled: &[CoupledBody],
        near: Near<'_>,
    ) -> Result<BodyReport, String> {
        let membership = self.update_membership(p, nl);
        let mut report = BodyReport {
            membership,
            moved: membership.joined > 0,
            contacts: 0,
        };
        let nb = self.state.bodies.len();
        if nb == 0 || dt <= 0.0 {
            return Ok(report);
        }
        self.index_members(p);
        let d = self.params.spacing;

        // Forces and torques about the centres of mass.
        let (mut force, mut torque) = match load {
            Some(WaterLoad::PerParticle(f)) => self.water_sums(p, f),
            Some(WaterLoad::PerBody { force, torque }) => {
                if force.len() != nb || torque.len() != nb {
                    return Err(format!(
                        "the water's load was given for {} and {} bodies, not the {nb} bodies \
                         after this step's membership changes",
                        force.len(),
                        torque.len()
                    ));
                }
                (force.to_vec(), torque.to_vec())
            }
            None => (vec![DVec3::ZERO; nb], vec![DVec3::ZERO; nb]),
        };
        let external_forces = load.is_some();
        // Under-relaxation of the water's force (Kuettler & Wall 2008): the water's
        // pressure answers the body's velocity of the previous step, which for a body
        // lighter than the water it moves would flip the body's velocity every step.
        for (b, body) in self.state.bodies.iter_mut().enumerate() {
            if external_forces && !body.fixed {
                force[b] =
                    WATER_RELAXATION * force[b] + (1.0 - WATER_RELAXATION) * body.water_force;
                torque[b] =
                    WATER_RELAXATION * torque[b] + (1.0 - WATER_RELAXATION) * body.water_torque;
            }
            body.water_force = force[b];
            body.water_torque = torque[b];
        }
        let g = self.params.gravity;
        let mut solver = Vec::with_capacity(nb);
        let mut disturbance = vec![0.0; nb];
        let mut momentum = vec![DVec3::ZERO; nb];
        for (b, body) in self.state.bodies.iter().enumerate() {
            if body.fixed {
                solver.push(SolverBody::STATIC);
                continue;
            }
            let inv_i = body.world_inverse_inertia();
            let mut dv = (g + force[b] / body.mass) * dt;
            let mut dl = torque[b] * dt;
            // The water's pressure impulse of the coupled solves (`Fluid::step_coupled`).
            if let Some(c) = coupled.get(b).filter(|c| c.moves()) {
                dv += c.impulse.0 / body.mass;
                dl += c.impulse.1;
            }
            let (v0, l0) = if body.sleeping {
                (DVec3::ZERO, DVec3::ZERO)
            } else {
                (body.velocity, body.angular_momentum)
            };
            momentum[b] = l0 + dl;
            disturbance[b] = dv.length() + (inv_i * dl).length() * body.radius;
            solver.push(SolverBody {
                inv_mass: 1.0 / body.mass,
                inv_inertia: inv_i,
                v: v0 + dv,
                w: inv_i * (l0 + dl),
            });
        }

        // Contacts.
        let detected = self.detect(p, near);
        let mut list = contacts::reduce(detected.clone());
        report.contacts = list.len();
        let mut touched = vec![false; nb];
        for c in &list {
            touched[c.a] = true;
            if let Some(b) = c.b {
                touched[b] = true;
            }
        }
        if !list.is_empty() {
            let centers: Vec<DVec3> = self.state.bodies.iter().map(|b| b.com).collect();
            contacts::solve(
                &mut solver,
                &centers,
                &mut list,
                dt,
                self.params.iterations,
                2.0 * g.length() * dt,
                contacts::TOUCH_SLOP * d,
            );
        }

        // New velocities; sleeping bodies stay asleep when the contacts hold them.
        let mut moving = vec![false; nb];
        let mut rewrite = vec![false; nb];
        for (b, body) in self.state.bodies.iter_mut().enumerate() {
            if body.fixed {
                continue;
            }
            let s = &solver[b];
            let l = if touched[b] {
                body.world_inertia() * s.w
            } else {
                momentum[b]
            };
            if !(s.v.is_finite() && l.is_finite()) {
                return Err(format!(
                    "body {b} (of object #{}) has a non-finite velocity or angular momentum",
                    body.object + 1
                ));
            }
            if body.sleeping {
                let speed = s.v.length() + s.w.length() * body.radius;
                if speed <= WAKE_FRACTION * disturbance[b] {
                    continue;
                }
                body.sleeping = false;
                body.slow_time = 0.0;
                // Awake, the body is coupled to the water's pressure solves, whose share
                // of the water's force it then takes as an impulse: the relaxed force it
                // carries over must not count that share a second time.
                body.water_force = DVec3::ZERO;
                body.water_torque = DVec3::ZERO;
            }
            body.velocity = s.v;
            body.angular_momentum = l;
            moving[b] = true;
        }

        // Integrate the awake bodies.
        for (b, body) in self.state.bodies.iter_mut().enumerate() {
            if !moving[b] {
                continue;
            }
            body.com += body.velocity * dt;
            // Explicit midpoint rule on the rotation group (e.g. Buss 2000, "Accurate and
            // efficient simulation of rigid-body rotations", J. Comput. Phys. 164, §2):
            // w at q_half = exp(w0 dt/2) q, then q' = exp(w_half dt) q; L is unchanged.
            let w0 = body.angular_velocity();
            let q0 = body.orientation;
            body.orientation = (DQuat::from_scaled_axis(w0 * (0.5 * dt)) * q0).normalize();
            let w_half = body.angular_velocity();
            body.orientation = (DQuat::from_scaled_axis(w_half * dt) * q0).normalize();
            rewrite[b] = true;
            let speed = body.max_point_speed();
            if speed < SLEEP_SPEED * d {
                body.slow_time += dt;
                if body.slow_time >= SLEEP_TIME {
                    body.sleeping = true;
                    body.velocity = DVec3::ZERO;
                    body.angular_momentum = DVec3::ZERO;
                }
            } else {
                body.slow_time = 0.0;
            }
        }
        if !rewrite.iter().any(|&r| r) {
            return Ok(report);
        }
        for (b, &r) in rewrite.iter().enumerate() {
            if r {
                self.place(p, b);
            }
        }
        self.correct_positions(p, &detected, &rewrite);
        report.moved = true;
        Ok(report)
    }

    /// Write the positions and velocities of body `b`'s particles from its state.
    fn place(&self, p: &mut Particles, b: usize) {
        let body = &self.state.bodies[b];
        let r = body.rotation();
        let w = body.angular_velocity();
        for &i in self.of(b) {
            let off = r * (self.state.local[p.id[i] as usize] - body.frame_com);
            p.position[i] = body.com + off;
            p.velocity[i] = body.velocity + w.cross(off);
        }
    }

    /// Translate moved bodies out of any penetration left after the velocity solve: first
    /// apart from each other (by inverse mass, along the deepest pair's direction, a few
    /// passes over every detected particle pair), then out of the planes, which have the
    /// last word. Positions only; velocities are those of the solve.
    fn correct_positions(&mut self, p: &mut Particles, pairs: &[Contact], moved: &[bool]) {
        let d = self.params.spacing;
        let nb = self.state.bodies.len();
        let slop = contacts::TOUCH_SLOP * d;
        for _ in 0..POSITION_PASSES {
            let mut shift = vec![DVec3::ZERO; nb];
            let mut any = false;
            let mut k = 0;
            while k < pairs.len() {
                let g = pairs[k].group;
                let end = k + pairs[k..].iter().take_while(|c| c.group == g).count();
                let c0 = pairs[k];
                if let Some(b) = c0.b {
                    let a = c0.a;
                    let wa = if moved[a] {
                        1.0 / self.state.bodies[a].mass
                    } else {
                        0.0
                    };
                    let wb = if moved[b] {
                        1.0 / self.state.bodies[b].mass
                    } else {
                        0.0
                    };
                    let mut depth: f64 = 0.0;
                    let mut normal = DVec3::ZERO;
                    for c in &pairs[k..end] {
                        if let Some(pb) = c.particle_b {
                            let dx = p.position[c.particle_a] - p.position[pb];
                            let pen = d - dx.length();
                            if pen > depth {
                                depth = pen;
                                normal = dx.normalize_or(c.normal);
                            }
                        }
                    }
                    if depth > slop && wa + wb > 0.0 {
                        shift[a] += normal * (depth * wa / (wa + wb));
                        shift[b] -= normal * (depth * wb / (wa + wb));
                        any = true;
                    }
                }
                k = end;
            }
            if !any {
                break;
            }
            for b in 0..nb {
                if moved[b] && shift[b] != DVec3::ZERO {
                    self.state.bodies[b].com += shift[b];
                    for &i in &self.members[self.start[b]..self.start[b + 1]] {
                        p.position[i] += shift[b];
                    }
                }
            }
        }
        // Planes: the deepest particle of each moved body along each plane's normal.
        for (b, _) in moved.iter().enumerate().filter(|(_, m)| **m) {
            let mut push = DVec3::ZERO;
            for plane in &self.planes {
                let mut depth: f64 = 0.0;
                for &i in self.of(b) {
                    if let Some(gap) = plane.gap(p.position[i], 2.0 * contact_radius(p, i, d)) {
                        depth = depth.max(-gap);
                    }
                }
                if depth > 0.0 {
                    // Opposite walls: take the larger push on each axis.
                    let s = plane.normal * depth;
                    for ax in 0..3 {
                        if s[ax].abs() > push[ax].abs() {
                            push[ax] = s[ax];
                        }
                    }
                }
            }
            if push != DVec3::ZERO {
                self.state.bodies[b].com += push;
                for &i in &self.members[self.start[b]..self.start[b + 1]] {
                    p.position[i] += push;
                }
            }
        }
    }

    /// Contacts of the particles of dynamic bodies with the planes and with particles of
    /// other bodies, within [`contacts::CONTACT_MARGIN`] spacings, sorted by group.
    fn detect(&self, p: &Particles, near: Near<'_>) -> Vec<Contact> {
        let d = self.params.spacing;
        let margin = contacts::CONTACT_MARGIN * d;
        let bodies = &self.state.bodies;
        let nb = bodies.len();
        let mut out = Vec::new();
        for (b, body) in bodies.iter().enumerate() {
            if body.fixed {
                continue;
            }
            let mu = self.params.friction_of(body.object);
            let e = self.params.restitution_of(body.object);
            for (k, plane) in self.planes.iter().enumerate() {
                for &i in self.of(b) {
                    let x = p.position[i];
                    let r = contact_radius(p, i, d);
                    if let Some(gap) = plane.gap(x, 2.0 * r)
                        && gap < margin
                    {
                        out.push(Contact::new(
                            b,
                            None,
                            i,
                            None,
                            x - plane.normal * r,
                            plane.normal,
                            gap,
                            mu,
                            e,
                            (b, nb + k),
                        ));
                    }
                }
            }
            // Water held between a body and something else must not be crushed: a water
            // particle closer than `WATER_CONTACT` d to a body particle is, for that body,
            // a frictionless obstacle (the pressure solve moves it away meanwhile). A
            // sleeping body is not coupled to the pressure solves, and the contacts solved
            // after the water can push a body onto water. At the water's normal distance
            // from a solid (one spacing) this never acts, so buoyancy and drag come from
            // the water alone.
            let key = (b, nb + self.planes.len());
            let mut water_contact = |i: usize, xj: DVec3| {
                let r = p.position[i] - xj;
                let rl = r.length();
                let gap = rl - WATER_CONTACT * d;
                if gap < margin && rl > 1e-9 * d {
                    let n = r / rl;
                    out.push(Contact::new(
                        b,
                        None,
                        i,
                        None,
                        xj + n * (0.5 * WATER_CONTACT * d),
                        n,
                        gap,
                        0.0,
                        0.0,
                        key,
                    ));
                }
            };
            match near {
                Near::List(nl) => {
                    for &i in self.of(b) {
                        for &j in nl.of(i) {
                            let j = j as usize;
                            if p.phase[j] == crate::materials::Phase::Water {
                                water_contact(i, p.position[j]);
                            }
                        }
                    }
                }
                Near::WaterPairs(pairs) => {
                    for &i in self.of(b) {
                        let from = pairs.partition_point(|q| q.0 < i);
                        for q in pairs[from..].iter().take_while(|q| q.0 == i) {
                            water_contact(i, q.2);
                        }
                    }
                }
            }
        }
        if nb > 1 {
            let reach2 = (d + margin).powi(2);
            // With the water's pairs alone, the body particles' own list, from their
            // positions (indices into `solids`).
            let (solids, own) = match near {
                Near::List(_) => (Vec::new(), None),
                Near::WaterPairs(_) => {
                    let solids: Vec<usize> = (0..p.len()).filter(|&i| p.body[i] >= 0).collect();
                    let x: Vec<DVec3> = solids.iter().map(|&i| p.position[i]).collect();
                    let list = NeighborList::build(&x, d + margin);
                    (solids, Some(list))
                }
            };
            let mut rows: Vec<u32> = Vec::new();
            for i in 0..p.len() {
                let bi = p.body[i];
                if bi < 0 {
                    continue;
                }
                let row: &[u32] = match (near, &own) {
                    (Near::List(nl), _) => nl.of(i),
                    (Near::WaterPairs(_), Some(list)) => {
                        let k = solids.partition_point(|&s| s < i);
                        rows.clear();
                        rows.extend(list.of(k).iter().map(|&m| solids[m as usize] as u32));
                        // In increasing index, as the rows of a list built on the CPU are
                        // not promised to be: the contacts' order is the same each run.
                        rows.sort_unstable();
                        &rows
                    }
                    (Near::WaterPairs(_), None) => &[],
                };
                for &j in row {
                    let j = j as usize;
                    let bj = p.body[j];
                    if j <= i || bj < 0 || bj == bi {
                        continue;
                    }
                    let (bi, bj) = (bi as usize, bj as usize);
                    if bodies[bi].fixed && bodies[bj].fixed {
                        continue;
                    }
                    let r2 = p.position[i].distance_squared(p.position[j]);
                    if r2 >= reach2 {
                        continue;
                    }
                    // Body `a` is the one of lower index; the normal points from b to a.
                    let (a, b, pa, pb) = if bi < bj {
                        (bi, bj, i, j)
                    } else {
                        (bj, bi, j, i)
                    };
                    let (a, b, pa, pb) = if bodies[a].fixed {
                        (b, a, pb, pa)
                    } else {
                        (a, b, pa, pb)
                    };
                    let dx = p.position[pa] - p.position[pb];
                    let dist = r2.sqrt();
                    let normal = if dist > 0.0 { dx / dist } else { DVec3::Y };
                    let mu = (self.params.friction_of(bodies[a].object)
                        * self.params.friction_of(bodies[b].object))
                    .sqrt();
                    let e = self
                        .params
                        .restitution_of(bodies[a].object)
                        .max(self.params.restitution_of(bodies[b].object));
                    out.push(Contact::new(
                        a,
                        Some(b),
                        pa,
                        Some(pb),
                        0.5 * (p.position[pa] + p.position[pb]),
                        normal,
                        dist - d,
                        mu,
                        e,
                        (a.min(b), a.max(b)),
                    ));
                }
            }
        }
        out.sort_by_key(|c| c.group);
        out
    }
}

//! Contacts of rigid bodies: particle-based detection against planes (the ground, the
//! container's floor and walls) and between bodies, contact-manifold reduction, and a
//! sequential-impulse solver with Coulomb friction and restitution.
//!
//! Every body particle is a sphere of diameter `d`. A contact is a particle against a plane
//! (gap `n . x - offset - d/2`) or a particle pair of two bodies (gap `|x_a - x_b| - d`).
//! Contacts closer than a margin are kept as *speculative* contacts (Catto 2013,
//! "Continuous collision", GDC: the normal velocity may not exceed `gap / dt`, so bodies
//! close the gap this step but do not pass it). The many particle contacts of one pair of
//! bodies (or of a body and a plane) are reduced to the deepest one and the extremes of the
//! contact patch in eight tangent directions, which support a rigid body exactly as the
//! whole patch does and let the solver converge in a few iterations.
//!
//! The solver is the accumulated-impulse projected Gauss-Seidel of Catto 2005 ("Iterative
//! Dynamics with Temporal Coherence", GDC; Box2D): per contact the normal impulse
//! `dl = m_n (v_target - v_n)`, `m_n = 1 / (1/m_a + 1/m_b + n.((I_a^-1 (r_a x n)) x r_a) +
//! n.((I_b^-1 (r_b x n)) x r_b))`, clamped so that the accumulated impulse stays >= 0, and
//! a friction impulse in the tangent plane clamped to the Coulomb cone `|l_t| <= mu l_n`.

use glam::{DMat3, DVec3};

/// Contacts closer than this many spacings are kept (speculative margin). Bodies move at
/// most [`super::MAX_STEP_TRAVEL`] spacings per step, so no contact is missed.
pub const CONTACT_MARGIN: f64 = 0.5;
/// Largest number of contacts kept per pair of bodies or body and plane.
pub const MAX_MANIFOLD: usize = 9;
/// Gaps below this many spacings count as touching (restitution applies).
pub const TOUCH_SLOP: f64 = 0.01;

/// The velocity state of one body in the solver.
#[derive(Clone, Copy, Debug)]
pub struct SolverBody {
    /// `1/m`, 1/kg; 0 for a static body.
    pub inv_mass: f64,
    /// World-frame inverse inertia tensor, 1/(kg m^2); zero for a static body.
    pub inv_inertia: DMat3,
    /// Linear velocity, m/s.
    pub v: DVec3,
    /// Angular velocity, rad/s.
    pub w: DVec3,
}

impl SolverBody {
    /// A body that never moves.
    pub const STATIC: SolverBody = SolverBody {
        inv_mass: 0.0,
        inv_inertia: DMat3::ZERO,
        v: DVec3::ZERO,
        w: DVec3::ZERO,
    };
}

/// A half-space boundary `n . x >= offset`, active for particles inside `region`.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    /// Unit normal, pointing into the free side.
    pub normal: DVec3,
    /// `n . x` of the plane, m.
    pub offset: f64,
    /// Only particles whose centre lies in this box (min, max), m, see the plane.
    pub region: Option<(DVec3, DVec3)>,
}

impl Plane {
    /// Gap between a particle (sphere of diameter `d` at `x`) and the plane, m, or `None`
    /// when the particle is outside the plane's region.
    pub fn gap(&self, x: DVec3, d: f64) -> Option<f64> {
        if let Some((lo, hi)) = self.region
            && (x.cmplt(lo).any() || x.cmpgt(hi).any())
        {
            return None;
        }
        Some(self.normal.dot(x) - self.offset - 0.5 * d)
    }
}

/// One contact point between body `a` and body `b` (or a static plane).
#[derive(Clone, Copy, Debug)]
pub struct Contact {
    /// Body pushed along `normal`.
    pub a: usize,
    /// The other body; `None` for a plane.
    pub b: Option<usize>,
    /// Particle of `a` in contact.
    pub particle_a: usize,
    /// Particle of `b` in contact (`None` for a plane).
    pub particle_b: Option<usize>,
    /// Contact point, m.
    pub point: DVec3,
    /// Unit normal from `b` to `a`.
    pub normal: DVec3,
    /// Gap, m; negative when penetrating.
    pub gap: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// Coefficient of restitution.
    pub restitution: f64,
    /// Key of the pair or plane this contact belongs to (for manifold reduction).
    pub group: (usize, usize),
    /// Between particles: their contact distance, m, and whether it is measured along the
    /// vertical (a melting particle on the top face of another body, which it sinks into).
    pub reach: f64,
    pub vertical: bool,
    ra: DVec3,
    rb: DVec3,
    normal_mass: f64,
    target: f64,
    lambda_n: f64,
    lambda_t: DVec3,
}

impl Contact {
    /// A contact before solving.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        a: usize,
        b: Option<usize>,
        particle_a: usize,
        particle_b: Option<usize>,
        point: DVec3,
        normal: DVec3,
        gap: f64,
        friction: f64,
        restitution: f64,
        group: (usize, usize),
    ) -> Contact {
        Contact {
            a,
            b,
            particle_a,
            particle_b,
            point,
            normal,
            gap,
            friction,
            restitution,
            group,
            reach: 0.0,
            vertical: false,
            ra: DVec3::ZERO,
            rb: DVec3::ZERO,
            normal_mass: 0.0,
            target: 0.0,
            lambda_n: 0.0,
            lambda_t: DVec3::ZERO,
        }
    }

    /// Accumulated normal impulse after solving, N s.
    pub fn normal_impulse(&self) -> f64 {
        self.lambda_n
    }
}

/// Keep at most [`MAX_MANIFOLD`] contacts of each group: the deepest and the extremes of
/// the group's contact points in eight directions of the plane normal to the group's mean
/// normal. `contacts` must be sorted by group; the order within a group is kept.
pub fn reduce(contacts: Vec<Contact>) -> Vec<Contact> {
    let mut out = Vec::with_capacity(contacts.len().min(64));
    let mut start = 0;
    while start < contacts.len() {
        let g = contacts[start].group;
        let end = start
            + contacts[start..]
                .iter()
                .take_while(|c| c.group == g)
                .count();
        let group = &contacts[start..end];
        if group.len() <= MAX_MANIFOLD {
            out.extend_from_slice(group);
        } else {
            let n = group
                .iter()
                .fold(DVec3::ZERO, |s, c| s + c.normal)
                .normalize_or(group[0].normal);
            let (t1, t2) = n.any_orthonormal_pair();
            let s = std::f64::consts::FRAC_1_SQRT_2;
            let dirs = [
                t1,
                -t1,
                t2,
                -t2,
                (t1 + t2) * s,
                -(t1 + t2) * s,
                (t1 - t2) * s,
                -(t1 - t2) * s,
            ];
            let mut keep = [usize::MAX; MAX_MANIFOLD];
            keep[0] = argmin(group, |c| c.gap);
            for (k, u) in dirs.iter().enumerate() {
                keep[k + 1] = argmin(group, |c| -u.dot(c.point));
            }
            let mut keep = keep.to_vec();
            keep.sort_unstable();
            keep.dedup();
            out.extend(keep.into_iter().map(|k| group[k]));
        }
        start = end;
    }
    out
}

/// Index of the first element minimising `f`.
fn argmin(group: &[Contact], f: impl Fn(&Contact) -> f64) -> usize {
    let mut best = 0;
    let mut value = f64::INFINITY;
    for (k, c) in group.iter().enumerate() {
        let v = f(c);
        if v < value {
            value = v;
            best = k;
        }
    }
    best
}

/// Velocity of body `b` at offset `r` from its centre of mass, m/s.
fn point_velocity(b: &SolverBody, r: DVec3) -> DVec3 {
    b.v + b.w.cross(r)
}

/// `1 / k` with `k` the inverse effective mass of the pair along `u`, kg.
fn effective_mass(a: &SolverBody, ra: DVec3, b: Option<&SolverBody>, rb: DVec3, u: DVec3) -> f64 {
    let mut k = a.inv_mass + u.dot((a.inv_inertia * ra.cross(u)).cross(ra));
    if let Some(b) = b {
        k += b.inv_mass + u.dot((b.inv_inertia * rb.cross(u)).cross(rb));
    }
    if k > 0.0 { 1.0 / k } else { 0.0 }
}

fn apply(bodies: &mut [SolverBody], c: &Contact, impulse: DVec3) {
    let a = &mut bodies[c.a];
    a.v += impulse * a.inv_mass;
    a.w += a.inv_inertia * c.ra.cross(impulse);
    if let Some(b) = c.b {
        let b = &mut bodies[b];
        b.v -= impulse * b.inv_mass;
        b.w -= b.inv_inertia * c.rb.cross(impulse);
    }
}

fn relative_velocity(bodies: &[SolverBody], c: &Contact) -> DVec3 {
    let va = point_velocity(&bodies[c.a], c.ra);
    match c.b {
        Some(b) => va - point_velocity(&bodies[b], c.rb),
        None => va,
    }
}

/// Solve the contacts for `iterations` sweeps. `centers` are the bodies' centres of mass
/// (m); `dt` the step (s); normal approach speeds above `bounce_speed` (m/s) rebound with
/// the contact's restitution; `slop` (m) is the gap below which a contact is touching.
pub fn solve(
    bodies: &mut [SolverBody],
    centers: &[DVec3],
    contacts: &mut [Contact],
    dt: f64,
    iterations: usize,
    bounce_speed: f64,
    slop: f64,
) {
    for c in contacts.iter_mut() {
        c.ra = c.point - centers[c.a];
        c.rb = c.b.map_or(DVec3::ZERO, |b| c.point - centers[b]);
        let a = &bodies[c.a];
        let b = c.b.map(|b| &bodies[b]);
        c.normal_mass = effective_mass(a, c.ra, b, c.rb, c.normal);
        let vn = relative_velocity(bodies, c).dot(c.normal);
        c.target = if c.gap > slop {
            // Speculative: may approach by the gap within this step, no further.
            -c.gap / dt
        } else if vn < -bounce_speed {
            // Newton's law of restitution, v_n+ = -e v_n- (e.g. Catto 2005).
            -c.restitution * vn
        } else {
            0.0
        };
    }
    for _ in 0..iterations {
        for slot in contacts.iter_mut() {
            let mut c = *slot;
            // Friction first, so that the normal constraint has the last word.
            let dv = relative_velocity(bodies, &c);
            let vt = dv - dv.dot(c.normal) * c.normal;
            let speed = vt.length();
            if speed > 0.0 && c.lambda_n > 0.0 {
                let t = vt / speed;
                let mt = effective_mass(&bodies[c.a], c.ra, c.b.map(|b| &bodies[b]), c.rb, t);
                let mut acc = c.lambda_t - t * (speed * mt);
                let limit = c.friction * c.lambda_n;
                let len = acc.length();
                if len > limit {
                    acc *= limit / len;
                }
                let delta = acc - c.lambda_t;
                c.lambda_t = acc;
                apply(bodies, &c, delta);
            }
            let vn = relative_velocity(bodies, &c).dot(c.normal);
            let acc = (c.lambda_n + c.normal_mass * (c.target - vn)).max(0.0);
            let delta = acc - c.lambda_n;
            c.lambda_n = acc;
            apply(bodies, &c, c.normal * delta);
            *slot = c;
        }
    }
}

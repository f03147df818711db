// Declarations shared by thaw's compute shaders: prepended to every stage's source by
// `gpu/fluid.rs`, which also writes `Params` (its layout is `fluid::Params`, field by
// field). Positions are relative to the scene's centre, a multiple of the particle
// spacing `d`, so the lattice of the wall particles, `(k + 1/2) d`, is the same there.
// Units SI throughout (m, s, kg).

struct Params {
    gravity: vec4<f32>,    // m/s^2
    cont_min: vec4<f32>,   // container, relative position, m
    cont_max: vec4<f32>,
    dom_min: vec4<f32>,    // simulation domain, relative position, m
    dom_max: vec4<f32>,
    n: u32,                // particles (water and solids)
    table_mask: u32,       // hash-table buckets minus one (a power of two minus one)
    max_iterations: u32,   // iteration cap of each solve
    has_container: u32,
    has_ground: u32,
    min_neighbors: u32,    // fewer neighbours: no divergence solve (Bender & Koschier 2017, 4.2)
    full_iters: u32,       // unrelaxed Jacobi iterations before `relax`
    min_den_iters: u32,    // fewest density iterations
    h: f32,                // kernel support 2 d, m
    d: f32,                // particle spacing, m
    dt: f32,               // this step, s
    warm_ratio: f32,       // share of the previous coefficients the solves start from
    ground: f32,           // ground height, relative, m
    rest_density: f32,     // kg/m^3
    kernel_k: f32,         // cubic spline 8 / (pi h^3)
    kernel_l: f32,         // its gradient's 48 / (pi h^3)
    nu: f32,               // kinematic viscosity, m^2/s
    nub: f32,              // boundary viscosity, m^2/s
    gamma: f32,            // surface tension (Akinci et al. 2013)
    beta_wall: f32,        // wall adhesion (Akinci et al. 2013)
    kw: f32,               // interfacial tension between water particles (Iwasaki et al. 2010)
    cf: f32,               // skin-friction coefficient
    pin: f32,              // contact-line pinning, N/m
    xsph: f32,             // XSPH coefficient
    tol_div: f32,          // divergence tolerance
    tol_den: f32,          // density tolerance
    alpha_eps: f32,        // smallest DFSPH denominator, 1e-9 / d^2
    speed_bound: f32,      // m/s
    coh_k: f32,            // cohesion kernel 32 / (pi h^9)
    coh_c: f32,            // and h^6 / 64
    adh_k: f32,            // adhesion kernel 0.007 / h^3.25
    vb: f32,               // boundary particle volume d^3
    relax: f32,            // relaxation of the later Jacobi iterations
    confine: f32,          // confinement distance from ground and container planes, m
    interf_eps2: f32,      // (d / 2)^2 of the interfacial weight
    boundary_pressure: f32, // weight of the walls' term of the pressure force
    // The heat stage (crate::thermal, `heat.wgsl`), water's constants from
    // `HeatModel::water_constants`.
    heat_formulation: u32, // 0: conservative (Cleary & Monaghan 1999), 1: seed
    heat_reach: u32,       // grid cells (of size h) the heat support spans each way
    freezing: u32,         // water that gives up its latent heat would freeze
    has_cont_heat: u32,    // a container whose faces count (exchanging heat or adiabatic)
    has_heat_ground: u32,  // a ground plane whose faces count
    hh: f32,               // heat kernel support H_h, m
    lap_c: f32,            // 45 / (pi H_h^6) (Mueller et al. 2003 viscosity Laplacian)
    lap_gamma: f32,        // its lattice normalisation
    sdt: f32,              // S_f dt of this thermal sub-step, s (0: rates only)
    sf: f32,               // thermal_time_scale S_f
    k_w: f32,              // water's conductivity, W/(m K)
    c_w: f32,              // specific heat, J/(kg K)
    alpha_w: f32,          // diffusivity (seed), m^2/s
    h_air: f32,            // heat transfer coefficients, W/(m^2 K)
    h_ground: f32,
    h_cont: f32,
    rate_bound: f32,       // HeatModel::freezing_rate_bound of water
    t_air: f32,            // K
    t_ground: f32,
    t_cont: f32,
    t_melt: f32,           // T_m, K
    t_lo: f32,             // temperatures outside [t_lo, t_hi] stop the run (check_thermal_state)
    t_hi: f32,
    rc2: f32,              // (CONTACT_RADIUS d)^2 of the exposed faces, m^2
    rp2: f32,              // (PARTIAL_RADIUS d)^2
    cone_cos: f32,         // cos FACE_CONE_DEGREES
    ground_tol: f32,       // GROUND_CONTACT_TOLERANCE d, m
    full_tol: f32,         // a second moment within this of the identity: a full neighbourhood
    heat_ground: f32,      // the ground's height, relative, m
    k_ice: f32,            // ice's conductivity, W/(m K) (water that freezes takes ice's constants)
    c_ice: f32,            // its specific heat, J/(kg K)
    alpha_ice: f32,        // its diffusivity (seed), m^2/s
    hc_min: vec4<f32>,     // the container of the heat stage, relative position, m
    hc_max: vec4<f32>,
    ice_h: vec4<f32>,      // ice's coefficients with air, ground, container (W/(m^2 K)), its rate bound
    // Solids (fixed ice, snow and rigid objects) as boundary particles of the water.
    n_water: u32,          // water particles (the solves' mean errors are over them)
    has_solids: u32,       // any particle not water
    beta_solid: f32,       // adhesion to solids (Akinci et al. 2013), `fluid.adhesion`
    kice: f32,             // interfacial tension toward ice and snow (Iwasaki et al. 2010)
    latent: f32,           // L, J/kg: solids hold e, water e - L
    c_prev_scale: f32,     // dt / dt_prev (0 in a first step): the previous coefficients' scale
    solid_bp: f32,         // weight of the solids' term of the pressure force (mirroring)
    melt_decay: f32,       // exp(-dt / tau) of a melted particle's rest excess
    // Radiation (crate::thermal::radiation, `heat.wgsl`).
    sun: vec4<f32>,        // xyz: unit vector towards the sun; w: direct-normal irradiance I_b, W/m^2
    rad: vec4<f32>,        // x: diffuse irradiance I_d, W/m^2; y: sky temperature, K; z: the stability rate's h_r temperature, K
    rad_mat: vec4<f32>,    // albedo and emissivity of water (xy) and of ice (zw)
    rad_cmin: vec4<f32>,   // the container whose walls shade, relative position, m
    rad_cmax: vec4<f32>,
    has_radiation: u32,    // [sun] or [sky]
    has_sun: u32,
    sky_is_air: u32,       // the sky at exactly the air's temperature
    has_rad_walls: u32,    // a container whose walls occupy radiation's grid
    heat_slots: u32,       // slots of each particle's heat-neighbour list (`nbj`, `nbf`)
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> P: Params;
// xyz: position (relative), w: mass.
@group(0) @binding(1) var<storage, read_write> pos: array<vec4<f32>>;
// The particles' velocities between steps.
@group(0) @binding(2) var<storage, read_write> vel: array<vec4<f32>>;
// Velocities being solved for within a step.
@group(0) @binding(3) var<storage, read_write> vs: array<vec4<f32>>;
// Velocities the forces see, then XSPH's output.
@group(0) @binding(4) var<storage, read_write> vt: array<vec4<f32>>;
// Scalar fields, field * n + particle (the F_* constants).
@group(0) @binding(5) var<storage, read_write> sf: array<f32>;
// Vector fields, field * n + particle (the V_* constants).
@group(0) @binding(6) var<storage, read_write> vf: array<vec4<f32>>;
// Bucket counts [0, T) and scatter cursors [T, 2 T).
@group(0) @binding(7) var<storage, read_write> cells: array<atomic<u32>>;
// Keys [0, n), bucket starts [n, n + T + 1), sorted particles, neighbour counts.
@group(0) @binding(8) var<storage, read_write> ints: array<u32>;
// Each particle's water neighbours (MAXN slots, slot-major: `nb_at`) and their
// `V_j F(r)` (grad W = x F(r)).
@group(0) @binding(9) var<storage, read_write> nbj: array<u32>;
@group(0) @binding(10) var<storage, read_write> nbf: array<f32>;
// Control words (the C_* constants); floats as their bits.
@group(0) @binding(11) var<storage, read_write> ctl: array<atomic<u32>>;
// Per-workgroup partial reductions.
@group(0) @binding(12) var<storage, read_write> partials: array<f32>;
// Block sums of the bucket scan.
@group(0) @binding(13) var<storage, read_write> blocks: array<u32>;
// The heat stage's fields, field * n + particle (the H_* constants), then the sums of
// its sub-steps (`heat_sums_at`).
@group(0) @binding(14) var<storage, read_write> hf: array<f32>;
// The bodies the pressure solves couple strongly, a record of CB vectors each (couple.wgsl).
@group(0) @binding(15) var<storage, read_write> cb: array<vec4<f32>>;

// The coupled bodies' records (couple.wgsl).
const MAXB: u32 = 4u;
// Each body's record in `cb`: CB_* vectors.
const CB: u32 = 17u;
const CB_COM: u32 = 0u;     // centre of mass, relative (w: 1 / M)
const CB_IINV: u32 = 1u;    // inverse inertia in world axes, columns 1 .. 3
const CB_PLACED_V: u32 = 4u; // the velocity and angular velocity the particles carry
const CB_PLACED_W: u32 = 5u;
const CB_PRED_V: u32 = 6u;  // the motion without the water's pressure
const CB_PRED_W: u32 = 7u;
const CB_V: u32 = 8u;       // the motion in the solves now
const CB_W: u32 = 9u;
const CB_P: u32 = 10u;      // impulse so far, N s
const CB_L: u32 = 11u;      // angular impulse so far, N m s
const CB_DV: u32 = 12u;     // the last answer's change of velocity
const CB_DW: u32 = 13u;
const CB_LAMBDA: u32 = 14u; // x: lambda_B, y: s_B
const CB_INC_P: u32 = 15u;  // scratch: this answer's impulse (w: any coefficient non-zero)
const CB_INC_L: u32 = 16u;

fn cbi(b: u32, f: u32) -> u32 { return CB * b + f; }

const MAXN: u32 = 64u;
const WG: u32 = 64u;
const RWG: u32 = 256u;

const F_RHO: u32 = 0u;    // rho^ = rho / rho_0, with the walls
const F_ALPHA: u32 = 1u;  // DFSPH factor
const F_C: u32 = 2u;      // this iteration's coefficient
const F_ERR: u32 = 3u;    // this iteration's error
const F_DIVC: u32 = 4u;   // accumulated divergence coefficients
const F_DENC: u32 = 5u;   // accumulated density coefficients
const F_WDIV: u32 = 6u;   // warm start of the divergence solve (previous step's)
const F_WDEN: u32 = 7u;   // warm start of the density solve
const F_DOUT: u32 = 8u;   // SPH density sum_j m_j W_ij, kg/m^3 (the output's)
const F_AMAG: u32 = 9u;   // non-pressure acceleration, m/s^2
const F_SPEED: u32 = 10u; // speed after the step, m/s
const F_WALL_X: u32 = 11u; // force of the particle on the ground and container walls, N
const F_WALL_Y: u32 = 12u;
const F_WALL_Z: u32 = 13u;
const F_EXCESS: u32 = 14u; // rest excess of melted water (Particles::rest_excess); < 0: just melted
const N_SCALAR_FIELDS: u32 = 15u;

const V_BGRAD: u32 = 0u;  // sum_b V_b grad W_kb (w: 1 if in the divergence solve)
const V_WGRAD: u32 = 1u;  // sum_j V_j grad W_kj (w: wall neighbours)
const V_WALL_MD: u32 = 2u; // WallSums.m_diag (w: WallSums.w)
const V_WALL_MO: u32 = 3u; // WallSums.m_off
const V_WALL_ADH: u32 = 4u; // WallSums.adh (with the solids' adhesion and interfacial pull)
const V_BGP: u32 = 5u;    // sum_b w_b V_b grad W_kb, pressure weights w_b (w: sum_b V_b v_b . grad W_kb)
const V_WALLG: u32 = 6u;  // the walls' sum_b V_b grad W_kb (their load)
const V_HYD: u32 = 7u;    // sum_b V_b delta_kb grad W_kb, the solids' hydrostatic part
// The solids' velocities v_b (zero for fixed solids): their friction term
// sum_b V_b s(r) x_kb (x_kb . v_b) / (|x_kb|^2 + 0.01 h^2), and sum_b V_b W_kb v_b.
const V_SVR: u32 = 8u;
const V_SWV: u32 = 9u;
const V_VFORCE: u32 = 10u; // the velocity the water's forces saw (after the divergence solve)
const V_SHEAR: u32 = 11u;  // skin-friction force, N (w: sum_b V_b W_kb, walls and solids)
// A solid's reaction: the water's force on it, N (Fluid::solid_force); w: the weight w_b
// of the pressure solves' share in it (the mirroring weight), or -(1 + B) for a particle
// of body B, which the solves couple strongly (couple.wgsl) and which takes that share as
// its impulse. Set by the host; the densities pass keeps it.
const V_SOLIDF: u32 = 12u;
// The strong coupling (couple.wgsl): water particle k's sums toward each coupled body it
// touches, MAXB slots of two vectors: (G_kB, B; B = -1 for an empty slot) and (T_kB, its
// Jacobi gain).
const V_CG: u32 = 13u;
const N_VECTOR_FIELDS: u32 = 21u;

const C_PHASE: u32 = 0u;
const C_DIV_IT: u32 = 1u;
const C_DEN_IT: u32 = 2u;
const C_DEN_ERR: u32 = 3u;
const C_DIV_ERR: u32 = 4u;
const C_AMAX: u32 = 5u;
const C_VMAX: u32 = 6u;
const C_FLAGS: u32 = 7u;
const C_WALL_X: u32 = 8u;  // the water's force on the walls, N (C_WALL_X + axis)
const C_HEAT_RC: u32 = 11u; // largest conduction rate S_f sum|dP/dT| / (m c), 1/s
const C_HEAT_RN: u32 = 12u; // largest Newton rate S_f (h A) / (m c), 1/s
const C_HEAT_SUB: u32 = 13u; // sub-steps whose sums are written in this submission
const C_MELTED: u32 = 14u;  // particles that melted in this heat stage
const C_RC_ARG: u32 = 15u;  // the first particle of the largest conduction rate (integer min)
const C_FROZEN: u32 = 16u;  // particles that froze in this heat stage
// The box of the occupied cells of radiation's grid: its lower and upper corners' cells
// (C_OCC_LO + axis, C_OCC_HI + axis), offset by OCC_BIAS (integer atomic min and max).
const C_OCC_LO: u32 = 17u;
const C_OCC_HI: u32 = 20u;
const OCC_BIAS: i32 = 1073741824;

// Phases of a step: each guarded pass runs only in its phase, so the tail of a step can
// be submitted again when a solve needs more iterations than one submission holds.
const PH_DIV: u32 = 1u;
const PH_FORCES: u32 = 2u;
const PH_DEN: u32 = 3u;
const PH_INTEGRATE: u32 = 4u;
const PH_DONE: u32 = 5u;

const FLAG_BAD: u32 = 1u;       // a non-finite or too fast particle
const FLAG_OUTSIDE: u32 = 2u;   // a particle left the domain
const FLAG_OVERFLOW: u32 = 4u;  // more than MAXN water neighbours
const FLAG_HEAT: u32 = 8u;      // a temperature non-finite or outside [t_lo, t_hi]
const FLAG_FREEZE: u32 = 16u;   // water froze in the heat stage (C_FROZEN of them)
const FLAG_MELT: u32 = 32u;     // ice or snow melted in the heat stage (C_MELTED of them)
const FLAG_BODIES: u32 = 64u;   // a water particle touches more than MAXB coupled bodies

// Heat fields.
const H_S: u32 = 0u;      // sensible enthalpy e - L of the water, J/kg (e - L: finer in f32)
const H_T: u32 = 1u;      // temperature, K
const H_VOL: u32 = 2u;    // rest volume V = m / rho_0, m^3
const H_FIXED: u32 = 3u;  // 1: held at its temperature (fixed_temperature)
const H_AAIR: u32 = 4u;   // exposed areas to air, ground and container, m^2
const H_AGND: u32 = 5u;
const H_ACONT: u32 = 6u;
const H_Q: u32 = 7u;      // surface correction Q_i, [xx, yy, zz, xy, xz, yz] (7 .. 12)
const H_PC: u32 = 13u;    // conduction power, W
const H_PA: u32 = 14u;    // air, ground and container powers, W
const H_PG: u32 = 15u;
const H_PK: u32 = 16u;
const H_RC: u32 = 17u;    // conduction rate, 1/s (0 for a held particle)
const H_RN: u32 = 18u;    // Newton rate, 1/s (0 for a held particle)
// Each particle's material (HeatModel::particle_constants).
const H_KIND: u32 = 19u;  // 0: water, 1: ice or snow (melts), 2: rigid
const H_K: u32 = 20u;     // its material's conductivity, W/(m K)
const H_C: u32 = 21u;     // specific heat (the solid's for a solid), J/(kg K)
const H_HA: u32 = 22u;    // heat transfer coefficients with air, ground, container, W/(m^2 K)
const H_HG: u32 = 23u;
const H_HC: u32 = 24u;
const H_ALPHA: u32 = 25u; // diffusivity (seed), m^2/s
const H_RB: u32 = 26u;    // HeatModel::freezing_rate_bound
const H_BODY: u32 = 27u;  // its body (Particles::body), -1: none
const H_ALB: u32 = 28u;   // shortwave albedo (MaterialProperties::albedo)
const H_EMI: u32 = 29u;   // longwave emissivity
const H_RF: u32 = 30u;    // radiating areas (radiation.rs RadiationGeometry): exposed faces A_faces, m^2
const H_RS: u32 = 31u;    // view-factor-weighted A_sky, m^2
const H_RL: u32 = 32u;    // sunlit, projected normal to the sun, A_sun, m^2
const H_PR: u32 = 33u;    // radiation power (sunlight and longwave), W
// Heat neighbours in the particle's list (`heat_pairs`); more than P.heat_slots: the list
// is incomplete and the sums search the grid.
const H_HN: u32 = 34u;
const N_HEAT_FIELDS: u32 = 35u;
const KIND_WATER: f32 = 0.0;
const KIND_MELTS: f32 = 1.0;
const KIND_RIGID: f32 = 2.0;
fn is_water(i: u32) -> bool { return hf[H_KIND * P.n + i] == KIND_WATER; }
fn hfi(field: u32, i: u32) -> u32 { return field * P.n + i; }
// Sub-step k's sums of air, ground, container, source and radiation powers, W
// (SUM_WORDS words a sub-step, fluid.rs SUM_WORDS).
const SUM_WORDS: u32 = 8u;
fn heat_sums_at(k: u32) -> u32 { return N_HEAT_FIELDS * P.n + SUM_WORDS * k; }
// Sub-steps whose sums one submission holds (fluid.rs SUBSTEPS_PER_SUBMIT).
const SUBSTEPS_PER_SUBMIT: u32 = 64u;
// Body b's rotation from its frame to the world, a unit quaternion (x, y, z, w).
fn body_frame(b: u32) -> vec4<f32> {
    let at = N_HEAT_FIELDS * P.n + SUM_WORDS * SUBSTEPS_PER_SUBMIT + 4u * b;
    return vec4<f32>(hf[at], hf[at + 1u], hf[at + 2u], hf[at + 3u]);
}
// v rotated by the inverse of the unit quaternion q (world to the body's frame).
fn to_frame(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let u = -q.xyz;
    let t = 2.0 * cross(u, v);
    return v + q.w * t + cross(u, t);
}

fn sfi(field: u32, i: u32) -> u32 { return field * P.n + i; }
fn vfi(field: u32, i: u32) -> u32 { return field * P.n + i; }
fn table_size() -> u32 { return P.table_mask + 1u; }
fn starts_at() -> u32 { return P.n; }
fn sorted_at() -> u32 { return P.n + table_size() + 1u; }
fn nbcount_at() -> u32 { return 2u * P.n + table_size() + 1u; }
// Slot `e` of particle `i`'s neighbours: consecutive particles side by side.
fn nb_at(i: u32, e: u32) -> u32 { return e * P.n + i; }
fn phase() -> u32 { return atomicLoad(&ctl[C_PHASE]); }

// Cubic spline (Monaghan 1992), support h:
// W = 8/(pi h^3) {6(q^3 - q^2) + 1 for q <= 1/2; 2(1 - q)^3 for q <= 1}, q = r/h.
fn kernel_w(r: f32) -> f32 {
    let q = r / P.h;
    if (q >= 1.0) { return 0.0; }
    if (q <= 0.5) { return P.kernel_k * (6.0 * q * q * (q - 1.0) + 1.0); }
    let a = 1.0 - q;
    return P.kernel_k * 2.0 * a * a * a;
}

// `s` with grad W(r) = r s (the same spline), 1/m^5.
fn kernel_s(r: f32) -> f32 {
    let q = r / P.h;
    if (q >= 1.0 || r <= 1e-12 * P.h) { return 0.0; }
    var gq: f32;
    if (q <= 0.5) { gq = q * (3.0 * q - 2.0); } else { let a = 1.0 - q; gq = -a * a; }
    return P.kernel_l / P.h * gq / r;
}

fn normalize_or_zero(v: vec3<f32>) -> vec3<f32> {
    let l = length(v);
    if (l > 0.0 && l < 3.0e38) { return v / l; }
    return vec3<f32>(0.0);
}

fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn cell_of(x: vec3<f32>) -> vec3<i32> {
    return grid_cell_of(x, P.h);
}

// Bucket of a grid cell (cells of size h, hashed into the table; `hash.wgsl`).
fn bucket(c: vec3<i32>) -> u32 {
    return grid_bucket(c, P.table_mask);
}

// How many cells lie within `reach` cells of one (itself included): `(2 reach + 1)^3`.
fn cells_around(reach: i32) -> i32 {
    let side = 2 * reach + 1;
    return side * side * side;
}

// The `q`-th of the cells within `reach` cells of `c` (`q < cells_around(reach)`), x
// fastest, then y, then z: the order every neighbour sum takes.
fn cell_around(c: vec3<i32>, reach: i32, q: i32) -> vec3<i32> {
    let side = 2 * reach + 1;
    return c + vec3<i32>(q % side, (q / side) % side, q / (side * side)) - vec3<i32>(reach);
}

// True when every point of grid cell `cc` lies farther than `sqrt(r2)` from `x`: none of
// its particles is within that distance, and the cell need not be looked at. The gap is
// shortened by single precision's rounding of positions this far from the centre (a few
// ulps of |x / h| cells: the division, the particles' own cells, their offsets) and the
// distance given a margin of 1e-4 of r2, so that the sums skip only particles their own
// distance test would skip: they are the same.
fn cell_beyond(x: vec3<f32>, cc: vec3<i32>, r2: f32) -> bool {
    let u = x / P.h;
    let lo = vec3<f32>(cc);
    let au = abs(u);
    let slack = 1e-6 * (max(max(au.x, au.y), au.z) + 1.0);
    let gap = max(max(lo - u, u - (lo + 1.0)) - vec3<f32>(slack), vec3<f32>(0.0));
    return dot(gap, gap) * (P.h * P.h) > 1.0001 * r2;
}

// The run `[start, end)` of the sorted particles (`ints[sorted_at() + t]`) in cell `cc`'s
// bucket; it may hold other cells' particles that share the bucket.
fn cell_run(cc: vec3<i32>) -> vec2<u32> {
    let key = bucket(cc);
    return vec2<u32>(ints[starts_at() + key], ints[starts_at() + key + 1u]);
}

// Moving bodies on the device: their particles follow the bodies' transforms, and the
// water's force on their particles is summed per body in a fixed order (no atomics).
// Positions are relative to the scene's centre, in single precision.

struct BodyParams {
    // Particles.
    n: u32,
    // Bodies.
    nb: u32,
    // Capacity of the water-contact pair list.
    cap: u32,
    // Squared distance of a water contact (`Bodies::water_reach`), m^2.
    reach2: f32,
    // 1: `grid` is the water's step's neighbour grid, sorted from the current positions
    // (cells of `h` at least the reach); 0: none, every water particle is looked at.
    has_grid: u32,
    // Its bucket count minus one, and its cell size, m.
    table_mask: u32,
    h: f32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> BP: BodyParams;
// Each particle's body; -1 for water, -2 for the other particles (fixed bodies' and
// solids of no body).
@group(0) @binding(1) var<storage, read> body_of: array<i32>;
// Each body particle's place in its body's frame less the frame's centre of mass, m.
@group(0) @binding(2) var<storage, read> offset: array<vec4<f32>>;
// Per body, six vectors: centre of mass (relative to the scene's centre), the rotation's
// three columns, velocity, angular velocity.
@group(0) @binding(3) var<storage, read> xf: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> bpos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> bvel: array<vec4<f32>>;
// The body particles grouped by body, each body's in increasing index:
// body b's are members[start[b]..start[b + 1]].
@group(0) @binding(6) var<storage, read> members: array<u32>;
@group(0) @binding(7) var<storage, read> start: array<u32>;
// The water's force on each particle, N (`Fluid::solid_force`).
@group(0) @binding(8) var<storage, read> bforce: array<vec4<f32>>;
// Per body: the force, N, and the torque about its centre of mass, N m.
@group(0) @binding(9) var<storage, read_write> sums: array<vec4<f32>>;
// The water-contact pairs, eight words each: body particle, water particle, the water
// particle's position (three f32 bits, relative to the scene's centre), unused.
@group(0) @binding(10) var<storage, read_write> pairs: array<u32>;
// The pairs found (more than `cap` is an overflow; an integer atomic).
@group(0) @binding(11) var<storage, read_write> pair_count: array<atomic<u32>>;
// The water's step's grid (`ints` of `common.wgsl`): keys [0, n), bucket starts from n,
// then the particles sorted by bucket.
@group(0) @binding(12) var<storage, read> grid: array<u32>;

const BODY_WATER: i32 = -1;

// `Bodies::place` (bodies/mod.rs): x = c + R (l - c_f), v = v_c + w x (x - c).
@compute @workgroup_size(256)
fn body_place(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= BP.n) { return; }
    let b = body_of[i];
    if (b < 0) { return; }
    let k = 6u * u32(b);
    let l = offset[i].xyz;
    let off = xf[k + 1u].xyz * l.x + xf[k + 2u].xyz * l.y + xf[k + 3u].xyz * l.z;
    // w: the water's step keeps the particle's mass there.
    bpos[i] = vec4<f32>(xf[k].xyz + off, bpos[i].w);
    bvel[i] = vec4<f32>(xf[k + 4u].xyz + cross(xf[k + 5u].xyz, off), 0.0);
}

const BODY_WG: u32 = 64u;
var<workgroup> f_tmp: array<vec3<f32>, 64>;
var<workgroup> t_tmp: array<vec3<f32>, 64>;

// `Bodies::water_sums` (bodies/mod.rs): one workgroup per body. Invocation t sums the
// body's members t, t + 64, ... in order; a tree in workgroup memory then adds the 64.
// Torques are about the body's centre of mass, from the particles' current positions.
@compute @workgroup_size(64)
fn body_sums(@builtin(local_invocation_id) lid: vec3<u32>,
             @builtin(workgroup_id) wid: vec3<u32>) {
    let b = wid.x;
    let t = lid.x;
    var f = vec3<f32>(0.0);
    var tq = vec3<f32>(0.0);
    if (b < BP.nb) {
        let c = xf[6u * b].xyz;
        for (var m = start[b] + t; m < start[b + 1u]; m = m + BODY_WG) {
            let i = members[m];
            let fi = bforce[i].xyz;
            f = f + fi;
            tq = tq + cross(bpos[i].xyz - c, fi);
        }
    }
    f_tmp[t] = f;
    t_tmp[t] = tq;
    workgroupBarrier();
    for (var s = BODY_WG / 2u; s > 0u; s = s / 2u) {
        if (t < s) {
            f_tmp[t] = f_tmp[t] + f_tmp[t + s];
            t_tmp[t] = t_tmp[t] + t_tmp[t + s];
        }
        workgroupBarrier();
    }
    if (t == 0u && b < BP.nb) {
        sums[2u * b] = vec4<f32>(f_tmp[0], 0.0);
        sums[2u * b + 1u] = vec4<f32>(t_tmp[0], 0.0);
    }
}

// Body particle i and water particle j, if within the reach: a pair of the list.
fn water_pair(i: u32, xi: vec3<f32>, j: u32) {
    if (body_of[j] != BODY_WATER) { return; }
    let xj = bpos[j].xyz;
    let r = xi - xj;
    if (dot(r, r) >= BP.reach2) { return; }
    let slot = atomicAdd(&pair_count[0], 1u);
    if (slot >= BP.cap) { return; }
    pairs[8u * slot] = i;
    pairs[8u * slot + 1u] = j;
    pairs[8u * slot + 2u] = bitcast<u32>(xj.x);
    pairs[8u * slot + 3u] = bitcast<u32>(xj.y);
    pairs[8u * slot + 4u] = bitcast<u32>(xj.z);
}

// `Bodies::detect` (bodies/mod.rs): the water particles within `Bodies::water_reach` of a
// moving body's particle, for its water contacts. With the grid, each body particle looks
// at the particles of the 27 cells around its own (cells of h >= the reach hold every
// particle within it), each once (a particle of another cell that shares a bucket fails
// the cell test); without, at every water particle. Slots come from an integer atomic
// counter, so the host sorts the list by (body particle, water particle), which fixes its
// order: the same list either way.
@compute @workgroup_size(256)
fn body_water_pairs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= BP.n) { return; }
    if (body_of[i] < 0) { return; }
    let xi = bpos[i].xyz;
    if (BP.has_grid == 0u) {
        for (var j = 0u; j < BP.n; j = j + 1u) { water_pair(i, xi, j); }
        return;
    }
    let c = grid_cell_of(xi, BP.h);
    let sorted = BP.n + BP.table_mask + 2u;
    for (var q = 0; q < 27; q++) {
        let cc = c + vec3<i32>(q % 3, (q / 3) % 3, q / 9) - vec3<i32>(1);
        let key = grid_bucket(cc, BP.table_mask);
        let run = vec2<u32>(grid[BP.n + key], grid[BP.n + key + 1u]);
        for (var t = run.x; t < run.y; t++) {
            let j = grid[sorted + t];
            if (any(grid_cell_of(bpos[j].xyz, BP.h) != cc)) { continue; }
            water_pair(i, xi, j);
        }
    }
}

// Reductions in a fixed order, without floating-point atomics: each workgroup of 256
// sums (or takes the maximum of) its particles' values by a tree in workgroup memory
// into `partials`; a single invocation then combines the partials in their order. The
// reductions are not guarded by the step's phase (they only write scratch); their
// finishers are.

var<workgroup> red_tmp: array<f32, 256>;

fn reduce_field(field: u32, lid: u32, gid: u32, wid: u32, take_max: bool) {
    var v = 0.0;
    if (gid < P.n) { v = sf[sfi(field, gid)]; }
    red_tmp[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s = s / 2u) {
        if (lid < s) {
            if (take_max) {
                red_tmp[lid] = max(red_tmp[lid], red_tmp[lid + s]);
            } else {
                red_tmp[lid] = red_tmp[lid] + red_tmp[lid + s];
            }
        }
        workgroupBarrier();
    }
    if (lid == 0u) { partials[wid] = red_tmp[0]; }
}

@compute @workgroup_size(256)
fn reduce_err(@builtin(local_invocation_id) lid: vec3<u32>,
              @builtin(global_invocation_id) gid: vec3<u32>,
              @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_ERR, lid.x, gid.x, wid.x, false);
}

@compute @workgroup_size(256)
fn reduce_amag(@builtin(local_invocation_id) lid: vec3<u32>,
               @builtin(global_invocation_id) gid: vec3<u32>,
               @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_AMAG, lid.x, gid.x, wid.x, true);
}

@compute @workgroup_size(256)
fn reduce_speed(@builtin(local_invocation_id) lid: vec3<u32>,
                @builtin(global_invocation_id) gid: vec3<u32>,
                @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_SPEED, lid.x, gid.x, wid.x, true);
}

@compute @workgroup_size(256)
fn reduce_wall_x(@builtin(local_invocation_id) lid: vec3<u32>,
                 @builtin(global_invocation_id) gid: vec3<u32>,
                 @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_WALL_X, lid.x, gid.x, wid.x, false);
}

@compute @workgroup_size(256)
fn reduce_wall_y(@builtin(local_invocation_id) lid: vec3<u32>,
                 @builtin(global_invocation_id) gid: vec3<u32>,
                 @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_WALL_Y, lid.x, gid.x, wid.x, false);
}

@compute @workgroup_size(256)
fn reduce_wall_z(@builtin(local_invocation_id) lid: vec3<u32>,
                 @builtin(global_invocation_id) gid: vec3<u32>,
                 @builtin(workgroup_id) wid: vec3<u32>) {
    reduce_field(F_WALL_Z, lid.x, gid.x, wid.x, false);
}

fn partials_sum() -> f32 {
    let groups = (P.n + RWG - 1u) / RWG;
    var s = 0.0;
    for (var g = 0u; g < groups; g++) { s += partials[g]; }
    return s;
}

@compute @workgroup_size(1)
fn wall_x_finish() {
    if (phase() != PH_INTEGRATE) { return; }
    atomicStore(&ctl[C_WALL_X], bitcast<u32>(partials_sum()));
}

@compute @workgroup_size(1)
fn wall_y_finish() {
    if (phase() != PH_INTEGRATE) { return; }
    atomicStore(&ctl[C_WALL_X + 1u], bitcast<u32>(partials_sum()));
}

@compute @workgroup_size(1)
fn wall_z_finish() {
    if (phase() != PH_INTEGRATE) { return; }
    atomicStore(&ctl[C_WALL_X + 2u], bitcast<u32>(partials_sum()));
}

fn partials_max() -> f32 {
    let groups = (P.n + RWG - 1u) / RWG;
    var m = 0.0;
    for (var g = 0u; g < groups; g++) { m = max(m, partials[g]); }
    return m;
}

@compute @workgroup_size(1)
fn amax_finish() {
    if (phase() != PH_FORCES) { return; }
    atomicStore(&ctl[C_AMAX], bitcast<u32>(partials_max()));
}

@compute @workgroup_size(1)
fn vmax_finish() {
    if (phase() != PH_INTEGRATE) { return; }
    atomicStore(&ctl[C_VMAX], bitcast<u32>(partials_max()));
    atomicStore(&ctl[C_PHASE], PH_DONE);
}

// Strong coupling of the moving rigid bodies with both pressure solves (crate::fluid's
// `coupling`; Gissler et al. 2019, "Interlinked SPH pressure solvers for strong
// fluid-rigid coupling", sec. 4: the rigid velocities updated inside the fluid's pressure
// iterations). Each water particle k keeps, toward each coupled body B it touches (at most
// MAXB), G_kB = sum_b V_b grad W_kb and T_kB = sum_b (x_b - c_B) x V_b grad W_kb over B's
// particles b within the support (the densities pass). A coefficient increment c_k gives B
// the impulse w_b m_k c_k (G_kB, T_kB); after each application B's velocity moves
// lambda_B = 1 / (1 + s_B) of the way to the one its impulse so far gives it, with the
// Jacobi gain s_B = sum_k alpha_k w_b m_k (|G_kB|^2 / M_B + T_kB . I_B^-1 T_kB), and the
// water's divergence term sum_b V_b v_b . grad W_kb (V_BGP.w) follows by
// G_kB . dv_B + T_kB . dw_B. The per-body sums are taken by one workgroup per body in a
// fixed order (64 strided partial sums over the particles in increasing index, then a
// tree), never with floating-point atomics; the sums are not guarded by the step's
// phase (they write scratch), the updates are.

var<workgroup> cp_tmp: array<vec3<f32>, 64>;
var<workgroup> cl_tmp: array<vec3<f32>, 64>;
var<workgroup> cw_tmp: array<f32, 64>;

// The body b's slot of water particle k (MAXB if none).
fn slot_of(k: u32, b: u32) -> u32 {
    for (var s = 0u; s < MAXB; s++) {
        if (vf[vfi(V_CG + 2u * s, k)].w == f32(b)) { return s; }
    }
    return MAXB;
}

// Tree of the workgroup's 64 partial sums (x: cp_tmp, cl_tmp, cw_tmp).
fn tree(t: u32, take_max_w: bool) {
    workgroupBarrier();
    for (var s = 32u; s > 0u; s = s / 2u) {
        if (t < s) {
            cp_tmp[t] = cp_tmp[t] + cp_tmp[t + s];
            cl_tmp[t] = cl_tmp[t] + cl_tmp[t + s];
            if (take_max_w) {
                cw_tmp[t] = max(cw_tmp[t], cw_tmp[t + s]);
            } else {
                cw_tmp[t] = cw_tmp[t] + cw_tmp[t + s];
            }
        }
        workgroupBarrier();
    }
}

// At the step's start: each body's gain s_B and relaxation lambda_B, and its motion in the
// solves from the predicted one.
@compute @workgroup_size(64)
fn body_gain(@builtin(local_invocation_id) lid: vec3<u32>,
             @builtin(workgroup_id) wid: vec3<u32>) {
    let b = wid.x;
    let t = lid.x;
    var gain = 0.0;
    for (var k = t; k < P.n; k += 64u) {
        if (!is_water(k)) { continue; }
        let s = slot_of(k, b);
        if (s < MAXB) { gain += vf[vfi(V_CG + 2u * s + 1u, k)].w; }
    }
    cp_tmp[t] = vec3<f32>(0.0);
    cl_tmp[t] = vec3<f32>(0.0);
    cw_tmp[t] = gain;
    tree(t, false);
    if (t == 0u) {
        let g = cw_tmp[0];
        cb[cbi(b, CB_LAMBDA)] = vec4<f32>(1.0 / (1.0 + g), g, 0.0, 0.0);
        cb[cbi(b, CB_V)] = cb[cbi(b, CB_PRED_V)];
        cb[cbi(b, CB_W)] = cb[cbi(b, CB_PRED_W)];
        cb[cbi(b, CB_P)] = vec4<f32>(0.0);
        cb[cbi(b, CB_L)] = vec4<f32>(0.0);
        cb[cbi(b, CB_DV)] = vec4<f32>(0.0);
        cb[cbi(b, CB_DW)] = vec4<f32>(0.0);
    }
}

// Body b's impulse from the coefficients in `field`: sum_k w_b m_k c_k (G_kB, T_kB), and
// whether any water coefficient is non-zero.
fn impulse_sums(b: u32, t: u32, field: u32) {
    var ip = vec3<f32>(0.0);
    var il = vec3<f32>(0.0);
    var any_c = 0.0;
    for (var k = t; k < P.n; k += 64u) {
        if (!is_water(k)) { continue; }
        let c = sf[sfi(field, k)];
        if (c != 0.0) { any_c = 1.0; }
        let s = slot_of(k, b);
        if (s < MAXB) {
            let j = P.solid_bp * pos[k].w * c;
            ip += vf[vfi(V_CG + 2u * s, k)].xyz * j;
            il += vf[vfi(V_CG + 2u * s + 1u, k)].xyz * j;
        }
    }
    cp_tmp[t] = ip;
    cl_tmp[t] = il;
    cw_tmp[t] = any_c;
    tree(t, true);
    if (t == 0u) {
        cb[cbi(b, CB_INC_P)] = vec4<f32>(cp_tmp[0], cw_tmp[0]);
        cb[cbi(b, CB_INC_L)] = vec4<f32>(cl_tmp[0], 0.0);
    }
}

@compute @workgroup_size(64)
fn body_sum_divc(@builtin(local_invocation_id) lid: vec3<u32>,
                 @builtin(workgroup_id) wid: vec3<u32>) {
    impulse_sums(wid.x, lid.x, F_DIVC);
}

@compute @workgroup_size(64)
fn body_sum_denc(@builtin(local_invocation_id) lid: vec3<u32>,
                 @builtin(workgroup_id) wid: vec3<u32>) {
    impulse_sums(wid.x, lid.x, F_DENC);
}

@compute @workgroup_size(64)
fn body_sum_c(@builtin(local_invocation_id) lid: vec3<u32>,
              @builtin(workgroup_id) wid: vec3<u32>) {
    impulse_sums(wid.x, lid.x, F_C);
}

// The body's answer to the impulse just summed: a warm start of only zeros is no answer
// (crate::fluid's `solve` skips it).
fn update_body(b: u32, warm: bool) {
    let inc_p = cb[cbi(b, CB_INC_P)];
    if (warm && inc_p.w == 0.0) {
        cb[cbi(b, CB_DV)] = vec4<f32>(0.0);
        cb[cbi(b, CB_DW)] = vec4<f32>(0.0);
        return;
    }
    let p = cb[cbi(b, CB_P)].xyz + inc_p.xyz;
    let l = cb[cbi(b, CB_L)].xyz + cb[cbi(b, CB_INC_L)].xyz;
    cb[cbi(b, CB_P)] = vec4<f32>(p, 0.0);
    cb[cbi(b, CB_L)] = vec4<f32>(l, 0.0);
    let inv_m = cb[cbi(b, CB_COM)].w;
    let iinv = mat3x3<f32>(cb[cbi(b, CB_IINV)].xyz, cb[cbi(b, CB_IINV + 1u)].xyz,
        cb[cbi(b, CB_IINV + 2u)].xyz);
    let target_v = cb[cbi(b, CB_PRED_V)].xyz + p * inv_m;
    let target_w = cb[cbi(b, CB_PRED_W)].xyz + iinv * l;
    let lambda = cb[cbi(b, CB_LAMBDA)].x;
    let v = cb[cbi(b, CB_V)].xyz;
    let w = cb[cbi(b, CB_W)].xyz;
    let dv = (target_v - v) * lambda;
    let dw = (target_w - w) * lambda;
    cb[cbi(b, CB_V)] = vec4<f32>(v + dv, 0.0);
    cb[cbi(b, CB_W)] = vec4<f32>(w + dw, 0.0);
    cb[cbi(b, CB_DV)] = vec4<f32>(dv, 0.0);
    cb[cbi(b, CB_DW)] = vec4<f32>(dw, 0.0);
}

fn n_bodies() -> u32 { return arrayLength(&cb) / CB; }

@compute @workgroup_size(64)
fn body_update_div_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= n_bodies()) { return; }
    update_body(gid.x, true);
}

@compute @workgroup_size(64)
fn body_update_div(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= n_bodies() || phase() != PH_DIV) { return; }
    update_body(gid.x, false);
}

@compute @workgroup_size(64)
fn body_update_den_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= n_bodies() || phase() != PH_FORCES) { return; }
    update_body(gid.x, true);
}

@compute @workgroup_size(64)
fn body_update_den(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= n_bodies() || phase() != PH_DEN) { return; }
    update_body(gid.x, false);
}

// Water particle k's divergence term follows its bodies' change of motion.
fn follow_bodies(k: u32) {
    if (!is_water(k)) { return; }
    var d = 0.0;
    for (var s = 0u; s < MAXB; s++) {
        let g = vf[vfi(V_CG + 2u * s, k)];
        if (g.w < 0.0) { continue; }
        let b = u32(g.w);
        d += dot(g.xyz, cb[cbi(b, CB_DV)].xyz)
            + dot(vf[vfi(V_CG + 2u * s + 1u, k)].xyz, cb[cbi(b, CB_DW)].xyz);
    }
    let i = vfi(V_BGP, k);
    vf[i] = vec4<f32>(vf[i].xyz, vf[i].w + d);
}

@compute @workgroup_size(64)
fn body_follow_div_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.n) { return; }
    follow_bodies(gid.x);
}

@compute @workgroup_size(64)
fn body_follow_div(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.n || phase() != PH_DIV) { return; }
    follow_bodies(gid.x);
}

@compute @workgroup_size(64)
fn body_follow_den_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.n || phase() != PH_FORCES) { return; }
    follow_bodies(gid.x);
}

@compute @workgroup_size(64)
fn body_follow_den(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (gid.x >= P.n || phase() != PH_DEN) { return; }
    follow_bodies(gid.x);
}

// The two DFSPH solves (Bender & Koschier 2017), as crate::fluid's `solve`: Jacobi
// iterations on coefficients c that change velocities by
// dv_k = -sum_j V_j (c_k + c_j) grad W_kj - c_k sum_b V_b grad W_kb (eqs. 9 and 12), with
// D rho^_k/Dt = sum_j V_j (v_k - v_j) . grad W_kj + sum_b V_b (v_k - v_b) . grad W_kb, and
// the boundary's share of the pressure force weighted by w_b (1 for the walls, mirroring
// for the solids: crate::fluid's BOUNDARY_PRESSURE and SOLID_BOUNDARY_PRESSURE).
// Solid particles have no neighbour rows and no coefficients: they do not move.
// - divergence solve: c_k = relax alpha_k max(D rho^_k/Dt, 0) (particles with enough
//   neighbours only, section 4.2), error max(D rho^/Dt, 0) dt;
// - density solve: c_k = relax alpha_k max(rho^_k + dt D rho^_k/Dt - 1, 0) / dt (eq. 12's
//   predicted density), error max(rho^* - 1, 0).
// Both start from a share of the previous step's coefficients. The mean error is summed in
// a fixed order (reduce.wgsl); `*_finish` ends a solve when it is below the tolerance
// (after the fewest iterations) or at the iteration cap, as the CPU's loop does.

fn divergence(k: u32) -> f32 {
    let xk = pos[k].xyz;
    let vk = vs[k].xyz;
    let m = ints[nbcount_at() + k];
    var s = 0.0;
    for (var e = 0u; e < m; e++) {
        let j = nbj[nb_at(k, e)];
        s += dot(vk - vs[j].xyz, xk - pos[j].xyz) * nbf[nb_at(k, e)];
    }
    return dot(vk, vf[vfi(V_BGRAD, k)].xyz) - vf[vfi(V_BGP, k)].w + s;
}

// The change of v_k by the coefficients in `field`, negated.
fn apply_row(k: u32, field: u32) -> vec3<f32> {
    let xk = pos[k].xyz;
    let ck = sf[sfi(field, k)];
    let m = ints[nbcount_at() + k];
    var s = vec3<f32>(0.0);
    for (var e = 0u; e < m; e++) {
        let j = nbj[nb_at(k, e)];
        s += (xk - pos[j].xyz) * (nbf[nb_at(k, e)] * (ck + sf[sfi(field, j)]));
    }
    return vf[vfi(V_BGP, k)].xyz * ck + s;
}

fn in_divergence_solve(k: u32) -> bool {
    return vf[vfi(V_BGRAD, k)].w != 0.0;
}

fn relaxation(iters: u32) -> f32 {
    if (iters < P.full_iters) { return 1.0; }
    return P.relax;
}

// Start of a step: the velocities to solve for, and the divergence warm start.
@compute @workgroup_size(64)
fn div_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n) { return; }
    vs[k] = vel[k];
    var c = 0.0;
    if (in_divergence_solve(k)) { c = P.warm_ratio * sf[sfi(F_WDIV, k)]; }
    sf[sfi(F_DIVC, k)] = c;
}

@compute @workgroup_size(64)
fn div_apply_total(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n) { return; }
    vs[k] = vec4<f32>(vs[k].xyz - apply_row(k, F_DIVC), 0.0);
}

@compute @workgroup_size(64)
fn div_coef(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_DIV) { return; }
    var c = 0.0;
    var err = 0.0;
    if (in_divergence_solve(k)) {
        let d = max(divergence(k), 0.0);
        c = relaxation(atomicLoad(&ctl[C_DIV_IT])) * sf[sfi(F_ALPHA, k)] * d;
        err = d * P.dt;
    }
    sf[sfi(F_C, k)] = c;
    sf[sfi(F_ERR, k)] = err;
}

@compute @workgroup_size(64)
fn div_apply_iter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_DIV) { return; }
    vs[k] = vec4<f32>(vs[k].xyz - apply_row(k, F_C), 0.0);
    sf[sfi(F_DIVC, k)] += sf[sfi(F_C, k)];
}

// After the forces: the density warm start, applied.
@compute @workgroup_size(64)
fn den_warm(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    var c = 0.0;
    if (in_divergence_solve(k)) { c = P.warm_ratio * sf[sfi(F_WDEN, k)]; }
    sf[sfi(F_DENC, k)] = c;
}

@compute @workgroup_size(64)
fn den_apply_total(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    vs[k] = vec4<f32>(vs[k].xyz - apply_row(k, F_DENC), 0.0);
}

@compute @workgroup_size(64)
fn den_coef(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_DEN) { return; }
    var err = 0.0;
    if (is_water(k)) {
        let excess = sf[sfi(F_EXCESS, k)];
        err = max(sf[sfi(F_RHO, k)] + P.dt * divergence(k) - 1.0 - excess, 0.0);
    }
    let relax = relaxation(atomicLoad(&ctl[C_DEN_IT]));
    sf[sfi(F_C, k)] = relax * sf[sfi(F_ALPHA, k)] * err / P.dt;
    sf[sfi(F_ERR, k)] = err;
}

@compute @workgroup_size(64)
fn den_apply_iter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_DEN) { return; }
    vs[k] = vec4<f32>(vs[k].xyz - apply_row(k, F_C), 0.0);
    sf[sfi(F_DENC, k)] += sf[sfi(F_C, k)];
}

// The mean error of an iteration from the partial sums, in their order.
fn mean_error() -> f32 {
    let groups = (P.n + RWG - 1u) / RWG;
    var s = 0.0;
    for (var g = 0u; g < groups; g++) { s += partials[g]; }
    return s / f32(max(P.n_water, 1u));
}

@compute @workgroup_size(1)
fn div_finish() {
    if (phase() != PH_DIV) { return; }
    let mean = mean_error();
    let it = atomicLoad(&ctl[C_DIV_IT]);
    if (mean <= P.tol_div || it >= P.max_iterations) {
        atomicStore(&ctl[C_DIV_ERR], bitcast<u32>(mean));
        atomicStore(&ctl[C_PHASE], PH_FORCES);
    } else {
        atomicStore(&ctl[C_DIV_IT], it + 1u);
    }
}

@compute @workgroup_size(1)
fn den_finish() {
    if (phase() != PH_DEN) { return; }
    let mean = mean_error();
    let it = atomicLoad(&ctl[C_DEN_IT]);
    if ((mean <= P.tol_den && it >= P.min_den_iters) || it >= P.max_iterations) {
        atomicStore(&ctl[C_DEN_ERR], bitcast<u32>(mean));
        atomicStore(&ctl[C_PHASE], PH_INTEGRATE);
    } else {
        atomicStore(&ctl[C_DEN_IT], it + 1u);
    }
}

// The water's non-pressure forces (crate::fluid's `accelerate`, `water_forces` and
// `smooth_velocities`), for water among the ground and container walls and fixed solids
// (their sums from the densities pass):
// - viscosity, Monaghan (1992, eq. 4.8) in the form of Akinci et al. (2012, eq. 13):
//   a_k = 10 nu sum_j V_j (v_kj . x_kj) / (|x_kj|^2 + 0.01 h^2) grad W_kj, and the same
//   with the walls (boundary_viscosity);
// - surface tension, Akinci et al. (2013, eqs. 1-5): cohesion -gamma m_k m_j C(r) x^_kj
//   and curvature -gamma m_k (n_k - n_j), n = h sum_j V_j grad W, times
//   K_kj = 2 / (rho^_k + rho^_j);
// - interfacial tension between water particles, Iwasaki et al. (2010), regularised:
//   -k_w x_kj (1 - r^2/h^2)^2 / (r^2 + (d/2)^2);
// - wall and solid adhesion, Akinci et al. (2013, eq. 6), and the Iwasaki et al. (2010)
//   pull toward ice and snow;
// - the hydrostatic part of the solids' mirrored pressure (Adami et al. 2012, eq. 27):
//   -m_k V_b delta_kb grad W_kb / dt;
// - skin friction of the walls, a = -c_f |v_t| v_t (sum_b V_b W_kb) / d (Dressler 1952),
//   never reversing v_t within a step;
// - contact-line pinning (Furmidge 1962) at wall particles on the free surface;
// - XSPH smoothing (Monaghan 1989, eq. 2.4): v_k + eps sum_j 2 V_j W_kj / (rho^_k + rho^_j)
//   (v_j - v_k).

// Akinci et al. (2013, eq. 2) cohesion kernel over r, as forces.rs's `c_over_r`.
fn cohesion_over_r(r: f32) -> f32 {
    let u = P.h - r;
    let a = u * u * u * r * r * r;
    if (2.0 * r <= P.h) { return P.coh_k * (2.0 * a - P.coh_c) / r; }
    return P.coh_k * a / r;
}


@compute @workgroup_size(64)
fn copy_vs_vt(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    vt[k] = vs[k];
}

@compute @workgroup_size(64)
fn copy_vt_vs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    vs[k] = vt[k];
}

@compute @workgroup_size(64)
fn forces(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    if (!is_water(k)) {
        // A solid does not move.
        sf[sfi(F_AMAG, k)] = 0.0;
        return;
    }
    let xk = pos[k].xyz;
    let mk = pos[k].w;
    let vk = vt[k].xyz;
    let rhok = sf[sfi(F_RHO, k)];
    let nk = vf[vfi(V_WGRAD, k)].xyz;
    let bg = vf[vfi(V_BGRAD, k)].xyz;
    let h = P.h;
    let reg = 0.01 * h * h;
    let dt = P.dt;
    var visc = vec3<f32>(0.0);
    var f = vec3<f32>(0.0);
    let m = ints[nbcount_at() + k];
    for (var e = 0u; e < m; e++) {
        let j = nbj[nb_at(k, e)];
        let pj = pos[j];
        let r = xk - pj.xyz;
        let r2 = dot(r, r);
        visc += r * (nbf[nb_at(k, e)] * (dot(vk - vt[j].xyz, r) / (r2 + reg)));
        if (P.gamma != 0.0 && r2 > 0.0) {
            let rl = sqrt(max(r2, 1e-24 * h * h));
            let kij = 2.0 / (rhok + sf[sfi(F_RHO, j)]);
            let cohesion = r * (-P.gamma * mk * pj.w * cohesion_over_r(rl));
            let curvature = (nk - vf[vfi(V_WGRAD, j)].xyz) * (P.gamma * mk * h);
            f += (cohesion + curvature) * kij;
        }
        if (P.kw != 0.0) { f -= r * (P.kw * interfacial_w(r2)); }
    }
    // The walls' sums of the densities pass.
    let md = vf[vfi(V_WALL_MD, k)];
    let wsum = md.w;
    let wall_count = vf[vfi(V_WGRAD, k)].w;
    // Relative to the solids' velocities (zero for the walls and fixed solids).
    var fric = wall_friction(md.xyz, vf[vfi(V_WALL_MO, k)].xyz, vk);
    var swv = vec3<f32>(0.0);
    if (P.has_solids != 0u) {
        fric -= vf[vfi(V_SVR, k)].xyz;
        swv = vf[vfi(V_SWV, k)].xyz;
    }
    f += vf[vfi(V_WALL_ADH, k)].xyz * mk;
    // The solids' mirrored pressure's hydrostatic part (Adami et al. 2012, eq. 27).
    f -= vf[vfi(V_HYD, k)].xyz * (mk / dt);
    var shear = vec3<f32>(0.0);
    if (P.cf > 0.0 && wsum > 0.0) {
        let nrm = -normalize_or_zero(bg);
        let vr = vk - swv / wsum;
        let vtan = vr - nrm * dot(vr, nrm);
        let ft = min(dt * P.cf * length(vtan) * wsum / P.d, 1.0);
        shear = -vtan * (ft / dt);
    }
    var a = P.gravity.xyz + 10.0 * P.nu * visc + 10.0 * P.nub * fric + shear + f / mk;
    if (P.pin > 0.0 && wall_count > 0.0 && length(nk + bg) * h >= 0.5) {
        let nrm = -normalize_or_zero(bg);
        let vnew = vk + dt * a;
        let vtan = vnew - nrm * dot(vnew, nrm);
        let cut = min(P.pin * P.d / mk * dt, length(vtan));
        a -= normalize_or_zero(vtan) * (cut / dt);
    }
    vs[k] = vec4<f32>(vk + dt * a, 0.0);
    sf[sfi(F_AMAG, k)] = length(a);
    // For the solids' reactions (`solid_reactions`).
    if (P.has_solids != 0u) {
        vf[vfi(V_VFORCE, k)] = vec4<f32>(vk, 0.0);
        vf[vfi(V_SHEAR, k)] = vec4<f32>(shear * mk, wsum);
    }
}

// The water's force on each solid particle b (crate::fluid's `solid_reactions`), each term
// the reaction of one the water felt, over the water particles k within the support, after
// both solves and before the water moves:
// - pressure, Bender & Koschier (2017, eq. 12's boundary term; Akinci et al. 2012, eq. 11's
//   reaction): (w_b (c_div,k + c_den,k) + delta_kb) m_k V_b grad W_kb / dt, with the
//   hydrostatic part delta_kb of Adami et al. (2012, eq. 27) and w_b the host's weight
//   (0 for a body coupled to the solves, which takes that share as an impulse);
// - friction, Akinci et al. (2012, eq. 14): -10 nu_b m_k V_b (v_kb . x_kb) / (|x_kb|^2 +
//   0.01 h^2) grad W_kb, v_k the velocity the forces saw;
// - adhesion, Akinci et al. (2013, eq. 6): beta m_k rho_0 V_b A(r) x^_kb;
// - skin friction (Dressler 1952): -f_k V_b W_kb / sum_b V_b W_kb of water k's force f_k;
// - toward ice and snow, Iwasaki et al. (2010): k_ice x_kb (1 - r^2/h^2)^2 / (r^2 + (d/2)^2).
// x_kb = x_k - x_b. Water is all liquid on the device (freezing is refused).
@compute @workgroup_size(64)
fn solid_reactions(@builtin(global_invocation_id) gid: vec3<u32>) {
    let b = gid.x;
    if (b >= P.n || phase() != PH_INTEGRATE || is_water(b)) { return; }
    let xb = pos[b].xyz;
    let vb = vel[b].xyz;
    let code = vf[vfi(V_SOLIDF, b)].w;
    let wb = max(code, 0.0);
    let melts = hf[hfi(H_KIND, b)] == KIND_MELTS;
    let h2 = P.h * P.h;
    let reg = 0.01 * h2;
    let dt = P.dt;
    var f = vec3<f32>(0.0);
    let c = cell_of(xb);
    let sorted = sorted_at();
    for (var q = 0; q < cells_around(1); q++) {
        let cc = cell_around(c, 1, q);
        if (cell_beyond(xb, cc, h2)) { continue; }
        let run = cell_run(cc);
        for (var t = run.x; t < run.y; t++) {
            let k = ints[sorted + t];
            if (!is_water(k)) { continue; }
            let pk = pos[k];
            let r = pk.xyz - xb;
            let r2 = dot(r, r);
            if (r2 >= h2) { continue; }
            if (any(cell_of(pk.xyz) != cc)) { continue; }
            let mk = pk.w;
            let rl = sqrt(r2);
            let g = r * kernel_s(rl);
            let c_prev = P.c_prev_scale * (sf[sfi(F_WDEN, k)] + sf[sfi(F_WDIV, k)]);
            let delta = max(dt * dot(P.gravity.xyz, xb - pk.xyz), -c_prev);
            let ck = wb * (sf[sfi(F_DIVC, k)] + sf[sfi(F_DENC, k)]) + delta;
            f += g * (ck * mk * P.vb / dt);
            let vkb = vf[vfi(V_VFORCE, k)].xyz - vb;
            f -= g * (mk * 10.0 * P.nub * P.vb * dot(vkb, r) / (r2 + reg));
            if (P.beta_solid != 0.0 && r2 > 0.0) {
                f += r * (P.beta_solid * mk * P.rest_density * P.vb * adhesion_a(rl) / rl);
            }
            let sh = vf[vfi(V_SHEAR, k)];
            if (sh.w > 0.0) { f -= sh.xyz * (P.vb * kernel_w(rl) / sh.w); }
            if (P.kice != 0.0 && melts) { f += r * (P.kice * interfacial_w(r2)); }
        }
    }
    vf[vfi(V_SOLIDF, b)] = vec4<f32>(f, code);
}

@compute @workgroup_size(64)
fn xsph(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_FORCES) { return; }
    let xk = pos[k].xyz;
    let vk = vs[k].xyz;
    let rhok = sf[sfi(F_RHO, k)];
    let m = ints[nbcount_at() + k];
    var dv = vec3<f32>(0.0);
    for (var e = 0u; e < m; e++) {
        let j = nbj[nb_at(k, e)];
        let pj = pos[j];
        let r = xk - pj.xyz;
        let c = pj.w / P.rest_density / (rhok + sf[sfi(F_RHO, j)]) * 2.0
            * kernel_w(sqrt(dot(r, r)));
        dv += (vs[j].xyz - vk) * c;
    }
    vt[k] = vec4<f32>(vk + P.xsph * dv, 0.0);
}

@compute @workgroup_size(1)
fn forces_done() {
    if (phase() == PH_FORCES) { atomicStore(&ctl[C_PHASE], PH_DEN); }
}

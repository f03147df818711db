// Densities, DFSPH factors and each particle's water neighbours (crate::fluid's
// `gather` and `densities`, in volume form: rho^ = rho / rho_0, V_j = m_j / rho_0):
// - rho^_i = V_i W(0) + sum_j V_j W_ij + sum_b V_b W_ib (Akinci et al. 2012 boundary);
// - alpha_i = 1 / (|sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2
//   + V_i (sum_j V_j |grad W_ij|^2 + sum_b V_b |grad W_ib|^2)) (Bender & Koschier 2017,
//   eq. 8, in volume form; the boundary's own sum as the CPU keeps it);
// - the output's SPH density rho_i = sum_j m_j W_ij (Monaghan 1992), kg/m^3.
// Neighbours come from the 27 cells around the particle's, bucket by bucket in a fixed
// order, each bucket in increasing particle index.

@compute @workgroup_size(64)
fn densities(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let xi = pos[i].xyz;
    let mi = pos[i].w;
    let vi = mi / P.rest_density;
    let h2 = P.h * P.h;
    let w0 = kernel_w(0.0);
    var rho = vi * w0;
    var dens = mi * w0;
    var g = vec3<f32>(0.0);
    var s2 = 0.0;
    var cnt = 0u;
    let c = cell_of(xi);
    let sorted = sorted_at();
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let cc = c + vec3<i32>(dx, dy, dz);
                let key = bucket(cc);
                let start = ints[starts_at() + key];
                let end = ints[starts_at() + key + 1u];
                for (var t = start; t < end; t++) {
                    let j = ints[sorted + t];
                    if (j == i) { continue; }
                    let pj = pos[j];
                    let r = xi - pj.xyz;
                    let r2 = dot(r, r);
                    if (r2 >= h2) { continue; }
                    // The bucket may hold other cells' particles too.
                    if (any(cell_of(pj.xyz) != cc)) { continue; }
                    let vj = pj.w / P.rest_density;
                    let rl = sqrt(r2);
                    let wk = kernel_w(rl);
                    rho += vj * wk;
                    dens += pj.w * wk;
                    let f = vj * kernel_s(rl);
                    let gv = r * f;
                    g += gv;
                    s2 += dot(gv, gv) / vj;
                    if (cnt < MAXN) {
                        nbj[nb_at(i, cnt)] = j;
                        nbf[nb_at(i, cnt)] = f;
                    }
                    cnt += 1u;
                }
            }
        }
    }
    let wl = walls(xi);
    var ok = 0.0;
    if (cnt + wl.count >= P.min_neighbors) { ok = 1.0; }
    if (cnt > MAXN) {
        atomicOr(&ctl[C_FLAGS], FLAG_OVERFLOW);
        cnt = MAXN;
    }
    rho += wl.w;
    let gt = g + wl.g;
    let denom = dot(gt, gt) + vi * (s2 + wl.g2);
    var alpha = 0.0;
    if (denom > P.alpha_eps) { alpha = 1.0 / denom; }
    sf[sfi(F_RHO, i)] = rho;
    sf[sfi(F_ALPHA, i)] = alpha;
    sf[sfi(F_DOUT, i)] = dens;
    vf[vfi(V_BGRAD, i)] = vec4<f32>(wl.g, ok);
    vf[vfi(V_WGRAD, i)] = vec4<f32>(g, f32(wl.count));
    vf[vfi(V_WALL_MD, i)] = vec4<f32>(wl.m_diag, wl.w);
    vf[vfi(V_WALL_MO, i)] = vec4<f32>(wl.m_off, 0.0);
    vf[vfi(V_WALL_ADH, i)] = vec4<f32>(wl.adh, 0.0);
    ints[nbcount_at() + i] = cnt;
}

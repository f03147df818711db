// Densities, DFSPH factors and each particle's water neighbours (crate::fluid's
// `gather` and `densities`, in volume form: rho^ = rho / rho_0, V_j = m_j / rho_0):
// - rho^_i = V_i W(0) + sum_j V_j W_ij + sum_b V_b W_ib (Akinci et al. 2012 boundary:
//   the walls and the solid particles, V_b = d^3);
// - alpha_i = 1 / (|g_t|^2 + max(g_t . (sum_b (w_b - 1) V_b grad W_ib), 0)
//   + V_i (sum_j V_j |grad W_ij|^2 + sum_b V_b |grad W_ib|^2)) with
//   g_t = sum_j V_j grad W_ij + sum_b V_b grad W_ib (Bender & Koschier 2017, eq. 8, in
//   volume form, with the boundary's pressure weights w_b and its own sum as the CPU
//   keeps them);
// - the output's SPH density rho_i = sum_j m_j W_ij over every particle (Monaghan 1992),
//   kg/m^3, for solids too.
// The solids' sums of the forces are kept with the walls' (a fixed solid is a wall
// particle off the lattice: friction, adhesion with `adhesion` rather than
// `wall_adhesion`, the Iwasaki et al. 2010 pull of ice and snow; friction and skin
// friction relative to the solid's velocity v_b), and the hydrostatic part
// of their mirrored pressure, sum_b V_b delta_kb grad W_kb with
// delta_kb = max(dt g . (x_b - x_k), -c_prev_k) (Adami et al. 2012, eq. 27).
// Toward each body coupled to the solves (couple.wgsl) a water particle keeps
// G = sum_b V_b grad W_kb and T = sum_b (x_b - c_B) x V_b grad W_kb over its particles.
// A melted particle's rest excess (crate::fluid's melting hand-over) is set from its first
// density (max(rho^ - 1, 0)) and decays by exp(-dt / tau) a step.
// Neighbours come from the 27 cells around the particle's, bucket by bucket in a fixed
// order, each bucket in increasing particle index.

@compute @workgroup_size(64)
fn densities(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let xi = pos[i].xyz;
    let mi = pos[i].w;
    let water = is_water(i);
    let vi = mi / P.rest_density;
    let h2 = P.h * P.h;
    let w0 = kernel_w(0.0);
    var rho = vi * w0;
    var dens = mi * w0;
    var g = vec3<f32>(0.0);
    var s2 = 0.0;
    var cnt = 0u;
    // The solids' sums.
    var sw = 0.0;
    var sg = vec3<f32>(0.0);
    var sg2 = 0.0;
    var sdiv = 0.0;
    var scount = 0u;
    var smd = vec3<f32>(0.0);
    var smo = vec3<f32>(0.0);
    var sadh = vec3<f32>(0.0);
    var shyd = vec3<f32>(0.0);
    var svr = vec3<f32>(0.0);
    var swv = vec3<f32>(0.0);
    // Toward the coupled bodies (couple.wgsl): their indices and G, T sums.
    var nsl = 0u;
    var slb: array<u32, 4>;
    var slg: array<vec3<f32>, 4>;
    var slt: array<vec3<f32>, 4>;
    let c_prev = P.c_prev_scale * (sf[sfi(F_WDEN, i)] + sf[sfi(F_WDIV, i)]);
    let c = cell_of(xi);
    let sorted = sorted_at();
    for (var q = 0; q < cells_around(1); q++) {
        let cc = cell_around(c, 1, q);
        if (cell_beyond(xi, cc, h2)) { continue; }
        let run = cell_run(cc);
        for (var t = run.x; t < run.y; t++) {
            let j = ints[sorted + t];
            if (j == i) { continue; }
            let pj = pos[j];
            let r = xi - pj.xyz;
            let r2 = dot(r, r);
            if (r2 >= h2) { continue; }
            // The bucket may hold other cells' particles too.
            if (any(cell_of(pj.xyz) != cc)) { continue; }
            let rl = sqrt(r2);
            let wk = kernel_w(rl);
            dens += pj.w * wk;
            if (!water) { continue; }
            if (!is_water(j)) {
                // A solid particle b: boundary of volume V_b = d^3.
                let s = kernel_s(rl);
                let gr = r * s;
                let gv = gr * P.vb;
                sw += P.vb * wk;
                sg += gv;
                sg2 += P.vb * dot(gr, gr);
                let vb = vel[j].xyz;
                sdiv += dot(vb, gv);
                scount += 1u;
                let f = P.vb * s / (r2 + 0.01 * h2);
                smd += r * r * f;
                smo += vec3<f32>(r.x * r.y, r.x * r.z, r.y * r.z) * f;
                svr += r * (dot(r, vb) * f);
                swv += vb * (P.vb * wk);
                let code = vf[vfi(V_SOLIDF, j)].w;
                if (code < 0.0) {
                    // A particle of coupled body B = -code - 1.
                    let bj = u32(-code) - 1u;
                    var s = 0u;
                    while (s < nsl && slb[s] != bj) { s++; }
                    if (s == nsl) {
                        if (nsl < MAXB) {
                            slb[s] = bj;
                            slg[s] = vec3<f32>(0.0);
                            slt[s] = vec3<f32>(0.0);
                            nsl++;
                        } else {
                            atomicOr(&ctl[C_FLAGS], FLAG_BODIES);
                        }
                    }
                    if (s < nsl) {
                        slg[s] += gv;
                        slt[s] += cross(pj.xyz - cb[cbi(bj, CB_COM)].xyz, gv);
                    }
                }
                if (P.beta_solid != 0.0 && r2 > 0.0) {
                    sadh += r * (-P.beta_solid * P.rest_density * P.vb * adhesion_a(rl) / rl);
                }
                if (P.kice != 0.0 && hf[hfi(H_KIND, j)] == KIND_MELTS) {
                    sadh -= r * (P.kice * interfacial_w(r2) / mi);
                }
                let delta = max(P.dt * dot(P.gravity.xyz, pj.xyz - xi), -c_prev);
                shyd += gr * (P.vb * delta);
                continue;
            }
            let vj = pj.w / P.rest_density;
            rho += vj * wk;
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
    sf[sfi(F_DOUT, i)] = dens;
    if (!water) {
        // A solid takes no part in the water's step.
        sf[sfi(F_RHO, i)] = 0.0;
        sf[sfi(F_ALPHA, i)] = 0.0;
        // (V_SOLIDF, its reaction, is the reactions pass's; its weight the host's.)
        for (var v = 0u; v < N_VECTOR_FIELDS; v++) {
            if (v != V_SOLIDF) { vf[vfi(v, i)] = vec4<f32>(0.0); }
        }
        ints[nbcount_at() + i] = 0u;
        return;
    }
    let wl = walls(xi);
    var ok = 0.0;
    if (cnt + wl.count + scount >= P.min_neighbors) { ok = 1.0; }
    if (cnt > MAXN) {
        atomicOr(&ctl[C_FLAGS], FLAG_OVERFLOW);
        cnt = MAXN;
    }
    rho += sw;
    rho += wl.w;
    let bg = sg + wl.g;
    let bgp = sg * P.solid_bp + wl.g * P.boundary_pressure;
    let gt = g + bg;
    // The cross term of the diagonal can be negative next to a wall: only its positive
    // part is kept (crate::fluid's `densities`).
    let cross = dot(gt, bgp - bg);
    let denom = dot(gt, gt) + max(cross, 0.0) + vi * (s2 + (sg2 + wl.g2));
    var alpha = 0.0;
    if (denom > P.alpha_eps) { alpha = 1.0 / denom; }
    // The melting hand-over's rest excess.
    var excess = sf[sfi(F_EXCESS, i)];
    if (excess < 0.0) {
        excess = max(rho - 1.0, 0.0);
    } else {
        excess *= P.melt_decay;
        if (excess < 1e-9) { excess = 0.0; }
    }
    sf[sfi(F_EXCESS, i)] = excess;
    sf[sfi(F_RHO, i)] = rho;
    sf[sfi(F_ALPHA, i)] = alpha;
    vf[vfi(V_BGRAD, i)] = vec4<f32>(bg, ok);
    vf[vfi(V_WGRAD, i)] = vec4<f32>(g, f32(wl.count));
    vf[vfi(V_WALL_MD, i)] = vec4<f32>(wl.m_diag + smd, wl.w + sw);
    vf[vfi(V_WALL_MO, i)] = vec4<f32>(wl.m_off + smo, 0.0);
    vf[vfi(V_WALL_ADH, i)] = vec4<f32>(wl.adh + sadh, 0.0);
    // The coupled bodies' slots (Gissler et al. 2019, sec. 4; crate::fluid's
    // `Coupling::build`): the divergence term from the placed to the predicted motion,
    // G . (v_pred - v_placed) + T . (w_pred - w_placed), and each one's share of the
    // body's Jacobi gain alpha_k w_b m_k (|G|^2 / M + T . I^-1 T).
    // (Without solids there is nothing to couple, and no reader.)
    for (var s = 0u; s < MAXB * P.has_solids; s++) {
        var g = vec4<f32>(0.0, 0.0, 0.0, -1.0);
        var tq = vec4<f32>(0.0);
        if (s < nsl) {
            let b = slb[s];
            let gs = slg[s];
            let ts = slt[s];
            sdiv += dot(gs, cb[cbi(b, CB_PRED_V)].xyz - cb[cbi(b, CB_PLACED_V)].xyz)
                + dot(ts, cb[cbi(b, CB_PRED_W)].xyz - cb[cbi(b, CB_PLACED_W)].xyz);
            let iinv = mat3x3<f32>(cb[cbi(b, CB_IINV)].xyz, cb[cbi(b, CB_IINV + 1u)].xyz,
                cb[cbi(b, CB_IINV + 2u)].xyz);
            let gain = alpha * P.solid_bp * mi
                * (dot(gs, gs) * cb[cbi(b, CB_COM)].w + dot(ts, iinv * ts));
            g = vec4<f32>(gs, f32(b));
            tq = vec4<f32>(ts, gain);
        }
        vf[vfi(V_CG + 2u * s, i)] = g;
        vf[vfi(V_CG + 2u * s + 1u, i)] = tq;
    }
    vf[vfi(V_BGP, i)] = vec4<f32>(bgp, sdiv);
    vf[vfi(V_WALLG, i)] = vec4<f32>(wl.g, 0.0);
    vf[vfi(V_HYD, i)] = vec4<f32>(shyd, 0.0);
    if (P.has_solids != 0u) {
        vf[vfi(V_SVR, i)] = vec4<f32>(svr, 0.0);
        vf[vfi(V_SWV, i)] = vec4<f32>(swv, 0.0);
    }
    ints[nbcount_at() + i] = cnt;
}

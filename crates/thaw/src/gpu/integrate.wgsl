// Integration (symplectic Euler, x += dt v with the solved velocities) and the
// confinement of crate::fluid's `confine`: a particle within CONFINE spacings of the
// ground or of a container wall it is held by is put back, its velocity into the wall
// removed. Flags a non-finite state, a speed beyond the scene's bound (inside the
// domain) and a particle that left the domain.

fn confine(start: vec3<f32>, xin: vec3<f32>, vin: vec3<f32>) -> array<vec3<f32>, 2> {
    var x = xin;
    var v = vin;
    let r = P.confine;
    if (P.has_ground != 0u && x.y < P.ground + r) {
        x.y = P.ground + r;
        v.y = max(v.y, 0.0);
    }
    if (P.has_container != 0u) {
        let cmin = P.cont_min.xyz;
        let cmax = P.cont_max.xyz;
        let held = start.x >= cmin.x && start.x <= cmax.x && start.z >= cmin.z && start.z <= cmax.z;
        if (held && x.y <= cmax.y && start.y >= cmin.y) {
            for (var a = 0; a < 3; a++) {
                if (x[a] < cmin[a] + r) {
                    x[a] = cmin[a] + r;
                    v[a] = max(v[a], 0.0);
                }
                if (a != 1 && x[a] > cmax[a] - r) {
                    x[a] = cmax[a] - r;
                    v[a] = min(v[a], 0.0);
                }
            }
        }
    }
    return array<vec3<f32>, 2>(x, v);
}

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= P.n || phase() != PH_INTEGRATE) { return; }
    if (!is_water(k)) {
        // A fixed solid stays where it is.
        sf[sfi(F_SPEED, k)] = 0.0;
        sf[sfi(F_WALL_X, k)] = 0.0;
        sf[sfi(F_WALL_Y, k)] = 0.0;
        sf[sfi(F_WALL_Z, k)] = 0.0;
        return;
    }
    let p = pos[k];
    let v = vs[k].xyz;
    let out = confine(p.xyz, p.xyz + P.dt * v, v);
    let x = out[0];
    let vn = out[1];
    pos[k] = vec4<f32>(x, p.w);
    vel[k] = vec4<f32>(vn, 0.0);
    sf[sfi(F_WDIV, k)] = sf[sfi(F_DIVC, k)];
    sf[sfi(F_WDEN, k)] = sf[sfi(F_DENC, k)];
    let speed = length(vn);
    sf[sfi(F_SPEED, k)] = speed;
    // The water's force on the walls (crate::fluid's `wall_force`): the walls' share of
    // both pressure solves, w_b m_k (c_div + c_den) / dt sum_b V_b grad W_kb (Bender &
    // Koschier 2017, eq. 12's boundary term; Akinci et al. 2012, eq. 11's reaction), and
    // the momentum the confinement took.
    let c = sf[sfi(F_DIVC, k)] + sf[sfi(F_DENC, k)];
    let wf = vf[vfi(V_WALLG, k)].xyz * (P.boundary_pressure * p.w * c / P.dt)
        + (v - vn) * (p.w / P.dt);
    sf[sfi(F_WALL_X, k)] = wf.x;
    sf[sfi(F_WALL_Y, k)] = wf.y;
    sf[sfi(F_WALL_Z, k)] = wf.z;
    let inside = all(x >= P.dom_min.xyz) && all(x <= P.dom_max.xyz);
    let finite = is_finite(x.x) && is_finite(x.y) && is_finite(x.z) && is_finite(vn.x)
        && is_finite(vn.y) && is_finite(vn.z);
    if (!finite || (speed > P.speed_bound && inside)) {
        atomicOr(&ctl[C_FLAGS], FLAG_BAD);
    }
    if (!inside) { atomicOr(&ctl[C_FLAGS], FLAG_OUTSIDE); }
}

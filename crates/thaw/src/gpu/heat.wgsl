// The heat stage of water and fixed solids (crate::thermal: mod.rs, diffusion.rs, exchange.rs),
// one sub-step at a time, from the positions at the step's start:
// - `heat_geometry`: each particle's exposed faces (exchange.rs, `exposed_areas_into`)
//   and the surface correction Q_i of the conduction sum (diffusion.rs,
//   `surface_corrections_into`: Randles & Libersky 1996's normalisation applied to the
//   second moment);
// - `heat_powers`: conduction between particles, in the `conservative` form (Cleary &
//   Monaghan 1999, eq. 22, with the Brookshaw kernel Laplacian and Mueller et al. 2003's
//   viscosity-kernel Laplacian lapW(r, H) = 45/(pi H^6) (H - r) times the lattice
//   normalisation gamma) or the `seed` form (the design notes' section 1), and Newton's law
//   of cooling with the air, the ground and the container (SPEC 3.3), integrated exactly
//   on the liquid branch: Q = h A (T_ext - T) dt (1 - exp(-x))/x, x = S_f dt h A/(m c);
// - `heat_update`: e += S_f dt P / m and the temperature from the particle's enthalpy
//   curve (SPEC 3.5), melting ice and snow into water (SPEC 3.6) and, with freezing on,
//   freezing water into ice;
// - fixed-order reductions: the largest stability rates (for the sub-step count) and each
//   sub-step's powers from the air, the ground, the container and the held particles (the
//   energy ledger, summed in f64 on the host).
// - `occupancy_bounds`, `radiation_geometry` (with `[sun]` or `[sky]`): radiation.rs's
//   occupancy grid of cell d, read from the neighbour search's grid (a cell is occupied
//   when a particle of any phase lies in it, or a container wall), and each particle's
//   radiating areas: exposed faces, their sky view factors (Liu & Jordan 1963) and the
//   faces lit by the sun, each lit face's ray marched through the cells towards the sun
//   (Amanatides & Woo 1987); `heat_powers` adds absorbed sunlight and the longwave
//   exchange with the sky and the surroundings (Stefan–Boltzmann with Kirchhoff's law),
//   relaxed with Newton's terms, as thermal/mod.rs does.
// Heat neighbours are every particle within H_h, from the grid of the neighbour search
// (cells of the water's support h, `heat_reach` cells each way).

var<workgroup> heat_tmp: array<vec4<f32>, 256>;

// Mueller et al. (2003) viscosity-kernel Laplacian times the lattice normalisation.
fn heat_lap(r: f32) -> f32 {
    return P.lap_gamma * P.lap_c * max(P.hh - r, 0.0);
}

// How often each entry of [xx, yy, zz, xy, xz, yz] occurs in a symmetric 3x3 matrix.
fn multiplicity(l: u32) -> f32 {
    if (l < 3u) { return 1.0; }
    return 2.0;
}

fn identity6(k: u32) -> f32 {
    if (k < 3u) { return 1.0; }
    return 0.0;
}

// `eps` of the regularised system (diffusion.rs SURFACE_REGULARISATION).
const SURFACE_REGULARISATION: f32 = 1e-6;
// Largest pair correction c_ij (diffusion.rs SURFACE_CORRECTION_MAX).
const SURFACE_CORRECTION_MAX: f32 = 10.0;

// A particle whose lower face is on the ground (exchange.rs `on_ground`).
fn on_ground_face(p: vec3<f32>) -> bool {
    return p.y - 0.5 * P.d <= P.heat_ground + P.ground_tol;
}

// Over the container's floor (exchange.rs `over_floor`).
fn over_floor(p: vec3<f32>) -> bool {
    let lo = P.hc_min.xyz;
    let hi = P.hc_max.xyz;
    return p.x >= lo.x && p.x <= hi.x && p.z >= lo.z && p.z <= hi.z && p.y >= lo.y;
}

// Faces on the container's floor and walls (exchange.rs `container_faces`).
fn container_faces(p: vec3<f32>) -> u32 {
    let lo = P.hc_min.xyz;
    let hi = P.hc_max.xyz;
    let h = 0.5 * P.d;
    let tol = P.ground_tol;
    if (!over_floor(p) || p.y > hi.y) { return 0u; }
    var n = 0u;
    if (p.y - h <= lo.y + tol) { n += 1u; }
    if (p.x - h <= lo.x + tol) { n += 1u; }
    if (p.x + h >= hi.x - tol) { n += 1u; }
    if (p.z - h <= lo.z + tol) { n += 1u; }
    if (p.z + h >= hi.z - tol) { n += 1u; }
    return n;
}

@compute @workgroup_size(64)
fn heat_geometry(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let xi = pos[i].xyz;
    let hh2 = P.hh * P.hh;
    var m: array<f32, 6>;
    var g: array<array<f32, 6>, 6>;
    var full: array<bool, 6>;
    var part: array<f32, 6>;
    let body = hf[hfi(H_BODY, i)];
    var frame = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    if (body >= 0.0) { frame = body_frame(u32(body)); }
    let c = cell_of(xi);
    let reach = i32(P.heat_reach);
    let sorted = sorted_at();
    let cull2 = max(hh2, P.rc2);
    for (var q = 0; q < cells_around(reach); q++) {
        let cc = cell_around(c, reach, q);
        if (cell_beyond(xi, cc, cull2)) { continue; }
        let run = cell_run(cc);
        for (var t = run.x; t < run.y; t++) {
            let j = ints[sorted + t];
            if (j == i) { continue; }
            let pj = pos[j].xyz;
            if (any(cell_of(pj) != cc)) { continue; }
            var r = pj - xi;
            let r2 = dot(r, r);
            // The faces lie in the particle's frame: its body's (exchange.rs).
            var rf = r;
            if (body >= 0.0) { rf = to_frame(frame, r); }
            // The contact radius may exceed a short heat support (1.5 spacings).
            if (r2 >= max(hh2, P.rc2) || r2 == 0.0) { continue; }
            let len = sqrt(r2);
            // Faces covered (exchange.rs `face_cover`).
            if (r2 < P.rc2) {
                for (var k = 0u; k < 3u; k++) {
                    let comp = rf[k];
                    var face = 2u * k;
                    if (comp < 0.0) { face += 1u; }
                    let cos_theta = abs(comp) / len;
                    if (cos_theta > P.cone_cos) {
                        full[face] = true;
                    } else if (r2 < P.rp2) {
                        part[face] = max(part[face], cos_theta / P.cone_cos);
                    }
                }
            }
            if (r2 >= hh2) { continue; }
            // Second and fourth moments (diffusion.rs, the module notes).
            let w = 0.5 * P.lap_gamma * hf[hfi(H_VOL, j)] * (P.lap_c * max(P.hh - len, 0.0)) * r2;
            let u = r / len;
            var phi = array<f32, 6>(u.x * u.x, u.y * u.y, u.z * u.z, u.x * u.y, u.x * u.z, u.y * u.z);
            for (var k = 0u; k < 6u; k++) {
                m[k] += w * phi[k];
                for (var l = 0u; l < 6u; l++) {
                    g[k][l] += w * phi[k] * phi[l] * multiplicity(l);
                }
            }
        }
    }
    // Exposed areas.
    var n = 0.0;
    for (var f = 0u; f < 6u; f++) {
        if (full[f]) { n += 1.0; } else { n += part[f]; }
    }
    var walls = 0u;
    var on_floor = false;
    if (P.has_cont_heat != 0u) {
        walls = container_faces(xi);
        on_floor = over_floor(xi);
    }
    let on_gr = !on_floor && P.has_heat_ground != 0u && on_ground_face(xi);
    var g_face = 0.0;
    if (on_gr) { g_face = 1.0; }
    let covered = n + g_face + f32(walls);
    let face = P.d * P.d;
    hf[hfi(H_AAIR, i)] = max(6.0 - covered, 0.0) * face;
    hf[hfi(H_AGND, i)] = g_face * face;
    hf[hfi(H_ACONT, i)] = f32(walls) * face;
    // Q_i: the identity for a full neighbourhood, else the regularised solve.
    var is_full = true;
    for (var k = 0u; k < 6u; k++) {
        if (abs(m[k] - identity6(k)) > P.full_tol) { is_full = false; }
    }
    var q: array<f32, 6>;
    for (var k = 0u; k < 6u; k++) { q[k] = identity6(k); }
    if (!is_full) {
        var b: array<f32, 6>;
        for (var k = 0u; k < 6u; k++) {
            g[k][k] += SURFACE_REGULARISATION;
            b[k] = identity6(k) + SURFACE_REGULARISATION * identity6(k);
        }
        // Gaussian elimination with partial pivoting (diffusion.rs `solve6`).
        var ok = true;
        for (var col = 0u; col < 6u; col++) {
            var pivot = col;
            for (var r = col + 1u; r < 6u; r++) {
                if (abs(g[r][col]) > abs(g[pivot][col])) { pivot = r; }
            }
            let pv = g[pivot][col];
            if (!is_finite(pv) || pv != pv || abs(pv) <= 1e-30) { ok = false; break; }
            if (pivot != col) {
                let row = g[col];
                g[col] = g[pivot];
                g[pivot] = row;
                let bb = b[col];
                b[col] = b[pivot];
                b[pivot] = bb;
            }
            for (var r = col + 1u; r < 6u; r++) {
                let f = g[r][col] / g[col][col];
                for (var cc = col; cc < 6u; cc++) {
                    g[r][cc] -= f * g[col][cc];
                }
                b[r] -= f * b[col];
            }
        }
        if (ok) {
            var x: array<f32, 6>;
            for (var rr = 0; rr < 6; rr++) {
                let r = u32(5 - rr);
                var s = b[r];
                for (var cc = r + 1u; cc < 6u; cc++) { s -= g[r][cc] * x[cc]; }
                x[r] = s / g[r][r];
                if (!is_finite(x[r]) || x[r] != x[r]) { ok = false; }
            }
            if (ok) { q = x; }
        }
    }
    for (var k = 0u; k < 6u; k++) { hf[hfi(H_Q + k, i)] = q[k]; }
}

// The pair correction c_ij from s = Q_i + Q_j (diffusion.rs `correction`).
fn pair_correction(s: array<f32, 6>, r: vec3<f32>, r2: f32) -> f32 {
    let q = s[0] * (r.x * r.x) + s[1] * (r.y * r.y) + s[2] * (r.z * r.z)
        + 2.0 * (s[3] * (r.x * r.y) + s[4] * (r.x * r.z) + s[5] * (r.y * r.z));
    if (r2 > 0.0) { return clamp(0.5 * q / r2, 0.0, SURFACE_CORRECTION_MAX); }
    return 0.0;
}

fn q_of(i: u32) -> array<f32, 6> {
    var q: array<f32, 6>;
    for (var k = 0u; k < 6u; k++) { q[k] = hf[hfi(H_Q + k, i)]; }
    return q;
}

fn q_is_identity(q: array<f32, 6>) -> bool {
    return q[0] == 1.0 && q[1] == 1.0 && q[2] == 1.0 && q[3] == 0.0 && q[4] == 0.0 && q[5] == 0.0;
}

// (1 - exp(-x)) / x, the exact relaxation of Newton's law over a sub-step: its series
// below x = 1/2 (where 1 - exp(-x) loses digits in single precision; the truncation is
// below 1e-8), the closed form above.
fn relax(x: f32) -> f32 {
    if (x <= 1e-12) { return 1.0; }
    if (x < 0.5) {
        return 1.0 - x / 2.0 * (1.0 - x / 3.0 * (1.0 - x / 4.0 * (1.0 - x / 5.0
            * (1.0 - x / 6.0 * (1.0 - x / 7.0 * (1.0 - x / 8.0))))));
    }
    return (1.0 - exp(-x)) / x;
}

// Particle i's entry of the conduction column (thermal::conduction_entry), its fixed
// temperature apart (`held`): -k_solid for ice or snow on its melting plateau with
// some of it melted (0 < e < L), and with freezing on -k_ice for water that has begun
// to freeze (e < L: the water holds e - L < 0), else its material's k.
fn conduction_entry(i: u32) -> f32 {
    let k = hf[hfi(H_K, i)];
    if (hf[hfi(H_FIXED, i)] != 0.0) { return k; }
    let s = hf[hfi(H_S, i)];
    let kind = hf[hfi(H_KIND, i)];
    if (kind == KIND_MELTS && s > 0.0 && s < P.latent) { return -k; }
    if (kind == KIND_WATER && P.freezing != 0u && s < 0.0) { return -P.k_ice; }
    return k;
}

fn held(i: u32) -> bool { return hf[hfi(H_FIXED, i)] != 0.0; }

// The conductivity a particle with entry k presents to a neighbour (diffusion.rs
// `facing`): a particle with both phases conducts as its melt (water's) toward a warmer
// neighbour and as its solid toward a colder one.
fn facing(k: f32, neighbour_warmer: bool) -> f32 {
    if (k < 0.0) {
        if (neighbour_warmer) { return P.k_w; }
        return -k;
    }
    return k;
}

// The largest conductivity it may present (diffusion.rs `largest_facing`).
fn largest_facing(k: f32) -> f32 {
    if (k < 0.0) { return max(-k, P.k_w); }
    return k;
}

// The harmonic-mean pair conductivity 2 k_i k_j / (k_i + k_j) (diffusion.rs
// `pair_conductivity`); a particle held at a fixed temperature is a perfect conductor
// (the CPU's entry +inf): 2 k of the other, and nothing between two of them.
fn pair_k(ki: f32, hi: bool, kj: f32, hj: bool) -> f32 {
    if (hi && hj) { return 0.0; }
    if (hi) { return 2.0 * kj; }
    if (hj) { return 2.0 * ki; }
    if (ki == kj) { return ki; }
    let s = ki + kj;
    if (s > 0.0) { return 2.0 * (ki * kj) / s; }
    return 0.0;
}

// On the melting plateau of its curve (thermal's `on_plateau`): T = T_m while heat
// changes beta; Newton's exchange is explicit there. Ice and snow 0 <= e < L; with
// freezing on, water 0 < e <= L (it holds e - L).
fn on_plateau(i: u32) -> bool {
    let s = hf[hfi(H_S, i)];
    let kind = hf[hfi(H_KIND, i)];
    if (kind == KIND_WATER) { return P.freezing != 0u && s <= 0.0 && s > -P.latent; }
    return kind == KIND_MELTS && s >= 0.0 && s < P.latent;
}

// The geometric factor of the pair (i, j) at squared distance r2 and offset r: the
// kernel Laplacian times the surface correction c_ij (1 between two full
// neighbourhoods).
fn pair_factor(qi: array<f32, 6>, qi_id: bool, j: u32, r: vec3<f32>, r2: f32) -> f32 {
    let w = heat_lap(sqrt(r2));
    let qj = q_of(j);
    var cij = 1.0;
    if (!(qi_id && q_is_identity(qj))) {
        var s: array<f32, 6>;
        for (var k = 0u; k < 6u; k++) { s[k] = qi[k] + qj[k]; }
        cij = pair_correction(s, r, r2);
    }
    return w * cij;
}

// Each particle's heat neighbours (every particle within H_h, in the order of the grid's
// cells and runs) and their geometric factors, once per heat stage (the positions do not
// change within it): the sub-steps' sums read the list instead of searching the grid
// (the same terms in the same order). The list shares the water's rows (`nbj`, `nbf`,
// slot-major), which the water's step rebuilds after the heat stage; a particle with
// more than P.heat_slots neighbours keeps its count (over the slots) and is summed by
// the search.
@compute @workgroup_size(64)
fn heat_pairs(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let xi = pos[i].xyz;
    let qi = q_of(i);
    let qi_id = q_is_identity(qi);
    let hh2 = P.hh * P.hh;
    var count = 0u;
    let c = cell_of(xi);
    let reach = i32(P.heat_reach);
    let sorted = sorted_at();
    for (var q = 0; q < cells_around(reach); q++) {
        let cc = cell_around(c, reach, q);
        if (cell_beyond(xi, cc, hh2)) { continue; }
        let run = cell_run(cc);
        for (var t = run.x; t < run.y; t++) {
            let j = ints[sorted + t];
            if (j == i) { continue; }
            let pj = pos[j].xyz;
            if (any(cell_of(pj) != cc)) { continue; }
            let r = pj - xi;
            let r2 = dot(r, r);
            if (r2 >= hh2) { continue; }
            if (count < P.heat_slots) {
                nbj[nb_at(i, count)] = j;
                nbf[nb_at(i, count)] = pair_factor(qi, qi_id, j, r, r2);
            }
            count++;
        }
    }
    hf[hfi(H_HN, i)] = f32(count);
}

// The conduction term of pair (i, j) with geometric factor wc (`pair_factor`):
// (power, its rate's diagonal).
fn pair_conduction(ti: f32, vi: f32, ki: f32, hi: bool, ki_max: f32, j: u32, wc: f32) -> vec2<f32> {
    let tj = hf[hfi(H_T, j)];
    let vj = hf[hfi(H_VOL, j)];
    if (P.heat_formulation == 0u) {
        // Cleary & Monaghan (1999, eq. 22): V_i V_j kbar (T_j - T_i) gamma lapW, kbar the
        // harmonic mean of the conductivities each particle presents to the other.
        let vw = (vi * vj) * wc;
        let kj = conduction_entry(j);
        let hj = held(j);
        var k: f32;
        var k_max: f32;
        if (ki >= 0.0 && kj >= 0.0) {
            k = pair_k(ki, hi, kj, hj);
            k_max = k;
        } else {
            k = pair_k(facing(ki, tj > ti), hi, facing(kj, ti > tj), hj);
            k_max = pair_k(ki_max, hi, largest_facing(kj), hj);
        }
        return vec2<f32>((vw * k) * (tj - ti), vw * k_max);
    }
    let wv = wc * vj;
    return vec2<f32>(wv * (tj - ti), wv);
}

@compute @workgroup_size(64)
fn heat_powers(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let xi = pos[i].xyz;
    let mi = pos[i].w;
    let ti = hf[hfi(H_T, i)];
    let vi = hf[hfi(H_VOL, i)];
    let ki = conduction_entry(i);
    let hi = held(i);
    let ki_max = largest_facing(ki);
    var power = 0.0;
    var diag = 0.0;
    let count = u32(hf[hfi(H_HN, i)]);
    if (count <= P.heat_slots) {
        for (var e = 0u; e < count; e++) {
            let t = pair_conduction(ti, vi, ki, hi, ki_max, nbj[nb_at(i, e)], nbf[nb_at(i, e)]);
            power += t.x;
            diag += t.y;
        }
    } else {
        let qi = q_of(i);
        let qi_id = q_is_identity(qi);
        let hh2 = P.hh * P.hh;
        let c = cell_of(xi);
        let reach = i32(P.heat_reach);
        let sorted = sorted_at();
        for (var q = 0; q < cells_around(reach); q++) {
            let cc = cell_around(c, reach, q);
            if (cell_beyond(xi, cc, hh2)) { continue; }
            let run = cell_run(cc);
            for (var t = run.x; t < run.y; t++) {
                let j = ints[sorted + t];
                if (j == i) { continue; }
                let pj = pos[j].xyz;
                if (any(cell_of(pj) != cc)) { continue; }
                let r = pj - xi;
                let r2 = dot(r, r);
                if (r2 >= hh2) { continue; }
                let tc = pair_conduction(ti, vi, ki, hi, ki_max, j, pair_factor(qi, qi_id, j, r, r2));
                power += tc.x;
                diag += tc.y;
            }
        }
    }
    let mc = mi * hf[hfi(H_C, i)];
    var pc: f32;
    var rate: f32;
    if (P.heat_formulation == 0u) {
        pc = power;
        rate = diag / mc;
    } else {
        // The seed form: the particle's own diffusivity.
        let alpha = hf[hfi(H_ALPHA, i)];
        pc = mc * alpha * power;
        rate = alpha * diag;
    }
    let ha = hf[hfi(H_HA, i)] * hf[hfi(H_AAIR, i)];
    let hg = hf[hfi(H_HG, i)] * hf[hfi(H_AGND, i)];
    let hc = hf[hfi(H_HC, i)] * hf[hfi(H_ACONT, i)];
    var newton = (ha + hg + hc) / mc;
    // Exact on the sensible branches, explicit on the melting plateau.
    let plateau = on_plateau(i);
    var phi = 1.0;
    if (P.has_radiation != 0u) {
        let r = radiation_power(i, ti, mc, ha, hg, hc, plateau);
        phi = r.y;
        hf[hfi(H_PR, i)] = r.x;
        newton = r.z;
    } else if (!plateau) {
        phi = relax(P.sdt * newton);
    }
    hf[hfi(H_PC, i)] = pc;
    hf[hfi(H_PA, i)] = ha * (P.t_air - ti) * phi;
    hf[hfi(H_PG, i)] = hg * (P.t_ground - ti) * phi;
    hf[hfi(H_PK, i)] = hc * (P.t_cont - ti) * phi;
    if (hi) {
        hf[hfi(H_RC, i)] = 0.0;
        hf[hfi(H_RN, i)] = 0.0;
    } else {
        hf[hfi(H_RC, i)] = P.sf * rate * hf[hfi(H_RB, i)];
        hf[hfi(H_RN, i)] = P.sf * newton;
    }
}

// The water's e - L rounded to a multiple of 2^-32 J/kg (1e-13 K; a change only where
// |e - L| < 2^-9 J/kg, within 5e-7 K of the melting point): the host's e = L + (e - L)
// in double precision is then exact, so that the state read back (a checkpoint) uploads
// again to the very same values.
fn on_water_grid(s: f32) -> f32 {
    return round(s * 4294967296.0) / 4294967296.0;
}

// e += S_f dt P / m and the temperature from the particle's enthalpy curve
// (crate::materials' EnthalpyCurve, SPEC 3.5): water T = T_m + (e - L)/c_w (the device
// holds e - L); ice and snow (the device holds e) T = T_m + e/c_s below the plateau, T_m
// on it (0 <= e <= L) and water once e >= L (SPEC 3.6: the particle melts, flagged for
// the host's hand-over, and holds e - L from then on); rigid T = T_m + e/c_s. With
// freezing on, water on its plateau (0 < e <= L) is at T_m, and water that has given up
// all its latent heat (e <= 0) freezes: ice with ice's constants from then on, flagged
// for the host's hand-over (the CPU's EnthalpyCurve::phase_after).
@compute @workgroup_size(64)
fn heat_update(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    if (held(i)) { return; }
    var total = hf[hfi(H_PC, i)] + hf[hfi(H_PA, i)] + hf[hfi(H_PG, i)] + hf[hfi(H_PK, i)];
    if (P.has_radiation != 0u) { total += hf[hfi(H_PR, i)]; }
    var s = hf[hfi(H_S, i)] + P.sdt * total / pos[i].w;
    let kind = hf[hfi(H_KIND, i)];
    var t: f32;
    if (kind == KIND_WATER && P.freezing != 0u && s + P.latent <= 0.0) {
        // Frozen: it has given up all its latent heat (e <= 0, SPEC 3.6 with freezing
        // on); ice from now on, holding e, with ice's constants.
        s = s + P.latent;
        t = P.t_melt + s / P.c_ice;
        hf[hfi(H_KIND, i)] = KIND_MELTS;
        hf[hfi(H_K, i)] = P.k_ice;
        hf[hfi(H_C, i)] = P.c_ice;
        hf[hfi(H_HA, i)] = P.ice_h.x;
        hf[hfi(H_HG, i)] = P.ice_h.y;
        hf[hfi(H_HC, i)] = P.ice_h.z;
        hf[hfi(H_ALPHA, i)] = P.alpha_ice;
        hf[hfi(H_RB, i)] = P.ice_h.w;
        hf[hfi(H_ALB, i)] = P.rad_mat.z;
        hf[hfi(H_EMI, i)] = P.rad_mat.w;
        atomicOr(&ctl[C_FLAGS], FLAG_FREEZE);
        atomicAdd(&ctl[C_FROZEN], 1u);
    } else if (kind == KIND_WATER) {
        s = on_water_grid(s);
        if (P.freezing != 0u && s <= 0.0) {
            // Freezing: on the plateau (0 < e <= L).
            t = P.t_melt;
        } else {
            t = P.t_melt + s / P.c_w;
        }
    } else if (kind == KIND_MELTS && s >= P.latent) {
        // Melted: water from now on, with water's constants.
        s = on_water_grid(s - P.latent);
        t = P.t_melt + s / P.c_w;
        hf[hfi(H_KIND, i)] = KIND_WATER;
        hf[hfi(H_K, i)] = P.k_w;
        hf[hfi(H_C, i)] = P.c_w;
        hf[hfi(H_HA, i)] = P.h_air;
        hf[hfi(H_HG, i)] = P.h_ground;
        hf[hfi(H_HC, i)] = P.h_cont;
        hf[hfi(H_ALPHA, i)] = P.alpha_w;
        hf[hfi(H_RB, i)] = P.rate_bound;
        hf[hfi(H_ALB, i)] = P.rad_mat.x;
        hf[hfi(H_EMI, i)] = P.rad_mat.y;
        atomicOr(&ctl[C_FLAGS], FLAG_MELT);
        atomicAdd(&ctl[C_MELTED], 1u);
    } else if (kind == KIND_MELTS && s >= 0.0) {
        t = P.t_melt;
    } else {
        t = P.t_melt + s / hf[hfi(H_C, i)];
    }
    hf[hfi(H_S, i)] = s;
    hf[hfi(H_T, i)] = t;
    if (!is_finite(s) || !is_finite(t) || t < P.t_lo || t > P.t_hi) {
        atomicOr(&ctl[C_FLAGS], FLAG_HEAT);
    }
}

fn heat_tree(lid: u32, v: vec4<f32>, take_max: bool) -> vec4<f32> {
    // A tree before may still be read (its result, heat_tmp[0]).
    workgroupBarrier();
    heat_tmp[lid] = v;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s = s / 2u) {
        if (lid < s) {
            if (take_max) {
                heat_tmp[lid] = max(heat_tmp[lid], heat_tmp[lid + s]);
            } else {
                heat_tmp[lid] = heat_tmp[lid] + heat_tmp[lid + s];
            }
        }
        workgroupBarrier();
    }
    return heat_tmp[0];
}

fn heat_groups() -> u32 { return (P.n + RWG - 1u) / RWG; }

@compute @workgroup_size(256)
fn heat_reduce_rates(@builtin(local_invocation_id) lid: vec3<u32>,
                     @builtin(global_invocation_id) gid: vec3<u32>,
                     @builtin(workgroup_id) wid: vec3<u32>) {
    var v = vec4<f32>(0.0);
    if (gid.x < P.n) { v = vec4<f32>(hf[hfi(H_RC, gid.x)], hf[hfi(H_RN, gid.x)], 0.0, 0.0); }
    let m = heat_tree(lid.x, v, true);
    if (lid.x == 0u) {
        partials[wid.x] = m.x;
        partials[heat_groups() + wid.x] = m.y;
    }
}

@compute @workgroup_size(1)
fn heat_rates_finish() {
    let groups = heat_groups();
    var rc = 0.0;
    var rn = 0.0;
    for (var g = 0u; g < groups; g++) {
        rc = max(rc, partials[g]);
        rn = max(rn, partials[groups + g]);
    }
    atomicStore(&ctl[C_HEAT_RC], bitcast<u32>(rc));
    atomicStore(&ctl[C_HEAT_RN], bitcast<u32>(rn));
}

// The first particle (smallest index) whose conduction rate is the largest, as the CPU's
// scan finds it, for the messages naming the limit's material (an integer atomic min: the
// same particle whatever the order of the invocations).
@compute @workgroup_size(64)
fn heat_rate_argmax(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n || held(i)) { return; }
    let rc = bitcast<f32>(atomicLoad(&ctl[C_HEAT_RC]));
    if (rc > 0.0 && hf[hfi(H_RC, i)] == rc) { atomicMin(&ctl[C_RC_ARG], i); }
}

// Air, ground, container, sources (the conduction out of held particles) and radiation.
@compute @workgroup_size(256)
fn heat_reduce_sums(@builtin(local_invocation_id) lid: vec3<u32>,
                    @builtin(global_invocation_id) gid: vec3<u32>,
                    @builtin(workgroup_id) wid: vec3<u32>) {
    var v = vec4<f32>(0.0);
    var w = vec4<f32>(0.0);
    let i = gid.x;
    if (i < P.n) {
        if (hf[hfi(H_FIXED, i)] != 0.0) {
            v = vec4<f32>(0.0, 0.0, 0.0, -hf[hfi(H_PC, i)]);
        } else {
            v = vec4<f32>(hf[hfi(H_PA, i)], hf[hfi(H_PG, i)], hf[hfi(H_PK, i)], 0.0);
            if (P.has_radiation != 0u) { w.x = hf[hfi(H_PR, i)]; }
        }
    }
    let s = heat_tree(lid.x, v, false);
    let r = heat_tree(lid.x, w, false);
    if (lid.x == 0u) {
        let groups = heat_groups();
        for (var k = 0u; k < 4u; k++) { partials[k * groups + wid.x] = s[k]; }
        partials[4u * groups + wid.x] = r.x;
    }
}

@compute @workgroup_size(1)
fn heat_sums_finish() {
    let groups = heat_groups();
    let slot = atomicLoad(&ctl[C_HEAT_SUB]);
    for (var k = 0u; k < 5u; k++) {
        var s = 0.0;
        for (var g = 0u; g < groups; g++) { s += partials[k * groups + g]; }
        hf[heat_sums_at(slot) + k] = s;
    }
    atomicStore(&ctl[C_HEAT_SUB], slot + 1u);
}

// ---- Radiation (crate::thermal::radiation) ----

// Stefan–Boltzmann constant, W/(m^2 K^4) (CODATA 2018; radiation.rs STEFAN_BOLTZMANN).
const STEFAN_BOLTZMANN: f32 = 5.670374419e-8;
// Larger than any ray parameter: an axis the ray does not cross.
const NEVER: f32 = 3.0e38;

// The lattice cell of cell size d that holds x (radiation.rs `cell`; relative positions,
// the scene's centre a multiple of d: the CPU's cells offset by a whole number), taken
// from x / h with h = 2 d (fluid's kernel support), so that it lies in the grid cell
// `cell_of(x)` whatever the division's rounding: floor(floor(2 u) / 2) = floor(u).
fn rad_cell(x: vec3<f32>) -> vec3<i32> {
    return vec3<i32>(floor((x / P.h) * 2.0));
}

// The grid cell (of size h = 2 d) that holds lattice cell k.
fn grid_cell_of_lattice(k: vec3<i32>) -> vec3<i32> {
    return vec3<i32>(floor(vec3<f32>(k) * 0.5));
}

// A cell whose centre is a site of the container's walls (radiation.rs `geometry_into`:
// inside the box grown by the walls' layers, except upward, and not inside the box, open
// at the top). `rad_cmin.w`: the walls' thickness, m.
fn wall_cell(k: vec3<i32>) -> bool {
    let c = (vec3<f32>(k) + 0.5) * P.d;
    let lo = P.rad_cmin.xyz;
    let hi = P.rad_cmax.xyz;
    let m = P.rad_cmin.w;
    let olo = lo - vec3<f32>(m);
    let ohi = vec3<f32>(hi.x + m, hi.y, hi.z + m);
    let band = all(c > olo) && all(c < ohi);
    let inside = c.x > lo.x && c.x < hi.x && c.y > lo.y && c.z > lo.z && c.z < hi.z;
    return band && !inside;
}

// Occupied: a wall, or a particle of any phase in cell k (the neighbour search's grid
// holds every particle; cells of h = 2 d hold whole cells of d).
fn occupied(k: vec3<i32>) -> bool {
    if (P.has_rad_walls != 0u && wall_cell(k)) { return true; }
    let run = cell_run(grid_cell_of_lattice(k));
    let sorted = sorted_at();
    for (var t = run.x; t < run.y; t++) {
        let j = ints[sorted + t];
        if (all(rad_cell(pos[j].xyz) == k)) { return true; }
    }
    return false;
}

fn occ_include(k: vec3<i32>) {
    for (var a = 0u; a < 3u; a++) {
        let w = u32(k[a] + OCC_BIAS);
        atomicMin(&ctl[C_OCC_LO + a], w);
        atomicMax(&ctl[C_OCC_HI + a], w);
    }
}

// The box of the occupied cells (integer atomics: the same box in any order), walls
// included; the rays leave the grid once outside it.
@compute @workgroup_size(64)
fn occupancy_bounds(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i == 0u && P.has_rad_walls != 0u) {
        let m = P.rad_cmin.w;
        let lo = P.rad_cmin.xyz - vec3<f32>(m);
        let hi = P.rad_cmax.xyz;
        occ_include(rad_cell(lo));
        occ_include(rad_cell(vec3<f32>(hi.x + m, hi.y, hi.z + m)));
    }
    if (i >= P.n) { return; }
    occ_include(rad_cell(pos[i].xyz));
}

fn occ_corner(at: u32) -> vec3<i32> {
    return vec3<i32>(
        i32(atomicLoad(&ctl[at])) - OCC_BIAS,
        i32(atomicLoad(&ctl[at + 1u])) - OCC_BIAS,
        i32(atomicLoad(&ctl[at + 2u])) - OCC_BIAS);
}

// One axis of the voxel traversal: (step, first crossing, crossing interval) in cells,
// from the start's place `f` within its cell (0 .. 1) and the ray's component `s`.
fn ray_axis(s: f32, f: f32) -> vec3<f32> {
    if (s > 0.0) { return vec3<f32>(1.0, (1.0 - f) / s, 1.0 / s); }
    if (s < 0.0) { return vec3<f32>(-1.0, f / -s, -1.0 / s); }
    return vec3<f32>(0.0, NEVER, NEVER);
}

// True when the ray towards the sun from the centre of the face with outward normal `n`
// of cell `k0 - n`, a millionth of a spacing into cell `k0` beyond it, meets an occupied
// cell before it leaves the box [lo, hi] (radiation.rs `blocked`, Amanatides & Woo 1987;
// on ties the x crossing first, then y).
fn shadowed(k0: vec3<i32>, n: vec3<i32>, lo: vec3<i32>, hi: vec3<i32>) -> bool {
    let s = P.sun.xyz;
    let f = vec3<f32>(0.5) - vec3<f32>(n) * (0.5 - 1e-6);
    let ax = ray_axis(s.x, f.x);
    let ay = ray_axis(s.y, f.y);
    let az = ray_axis(s.z, f.z);
    let step = vec3<i32>(i32(ax.x), i32(ay.x), i32(az.x));
    var t = vec3<f32>(ax.y, ay.y, az.y);
    let dt = vec3<f32>(ax.z, ay.z, az.z);
    var k = k0;
    // Each crossing moves one cell along one axis, never back: the box's side lengths
    // bound the crossings before the ray leaves it.
    let cap = (hi.x - lo.x) + (hi.y - lo.y) + (hi.z - lo.z) + 3;
    for (var it = 0; it < cap; it++) {
        if (any(k < lo) || any(k > hi)) { return false; }
        if (occupied(k)) { return true; }
        if (t.x <= t.y && t.x <= t.z) {
            k.x += step.x;
            t.x += dt.x;
        } else if (t.y <= t.z) {
            k.y += step.y;
            t.y += dt.y;
        } else {
            k.z += step.z;
            t.z += dt.z;
        }
    }
    return false;
}

// Each particle's radiating areas (radiation.rs `geometry_into`): a face is exposed when
// the cell beyond it is empty and, for a downward face, the particle does not rest on the
// ground; its sky view factor (1 + cos beta) / 2 (Liu & Jordan 1963); lit, with Lambert's
// cos = n . s, when it faces the sun and its ray reaches the sky.
@compute @workgroup_size(64)
fn radiation_geometry(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let x = pos[i].xyz;
    let k = rad_cell(x);
    let on_gr = P.has_heat_ground != 0u && on_ground_face(x);
    // The grid's box: the occupied cells' and one cell more on every side.
    let lo = occ_corner(C_OCC_LO) - vec3<i32>(1);
    let hi = occ_corner(C_OCC_HI) + vec3<i32>(1);
    let face = P.d * P.d;
    var faces = 0.0;
    var sky = 0.0;
    var lit = 0.0;
    // +x, -x, +y, -y, +z, -z (radiation.rs FACES).
    for (var q = 0u; q < 6u; q++) {
        let a = q / 2u;
        var sgn = 1;
        if (q % 2u == 1u) { sgn = -1; }
        let n = vec3<i32>(select(0, sgn, a == 0u), select(0, sgn, a == 1u), select(0, sgn, a == 2u));
        if (occupied(k + n) || (n.y == -1 && on_gr)) { continue; }
        faces += face;
        sky += face * 0.5 * (1.0 + f32(n.y));
        if (P.has_sun != 0u) {
            let c = dot(vec3<f32>(n), P.sun.xyz);
            if (c > 0.0 && !shadowed(k + n, n, lo, hi)) { lit += face * c; }
        }
    }
    hf[hfi(H_RF, i)] = faces;
    hf[hfi(H_RS, i)] = sky;
    hf[hfi(H_RL, i)] = lit;
}

// The longwave coefficient eps sigma (T_env^2 + T^2)(T_env + T), W/(m^2 K): the
// linearisation of eps sigma (T_env^4 - T^4) = h_r (T_env - T).
fn longwave_h(emissivity: f32, t_env: f32, t: f32) -> f32 {
    return emissivity * STEFAN_BOLTZMANN * (t_env * t_env + t * t) * (t_env + t);
}

// Particle i's radiation power (x, W), the relaxation factor of its Newton terms with the
// longwave's (y) and its Newton stability rate (z, 1/s), at temperature t, m c, and the
// air's, ground's and container's h A (thermal/mod.rs, `compute_powers`): absorbed
// sunlight (1 - albedo)(I_b A_sun + I_d A_sky), explicit; the longwave exchange
// eps sigma A_faces (T_env^4 - T^4), T_env^4 = (A_sky T_sky^4 + (A_faces - A_sky) T_air^4)
// / A_faces, as h_r A_faces (T_env - T) with h_r at the sub-step's midpoint temperature
// predicted from its start, relaxed with the Newton terms; the rate takes h_r at the
// reference temperature (4 eps sigma T_ref^3).
fn radiation_power(i: u32, t: f32, mc: f32, ha: f32, hg: f32, hc: f32, plateau: bool) -> vec3<f32> {
    let a_faces = hf[hfi(H_RF, i)];
    let a_sky = hf[hfi(H_RS, i)];
    let emissivity = hf[hfi(H_EMI, i)];
    var shortwave = 0.0;
    if (P.has_sun != 0u) {
        shortwave = (1.0 - hf[hfi(H_ALB, i)]) * (P.sun.w * hf[hfi(H_RL, i)] + P.rad.x * a_sky);
    }
    var t_env = t;
    var hr_area = 0.0;
    if (a_faces > 0.0 && emissivity > 0.0) {
        if (P.sky_is_air != 0u) {
            t_env = P.t_air;
        } else {
            let sky2 = P.rad.y * P.rad.y;
            let air2 = P.t_air * P.t_air;
            t_env = sqrt(sqrt((a_sky * (sky2 * sky2) + (a_faces - a_sky) * (air2 * air2)) / a_faces));
        }
        let hr0 = longwave_h(emissivity, t_env, t) * a_faces;
        if (plateau || P.sdt <= 0.0) {
            hr_area = hr0;
        } else {
            let phi0 = relax(P.sdt * ((ha + hg + hc + hr0) / mc));
            let gain = (ha * (P.t_air - t) + hg * (P.t_ground - t) + hc * (P.t_cont - t)
                + hr0 * (t_env - t)) * phi0 + shortwave;
            let t_mid = max(t + 0.5 * P.sdt * gain / mc, 0.5 * t);
            hr_area = longwave_h(emissivity, t_env, t_mid) * a_faces;
        }
    }
    var phi = 1.0;
    if (!plateau) { phi = relax(P.sdt * ((ha + hg + hc + hr_area) / mc)); }
    let t_ref = P.rad.z;
    let hr_ref = 4.0 * emissivity * STEFAN_BOLTZMANN * (t_ref * t_ref * t_ref) * a_faces;
    return vec3<f32>(shortwave + hr_area * (t_env - t) * phi, phi, (ha + hg + hc + hr_ref) / mc);
}

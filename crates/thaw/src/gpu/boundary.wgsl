// The ground and container walls as the CPU models them (fluid/boundary.rs): particles on
// the voxel lattice `(k + 1/2) d`, two layers deep outside the fluid domain, each of
// volume V_b = d^3 (Akinci et al. 2012 boundary particles, volume as in boundary.rs).

// Sums over the wall particles within the support of a water particle, computed once a
// step (in the densities pass) and kept for the forces.
struct WallSums {
    w: f32,          // sum_b V_b W_kb
    g: vec3<f32>,    // sum_b V_b grad W_kb
    g2: f32,         // sum_b V_b |grad W_kb|^2
    count: u32,      // wall particles within the support
    // The viscous wall friction of Akinci et al. (2012, eq. 13) is
    // sum_b V_b (v_k . x_kb) / (|x_kb|^2 + 0.01 h^2) grad W_kb = M v_k with the symmetric
    // M = sum_b V_b s(r) x_kb x_kb^T / (|x_kb|^2 + 0.01 h^2) (grad W = x s(r)):
    // its diagonal and its off-diagonal (xy, xz, yz).
    m_diag: vec3<f32>,
    m_off: vec3<f32>,
    adh: vec3<f32>,  // Akinci et al. (2013, eq. 6) adhesion over m_k, N/kg
}

// Akinci et al. (2013, eq. 7) adhesion kernel, 1/m^3.25... as forces.rs's AdhesionKernel.
fn adhesion_a(r: f32) -> f32 {
    let h = P.h;
    if (r >= h || 2.0 * r <= h) { return 0.0; }
    let s = -4.0 * r * r / h + 6.0 * r - 2.0 * h;
    if (s <= 0.0) { return 0.0; }
    return P.adh_k * pow(s, 0.25);
}

// Iwasaki et al. (2010) interfacial weight, as forces.rs's InterfacialWeight.
fn interfacial_w(r2: f32) -> f32 {
    let h2 = P.h * P.h;
    if (r2 >= h2) { return 0.0; }
    let s = 1.0 - r2 / h2;
    return s * s / (r2 + P.interf_eps2);
}

// One wall particle at offset r = x_k - x_b (|r| < h).
fn wall_add(a: ptr<function, WallSums>, r: vec3<f32>) {
    let r2 = dot(r, r);
    let rl = sqrt(r2);
    let s = kernel_s(rl);
    let gr = r * s;
    (*a).w += P.vb * kernel_w(rl);
    (*a).g += gr * P.vb;
    (*a).g2 += P.vb * dot(gr, gr);
    (*a).count += 1u;
    let f = P.vb * s / (r2 + 0.01 * P.h * P.h);
    (*a).m_diag += r * r * f;
    (*a).m_off += vec3<f32>(r.x * r.y, r.x * r.z, r.y * r.z) * f;
    // Adhesion -beta m_k rho_0 V_b A(r) x^_kb (Akinci et al. 2013, eq. 6), over m_k.
    if (P.beta_wall != 0.0 && r2 > 0.0) {
        (*a).adh += r * (-P.beta_wall * P.rest_density * P.vb * adhesion_a(rl) / rl);
    }
}

// M v of WallSums.
fn wall_friction(m_diag: vec3<f32>, m_off: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(
        m_diag.x * v.x + m_off.x * v.y + m_off.y * v.z,
        m_off.x * v.x + m_diag.y * v.y + m_off.z * v.z,
        m_off.y * v.x + m_off.z * v.y + m_diag.z * v.z,
    );
}

// The wall particles near x: Walls::for_each_near of boundary.rs. Of the 5 lattice points
// around x on each axis only those in the walls' band and within the support are visited.
fn walls(x: vec3<f32>) -> WallSums {
    var a = WallSums(0.0, vec3<f32>(0.0), 0.0, 0u, vec3<f32>(0.0), vec3<f32>(0.0),
        vec3<f32>(0.0));
    let d = P.d;
    let h = P.h;
    let r2max = h * h;
    let wall = 2.0 * d;
    if (P.has_container != 0u) {
        let cmin = P.cont_min.xyz;
        let cmax = P.cont_max.xyz;
        let m = wall + h;
        let near_box = x.x > cmin.x - m && x.x < cmax.x + m && x.z > cmin.z - m
            && x.z < cmax.z + m && x.y > cmin.y - m && x.y < cmax.y + h;
        let inner = x.x > cmin.x + h && x.x < cmax.x - h && x.z > cmin.z + h
            && x.z < cmax.z - h && x.y > cmin.y + h;
        if (near_box && !inner) {
            let k = floor(x / d);
            var off: array<vec3<f32>, 5>;
            var ins: array<vec3<bool>, 5>;
            var lo = vec3<i32>(5);
            var hi = vec3<i32>(0);
            let top = vec3<f32>(cmax.x + wall, cmax.y, cmax.z + wall);
            for (var t = 0; t < 5; t++) {
                let q = (k + vec3<f32>(f32(t - 2)) + 0.5) * d;
                off[t] = x - q;
                let band = (q > cmin - wall) & (q < top) & (abs(x - q) < vec3<f32>(h));
                ins[t] = (q > cmin) & ((q < cmax) | vec3<bool>(false, true, false));
                // The band within the support is an interval of t on each axis.
                lo = select(lo, min(lo, vec3<i32>(t)), band);
                hi = select(hi, max(hi, vec3<i32>(t + 1)), band);
            }
            for (var i = lo.x; i < hi.x; i++) {
                for (var j = lo.y; j < hi.y; j++) {
                    let rxy = off[i].x * off[i].x + off[j].y * off[j].y;
                    if (rxy >= r2max) { continue; }
                    let in_xy = ins[i].x && ins[j].y;
                    for (var l = lo.z; l < hi.z; l++) {
                        let r = vec3<f32>(off[i].x, off[j].y, off[l].z);
                        if (!(in_xy && ins[l].z) && dot(r, r) < r2max) {
                            wall_add(&a, r);
                        }
                    }
                }
            }
        }
    }
    if (P.has_ground != 0u) {
        let g = P.ground;
        if (x.y - g < h) {
            let kx = floor(x.x / d);
            let kz = floor(x.z / d);
            let cmin = P.cont_min.xyz;
            let cmax = P.cont_max.xyz;
            for (var i = -2; i <= 2; i++) {
                for (var l = -2; l <= 2; l++) {
                    let px = (kx + f32(i) + 0.5) * d;
                    let pz = (kz + f32(l) + 0.5) * d;
                    if (P.has_container != 0u) {
                        let under = px > cmin.x - wall && px < cmax.x + wall
                            && pz > cmin.z - wall && pz < cmax.z + wall;
                        if (under && cmin.y <= g + 1e-9 * d) { continue; }
                    }
                    for (var layer = 0; layer < 2; layer++) {
                        let p = vec3<f32>(px, g - (f32(layer) + 0.5) * d, pz);
                        let r = x - p;
                        if (dot(r, r) < r2max) { wall_add(&a, r); }
                    }
                }
            }
        }
    }
    return a;
}

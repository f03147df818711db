// The ground and container walls as the CPU models them (fluid/boundary.rs): particles on
// the voxel lattice `(k + 1/2) d`, two layers deep outside the fluid domain, each of
// volume V_b = d^3 (Akinci et al. 2012 boundary particles, volume as in boundary.rs).

// Sums over the wall particles within the support of a water particle.
struct WallSums {
    w: f32,          // sum_b V_b W_kb
    g: vec3<f32>,    // sum_b V_b grad W_kb
    g2: f32,         // sum_b V_b |grad W_kb|^2
    count: u32,      // wall particles within the support
    fric: vec3<f32>, // sum_b V_b (v_k . x_kb) / (|x_kb|^2 + 0.01 h^2) grad W_kb
    adh: vec3<f32>,  // Akinci et al. (2013, eq. 6) adhesion, N
}

// Akinci et al. (2013, eq. 7) adhesion kernel, 1/m^3.25... as forces.rs's AdhesionKernel.
fn adhesion_a(r: f32) -> f32 {
    let h = P.h;
    if (r >= h || 2.0 * r <= h) { return 0.0; }
    let s = -4.0 * r * r / h + 6.0 * r - 2.0 * h;
    if (s <= 0.0) { return 0.0; }
    return P.adh_k * pow(s, 0.25);
}

// One wall particle at offset r = x_k - x_b (|r| < h).
fn wall_add(a: ptr<function, WallSums>, r: vec3<f32>, v: vec3<f32>, mk: f32) {
    let r2 = dot(r, r);
    let rl = sqrt(r2);
    let s = kernel_s(rl);
    let gr = r * s;
    (*a).w += P.vb * kernel_w(rl);
    (*a).g += gr * P.vb;
    (*a).g2 += P.vb * dot(gr, gr);
    (*a).count += 1u;
    let reg = 0.01 * P.h * P.h;
    (*a).fric += gr * (P.vb * dot(v, r) / (r2 + reg));
    // Adhesion -beta m_k rho_0 V_b A(r) x^_kb (Akinci et al. 2013, eq. 6).
    if (P.beta_wall != 0.0 && r2 > 0.0) {
        (*a).adh += r * (-P.beta_wall * mk * P.rest_density * P.vb * adhesion_a(rl) / rl);
    }
}

// The wall particles near x (velocity v, mass mk): Walls::for_each_near of boundary.rs.
fn walls(x: vec3<f32>, v: vec3<f32>, mk: f32) -> WallSums {
    var a = WallSums(0.0, vec3<f32>(0.0), 0.0, 0u, vec3<f32>(0.0), vec3<f32>(0.0));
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
            var band: array<vec3<bool>, 5>;
            var ins: array<vec3<bool>, 5>;
            for (var t = 0; t < 5; t++) {
                let q = (k + vec3<f32>(f32(t - 2)) + 0.5) * d;
                off[t] = x - q;
                let top = vec3<f32>(cmax.x + wall, cmax.y, cmax.z + wall);
                band[t] = (q > cmin - wall) & (q < top);
                ins[t] = (q > cmin) & ((q < cmax) | vec3<bool>(false, true, false));
            }
            for (var i = 0; i < 5; i++) {
                if (!band[i].x) { continue; }
                for (var j = 0; j < 5; j++) {
                    let rxy = off[i].x * off[i].x + off[j].y * off[j].y;
                    if (!band[j].y || rxy >= r2max) { continue; }
                    let in_xy = ins[i].x && ins[j].y;
                    for (var l = 0; l < 5; l++) {
                        let r = vec3<f32>(off[i].x, off[j].y, off[l].z);
                        if (band[l].z && !(in_xy && ins[l].z) && dot(r, r) < r2max) {
                            wall_add(&a, r, v, mk);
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
                        if (dot(r, r) < r2max) { wall_add(&a, r, v, mk); }
                    }
                }
            }
        }
    }
    return a;
}

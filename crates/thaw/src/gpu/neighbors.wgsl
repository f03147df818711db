// Neighbour search: a counting sort of the particles by grid cell (cells of the kernel
// support h, hashed into a table of T buckets). Integer atomics count the particles of each
// bucket; an exclusive scan gives each bucket its start; particles are scattered into
// their bucket and each bucket is then sorted by particle index, so the order of the
// candidates (and of every sum over them) does not depend on the scatter's timing.

var<workgroup> scan_tmp: array<u32, 256>;

@compute @workgroup_size(64)
fn grid_count(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let key = bucket(cell_of(pos[i].xyz));
    ints[i] = key;
    atomicAdd(&cells[key], 1u);
}

// Exclusive scan of the bucket counts within blocks of 256 (Hillis & Steele 1986).
@compute @workgroup_size(256)
fn scan_blocks(@builtin(global_invocation_id) gid: vec3<u32>,
               @builtin(local_invocation_id) lid: vec3<u32>,
               @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    var v = 0u;
    if (i < table_size()) { v = atomicLoad(&cells[i]); }
    scan_tmp[lid.x] = v;
    workgroupBarrier();
    for (var s = 1u; s < 256u; s = s * 2u) {
        var add = 0u;
        if (lid.x >= s) { add = scan_tmp[lid.x - s]; }
        workgroupBarrier();
        scan_tmp[lid.x] += add;
        workgroupBarrier();
    }
    if (i < table_size()) { ints[starts_at() + i] = scan_tmp[lid.x] - v; }
    if (lid.x == 255u) { blocks[wid.x] = scan_tmp[255]; }
}

// Exclusive scan of the block sums, one workgroup: each thread a contiguous chunk.
@compute @workgroup_size(256)
fn scan_top(@builtin(local_invocation_id) lid: vec3<u32>) {
    let nblocks = table_size() / 256u;
    let chunk = (nblocks + 255u) / 256u;
    let a = min(lid.x * chunk, nblocks);
    let b = min(a + chunk, nblocks);
    var sum = 0u;
    for (var k = a; k < b; k++) { sum += blocks[k]; }
    scan_tmp[lid.x] = sum;
    workgroupBarrier();
    for (var s = 1u; s < 256u; s = s * 2u) {
        var add = 0u;
        if (lid.x >= s) { add = scan_tmp[lid.x - s]; }
        workgroupBarrier();
        scan_tmp[lid.x] += add;
        workgroupBarrier();
    }
    var run = scan_tmp[lid.x] - sum;
    for (var k = a; k < b; k++) {
        let t = blocks[k];
        blocks[k] = run;
        run += t;
    }
    if (lid.x == 255u) { ints[starts_at() + table_size()] = scan_tmp[255]; }
}

@compute @workgroup_size(256)
fn scan_add(@builtin(global_invocation_id) gid: vec3<u32>,
            @builtin(workgroup_id) wid: vec3<u32>) {
    let i = gid.x;
    if (i < table_size()) { ints[starts_at() + i] += blocks[wid.x]; }
}

@compute @workgroup_size(64)
fn grid_scatter(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= P.n) { return; }
    let key = ints[i];
    let slot = ints[starts_at() + key] + atomicAdd(&cells[table_size() + key], 1u);
    ints[sorted_at() + slot] = i;
}

// Each bucket's particles in increasing index (insertion sort: buckets hold a few).
@compute @workgroup_size(256)
fn grid_sort(@builtin(global_invocation_id) gid: vec3<u32>) {
    let b = gid.x;
    if (b >= table_size()) { return; }
    let s = sorted_at();
    let start = ints[starts_at() + b];
    let end = ints[starts_at() + b + 1u];
    for (var t = start + 1u; t < end; t++) {
        let v = ints[s + t];
        var u = t;
        while (u > start && ints[s + u - 1u] > v) {
            ints[s + u] = ints[s + u - 1u];
            u -= 1u;
        }
        ints[s + u] = v;
    }
}

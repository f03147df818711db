// The neighbour search's grid (`neighbors.wgsl`): cells of size h hashed into a table of
// a power-of-two buckets. Shared by the water's shaders and the bodies' (`bodies.wgsl`),
// which search the same grid.

fn grid_cell_of(x: vec3<f32>, h: f32) -> vec3<i32> {
    return vec3<i32>(floor(x / h));
}

// Bucket of a grid cell; `mask` is the bucket count minus one.
fn grid_bucket(c: vec3<i32>, mask: u32) -> u32 {
    let u = bitcast<vec3<u32>>(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u)) & mask;
}

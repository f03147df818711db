//! Moving bodies on the device (`bodies.wgsl`): each body particle follows its body's
//! transform, and the water's force on the body particles is summed per body in a fixed
//! order, so that only per-body data crosses the bus in a step. The CPU keeps integrating
//! the bodies and solving their contacts ([`crate::bodies::Bodies::step_with`] takes the
//! per-body sums as [`crate::bodies::WaterLoad::PerBody`]).
//!
//! | kernel | CPU counterpart |
//! | --- | --- |
//! | `body_place`: `x = c + R (l - c_f)`, `v = v_c + w x (x - c)` | `Bodies::place` |
//! | `body_sums`: force and torque about the centre of mass per body | [`crate::bodies::Bodies::water_sums`] |
//!
//! A run binds the water's step's own position and velocity buffers
//! ([`GpuBodies::upload_into`]): `body_place` moves the body particles the water's step
//! sees, and the water-contact list is of its water. [`GpuBodies::upload`] makes buffers of
//! its own from the particle arrays instead, for comparisons with the CPU. The water's
//! force on each particle is copied on the device from the water's step
//! ([`GpuBodies::sums_from`]).

use super::{GpuDevice, GpuError, GpuFluid};
use crate::bodies::Bodies;
use crate::materials::Phase;
use crate::particles::Particles;
use glam::DVec3;
use wgpu::util::DeviceExt;

const SHADER: &str = include_str!("bodies.wgsl");
/// Invocations of a `body_place` workgroup (`@workgroup_size` in `bodies.wgsl`).
const PLACE_WG: u64 = 256;
/// Bindings of `bodies.wgsl`: the uniform and twelve storage buffers.
const BINDINGS: u32 = 13;
/// Words of a water-contact pair (`pairs` in `bodies.wgsl`).
const PAIR_WORDS: usize = 8;
/// Vectors per body in the transform buffer (`xf` in `bodies.wgsl`).
const XF: usize = 6;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct BodyParams {
    n: u32,
    nb: u32,
    cap: u32,
    reach2: f32,
    has_grid: u32,
    table_mask: u32,
    h: f32,
    pad: u32,
}

/// The water's step's buffers a run's bodies bind: positions, velocities, and its grid
/// with the grid's bucket mask and cell size (m).
struct Shared {
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    grid: wgpu::Buffer,
    table_mask: u32,
    h: f32,
}

struct BodyBuffers {
    n: usize,
    nb: usize,
    xf: wgpu::Buffer,
    pos: wgpu::Buffer,
    vel: wgpu::Buffer,
    force: wgpu::Buffer,
    sums: wgpu::Buffer,
    pairs: wgpu::Buffer,
    pair_count: wgpu::Buffer,
    cap: usize,
    bind: wgpu::BindGroup,
}

/// The water particles near the moving bodies' particles, for their contacts
/// ([`GpuBodies::water_pairs`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WaterPairs {
    /// (body particle, water particle, the water particle's position in m), sorted by
    /// the two indices.
    pub pairs: Vec<(usize, usize, DVec3)>,
    /// More pairs than the list holds: `pairs` is incomplete, and the water's positions
    /// must be read back in full.
    pub overflow: bool,
    /// The pairs found (more than `pairs` holds on an overflow).
    pub found: usize,
}

/// The moving bodies' kernels and their buffers.
pub struct GpuBodies {
    layout: wgpu::BindGroupLayout,
    place: wgpu::ComputePipeline,
    sum: wgpu::ComputePipeline,
    pair: wgpu::ComputePipeline,
    centre: DVec3,
    bufs: Option<BodyBuffers>,
}

fn vec4(v: DVec3) -> [f32; 4] {
    [v.x as f32, v.y as f32, v.z as f32, 0.0]
}

/// The bytes of `v`, at least one element's worth (a buffer may not be empty).
fn bytes_of<T: bytemuck::Pod>(v: &[T]) -> Vec<u8> {
    let mut out = bytemuck::cast_slice(v).to_vec();
    if out.is_empty() {
        out.resize(std::mem::size_of::<T>().max(4), 0);
    }
    out
}

impl GpuBodies {
    /// Compile the kernels. Positions on the device are relative to `centre`, m (the
    /// scene's, as the water's step has them).
    pub fn new(dev: &GpuDevice, centre: DVec3) -> Result<GpuBodies, GpuError> {
        let device = &dev.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let entries: Vec<wgpu::BindGroupLayoutEntry> = (0..BINDINGS)
            .map(|b| wgpu::BindGroupLayoutEntry {
                binding: b,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match b {
                        0 => wgpu::BufferBindingType::Uniform,
                        4 | 5 | 9 | 10 | 11 => {
                            wgpu::BufferBindingType::Storage { read_only: false }
                        }
                        _ => wgpu::BufferBindingType::Storage { read_only: true },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("thaw bodies"),
            entries: &entries,
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("thaw bodies"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("bodies"),
            source: wgpu::ShaderSource::Wgsl(format!("{}\n{SHADER}", super::fluid::HASH).into()),
        });
        let pipe = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pl),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let place = pipe("body_place");
        let sum = pipe("body_sums");
        let pair = pipe("body_water_pairs");
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(format!(
                "the bodies' compute shaders do not build on {}: {e}",
                dev.info.name
            )));
        }
        Ok(GpuBodies {
            layout,
            place,
            sum,
            pair,
            centre,
            bufs: None,
        })
    }

    /// Upload the particles and the bodies' membership (at the start, and again after a
    /// membership event): every particle's position and velocity, each moving body
    /// particle's place in its body's frame less the frame's centre of mass
    /// (`Bodies::local - Body::frame_com`, taken in double precision), the bodies'
    /// transforms, and the body particles grouped by body in increasing index. Particles
    /// of fixed bodies keep their positions; their forces are summed too. The water-contact list holds `cap`
    /// pairs within `reach`, m ([`Bodies::water_reach`]).
    pub fn upload(
        &mut self,
        dev: &GpuDevice,
        p: &Particles,
        bodies: &Bodies,
        reach: f64,
        cap: usize,
    ) {
        self.upload_with(dev, p, bodies, reach, cap, None);
    }

    /// [`GpuBodies::upload`] onto the water's step's own position and velocity buffers
    /// (`fluid` holds `p`'s particles, just uploaded): `body_place` then moves the body
    /// particles the water's step sees, and the water-contact list is of the water's
    /// positions there. Only the membership (body codes, frame offsets, members) and the
    /// transforms are uploaded; the particles' state is the water step's. Call it again
    /// after every upload of `fluid`.
    pub fn upload_into(
        &mut self,
        fluid: &GpuFluid,
        p: &Particles,
        bodies: &Bodies,
        reach: f64,
        cap: usize,
    ) -> Result<(), GpuError> {
        let (pos, vel, n) = fluid.particle_buffers()?;
        if n != p.len() as u64 {
            return Err(GpuError::Device(format!(
                "the water's step holds {n} particles, the simulation {}",
                p.len()
            )));
        }
        let (grid, table_mask, h) = fluid.grid_buffer()?;
        let shared = Shared {
            pos: pos.clone(),
            vel: vel.clone(),
            grid: grid.clone(),
            table_mask,
            h,
        };
        self.upload_with(fluid.device(), p, bodies, reach, cap, Some(shared));
        Ok(())
    }

    /// The capacity of the water-contact list, pairs.
    pub fn pair_capacity(&self) -> usize {
        self.bufs.as_ref().map_or(0, |b| b.cap)
    }

    fn upload_with(
        &mut self,
        dev: &GpuDevice,
        p: &Particles,
        bodies: &Bodies,
        reach: f64,
        cap: usize,
        shared: Option<Shared>,
    ) {
        let list = bodies.list();
        let n = p.len();
        let nb = list.len();
        let mut body_of: Vec<i32> = p
            .phase
            .iter()
            .map(|&ph| if ph == Phase::Water { -1 } else { -2 })
            .collect();
        let mut offset = vec![[0f32; 4]; n];
        let mut count = vec![0u32; nb + 1];
        for i in 0..n {
            let b = p.body[i];
            if b < 0 || b as usize >= nb {
                continue;
            }
            let body = &list[b as usize];
            count[b as usize + 1] += 1;
            if !body.fixed {
                body_of[i] = b;
                offset[i] = vec4(bodies.local(p, i) - body.frame_com);
            }
        }
        let mut start = count;
        for b in 0..nb {
            start[b + 1] += start[b];
        }
        let mut next: Vec<u32> = start[..nb].to_vec();
        let mut members = vec![0u32; start[nb] as usize];
        for i in 0..n {
            let b = p.body[i];
            if b < 0 || b as usize >= nb {
                continue;
            }
            let slot = &mut next[b as usize];
            members[*slot as usize] = i as u32;
            *slot += 1;
        }
        let device = &dev.device;
        let usage = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_DST
            | wgpu::BufferUsages::COPY_SRC;
        let init = |label: &str, contents: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        // The water's grid finds every water particle within the reach when its cells are
        // no smaller.
        let grid_of = shared
            .as_ref()
            .filter(|s| f64::from(s.h) >= reach)
            .map(|s| (s.table_mask, s.h));
        let params = BodyParams {
            n: n as u32,
            nb: nb as u32,
            cap: cap as u32,
            reach2: (reach * reach) as f32,
            has_grid: u32::from(grid_of.is_some()),
            table_mask: grid_of.map_or(0, |g| g.0),
            h: grid_of.map_or(0.0, |g| g.1),
            pad: 0,
        };
        let params_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("thaw body params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let body_of = init("thaw body of", &bytes_of(&body_of));
        let offset = init("thaw body offsets", &bytes_of(&offset));
        let xf = init("thaw body transforms", &bytes_of(&self.transforms(bodies)));
        let (pos, vel, grid) = match shared {
            Some(s) => (s.pos, s.vel, s.grid),
            None => {
                let pos: Vec<[f32; 4]> =
                    p.position.iter().map(|&x| vec4(x - self.centre)).collect();
                let vel: Vec<[f32; 4]> = p.velocity.iter().map(|&v| vec4(v)).collect();
                (
                    init("thaw body positions", &bytes_of(&pos)),
                    init("thaw body velocities", &bytes_of(&vel)),
                    init("thaw body no grid", &bytes_of(&[0u32; 4])),
                )
            }
        };
        let members = init("thaw body members", &bytes_of(&members));
        let start = init("thaw body starts", &bytes_of(&start));
        let force = init("thaw body forces", &bytes_of(&vec![[0.0; 4]; n]));
        let sums = init("thaw body sums", &bytes_of(&vec![[0.0; 4]; 2 * nb]));
        let pairs = init(
            "thaw body water pairs",
            &bytes_of(&vec![0u32; PAIR_WORDS * cap]),
        );
        let pair_count = init("thaw body water pair count", &bytes_of(&[0u32]));
        let bound = [
            &params_buf,
            &body_of,
            &offset,
            &xf,
            &pos,
            &vel,
            &members,
            &start,
            &force,
            &sums,
            &pairs,
            &pair_count,
            &grid,
        ];
        let entries: Vec<wgpu::BindGroupEntry> = bound
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("thaw bodies"),
            layout: &self.layout,
            entries: &entries,
        });
        self.bufs = Some(BodyBuffers {
            n,
            nb,
            xf,
            pos,
            vel,
            force,
            sums,
            pairs,
            pair_count,
            cap,
            bind,
        });
    }

    /// Each body's transform as `xf` of `bodies.wgsl` holds it.
    fn transforms(&self, bodies: &Bodies) -> Vec<[f32; 4]> {
        let mut xf = Vec::with_capacity(XF * bodies.list().len());
        for body in bodies.list() {
            let r = body.rotation();
            xf.push(vec4(body.com - self.centre));
            xf.push(vec4(r.x_axis));
            xf.push(vec4(r.y_axis));
            xf.push(vec4(r.z_axis));
            xf.push(vec4(body.velocity));
            xf.push(vec4(body.angular_velocity()));
        }
        xf
    }

    fn buffers(&self) -> Result<&BodyBuffers, GpuError> {
        self.bufs
            .as_ref()
            .ok_or_else(|| GpuError::Device("the bodies' particles are not on the device".into()))
    }

    /// Upload each body's transform (the step's only per-body upload): centre of mass
    /// relative to the scene's centre, rotation, velocity, angular velocity; then set the
    /// moving bodies' particles from them (`body_place`).
    pub fn place(&self, dev: &GpuDevice, bodies: &Bodies) -> Result<(), GpuError> {
        let b = self.buffers()?;
        let list = bodies.list();
        if list.len() != b.nb {
            return Err(GpuError::Device(format!(
                "{} bodies on the device, {} on the host: upload the membership again",
                b.nb,
                list.len()
            )));
        }
        dev.queue
            .write_buffer(&b.xf, 0, &bytes_of(&self.transforms(bodies)));
        let mut enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body place"),
            });
        if b.n > 0 {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("thaw body place"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.place);
            pass.set_bind_group(0, &b.bind, &[]);
            pass.dispatch_workgroups((b.n as u64).div_ceil(PLACE_WG) as u32, 1, 1);
        }
        dev.queue.submit([enc.finish()]);
        Ok(())
    }

    /// Set the water's force on each particle, N (one per particle; until the water's
    /// step computes it on the device, the CPU's [`crate::fluid::Fluid::solid_force`]; an
    /// empty list is no force).
    pub fn set_forces(&self, dev: &GpuDevice, forces: &[DVec3]) -> Result<(), GpuError> {
        let b = self.buffers()?;
        let mut f: Vec<[f32; 4]> = forces.iter().take(b.n).map(|&x| vec4(x)).collect();
        f.resize(b.n, [0.0; 4]);
        if !f.is_empty() {
            dev.queue
                .write_buffer(&b.force, 0, bytemuck::cast_slice(&f));
        }
        Ok(())
    }

    /// Each body's force, N, and torque about its centre of mass, N m, summed on the
    /// device in a fixed order (`body_sums`: a workgroup per body, 64 strided partial sums
    /// and a tree), the torques from the device's current positions; only these sums are
    /// read back.
    pub fn sums(&self, dev: &GpuDevice) -> Result<(Vec<DVec3>, Vec<DVec3>), GpuError> {
        let enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body sums"),
            });
        self.sums_after(dev, enc)
    }

    /// [`GpuBodies::sums`] of the water's force on each particle as the water's last step
    /// on the device left it (`solid_reactions`, the CPU's `Fluid::solid_reactions`),
    /// copied on the device: no per-particle data crosses the bus. `fluid` must run on
    /// `dev` and hold the same particles.
    pub fn sums_from(
        &self,
        dev: &GpuDevice,
        fluid: &GpuFluid,
    ) -> Result<(Vec<DVec3>, Vec<DVec3>), GpuError> {
        let b = self.buffers()?;
        let (buf, offset, n) = fluid.solid_force_buffer()?;
        if n != b.n as u64 {
            return Err(GpuError::Device(format!(
                "the water's step holds {n} particles, the bodies {}",
                b.n
            )));
        }
        let mut enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body sums"),
            });
        if n > 0 {
            enc.copy_buffer_to_buffer(buf, offset, &b.force, 0, 16 * n);
        }
        self.sums_after(dev, enc)
    }

    /// The per-body sums, encoded after `enc`.
    fn sums_after(
        &self,
        dev: &GpuDevice,
        mut enc: wgpu::CommandEncoder,
    ) -> Result<(Vec<DVec3>, Vec<DVec3>), GpuError> {
        let b = self.buffers()?;
        if b.nb == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let max = dev.device.limits().max_compute_workgroups_per_dimension as usize;
        if b.nb > max {
            return Err(GpuError::Device(format!(
                "{} bodies: the device sums at most {max} (one workgroup each)",
                b.nb
            )));
        }
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("thaw body sums"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.sum);
            pass.set_bind_group(0, &b.bind, &[]);
            pass.dispatch_workgroups(b.nb as u32, 1, 1);
        }
        let v = read_vec3s(dev, enc, &[(&b.sums, 0, 32 * b.nb as u64)])?;
        let force = (0..b.nb).map(|k| v[2 * k]).collect();
        let torque = (0..b.nb).map(|k| v[2 * k + 1]).collect();
        Ok((force, torque))
    }

    /// The particles' positions (m, in the world) and velocities (m/s) on the device, for
    /// comparisons.
    pub fn read_particles(&self, dev: &GpuDevice) -> Result<(Vec<DVec3>, Vec<DVec3>), GpuError> {
        let b = self.buffers()?;
        if b.n == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let size = 16 * b.n as u64;
        let enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body particles"),
            });
        let v = read_vec3s(dev, enc, &[(&b.pos, 0, size), (&b.vel, 0, size)])?;
        let pos = v[..b.n].iter().map(|&x| x + self.centre).collect();
        Ok((pos, v[b.n..].to_vec()))
    }
}

impl GpuBodies {
    /// The water particles within the water-contact reach of a moving body's particle
    /// (`body_water_pairs`), from the device's positions: the only per-particle data a
    /// step with moving bodies reads back, usually none. Only the count and the pairs
    /// found are read.
    pub fn water_pairs(&self, dev: &GpuDevice) -> Result<WaterPairs, GpuError> {
        let b = self.buffers()?;
        if b.n == 0 {
            return Ok(WaterPairs::default());
        }
        dev.queue.write_buffer(&b.pair_count, 0, &[0u8; 4]);
        let mut enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body water pairs"),
            });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("thaw body water pairs"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pair);
            pass.set_bind_group(0, &b.bind, &[]);
            pass.dispatch_workgroups((b.n as u64).div_ceil(PLACE_WG) as u32, 1, 1);
        }
        let count: Vec<u32> = super::read_back(dev, enc, &[(&b.pair_count, 0, 4)])?;
        let found = count.first().copied().unwrap_or(0) as usize;
        let overflow = found > b.cap;
        let kept = found.min(b.cap);
        if kept == 0 {
            return Ok(WaterPairs {
                pairs: Vec::new(),
                overflow,
                found,
            });
        }
        let enc = dev
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("thaw body water pairs read"),
            });
        let w: Vec<u32> =
            super::read_back(dev, enc, &[(&b.pairs, 0, 4 * (PAIR_WORDS * kept) as u64)])?;
        let mut pairs: Vec<(usize, usize, DVec3)> = w
            .chunks_exact(PAIR_WORDS)
            .map(|c| {
                let f = |k: usize| f64::from(f32::from_bits(c[k]));
                (
                    c[0] as usize,
                    c[1] as usize,
                    DVec3::new(f(2), f(3), f(4)) + self.centre,
                )
            })
            .collect();
        pairs.sort_by_key(|&(i, j, _)| (i, j));
        Ok(WaterPairs {
            pairs,
            overflow,
            found,
        })
    }
}

/// Submit `enc` with `copies` and read them back as vectors (the `xyz` of each
/// `vec4<f32>`).
fn read_vec3s(
    dev: &GpuDevice,
    enc: wgpu::CommandEncoder,
    copies: &[(&wgpu::Buffer, u64, u64)],
) -> Result<Vec<DVec3>, GpuError> {
    Ok(super::vec3s(&super::read_back::<f32>(dev, enc, copies)?))
}

//! The bounds of the balls' centers and their Morton codes on the device
//! (`shaders/morton.wgsl`), the stage of a BVH build before the [`crate::sort`]; with its CPU
//! twin, [`reference_codes`], which the tests compare it with code for code.

use crate::context::GpuContext;
use crate::sort::read_back;
use glam::Vec3;
use metaray::model::Ball;
use metaray::{Error, Result};
use wgpu::util::DeviceExt;

/// The shader: center bounds, then codes.
pub const MORTON_SHADER: &str = include_str!("../shaders/morton.wgsl");

const WORKGROUP: u32 = 256;

/// The pipelines, made once per device.
pub struct MortonCodes {
    layout: wgpu::BindGroupLayout,
    bounds: wgpu::ComputePipeline,
    codes: wgpu::ComputePipeline,
}

/// What the device computed.
#[derive(Clone, Debug, PartialEq)]
pub struct Coded {
    /// Lower corner of the centers' box.
    pub low: Vec3,
    /// Upper corner.
    pub high: Vec3,
    /// Each ball's 30-bit Morton code.
    pub codes: Vec<u32>,
    /// The balls' indices, 0, 1, … (the values the sort carries).
    pub indices: Vec<u32>,
}

/// Spreads the ten low bits of `v` so that two zero bits follow each (the shader's
/// `spread_bits`).
pub fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

/// The CPU twin of the shader: the centers' box and each center's code (ten bits per axis of
/// its place in the box, x highest).
pub fn reference_codes(balls: &[Ball]) -> (Vec3, Vec3, Vec<u32>) {
    let centers = balls.iter().map(Ball::center);
    let low = centers.clone().fold(Vec3::INFINITY, Vec3::min);
    let high = centers.clone().fold(Vec3::NEG_INFINITY, Vec3::max);
    let extent = (high - low).max(Vec3::splat(1e-30));
    let cell = |value: f32, low: f32, extent: f32| {
        let unit = ((value - low) / extent).clamp(0.0, 1.0);
        ((unit * 1024.0) as u32).min(1023)
    };
    let codes = centers
        .map(|c| {
            (spread_bits(cell(c.x, low.x, extent.x)) << 2)
                | (spread_bits(cell(c.y, low.y, extent.y)) << 1)
                | spread_bits(cell(c.z, low.z, extent.z))
        })
        .collect();
    (low, high, codes)
}

/// The shader's order key of a float (see `order_key` there).
fn from_order_key(key: u32) -> f32 {
    if key & 0x8000_0000 != 0 {
        f32::from_bits(key & 0x7fff_ffff)
    } else {
        f32::from_bits(!key)
    }
}

impl MortonCodes {
    /// Compiles the shader.
    pub fn new(ctx: &GpuContext) -> Result<MortonCodes> {
        let device = &ctx.device;
        let entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let write = wgpu::BufferBindingType::Storage { read_only: false };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("metaray morton bindings"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
                entry(2, write),
                entry(3, write),
                entry(4, write),
            ],
        });
        let pipeline = |entry_point: &str| {
            crate::context::compute_pipeline(
                device,
                "metaray morton",
                MORTON_SHADER,
                entry_point,
                &layout,
            )
        };
        let (bounds, codes) = (pipeline("center_bounds"), pipeline("morton_codes"));
        ctx.check()?;
        Ok(MortonCodes {
            layout,
            bounds,
            codes,
        })
    }

    /// The centers' box and the codes of `balls`, computed on the device and read back.
    pub fn compute(&self, ctx: &GpuContext, balls: &[Ball]) -> Result<Coded> {
        if balls.is_empty() {
            return Ok(Coded {
                low: Vec3::INFINITY,
                high: Vec3::NEG_INFINITY,
                codes: Vec::new(),
                indices: Vec::new(),
            });
        }
        let groups = (balls.len() as u64).div_ceil(WORKGROUP as u64);
        let most = ctx.limits.max_compute_workgroups_per_dimension as u64;
        if groups > most {
            return Err(Error::Device {
                reason: format!(
                    "{}: {} balls are more than one dispatch codes ({})",
                    ctx.adapter_description(),
                    balls.len(),
                    most * WORKGROUP as u64
                ),
            });
        }
        let device = &ctx.device;
        let count = balls.len() as u32;
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let params = init(
            "morton params",
            bytemuck::cast_slice(&[count, 0, 0, 0]),
            wgpu::BufferUsages::UNIFORM,
        );
        let ball_buffer = init("morton balls", bytemuck::cast_slice(balls), storage);
        let empty_bounds = [u32::MAX, u32::MAX, u32::MAX, 0, 0, 0];
        let bounds = init(
            "morton bounds",
            bytemuck::cast_slice(&empty_bounds),
            storage,
        );
        let zeros = vec![0u32; balls.len()];
        let codes = init("morton codes", bytemuck::cast_slice(&zeros), storage);
        let indices = init("morton indices", bytemuck::cast_slice(&zeros), storage);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray morton"),
            layout: &self.layout,
            entries: &[&params, &ball_buffer, &bounds, &codes, &indices]
                .iter()
                .zip(0..)
                .map(|(buffer, binding)| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        for pipeline in [&self.bounds, &self.codes] {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(groups as u32, 1, 1);
        }
        let corner_keys = read_back(ctx, encoder, &bounds, 6)?;
        let corner = |at: usize| {
            Vec3::new(
                from_order_key(corner_keys[at]),
                from_order_key(corner_keys[at + 1]),
                from_order_key(corner_keys[at + 2]),
            )
        };
        let codes = read_back(
            ctx,
            device.create_command_encoder(&Default::default()),
            &codes,
            count,
        )?;
        let indices = read_back(
            ctx,
            device.create_command_encoder(&Default::default()),
            &indices,
            count,
        )?;
        Ok(Coded {
            low: corner(0),
            high: corner(3),
            codes,
            indices,
        })
    }
}

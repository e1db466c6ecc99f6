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
        use crate::context::{PARAMS, READ, WRITE};
        let (layout, [bounds, codes]) = crate::context::compute_pipelines(
            &ctx.device,
            "metaray morton",
            MORTON_SHADER,
            &[PARAMS, READ, WRITE, WRITE, WRITE],
            ["center_bounds", "morton_codes"],
        );
        ctx.check()?;
        Ok(MortonCodes {
            layout,
            bounds,
            codes,
        })
    }

    /// Checks that one dispatch codes `count` balls.
    pub fn check_count(ctx: &GpuContext, count: usize) -> Result<()> {
        let groups = (count as u64).div_ceil(WORKGROUP as u64);
        let most = ctx.limits.max_compute_workgroups_per_dimension as u64;
        if groups > most {
            return Err(Error::Device {
                reason: format!(
                    "{}: {count} balls are more than one dispatch codes ({})",
                    ctx.adapter_description(),
                    most * WORKGROUP as u64
                ),
            });
        }
        Ok(())
    }

    /// The bounds buffer's initial words: the order keys of +∞ (low corner) and −∞ (high).
    pub const EMPTY_BOUNDS: [u32; 6] = [u32::MAX, u32::MAX, u32::MAX, 0, 0, 0];

    /// A buffer of the centers' box as the shader accumulates it (empty until coded).
    pub fn bounds_buffer(ctx: &GpuContext) -> wgpu::Buffer {
        let empty_bounds = Self::EMPTY_BOUNDS;
        ctx.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("morton bounds"),
                contents: bytemuck::cast_slice(&empty_bounds),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            })
    }

    /// Records the two dispatches that fill `codes` and `indices` for the `count` balls in
    /// `balls` (32 bytes each), accumulating their box into `bounds` (from
    /// [`Self::bounds_buffer`]).
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        count: u32,
        [balls, bounds, codes, indices]: [&wgpu::Buffer; 4],
    ) {
        if count == 0 {
            return;
        }
        let device = &ctx.device;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("morton params"),
            contents: bytemuck::bytes_of(&crate::layout::MortonParams { count, pad: [0; 3] }),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray morton"),
            layout: &self.layout,
            entries: &[&params, balls, bounds, codes, indices]
                .iter()
                .zip(0..)
                .map(|(buffer, binding)| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        });
        for pipeline in [&self.bounds, &self.codes] {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(count.div_ceil(WORKGROUP), 1, 1);
        }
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
        Self::check_count(ctx, balls.len())?;
        let device = &ctx.device;
        let count = balls.len() as u32;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let ball_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("morton balls"),
            contents: bytemuck::cast_slice(balls),
            usage: storage,
        });
        let words = |label: &str| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 4 * count as u64,
                usage: storage,
                mapped_at_creation: false,
            })
        };
        let (codes, indices) = (words("morton codes"), words("morton indices"));
        let bounds = Self::bounds_buffer(ctx);
        let mut encoder = device.create_command_encoder(&Default::default());
        self.encode(
            ctx,
            &mut encoder,
            count,
            [&ball_buffer, &bounds, &codes, &indices],
        );
        let corner_keys = read_back(ctx, encoder, &bounds, 6)?;
        let corner = |at: usize| {
            Vec3::new(
                from_order_key(corner_keys[at]),
                from_order_key(corner_keys[at + 1]),
                from_order_key(corner_keys[at + 2]),
            )
        };
        let new_encoder = || device.create_command_encoder(&Default::default());
        let codes = read_back(ctx, new_encoder(), &codes, count)?;
        let indices = read_back(ctx, new_encoder(), &indices, count)?;
        Ok(Coded {
            low: corner(0),
            high: corner(3),
            codes,
            indices,
        })
    }
}

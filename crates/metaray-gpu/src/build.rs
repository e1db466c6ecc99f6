//! The BVH built on the device (`shaders/lbvh.wgsl`) in exactly the flat format the CPU builds,
//! so that the tracers and `metaray::bvh::validate` take it as they are: the centers' Morton
//! codes ([`crate::morton`]), sorted with the balls' indices ([`crate::sort`]), a binary radix
//! tree over them (Karras 2012), boxes fitted bottom-up, subtrees of at most the leaf size made
//! leaves, and every kept node written at its depth-first place.
//!
//! Coding, sorting and the tree run in one submission on the device's buffers; the tree, the
//! sorted balls and their input order are read back for the tracer.

use crate::context::GpuContext;
use crate::morton::MortonCodes;
use crate::sort::{read_back, RadixSort};
use metaray::bvh::{BuildStats, Bvh, BvhNode, MAX_DEPTH, MAX_LEAF_SIZE};
use metaray::geometry::Aabb;
use metaray::kernel::Kernel;
use metaray::model::Ball;
use metaray::{Error, Result};
use std::time::Instant;
use wgpu::util::DeviceExt;

/// The tree shader.
pub const LBVH_SHADER: &str = include_str!("../shaders/lbvh.wgsl");

/// Runs of the fitting step: the radix tree may be this deep (a deeper one is refused).
pub const FIT_PASSES: u32 = 96;

const WORKGROUP: u32 = 256;

/// The build's pipelines, made once per device.
pub struct GpuBuilder {
    morton: MortonCodes,
    sort: RadixSort,
    layout: wgpu::BindGroupLayout,
    hierarchy: wgpu::ComputePipeline,
    leaf_boxes: wgpu::ComputePipeline,
    fit: wgpu::ComputePipeline,
    emit: wgpu::ComputePipeline,
}

impl GpuBuilder {
    /// Compiles the build's shaders.
    pub fn new(ctx: &GpuContext) -> Result<GpuBuilder> {
        use crate::context::{READ, UNIFORM, WRITE};
        let mut kinds = vec![UNIFORM, READ, READ, READ];
        kinds.extend([WRITE; 7]);
        let (layout, [hierarchy, leaf_boxes, fit, emit]) = crate::context::compute_pipelines(
            &ctx.device,
            "metaray lbvh",
            LBVH_SHADER,
            &kinds,
            ["hierarchy", "leaf_boxes", "fit", "emit"],
        );
        let builder = GpuBuilder {
            morton: MortonCodes::new(ctx)?,
            sort: RadixSort::new(ctx)?,
            layout,
            hierarchy,
            leaf_boxes,
            fit,
            emit,
        };
        ctx.check()?;
        Ok(builder)
    }

    /// Builds the BVH of `balls` on the device, leaves of at most `leaf_size` balls, and reads
    /// it back in the CPU's format.
    pub fn build(
        &self,
        ctx: &GpuContext,
        balls: Vec<Ball>,
        kernel: Kernel,
        threshold: f32,
        leaf_size: usize,
    ) -> Result<Bvh> {
        let start = Instant::now();
        metaray::model::validate_threshold(threshold)?;
        metaray::model::validate_balls(&balls)?;
        if leaf_size == 0 || leaf_size > MAX_LEAF_SIZE {
            return Err(Error::InvalidParameter {
                name: "max_leaf_size".into(),
                value: leaf_size.to_string(),
                reason: format!("must be between 1 and {MAX_LEAF_SIZE}"),
            });
        }
        let n = balls.len();
        if n == 0 {
            return Ok(Bvh {
                nodes: Vec::new(),
                input_index: Vec::new(),
                balls,
                kernel,
                threshold,
                bounds: Aabb::EMPTY,
                stats: BuildStats {
                    on_device: true,
                    ..BuildStats::default()
                },
            });
        }
        // The boxes and the nodes are the largest buffers: two 16-byte vectors per node.
        let largest = 32 * (2 * n as u64 - 1);
        if largest > ctx.max_binding_bytes() {
            return Err(Error::Device {
                reason: format!(
                    "{}: {n} balls need {largest} bytes in one buffer, more than the {} bytes the device binds",
                    ctx.adapter_description(),
                    ctx.max_binding_bytes()
                ),
            });
        }
        MortonCodes::check_count(ctx, n)?;
        let count = self.sort.checked_count(ctx, n)?;
        let device = &ctx.device;
        let m = n - 1;
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let init = |label: &str, contents: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: storage,
            })
        };
        let zeroed = |label: &str, bytes: usize| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.max(16) as u64,
                usage: storage,
                mapped_at_creation: false,
            })
        };
        // Coding, sorting and the tree run in one submission: each stage reads the buffers the
        // one before wrote.
        let ball_buffer = init("build balls", bytemuck::cast_slice(&balls));
        let bounds = MortonCodes::bounds_buffer(ctx);
        let keys = [zeroed("build codes", 4 * n), zeroed("build codes", 4 * n)];
        let values = [zeroed("build order", 4 * n), zeroed("build order", 4 * n)];
        let histogram = RadixSort::histogram_buffer(ctx, count);
        let mut encoder = device.create_command_encoder(&Default::default());
        self.morton.encode(
            ctx,
            &mut encoder,
            count,
            [&ball_buffer, &bounds, &keys[0], &values[0]],
        );
        self.sort.encode(
            ctx,
            &mut encoder,
            count,
            [&keys[0], &keys[1]],
            [&values[0], &values[1]],
            &histogram,
        );
        let prepare_ms = start.elapsed().as_secs_f64() * 1e3;
        let tree_start = Instant::now();
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lbvh params"),
            contents: bytemuck::cast_slice(&[n as u32, leaf_size as u32, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let nodes_total = m + n;
        let tree_buffers = [
            zeroed("lbvh internal", 16 * m),
            // NONE everywhere: the root keeps it.
            init("lbvh parents", &vec![0xffu8; 4 * nodes_total]),
            zeroed("lbvh boxes", 32 * nodes_total),
            zeroed("lbvh subtree sizes", 4 * nodes_total),
            zeroed("lbvh nodes", 32 * (2 * n - 1)),
            zeroed("lbvh balls out", 32 * n),
            init("lbvh summary", &[0u8; 16]),
        ];
        let buffers: Vec<&wgpu::Buffer> = [&keys[0], &values[0], &ball_buffer]
            .into_iter()
            .chain(&tree_buffers)
            .collect();
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: params.as_entire_binding(),
        }];
        entries.extend(
            (1..)
                .zip(&buffers)
                .map(|(binding, buffer)| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                }),
        );
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray lbvh"),
            layout: &self.layout,
            entries: &entries,
        });
        let groups = |threads: usize| (threads as u32).div_ceil(WORKGROUP);
        let mut run = |pipeline: &wgpu::ComputePipeline, threads: usize| {
            if threads == 0 {
                return;
            }
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(groups(threads), 1, 1);
        };
        run(&self.hierarchy, m);
        run(&self.leaf_boxes, n);
        for _ in 0..FIT_PASSES.min(m as u32) {
            run(&self.fit, m);
        }
        run(&self.emit, nodes_total);
        let summary = read_back(ctx, encoder, buffers[9], 3)?;
        let (depth, node_count, tree_depth) = (summary[0], summary[1] as usize, summary[2]);
        if tree_depth >= FIT_PASSES {
            return Err(Error::Device {
                reason: format!(
                    "{}: the device's radix tree is {tree_depth} deep, more than its {FIT_PASSES} fitting runs",
                    ctx.adapter_description()
                ),
            });
        }
        if depth as usize >= MAX_DEPTH {
            return Err(Error::Device {
                reason: format!(
                    "{}: the device's tree is {depth} deep; the tracers' stacks hold {MAX_DEPTH}",
                    ctx.adapter_description()
                ),
            });
        }
        let new_encoder = || device.create_command_encoder(&Default::default());
        let raw_nodes = read_back(ctx, new_encoder(), buffers[7], 8 * node_count as u32)?;
        let raw_balls = read_back(ctx, new_encoder(), buffers[8], 8 * n as u32)?;
        let order = read_back(ctx, new_encoder(), &values[0], count)?;
        let nodes: Vec<BvhNode> = bytemuck::cast_slice(&raw_nodes).to_vec();
        let sorted: Vec<Ball> = bytemuck::cast_slice(&raw_balls).to_vec();
        let bounds = nodes[0].bounds();
        let build_ms = tree_start.elapsed().as_secs_f64() * 1e3;
        let stats = BuildStats {
            on_device: true,
            ..BuildStats::measure(&nodes, n, [prepare_ms, build_ms, 0.0])
        };
        Ok(Bvh {
            nodes,
            input_index: order,
            balls: sorted,
            kernel,
            threshold,
            bounds,
            stats,
        })
    }
}

//! The BVH built on the device (`shaders/lbvh.wgsl`) in exactly the flat format the CPU builds,
//! so that the tracers and `metaray::bvh::validate` take it as they are: the centers' Morton
//! codes ([`crate::morton`]), sorted with the balls' indices ([`crate::sort`]), a binary radix
//! tree over them (Karras 2012), boxes fitted bottom-up, subtrees of at most the leaf size made
//! leaves, and every kept node written at its depth-first place.
//!
//! Coding, sorting and the tree run in one submission on the buffers of a [`DeviceTree`], which
//! are kept from frame to frame. [`GpuBuilder::build`] reads the tree back in the CPU's format;
//! a frame built for tracing on the device ([`GpuBuilder::encode`]) leaves it there: the trace
//! binds the tree's nodes, balls and state as they are, and only the image returns.

use crate::context::GpuContext;
use crate::context::{STORAGE_BUFFER, TREE_STATE_BYTES};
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

/// Device bytes a build needs per ball, besides the sort's histogram: the input balls (32), the
/// codes and indices twice (16), the radix tree's ranges (16), parents (8), boxes (64) and subtree
/// sizes (8) over its 2n − 1 nodes, and the output nodes (64) and balls (32).
pub const DEVICE_BYTES_PER_BALL: u64 = 256;

/// A build's buffers on the device, kept from frame to frame (they grow, never shrink): the input
/// balls, the coding and sorting scratch, the radix tree, and the output the trace binds.
/// The queue runs submissions in order, so one tree serves frames in flight one after another.
pub struct DeviceTree {
    capacity: usize,
    input: wgpu::Buffer,
    bounds: wgpu::Buffer,
    keys: [wgpu::Buffer; 2],
    values: [wgpu::Buffer; 2],
    histogram: wgpu::Buffer,
    internal: wgpu::Buffer,
    parents: wgpu::Buffer,
    boxes: wgpu::Buffer,
    sizes: wgpu::Buffer,
    pub(crate) nodes: wgpu::Buffer,
    pub(crate) balls: wgpu::Buffer,
    /// The trace's `TreeState` (shaders/common.wgsl): the build's summary in its first words.
    pub(crate) state: wgpu::Buffer,
    /// Names these buffers, unique in the process: a bind group over another tree's, or over
    /// this tree's before it grew, has another and is rebuilt.
    pub(crate) generation: u64,
}

impl DeviceTree {
    /// Buffers for up to `capacity` balls.
    pub fn new(ctx: &GpuContext, capacity: usize) -> DeviceTree {
        let capacity = capacity.max(1);
        let n = capacity;
        let nodes = 2 * n - 1;
        let buffer = |label: &str, bytes: usize| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.max(16) as u64).next_multiple_of(16),
                usage: STORAGE_BUFFER,
                mapped_at_creation: false,
            })
        };
        DeviceTree {
            capacity,
            input: buffer("build input balls", 32 * n),
            bounds: buffer("morton bounds", 24),
            keys: [buffer("build codes", 4 * n), buffer("build codes", 4 * n)],
            values: [buffer("build order", 4 * n), buffer("build order", 4 * n)],
            histogram: RadixSort::histogram_buffer(ctx, n as u32),
            internal: buffer("lbvh internal", 16 * (n - 1)),
            parents: buffer("lbvh parents", 4 * nodes),
            boxes: buffer("lbvh boxes", 32 * nodes),
            sizes: buffer("lbvh subtree sizes", 4 * nodes),
            nodes: buffer("lbvh nodes", 32 * nodes),
            balls: buffer("lbvh balls", 32 * n),
            state: buffer("tree state", TREE_STATE_BYTES as usize),
            generation: {
                static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
                NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            },
        }
    }

    /// Makes room for `count` balls: half again, so that growing scenes do not reallocate every
    /// frame, but never past what the device binds ([`GpuBuilder::check`] refused more).
    fn reserve(&mut self, ctx: &GpuContext, count: usize) {
        if count > self.capacity {
            let most = most_balls_bound(ctx).max(count);
            *self = DeviceTree::new(ctx, (count + count / 2).min(most));
        }
    }

    /// Writes `balls` as the next build's input (the copy runs before the next submission).
    pub fn write_balls(&mut self, ctx: &GpuContext, balls: &[Ball]) {
        self.reserve(ctx, balls.len());
        if !balls.is_empty() {
            ctx.queue
                .write_buffer(&self.input, 0, bytemuck::cast_slice(balls));
        }
    }
}

/// The most balls whose largest build buffers (nodes and boxes, 32 × (2n − 1) bytes) the device
/// binds.
fn most_balls_bound(ctx: &GpuContext) -> usize {
    (ctx.max_binding_bytes() / 32).div_ceil(2) as usize
}

/// Refuses a device tree deeper than its fitting runs made exact, or than the tracers' stacks.
pub fn check_tree_depth(ctx: &GpuContext, depth: u32, radix_depth: u32) -> Result<()> {
    if radix_depth >= FIT_PASSES {
        return Err(Error::Device {
            reason: format!(
                "{}: the device's radix tree is {radix_depth} deep, more than its {FIT_PASSES} fitting runs",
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
    Ok(())
}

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
        use crate::context::{PARAMS, READ, WRITE};
        let mut kinds = vec![PARAMS, READ, READ, READ];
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

    /// Checks what a build of `count` balls in leaves of `leaf_size` asks of the device before
    /// anything is dispatched.
    pub fn check(&self, ctx: &GpuContext, count: usize, leaf_size: usize) -> Result<u32> {
        if leaf_size == 0 || leaf_size > MAX_LEAF_SIZE {
            return Err(Error::InvalidParameter {
                name: "max_leaf_size".into(),
                value: leaf_size.to_string(),
                reason: format!("must be between 1 and {MAX_LEAF_SIZE}"),
            });
        }
        // The boxes and the nodes are the largest buffers: two 16-byte vectors per node.
        let largest = 32 * (2 * count.max(1) as u64 - 1);
        if count > most_balls_bound(ctx) {
            return Err(Error::Device {
                reason: format!(
                    "{}: {count} balls need {largest} bytes in one buffer, more than the {} bytes the device binds",
                    ctx.adapter_description(),
                    ctx.max_binding_bytes()
                ),
            });
        }
        MortonCodes::check_count(ctx, count)?;
        self.sort.checked_count(ctx, count)
    }

    /// Records the build of the first `count` balls of `input` (the tree's own input buffer
    /// when `None`, as [`DeviceTree::write_balls`] filled it) into `tree`: coding, sorting and
    /// the tree, each stage reading the buffers the one before wrote. Nothing is read back.
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        tree: &mut DeviceTree,
        input: Option<&wgpu::Buffer>,
        count: usize,
        leaf_size: usize,
    ) -> Result<()> {
        let count32 = self.check(ctx, count, leaf_size)?;
        tree.reserve(ctx, count);
        encoder.clear_buffer(&tree.state, 0, None);
        if count == 0 {
            return Ok(());
        }
        ctx.queue.write_buffer(
            &tree.bounds,
            0,
            bytemuck::cast_slice(&MortonCodes::EMPTY_BOUNDS),
        );
        let device = &ctx.device;
        let input = input.unwrap_or(&tree.input);
        self.morton.encode(
            ctx,
            encoder,
            count32,
            [input, &tree.bounds, &tree.keys[0], &tree.values[0]],
        );
        self.sort.encode(
            ctx,
            encoder,
            count32,
            [&tree.keys[0], &tree.keys[1]],
            [&tree.values[0], &tree.values[1]],
            &tree.histogram,
        );
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lbvh params"),
            contents: bytemuck::bytes_of(&crate::layout::LbvhParams {
                count: count32,
                leaf_size: leaf_size as u32,
                pad: [0; 2],
            }),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let buffers = [
            &tree.keys[0],
            &tree.values[0],
            input,
            &tree.internal,
            &tree.parents,
            &tree.boxes,
            &tree.sizes,
            &tree.nodes,
            &tree.balls,
            &tree.state,
        ];
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: params.as_entire_binding(),
        }];
        entries.extend(
            (1..)
                .zip(buffers)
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
        let m = count - 1;
        run(&self.hierarchy, m);
        run(&self.leaf_boxes, count);
        for _ in 0..FIT_PASSES.min(m as u32) {
            run(&self.fit, m);
        }
        run(&self.emit, m + count);
        Ok(())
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
        let n = balls.len();
        self.check(ctx, n, leaf_size)?;
        if n == 0 {
            return Ok(Bvh {
                nodes: Vec::new(),
                input_index: Vec::new(),
                balls,
                shapes: Vec::new(),
                kernel,
                threshold,
                bounds: Aabb::EMPTY,
                stats: BuildStats {
                    on_device: true,
                    ..BuildStats::default()
                },
                wide: Default::default(),
                proven: Default::default(),
                motion: None,
            });
        }
        let mut tree = DeviceTree::new(ctx, n);
        tree.write_balls(ctx, &balls);
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let prepare_ms = start.elapsed().as_secs_f64() * 1e3;
        let tree_start = Instant::now();
        self.encode(ctx, &mut encoder, &mut tree, None, n, leaf_size)?;
        let summary = read_back(ctx, encoder, &tree.state, 3)?;
        let (depth, node_count, radix_depth) = (summary[0], summary[1] as usize, summary[2]);
        check_tree_depth(ctx, depth, radix_depth)?;
        let new_encoder = || ctx.device.create_command_encoder(&Default::default());
        let raw_nodes = read_back(ctx, new_encoder(), &tree.nodes, 8 * node_count as u32)?;
        let raw_balls = read_back(ctx, new_encoder(), &tree.balls, 8 * n as u32)?;
        let order = read_back(ctx, new_encoder(), &tree.values[0], n as u32)?;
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
            shapes: Vec::new(),
            kernel,
            threshold,
            bounds,
            stats,
            wide: Default::default(),
            proven: Default::default(),
            motion: None,
        })
    }
}

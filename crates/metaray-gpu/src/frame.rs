//! One frame on the GPU: the BVH arrays uploaded as they are, the trace dispatched in bands of
//! rows over 8×8 tiles, the image read back.

use crate::animate::map_and_wait;
use crate::build::DeviceTree;
use crate::context::GpuContext;
use crate::context::{STORAGE_BUFFER, TREE_STATE_BYTES};
use crate::layout::{gpu_lights, FrameParams, TreeState, OUTPUT_SHADED_AND_GUIDES};
use bytemuck::Zeroable;
use glam::Vec3;
use metaray::bvh::Bvh;
use metaray::frame::{Aov, Frame, FrameImage, RenderSettings};
use metaray::kernel::Kernel;
use metaray::scene::Scene;
use metaray::{Error, Result};

/// Stride of the per-band copies of the frame parameters (the dynamic-offset alignment).
const PARAMS_STRIDE: u64 = 512;
const _: () = assert!(size_of::<FrameParams>() as u64 <= PARAMS_STRIDE);
/// Most bands a frame is split into.
const MAX_BANDS: u32 = 64;
/// Most dispatches (band × sample range) a frame is split into: entries of the parameter buffer.
const MAX_DISPATCHES: u32 = 256;
/// Samples a band aims at: small enough that progress moves and no dispatch runs for long.
const SAMPLES_PER_BAND: u64 = 1 << 20;
/// Bytes of the trace's status words (`status` in shaders/common.wgsl).
const STATUS_BYTES: u64 = 16;
/// The workgroup's edge (`@workgroup_size(8, 8)`).
const TILE: u32 = 8;

/// A buffer that grows (never shrinks) as frames need more.
struct GrowableBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: wgpu::Buffer,
    capacity: u64,
}

impl GrowableBuffer {
    fn new(ctx: &GpuContext, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let capacity = 256;
        GrowableBuffer {
            label,
            usage,
            buffer: create_buffer(ctx, label, capacity, usage),
            capacity,
        }
    }

    /// Makes room for `bytes`; true when the buffer was replaced (bind groups must be rebuilt).
    fn reserve(&mut self, ctx: &GpuContext, bytes: u64) -> bool {
        if bytes <= self.capacity {
            return false;
        }
        // Grow by half again so that slowly growing scenes do not reallocate every frame.
        let capacity = (bytes + bytes / 2)
            .next_multiple_of(256)
            .min(ctx.limits.max_buffer_size.max(bytes));
        self.buffer = create_buffer(ctx, self.label, capacity, self.usage);
        self.capacity = capacity;
        true
    }
}

fn create_buffer(
    ctx: &GpuContext,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// The bands of rows one frame is dispatched in.
fn bands(settings: &RenderSettings) -> Vec<(u32, u32)> {
    let samples_per_row = settings.width as u64
        * if settings.aov.is_some() {
            1
        } else {
            settings.spp as u64
        };
    let rows = (SAMPLES_PER_BAND / samples_per_row.max(1)).max(TILE as u64) as u32;
    let rows = rows
        .max(settings.height.div_ceil(MAX_BANDS))
        .next_multiple_of(TILE)
        .min(settings.height.next_multiple_of(TILE));
    (0..settings.height.div_ceil(rows))
        .map(|b| (b * rows, rows.min(settings.height - b * rows)))
        .collect()
}

/// The sample ranges each band is dispatched in: one sample per dispatch while the parameter
/// buffer has room, else even chunks.
fn sample_ranges(settings: &RenderSettings, bands: u32) -> Vec<(u32, u32)> {
    if settings.aov.is_some() {
        return vec![(0, 1)];
    }
    let chunks = settings.spp.min((MAX_DISPATCHES / bands.max(1)).max(1));
    let per_chunk = settings.spp.div_ceil(chunks);
    (0..settings.spp.div_ceil(per_chunk))
        .map(|c| (c * per_chunk, per_chunk.min(settings.spp - c * per_chunk)))
        .collect()
}

/// The GPU-side state of one frame in flight: the scene arrays, parameters, output and its
/// readback. The animation pipeline keeps two, so that one uploads while the other traces.
pub struct FrameBuffers {
    params: wgpu::Buffer,
    nodes: GrowableBuffer,
    balls: GrowableBuffer,
    /// The balls' ellipsoid maps (`Bvh::shapes`), or one unused map for spheres.
    shapes: GrowableBuffer,
    /// A moving frame's node ends and displacements (`Bvh::motion`), or one unused vector.
    motion: GrowableBuffer,
    /// The path integrator's environment map (`EnvironmentMap::packed`), one unused entry
    /// without one.
    environment: GrowableBuffer,
    lights: GrowableBuffer,
    output: GrowableBuffer,
    status: wgpu::Buffer,
    /// The tree state of a tree the CPU built (a device tree brings its own).
    tree_state: wgpu::Buffer,
    readback: GrowableBuffer,
    /// The status words, then the tree state the frame was traced with.
    status_readback: wgpu::Buffer,
    bind_group: Option<wgpu::BindGroup>,
    /// The device tree the bind group holds (its generation), or `None` for the host's arrays.
    bound_tree: Option<u64>,
    /// The tree state the bind group holds: `tree_state` or a device tree's.
    bound_state: wgpu::Buffer,
    /// The tree state of the last frame read back.
    last_tree: std::cell::Cell<TreeState>,
    bands: Vec<(u32, u32)>,
    /// Per band, the sample ranges dispatched one after another: (first, count).
    sample_ranges: Vec<(u32, u32)>,
    settings: RenderSettings,
    /// The pipeline that traces the uploaded frame
    /// ([`crate::integrators::pixel_pipeline`]).
    pixel_pipeline: usize,
    output_bytes: u64,
    loop_iterations: std::cell::Cell<u32>,
}

/// Bytes of the uploaded arrays, for the size checks and the summary.
fn check_binding(ctx: &GpuContext, buffer: &str, bytes: u64) -> Result<()> {
    let limit = ctx.max_binding_bytes();
    if bytes > limit {
        return Err(Error::DeviceLimit {
            buffer: buffer.into(),
            bytes,
            limit,
            adapter: ctx.adapter_description(),
        });
    }
    Ok(())
}

impl FrameBuffers {
    /// Empty buffers; they grow on the first upload.
    pub fn new(ctx: &GpuContext) -> FrameBuffers {
        use wgpu::BufferUsages as U;
        let storage = U::STORAGE | U::COPY_DST;
        let tree_state = create_buffer(ctx, "metaray tree state", TREE_STATE_BYTES, STORAGE_BUFFER);
        FrameBuffers {
            params: create_buffer(
                ctx,
                "metaray frame params",
                PARAMS_STRIDE * MAX_DISPATCHES as u64,
                U::STORAGE | U::COPY_DST,
            ),
            nodes: GrowableBuffer::new(ctx, "metaray nodes", storage),
            balls: GrowableBuffer::new(ctx, "metaray balls", storage),
            shapes: GrowableBuffer::new(ctx, "metaray ellipsoid maps", storage),
            motion: GrowableBuffer::new(ctx, "metaray motion", storage),
            lights: GrowableBuffer::new(ctx, "metaray lights", storage),
            environment: GrowableBuffer::new(ctx, "metaray environment map", storage),
            output: GrowableBuffer::new(ctx, "metaray output", U::STORAGE | U::COPY_SRC),
            status: create_buffer(
                ctx,
                "metaray status",
                STATUS_BYTES,
                U::STORAGE | U::COPY_SRC | U::COPY_DST,
            ),
            readback: GrowableBuffer::new(
                ctx,
                "metaray output readback",
                U::MAP_READ | U::COPY_DST,
            ),
            tree_state: tree_state.clone(),
            status_readback: create_buffer(
                ctx,
                "metaray status readback",
                STATUS_BYTES + TREE_STATE_BYTES,
                U::MAP_READ | U::COPY_DST,
            ),
            bind_group: None,
            bound_tree: None,
            bound_state: tree_state,
            last_tree: std::cell::Cell::new(TreeState::zeroed()),
            bands: Vec::new(),
            sample_ranges: Vec::new(),
            settings: RenderSettings::new(1, 1),
            pixel_pipeline: 0,
            output_bytes: 0,
            loop_iterations: std::cell::Cell::new(0),
        }
    }

    /// Writes the frame's arrays exactly as the CPU built them (no re-encoding), their tree
    /// state and the frame's parameters; the copies run on the queue before the next submission.
    pub fn upload(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
    ) -> Result<()> {
        let nodes: &[u8] = bytemuck::cast_slice(&bvh.nodes);
        let balls: &[u8] = bytemuck::cast_slice(&bvh.balls);
        let shapes: &[u8] = bytemuck::cast_slice(&bvh.shapes);
        check_binding(ctx, "nodes", nodes.len() as u64)?;
        check_binding(ctx, "balls", balls.len() as u64)?;
        check_binding(ctx, "ellipsoid maps", shapes.len() as u64)?;
        let ellipsoids = !bvh.shapes.is_empty();
        let motion = bvh.motion.as_ref().map(|m| {
            let mut bytes: Vec<u8> = bytemuck::cast_slice(&m.ends).to_vec();
            bytes.extend_from_slice(bytemuck::cast_slice(&m.displacement));
            bytes
        });
        if let Some(motion) = &motion {
            check_binding(ctx, "motion", motion.len() as u64)?;
        }
        let mut replaced = self.prepare(
            ctx,
            scene,
            (bvh.kernel, bvh.threshold),
            (ellipsoids, motion.is_some()),
            settings,
        )?;
        replaced |= self.bound_tree.is_some();
        replaced |= self.nodes.reserve(ctx, nodes.len() as u64);
        replaced |= self.balls.reserve(ctx, balls.len() as u64);
        let queue = &ctx.queue;
        queue.write_buffer(&self.nodes.buffer, 0, nodes);
        queue.write_buffer(&self.balls.buffer, 0, balls);
        if ellipsoids {
            replaced |= self.shapes.reserve(ctx, shapes.len() as u64);
            queue.write_buffer(&self.shapes.buffer, 0, shapes);
        }
        if let Some(motion) = &motion {
            replaced |= self.motion.reserve(ctx, motion.len() as u64);
            queue.write_buffer(&self.motion.buffer, 0, motion);
        }
        queue.write_buffer(
            &self.tree_state,
            0,
            bytemuck::bytes_of(&TreeState::of(scene, bvh)),
        );
        if replaced {
            self.bind_group = Some(self.bind(
                ctx,
                &self.nodes.buffer,
                &self.balls.buffer,
                &self.tree_state,
            ));
            self.bound_tree = None;
            self.bound_state = self.tree_state.clone();
        }
        Ok(())
    }

    /// Binds a tree built on the device ([`crate::build::GpuBuilder::encode`]) as it lies, and
    /// writes the frame's parameters. The trace's first pass derives the tree state there
    /// (`frame_state`), so nothing of the tree returns to the host.
    pub fn upload_device_tree(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        tree: &DeviceTree,
        settings: &RenderSettings,
    ) -> Result<()> {
        // The device builds spheres only (ellipsoids build on the CPU).
        // (A moving frame builds on the CPU.)
        let replaced = self.prepare(
            ctx,
            scene,
            (scene.kernel, scene.threshold),
            (false, false),
            settings,
        )?;
        if replaced || self.bound_tree != Some(tree.generation) {
            self.bind_group = Some(self.bind(ctx, &tree.nodes, &tree.balls, &tree.state));
            self.bound_tree = Some(tree.generation);
            self.bound_state = tree.state.clone();
        }
        Ok(())
    }

    /// What both uploads share: checks, lights, output, parameters. True when a buffer the bind
    /// group holds was replaced.
    fn prepare(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        (kernel, threshold): (Kernel, f32),
        (ellipsoids, moving): (bool, bool),
        settings: &RenderSettings,
    ) -> Result<bool> {
        settings.validate()?;
        if scene.material.transparency > 0.0 && settings.max_depth + 1 > crate::layout::MAX_PENDING
        {
            return Err(Error::InvalidParameter {
                name: "max-depth".into(),
                value: settings.max_depth.to_string(),
                reason:
                    "the GPU backend traces at most 15 bounces with transparency (16 pending rays)"
                        .into(),
            });
        }
        let lights = gpu_lights(scene);
        let lights: &[u8] = bytemuck::cast_slice(&lights);
        // A denoised frame's guides follow its image in the output (two more images).
        let images = if crate::layout::output_mode(settings) == OUTPUT_SHADED_AND_GUIDES {
            3
        } else {
            1
        };
        let output_bytes = settings.width as u64 * settings.height as u64 * 16 * images;
        check_binding(ctx, "image", output_bytes)?;
        let mut replaced = self.bind_group.is_none();
        // A binding cannot be empty: spheres bind one unused map.
        replaced |= self
            .shapes
            .reserve(ctx, size_of::<metaray::model::Ellipsoid>() as u64);
        replaced |= self.motion.reserve(ctx, 16);
        replaced |= self.lights.reserve(ctx, lights.len() as u64);
        let environment = match &scene.background {
            metaray::scene::Background::Map(map) => map.packed(),
            _ => vec![0.0; 4],
        };
        let environment: &[u8] = bytemuck::cast_slice(&environment);
        check_binding(ctx, "environment map", environment.len() as u64)?;
        replaced |= self.environment.reserve(ctx, environment.len() as u64);
        replaced |= self.output.reserve(ctx, output_bytes);
        self.readback.reserve(ctx, output_bytes);
        let queue = &ctx.queue;
        queue.write_buffer(&self.lights.buffer, 0, lights);
        queue.write_buffer(&self.environment.buffer, 0, environment);
        queue.write_buffer(&self.status, 0, &[0u8; STATUS_BYTES as usize]);
        let mut base = FrameParams::new(scene, kernel, threshold, settings);
        base.ellipsoids = ellipsoids as u32;
        base.moving = moving as u32;
        if ctx.is_software() {
            base.loop_budget = crate::layout::SOFTWARE_LOOP_BUDGET;
        }
        self.bands = bands(settings);
        self.sample_ranges = sample_ranges(settings, self.bands.len() as u32);
        let mut params =
            vec![0u8; PARAMS_STRIDE as usize * self.bands.len() * self.sample_ranges.len()];
        for (b, &(first, rows)) in self.bands.iter().enumerate() {
            for (r, &(sample_first, sample_count)) in self.sample_ranges.iter().enumerate() {
                let dispatch = FrameParams {
                    band_first_row: first,
                    band_rows: rows,
                    sample_first,
                    sample_count,
                    ..base
                };
                let at = (b * self.sample_ranges.len() + r) * PARAMS_STRIDE as usize;
                params[at..at + size_of::<FrameParams>()]
                    .copy_from_slice(bytemuck::bytes_of(&dispatch));
            }
        }
        queue.write_buffer(&self.params, 0, &params);
        self.settings = *settings;
        self.pixel_pipeline = crate::integrators::pixel_pipeline(scene.integrator, settings.aov);
        self.output_bytes = output_bytes;
        Ok(replaced)
    }

    fn bind(
        &self,
        ctx: &GpuContext,
        nodes: &wgpu::Buffer,
        balls: &wgpu::Buffer,
        tree_state: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            }
        }
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray trace bind group"),
            layout: &ctx.trace_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &self.params,
                        offset: 0,
                        size: wgpu::BufferSize::new(size_of::<FrameParams>() as u64),
                    }),
                },
                entry(1, nodes),
                entry(4, balls),
                entry(5, &self.lights.buffer),
                entry(6, &self.output.buffer),
                entry(7, &self.status),
                entry(8, tree_state),
                entry(9, &self.shapes.buffer),
                entry(10, &self.environment.buffer),
                entry(11, &self.motion.buffer),
            ],
        })
    }

    /// The most loop iterations one invocation ran in the last frame read back (what the
    /// software adapter's loop budget is compared with).
    pub fn max_loop_iterations(&self) -> u32 {
        self.loop_iterations.get()
    }

    /// The tree state of the last frame read back (for a device tree: its depth and nodes).
    pub fn last_tree_state(&self) -> TreeState {
        self.last_tree.get()
    }

    /// Number of bands of the uploaded frame.
    pub fn band_count(&self) -> usize {
        self.bands.len()
    }

    /// Records the trace of bands `range` and, after the last band, the copies to the readback
    /// buffers.
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        range: std::ops::Range<usize>,
    ) {
        let Some(bind_group) = &self.bind_group else {
            return;
        };
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("metaray trace pass"),
                timestamp_writes: None,
            });
            if range.start == 0 && self.bound_tree.is_some() {
                pass.set_pipeline(&ctx.frame_state_pipeline);
                pass.set_bind_group(0, bind_group, &[0]);
                pass.dispatch_workgroups(1, 1, 1);
            }
            pass.set_pipeline(ctx.integrator_pipeline(self.pixel_pipeline));
            for band in range.clone() {
                let (_, rows) = self.bands[band];
                for r in 0..self.sample_ranges.len() {
                    let entry = (band * self.sample_ranges.len() + r) as u64;
                    pass.set_bind_group(0, bind_group, &[(entry * PARAMS_STRIDE) as u32]);
                    pass.dispatch_workgroups(
                        self.settings.width.div_ceil(TILE),
                        rows.div_ceil(TILE),
                        1,
                    );
                }
            }
        }
        if range.end == self.bands.len() {
            encoder.copy_buffer_to_buffer(
                &self.output.buffer,
                0,
                &self.readback.buffer,
                0,
                self.output_bytes,
            );
            encoder.copy_buffer_to_buffer(&self.status, 0, &self.status_readback, 0, STATUS_BYTES);
            encoder.copy_buffer_to_buffer(
                &self.bound_state,
                0,
                &self.status_readback,
                STATUS_BYTES,
                TREE_STATE_BYTES,
            );
        }
    }

    /// Submits the whole trace (all bands) and its readback copies.
    pub fn submit(&self, ctx: &GpuContext) -> wgpu::SubmissionIndex {
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("metaray frame"),
            });
        self.encode(ctx, &mut encoder, 0..self.bands.len());
        ctx.queue.submit([encoder.finish()])
    }

    /// Maps the readback of a submitted frame once it has finished (waiting for that submission
    /// alone) and turns it into an image.
    pub fn read(&self, ctx: &GpuContext, submission: wgpu::SubmissionIndex) -> Result<Frame> {
        let output = self.readback.buffer.slice(..self.output_bytes);
        let status = self.status_readback.slice(..);
        status.map_async(wgpu::MapMode::Read, |_| {});
        map_and_wait(ctx, &output, submission)?;
        let map_error = |e: wgpu::MapRangeError| Error::Device {
            reason: format!(
                "{}: reading the frame back failed: {e}",
                ctx.adapter_description()
            ),
        };
        let (flags, loop_iterations, tree) = {
            let view = status.get_mapped_range().map_err(map_error)?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            let tree: TreeState = bytemuck::pod_read_unaligned(bytemuck::cast_slice(
                &words[STATUS_BYTES as usize / 4..],
            ));
            (words[0], words[1], tree)
        };
        let pixels: Vec<[f32; 4]> = {
            let view = output.get_mapped_range().map_err(map_error)?;
            bytemuck::cast_slice(&view).to_vec()
        };
        self.readback.buffer.unmap();
        self.status_readback.unmap();
        self.last_tree.set(tree);
        if self.bound_tree.is_some() {
            crate::build::check_tree_depth(ctx, tree.depth, tree.radix_depth)?;
        }
        self.loop_iterations.set(loop_iterations);
        if flags != 0 {
            return Err(Error::Device {
                reason: format!(
                    "{}: a fixed-size shader resource ran out ({}); the frame is not trustworthy",
                    ctx.adapter_description(),
                    overflow_names(flags)
                ),
            });
        }
        let n = self.settings.width as usize * self.settings.height as usize;
        let mut frame = frame_from_pixels(&self.settings, &pixels[..n]);
        if pixels.len() >= 3 * n
            && crate::layout::output_mode(&self.settings) == OUTPUT_SHADED_AND_GUIDES
        {
            // The guides' sums over the samples, as the CPU's means; then OIDN on the CPU.
            let mean = |image: &[[f32; 4]]| -> Vec<Vec3> {
                let spp = self.settings.spp as f32;
                image
                    .iter()
                    .map(|p| Vec3::new(p[0], p[1], p[2]) / spp)
                    .collect()
            };
            let (albedo, normal) = (mean(&pixels[n..2 * n]), mean(&pixels[2 * n..3 * n]));
            if self.settings.denoise {
                metaray::denoise::denoise_frame(&mut frame, albedo, normal)?;
            } else {
                metaray::denoise::keep_guides(&mut frame, albedo, normal);
            }
        }
        Ok(frame)
    }
}

fn overflow_names(flags: u32) -> String {
    use crate::layout::{
        STATUS_ACTIVE_OVERFLOW, STATUS_GAP_OVERFLOW, STATUS_LOOP_BUDGET, STATUS_PENDING_OVERFLOW,
        STATUS_SWEEP_OVERFLOW, STATUS_TRAVERSAL_OVERFLOW,
    };
    let names = [
        (
            STATUS_TRAVERSAL_OVERFLOW,
            "BVH traversal stack: the tree is deeper than 64 levels",
        ),
        (STATUS_PENDING_OVERFLOW, "pending-ray stack of the shading loop"),
        (STATUS_GAP_OVERFLOW, "gap bisection stack"),
        (
            STATUS_SWEEP_OVERFLOW,
            "sweep lists: more BVH nodes or balls meet at one point of a ray than they hold",
        ),
        (
            STATUS_ACTIVE_OVERFLOW,
            "sweep active list: more than 96 supports hold one point of a ray; render this scene \
             with --backend cpu",
        ),
        (
            STATUS_LOOP_BUDGET,
            "loop budget of the software adapter (llvmpipe silently ends loops after 65 535 \
             iterations per SIMD vector); render this scene with --backend cpu or on a hardware GPU",
        ),
    ];
    names
        .iter()
        .filter(|(bit, _)| flags & bit != 0)
        .map(|(_, name)| *name)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The shader's output words as the CPU backend's frame: shaded pixels carry the sum of their
/// samples and their ray count in w; first-hit pixels carry the normal and t (negative for a miss).
fn frame_from_pixels(settings: &RenderSettings, pixels: &[[f32; 4]]) -> Frame {
    let (image, rays) = match settings.aov {
        None => (
            FrameImage::Shaded(
                pixels
                    .iter()
                    .map(|p| Vec3::new(p[0], p[1], p[2]) / settings.spp as f32)
                    .collect(),
            ),
            pixels.iter().map(|p| p[3] as u64).sum(),
        ),
        Some(aov) => {
            let rays = pixels.len() as u64;
            let image = match aov {
                Aov::Mask => FrameImage::Mask(
                    pixels
                        .iter()
                        .map(|p| if p[3] >= 0.0 { 255 } else { 0 })
                        .collect(),
                ),
                Aov::Depth => FrameImage::Depth(
                    pixels
                        .iter()
                        .map(|p| if p[3] >= 0.0 { p[3] } else { f32::INFINITY })
                        .collect(),
                ),
                Aov::Normal => {
                    FrameImage::Normal(pixels.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect())
                }
                Aov::Ao | Aov::Albedo => unreachable!("refused before the upload"),
            };
            (image, rays)
        }
    };
    Frame {
        width: settings.width,
        height: settings.height,
        image,
        rays,
        counts: Default::default(),
        trace_ms: 0.0,
        layers: None,
        noisy: None,
    }
}

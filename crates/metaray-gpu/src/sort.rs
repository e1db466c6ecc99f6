//! A radix sort and a prefix sum on the device (`shaders/radix_sort.wgsl`): the sorting stage of
//! a BVH build on the GPU, where Morton codes are sorted together with their balls' indices.
//! wgpu has none. Four passes of eight bits; each pass counts per block, scans the counts and
//! scatters stably, so equal keys keep their input order.

use crate::animate::map_and_wait;
use crate::context::GpuContext;
use metaray::{Error, Result};
use wgpu::util::DeviceExt;

/// The shader: count, scan and scatter.
pub const SORT_SHADER: &str = include_str!("../shaders/radix_sort.wgsl");

/// Keys a workgroup handles in one pass (`BLOCK` in the shader).
pub const BLOCK: u32 = 1024;
/// Buckets of one pass's digit (`RADIX` in the shader).
pub const RADIX: u32 = 256;
/// Passes over 32-bit keys.
const PASSES: u32 = 4;

/// The sort's pipelines, made once per device.
pub struct RadixSort {
    layout: wgpu::BindGroupLayout,
    count: wgpu::ComputePipeline,
    scan: wgpu::ComputePipeline,
    scatter: wgpu::ComputePipeline,
}

use crate::layout::SortParams;

impl RadixSort {
    /// Compiles the shader's three entry points.
    pub fn new(ctx: &GpuContext) -> Result<RadixSort> {
        use crate::context::{PARAMS, READ, WRITE};
        let (layout, [count, scan, scatter]) = crate::context::compute_pipelines(
            &ctx.device,
            "metaray sort",
            SORT_SHADER,
            &[PARAMS, READ, READ, WRITE, WRITE, WRITE],
            ["count", "scan", "scatter"],
        );
        ctx.check()?;
        Ok(RadixSort {
            layout,
            count,
            scan,
            scatter,
        })
    }

    /// Most keys one sort takes: a dispatch has at most `max_compute_workgroups_per_dimension`
    /// blocks, and the scan's lanes loop over at most 65 535 entries each (llvmpipe's limit).
    pub fn max_keys(ctx: &GpuContext) -> u64 {
        let blocks = ctx.limits.max_compute_workgroups_per_dimension as u64;
        let by_scan = 65_535 * 256 / RADIX as u64;
        blocks.min(by_scan) * BLOCK as u64
    }

    /// Sorts `(keys[i], values[i])` by key on the device, stably, and reads the pairs back.
    pub fn sort_pairs(
        &self,
        ctx: &GpuContext,
        keys: &[u32],
        values: &[u32],
    ) -> Result<(Vec<u32>, Vec<u32>)> {
        assert_eq!(keys.len(), values.len(), "one value per key");
        let count = self.checked_count(ctx, keys.len())?;
        if count == 0 {
            return Ok((Vec::new(), Vec::new()));
        }
        let device = &ctx.device;
        let storage = |label: &str, contents: &[u32]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(contents),
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            })
        };
        let keys = [storage("sort keys", keys), storage("sort keys", keys)];
        let values = [
            storage("sort values", values),
            storage("sort values", values),
        ];
        let histogram = Self::histogram_buffer(ctx, count);
        let mut encoder = device.create_command_encoder(&Default::default());
        self.encode(
            ctx,
            &mut encoder,
            count,
            [&keys[0], &keys[1]],
            [&values[0], &values[1]],
            &histogram,
        );
        // An even number of passes ends in the first buffers.
        let keys = read_back(ctx, encoder, &keys[0], count)?;
        let encoder = device.create_command_encoder(&Default::default());
        let values = read_back(ctx, encoder, &values[0], count)?;
        Ok((keys, values))
    }

    /// The scratch buffer a sort of `count` keys needs (a histogram per block).
    pub fn histogram_buffer(ctx: &GpuContext, count: u32) -> wgpu::Buffer {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sort histogram"),
            size: 4 * (RADIX * count.div_ceil(BLOCK)).max(4) as u64,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        })
    }

    /// Records the sort of the `count` pairs in `keys[0]`/`values[0]`, stably by key, using
    /// `keys[1]`/`values[1]` and `histogram` ([`Self::histogram_buffer`]) as scratch; the sorted
    /// pairs end in `keys[0]`/`values[0]` (four passes: an even number). The count must have
    /// passed [`Self::checked_count`].
    pub fn encode(
        &self,
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        count: u32,
        keys: [&wgpu::Buffer; 2],
        values: [&wgpu::Buffer; 2],
        histogram: &wgpu::Buffer,
    ) {
        if count == 0 {
            return;
        }
        let blocks = count.div_ceil(BLOCK);
        for pass in 0..PASSES {
            let (from, to) = ((pass % 2) as usize, (1 - pass % 2) as usize);
            let params = SortParams {
                count,
                shift: 8 * pass,
                blocks,
                scan_length: RADIX * blocks,
            };
            let group = self.bind_group(
                ctx,
                params,
                [keys[from], values[from], keys[to], values[to], histogram],
            );
            self.dispatch(encoder, &group, &self.count, blocks);
            self.dispatch(encoder, &group, &self.scan, 1);
            self.dispatch(encoder, &group, &self.scatter, blocks);
        }
    }

    /// The exclusive prefix sum of `values` on the device (the sort's scan on its own).
    pub fn exclusive_scan(&self, ctx: &GpuContext, values: &[u32]) -> Result<Vec<u32>> {
        let count = self.checked_count(ctx, values.len())?;
        if count == 0 {
            return Ok(Vec::new());
        }
        let device = &ctx.device;
        let data = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scan data"),
            contents: bytemuck::cast_slice(values),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        });
        // The scan reads only `histogram`; the other bindings need buffers of some size, one
        // for the read-only pair and one per writable binding (a buffer written through one
        // binding may not be bound again in the same dispatch).
        let unused = || {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("scan unused"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        };
        let (read, write_keys, write_values) = (unused(), unused(), unused());
        let params = SortParams {
            count,
            shift: 0,
            blocks: 0,
            scan_length: count,
        };
        let group = self.bind_group(
            ctx,
            params,
            [&read, &read, &write_keys, &write_values, &data],
        );
        let mut encoder = device.create_command_encoder(&Default::default());
        self.dispatch(&mut encoder, &group, &self.scan, 1);
        read_back(ctx, encoder, &data, count)
    }

    /// `len` as a key count, or an error when one sort cannot take that many.
    pub fn checked_count(&self, ctx: &GpuContext, len: usize) -> Result<u32> {
        let most = Self::max_keys(ctx);
        if len as u64 > most {
            return Err(Error::Device {
                reason: format!(
                    "{}: {len} keys are more than one device sort takes ({most})",
                    ctx.adapter_description()
                ),
            });
        }
        Ok(len as u32)
    }

    fn bind_group(
        &self,
        ctx: &GpuContext,
        params: SortParams,
        buffers: [&wgpu::Buffer; 5],
    ) -> wgpu::BindGroup {
        let params_buffer = ctx
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("sort params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::STORAGE,
            });
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: params_buffer.as_entire_binding(),
        }];
        for (binding, buffer) in (1..).zip(buffers) {
            entries.push(wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            });
        }
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("metaray sort"),
            layout: &self.layout,
            entries: &entries,
        })
    }

    fn dispatch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        group: &wgpu::BindGroup,
        pipeline: &wgpu::ComputePipeline,
        workgroups: u32,
    ) {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(workgroups, 1, 1);
    }
}

/// Copies `count` u32 of `buffer` out after the encoder's work and reads them.
pub(crate) fn read_back(
    ctx: &GpuContext,
    mut encoder: wgpu::CommandEncoder,
    buffer: &wgpu::Buffer,
    count: u32,
) -> Result<Vec<u32>> {
    let bytes = count as u64 * 4;
    let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("sort readback"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_buffer_to_buffer(buffer, 0, &readback, 0, bytes);
    let submission = ctx.queue.submit([encoder.finish()]);
    let slice = readback.slice(..);
    map_and_wait(ctx, &slice, submission)?;
    let view = slice.get_mapped_range().map_err(|e| Error::Device {
        reason: format!("{}: reading back failed: {e}", ctx.adapter_description()),
    })?;
    let values = bytemuck::cast_slice(&view).to_vec();
    drop(view);
    readback.unmap();
    Ok(values)
}

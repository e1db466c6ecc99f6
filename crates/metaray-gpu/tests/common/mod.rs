//! What the twin tests share: running one entry point of a test harness over its cases and
//! reading back what it wrote.

use metaray_gpu::GpuContext;
use wgpu::util::DeviceExt;

/// A read-only storage buffer holding `contents`.
pub fn storage(ctx: &GpuContext, label: &str, contents: &[u8]) -> wgpu::Buffer {
    ctx.device()
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE,
        })
}

/// Runs `entry_point` of `shader` (layout derived from the shader) over `invocations` threads in
/// workgroups of 64, with `group0` and `group1` bound as `(binding, buffer)` and a read-write
/// output of `out_vec4s` vec4s at `out_binding` of group 1; returns that output.
pub fn run_entry_point(
    ctx: &GpuContext,
    shader: &str,
    entry_point: &str,
    group0: &[(u32, &wgpu::Buffer)],
    group1: &[(u32, &wgpu::Buffer)],
    (out_binding, out_vec4s): (u32, usize),
    invocations: usize,
) -> Vec<[f32; 4]> {
    let device = ctx.device();
    let bytes = (out_vec4s * 16) as u64;
    let out = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("twin out"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("twin readback"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("twins"),
        source: wgpu::ShaderSource::Wgsl(shader.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry_point),
        layout: None,
        module: &module,
        entry_point: Some(entry_point),
        compilation_options: Default::default(),
        cache: None,
    });
    let group = |index: u32, entries: &[(u32, &wgpu::Buffer)]| {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("twin group"),
            layout: &pipeline.get_bind_group_layout(index),
            entries: &entries
                .iter()
                .map(|&(binding, buffer)| wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        })
    };
    let mut entries = group1.to_vec();
    entries.push((out_binding, &out));
    let frame_group = group(0, group0);
    let twin_group = group(1, &entries);
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("twins"),
    });
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("twins pass"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &frame_group, &[]);
        pass.set_bind_group(1, &twin_group, &[]);
        pass.dispatch_workgroups((invocations as u32).div_ceil(64), 1, 1);
    }
    encoder.copy_buffer_to_buffer(&out, 0, &readback, 0, bytes);
    let submission = ctx.queue().submit([encoder.finish()]);
    let slice = readback.slice(..);
    metaray_gpu::animate::map_and_wait(ctx, &slice, submission).unwrap();
    let values = bytemuck::cast_slice::<u8, [f32; 4]>(&slice.get_mapped_range().unwrap()).to_vec();
    readback.unmap();
    ctx.check().unwrap();
    values
}

//! The sweep's functions in WGSL against their Rust twins, one by one (not through whole images):
//! the field along a ray (`excess`, twin of `trace::ray_field`) and the root refinement
//! (`refine_root`) over brackets of seeded random balls, in every kernel. The entry point is
//! `shaders/twins.wgsl`, appended to the tracer's WGSL in this test only. Runs on whatever adapter
//! there is (llvmpipe in CI); skipped only when there is none, unless METARAY_REQUIRE_GPU is set.

use bytemuck::{Pod, Zeroable};
use metaray::kernel::Kernel;
use metaray::random::SplitMix64;
use metaray::trace::{ray_field, refine_root, RayBall};
use metaray_gpu::layout::FrameParams;
use metaray_gpu::{AdapterChoice, GpuContext};
use wgpu::util::DeviceExt;

const SHADER: &str = concat!(
    include_str!("../shaders/common.wgsl"),
    include_str!("../shaders/trace.wgsl"),
    include_str!("../shaders/twins.wgsl"),
);

/// `TwinCase` of `shaders/twins.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct TwinCase {
    a: f32,
    b: f32,
    first: u32,
    count: u32,
    tolerance: f32,
    pad: [u32; 3],
}

const THRESHOLD: f32 = 0.5;
const TOLERANCE: f32 = 1e-5;

/// Seeded cases: a few balls near a ray, and the first interval of a fine sampling where the
/// field crosses the threshold.
fn cases(kernel: Kernel, seed: u64) -> (Vec<TwinCase>, Vec<RayBall>) {
    let mut rng = SplitMix64(seed);
    let (mut cases, mut balls) = (Vec::new(), Vec::new());
    while cases.len() < 200 {
        let count = 1 + (rng.next_u64() % 8) as usize;
        let these: Vec<RayBall> = (0..count)
            .map(|_| {
                let radius = 0.5 + 1.5 * rng.next_f32();
                let miss = 0.9 * radius * rng.next_f32();
                let negative = rng.next_f32() < 0.15;
                RayBall {
                    center_t: 10.0 * rng.next_f32(),
                    miss_sq: miss * miss,
                    inv_r2: 1.0 / (radius * radius),
                    strength: if negative { -0.5 } else { 0.5 + rng.next_f32() },
                }
            })
            .collect();
        let g = |t: f32| ray_field(kernel, &these, t) - THRESHOLD;
        let step = 0.05;
        let bracket = (0..360)
            .map(|i| -3.0 + step * i as f32)
            .find(|&t| (g(t) > 0.0) != (g(t + step) > 0.0));
        let Some(a) = bracket else { continue };
        cases.push(TwinCase {
            a,
            b: a + step,
            first: balls.len() as u32,
            count: count as u32,
            tolerance: TOLERANCE,
            pad: [0; 3],
        });
        balls.extend(these);
    }
    (cases, balls)
}

/// Runs the entry point on `cases`; one `(excess(a), excess(b), root, loop iterations)` each.
fn run_on_device(
    ctx: &GpuContext,
    kernel: Kernel,
    cases: &[TwinCase],
    balls: &[RayBall],
) -> Vec<[f32; 4]> {
    let device = ctx.device();
    let params = FrameParams {
        threshold: THRESHOLD,
        kernel: kernel as u32,
        ..FrameParams::zeroed()
    };
    let storage = |label: &str, contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage,
        })
    };
    let read = wgpu::BufferUsages::STORAGE;
    let params_buffer = storage("twin params", bytemuck::bytes_of(&params), read);
    let cases_buffer = storage("twin cases", bytemuck::cast_slice(cases), read);
    let packed: Vec<[f32; 4]> = balls
        .iter()
        .map(|b| [b.center_t, b.miss_sq, b.inv_r2, b.strength])
        .collect();
    let balls_buffer = storage("twin balls", bytemuck::cast_slice(&packed), read);
    let bytes = (cases.len() * 16) as u64;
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
        source: wgpu::ShaderSource::Wgsl(SHADER.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("twin_excess_and_refine_root"),
        layout: None,
        module: &module,
        entry_point: Some("twin_excess_and_refine_root"),
        compilation_options: Default::default(),
        cache: None,
    });
    let group = |index: u32, buffers: &[&wgpu::Buffer]| {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("twin group"),
            layout: &pipeline.get_bind_group_layout(index),
            entries: &buffers
                .iter()
                .enumerate()
                .map(|(binding, buffer)| wgpu::BindGroupEntry {
                    binding: binding as u32,
                    resource: buffer.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        })
    };
    let frame_group = group(0, &[&params_buffer]);
    let twin_group = group(1, &[&cases_buffer, &balls_buffer, &out]);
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
        pass.dispatch_workgroups((cases.len() as u32).div_ceil(64), 1, 1);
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

#[test]
fn excess_and_refine_root_match_their_rust_twins() {
    let ctx = match GpuContext::new(AdapterChoice::Any) {
        Ok(ctx) => ctx,
        Err(e) if std::env::var_os("METARAY_REQUIRE_GPU").is_none() => {
            eprintln!("skipped: {e}");
            return;
        }
        Err(e) => panic!("METARAY_REQUIRE_GPU is set but {e}"),
    };
    for (seed, kernel) in Kernel::ALL.into_iter().enumerate() {
        let (cases, balls) = cases(kernel, seed as u64 + 1);
        let device = run_on_device(&ctx, kernel, &cases, &balls);
        for (case, [ga, gb, root, _]) in cases.iter().zip(device) {
            let these = &balls[case.first as usize..(case.first + case.count) as usize];
            let g = |t: f32| ray_field(kernel, these, t) - THRESHOLD;
            let (cpu_ga, cpu_gb) = (g(case.a), g(case.b));
            for (what, gpu, cpu) in [("excess(a)", ga, cpu_ga), ("excess(b)", gb, cpu_gb)] {
                assert!(
                    (gpu - cpu).abs() <= 1e-5 * (1.0 + cpu.abs()),
                    "{kernel:?}: {what} is {gpu} on the device, {cpu} on the CPU"
                );
            }
            let cpu_root = refine_root(g, case.a, cpu_ga, case.b, cpu_gb, TOLERANCE);
            assert!(
                (root - cpu_root).abs() <= 2.0 * TOLERANCE,
                "{kernel:?}: the root over [{}, {}] is {root} on the device, {cpu_root} on the CPU",
                case.a,
                case.b
            );
            assert!(
                (case.a - 1e-6..=case.b + 1e-6).contains(&root),
                "{kernel:?}: the root leaves its bracket"
            );
        }
    }
}

/// The harness is WGSL the validator accepts (checked without a device).
#[test]
fn the_twins_harness_validates() {
    let module = naga::front::wgsl::parse_str(SHADER)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(SHADER)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{e:?}"));
}

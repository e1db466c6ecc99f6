//! `metaray bench-gpu`: the paper's demos animated on the GPU backend for a fixed number of
//! frames, with the BVH built on the CPU and on the device, pipelined and not, printed as one
//! Markdown table (fps, milliseconds per stage,
//! Mrays/s) for docs/performance.md. Frames are read back but not written.

use crate::{bad_input, Failure};
use clap::Args;
use metaray::backend::Backend;
use metaray::backend::{FnSink, JobReport};
use metaray::bvh::BuildParams;
use metaray::frame::RenderSettings;
use metaray::job::RenderJob;
use metaray::scene::Demo;
use metaray_gpu::{AdapterChoice, GpuBackend};

#[derive(Args)]
pub struct GpuBenchArgs {
    #[command(flatten)]
    demo: crate::bench::DemoBenchArgs,
    /// Frames per demo and mode (the first frame, which warms up the device, is included).
    #[arg(long, default_value_t = 60)]
    frames: u32,
    /// Also accept a software adapter (llvmpipe): for trying the script without a GPU.
    #[arg(long)]
    allow_software: bool,
    /// Ball counts of the build table (sparse swirling clusters, as paper-200k's): the BVH
    /// built on the device against the CPU's, in the same run; empty for none.
    #[arg(long, value_delimiter = ',', default_value = "200000,1000000,10000000")]
    build_sizes: Vec<usize>,
    /// Where the animations' BVHs are built: `cpu` (the paper's split: motion read back, CPU
    /// build, GPU trace) and `gpu` (motion, build and trace on the device; only the image comes
    /// back). Each is timed pipelined and sequential.
    #[arg(long, value_delimiter = ',', default_value = "cpu,gpu")]
    builds: Vec<String>,
}

/// Median of `repeats` timings of `f` in milliseconds, with its last result.
fn median_ms<T>(
    repeats: usize,
    mut f: impl FnMut() -> Result<T, Failure>,
) -> Result<(f64, T), Failure> {
    let mut times = Vec::with_capacity(repeats);
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let start = std::time::Instant::now();
        last = Some(f()?);
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], last.expect("at least one run")))
}

/// The build table: each size built on the CPU and on the device (the whole device build:
/// upload, Morton codes, sort, tree, readback), with the trees' SAH costs.
fn build_table(gpu: &GpuBackend, sizes: &[usize]) -> Result<(), Failure> {
    if sizes.is_empty() {
        return Ok(());
    }
    let builder = metaray_gpu::build::GpuBuilder::new(gpu.context())?;
    println!("| balls | CPU build ms | device build ms | device M balls/s | SAH CPU | SAH device | device / CPU SAH |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for &n in sizes {
        let balls = metaray::scene::swirling_clusters(n, metaray::scene::demo_seed(n), 0.0);
        let kernel = metaray::kernel::Kernel::Povray;
        let params = BuildParams::fast();
        let repeats = if n > 2_000_000 { 1 } else { 3 };
        let (cpu_ms, cpu) = median_ms(repeats, || {
            Ok(metaray::bvh::build(balls.clone(), kernel, 0.5, &params)?)
        })?;
        let (device_ms, device) = median_ms(repeats, || {
            Ok(builder.build(
                gpu.context(),
                balls.clone(),
                kernel,
                0.5,
                params.max_leaf_size,
            )?)
        })?;
        println!(
            "| {n} | {cpu_ms:.1} | {device_ms:.1} | {:.1} | {:.1} | {:.1} | {:.2} |",
            n as f64 / (device_ms * 1e3),
            cpu.stats.sah_cost,
            device.stats.sah_cost,
            device.stats.sah_cost / cpu.stats.sah_cost.max(1e-9)
        );
    }
    println!();
    Ok(())
}

fn row(demo: Demo, settings: &RenderSettings, report: &JobReport) -> String {
    let n = report.rendered.len().max(1) as f64;
    let s = &report.stages;
    let frame_ms = report.wall_ms / n;
    let cpu_ms = (s.animate_ms + s.build_ms) / n;
    // Pipelined, a frame costs the larger of the CPU's build and the GPU's trace; the CPU is the
    // bottleneck when its own work fills most of the frame time. On the device, all is the GPU's.
    let bottleneck = if report.device_resident && report.pipelined {
        "GPU"
    } else if report.pipelined && cpu_ms >= 0.8 * frame_ms {
        "CPU build"
    } else if report.pipelined {
        "GPU trace"
    } else {
        "—"
    };
    format!(
        "| {} | {} | {}×{}, {} spp, depth {} | {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
        demo.name(),
        demo.ball_count(),
        settings.width,
        settings.height,
        settings.spp,
        settings.max_depth,
        if report.device_resident { "gpu" } else { "cpu" },
        if report.pipelined { "pipelined" } else { "sequential" },
        report.rendered.len(),
        report.fps(),
        s.animate_ms / n,
        s.build_ms / n,
        s.upload_ms / n,
        s.trace_ms / n,
        s.readback_ms / n,
        report.mrays_per_s(),
        bottleneck
    )
}

pub fn run(args: GpuBenchArgs) -> Result<(), Failure> {
    let demos = args.demo.resolve()?;
    if args.frames == 0 {
        return Err(bad_input("--frames 0: must be at least 1"));
    }
    let choice = if args.allow_software {
        AdapterChoice::Any
    } else {
        AdapterChoice::Hardware
    };
    let mut on_device = None;
    for build in &args.builds {
        match build.as_str() {
            "cpu" => {}
            "gpu" => on_device = Some(GpuBackend::new(choice)?.building_on_device(true)),
            other => {
                return Err(bad_input(format!(
                    "--builds {other}: must be cpu or gpu (comma-separated)"
                )))
            }
        }
    }
    let gpu = GpuBackend::new(choice)?;
    let backends: Vec<&GpuBackend> = args
        .builds
        .iter()
        .map(|b| match (b.as_str(), &on_device) {
            ("gpu", Some(device)) => device,
            _ => &gpu,
        })
        .collect();
    println!(
        "GPU: {}; CPU build on {} threads",
        gpu.context().adapter_description(),
        rayon::current_num_threads()
    );
    println!();
    build_table(&gpu, &args.build_sizes)?;
    println!("| demo | balls | frame | build | mode | frames | fps | animate ms | build ms | upload ms | trace ms | readback ms | Mrays/s | bottleneck |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for demo in demos {
        let settings = args.demo.settings(demo, 8);
        let mut job = RenderJob::of_demo(
            demo,
            (0..args.frames).collect(),
            24.0,
            settings,
            BuildParams::fast(),
        );
        for backend in &backends {
            for pipelined in [true, false] {
                job.pipeline = pipelined;
                let report = backend.render_frames(&job, &mut FnSink(|_, _| Ok(())))?;
                println!("{}", row(demo, &settings, &report));
            }
        }
    }
    println!();
    println!(
        "trace ms: pipelined, the time the CPU spent submitting and waiting for the GPU beyond its own \
         work (with the build on the GPU: motion, build and trace together); sequential, the GPU's \
         trace itself. backend: {}",
        gpu.name()
    );
    Ok(())
}

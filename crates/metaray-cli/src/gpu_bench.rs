//! `metaray bench-gpu`: the paper's demos animated on the GPU backend for a fixed number of
//! frames, pipelined and not, printed as one Markdown table (fps, milliseconds per stage,
//! Mrays/s) for docs/performance.md. Frames are read back but not written.

use crate::{bad_input, Failure};
use clap::Args;
use metaray::bvh::BuildParams;
use metaray::job::{FnSink, JobReport, RenderJob};
use metaray::render::{Backend, RenderSettings};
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
}

fn row(demo: Demo, settings: &RenderSettings, report: &JobReport) -> String {
    let n = report.rendered.len().max(1) as f64;
    let s = &report.stages;
    let frame_ms = report.wall_ms / n;
    let cpu_ms = (s.animate_ms + s.build_ms) / n;
    // Pipelined, a frame costs the larger of the CPU's build and the GPU's trace; the CPU is the
    // bottleneck when its own work fills most of the frame time.
    let bottleneck = if report.pipelined && cpu_ms >= 0.8 * frame_ms {
        "CPU build"
    } else if report.pipelined {
        "GPU trace"
    } else {
        "—"
    };
    format!(
        "| {} | {} | {}×{}, {} spp, depth {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
        demo.name(),
        demo.ball_count(),
        settings.width,
        settings.height,
        settings.spp,
        settings.max_depth,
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
    let gpu = GpuBackend::new(choice)?;
    println!(
        "GPU: {}; CPU build on {} threads",
        gpu.context().adapter_description(),
        rayon::current_num_threads()
    );
    println!();
    println!("| demo | balls | frame | mode | frames | fps | animate ms | build ms | upload ms | trace ms | readback ms | Mrays/s | bottleneck |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for demo in demos {
        let settings = args.demo.settings(demo, 8);
        let mut job = RenderJob::of_demo(
            demo,
            (0..args.frames).collect(),
            24.0,
            settings,
            BuildParams::fast(),
        );
        for pipelined in [true, false] {
            job.pipeline = pipelined;
            let report = gpu.render_frames(&job, &mut FnSink(|_, _| Ok(())))?;
            println!("{}", row(demo, &settings, &report));
        }
    }
    println!();
    println!(
        "trace ms: pipelined, the time the CPU spent submitting and waiting for the GPU beyond its own \
         work; sequential, the GPU's trace itself. backend: {}",
        gpu.name()
    );
    Ok(())
}

//! `metaray bench`: build and trace figures, the intersector's disagreement rate and POV-Ray on
//! the same frame, printed as Markdown tables for docs/performance.md. All figures of one run
//! come from the same machine and moment, so their ratios are what to compare.

use crate::{bad_input, set_threads, Failure};
use clap::Args;
use metaray::bvh::{self, BuildParams, Bvh};
use metaray::check::{compare_with_reference, random_balls, random_rays, Agreement};
use metaray::kernel::Kernel;
use metaray::povray::{povray_available, run_povray, scene_to_pov, PovMode};
use metaray::render::{Aov, Backend, CpuBackend, RenderSettings};
use metaray::scene::{demo_seed, swirling_clusters, Demo, Scene, SplitMix64};
use std::time::Instant;

#[derive(Args)]
pub struct BenchArgs {
    /// Ball counts for the build table.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1000,10000,100000,200000,1000000"
    )]
    sizes: Vec<usize>,
    /// Builds per size (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Demos for the trace table.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "paper-1k,paper-3k,paper-200k"
    )]
    demos: Vec<String>,
    /// Fraction of each demo's resolution to trace at (1 = the paper's sizes).
    #[arg(long, default_value_t = 1.0)]
    resolution_scale: f32,
    /// Demos rendered by POV-Ray too, at 640×480, 1 ray per pixel, shadows and 3 mirror levels.
    #[arg(long, value_delimiter = ',', default_value = "paper-1k,paper-200k")]
    povray_demos: Vec<String>,
    /// Skip the POV-Ray comparison.
    #[arg(long)]
    no_povray: bool,
    /// Random scenes for the intersector agreement figure (1000 rays each).
    #[arg(long, default_value_t = 20)]
    agreement_scenes: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Embree 3 reference harness built by bench/embree.sh: adds its binned-SAH build of the
    /// bare support boxes of the same balls, measured in the same run.
    #[arg(long, value_name = "PATH")]
    embree: Option<std::path::PathBuf>,
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

pub fn demo_named(name: &str) -> Result<Demo, Failure> {
    Demo::from_name(name).ok_or_else(|| bad_input(format!("--demos {name}: unknown demo")))
}

fn build_demo(scene: &Scene) -> Result<Bvh, Failure> {
    Ok(scene.build_bvh(&BuildParams::fast())?)
}

/// Refuses a `--resolution-scale` outside (0, 4].
pub fn check_resolution_scale(scale: f32) -> Result<(), Failure> {
    if scale > 0.0 && scale <= 4.0 {
        Ok(())
    } else {
        Err(bad_input(format!(
            "--resolution-scale {scale}: must be in (0, 4]"
        )))
    }
}

pub fn run(args: BenchArgs) -> Result<(), Failure> {
    set_threads(args.threads)?;
    if args.repeats == 0 {
        return Err(bad_input("--repeats 0: must be at least 1"));
    }
    check_resolution_scale(args.resolution_scale)?;
    let demos: Vec<Demo> = args
        .demos
        .iter()
        .map(|n| demo_named(n))
        .collect::<Result<_, _>>()?;
    let povray_demos: Vec<Demo> = args
        .povray_demos
        .iter()
        .map(|n| demo_named(n))
        .collect::<Result<_, _>>()?;
    println!(
        "metaray bench: {} threads, {}",
        rayon::current_num_threads(),
        CpuBackend.name()
    );
    println!();
    println!(
        "## BVH build (swirling-cluster demo scenes, BuildParams::fast, median of {})",
        args.repeats
    );
    println!();
    println!("| balls | build ms | prepare / recurse / flatten ms (last run) | nodes | depth | dup factor | SAH cost | MiB | Embree 3 ms (bare boxes) |");
    println!("|---:|---:|---|---:|---:|---:|---:|---:|---:|");
    let dir = tempfile_dir()?;
    for &count in &args.sizes {
        let balls = swirling_clusters(count, demo_seed(count), 0.0);
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..args.repeats {
            let bvh = bvh::build(balls.clone(), Kernel::Povray, 0.5, &BuildParams::fast())?;
            times.push(bvh.stats.total_ms());
            last = Some(bvh.stats);
        }
        let s = last.expect("repeats ≥ 1");
        let embree = match &args.embree {
            Some(harness) => format!(
                "{:.2}",
                embree_build_ms(harness, &dir, &balls, args.repeats)?
            ),
            None => "–".to_string(),
        };
        println!(
            "| {count} | {:.2} | {:.1} / {:.1} / {:.1} | {} | {} | {:.2} | {:.1} | {:.1} | {embree} |",
            median(times),
            s.prepare_ms,
            s.build_ms,
            s.flatten_ms,
            s.nodes,
            s.depth,
            s.duplication_factor,
            s.sah_cost,
            s.bytes as f64 / (1 << 20) as f64
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!();
    println!("## Trace (CPU backend; the build is included in fps)");
    println!();
    println!("| demo | image | spp | build ms | primary Mrays/s | shaded Mrays/s | shaded frame ms | fps |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|");
    for &demo in &demos {
        let s = demo.settings();
        let width = ((s.width as f32 * args.resolution_scale) as u32).max(1);
        let height = ((s.height as f32 * args.resolution_scale) as u32).max(1);
        let scene = demo.scene(0.0, width as f32 / height as f32);
        let bvh = build_demo(&scene)?;
        let primary = RenderSettings {
            width,
            height,
            spp: 1,
            max_depth: 0,
            aov: Some(Aov::Mask),
        };
        let shaded = RenderSettings {
            width,
            height,
            spp: s.spp,
            max_depth: s.max_depth,
            aov: None,
        };
        let p = CpuBackend.render_frame(&scene, &bvh, &primary, &|_| {})?;
        let f = CpuBackend.render_frame(&scene, &bvh, &shaded, &|_| {})?;
        let mrays = |frame: &metaray::render::Frame| frame.rays as f64 / (frame.trace_ms * 1e3);
        println!(
            "| {} | {width}×{height} | {} | {:.1} | {:.2} | {:.2} | {:.0} | {:.2} |",
            demo.name(),
            s.spp,
            bvh.stats.total_ms(),
            mrays(&p),
            mrays(&f),
            f.trace_ms,
            1e3 / (f.trace_ms + bvh.stats.total_ms())
        );
    }
    println!();
    let agreement = intersector_agreement(args.agreement_scenes);
    println!("## Intersector against the dense-stepping reference");
    println!();
    println!(
        "{} rays over {} random scenes (all four kernels, 10 % negative balls): {} hit/miss and {} distance \
         disagreements, rate {:.3} %.",
        agreement.rays,
        args.agreement_scenes,
        agreement.hit_mismatches,
        agreement.distance_mismatches,
        100.0 * agreement.disagreement_rate()
    );
    println!();
    if args.no_povray {
        return Ok(());
    }
    if !povray_available() {
        println!("POV-Ray: not installed (apt-get install povray), comparison skipped.");
        return Ok(());
    }
    println!("## Against POV-Ray 3.7 on the same frame (640×480, 1 ray per pixel, shadows, 3 mirror levels)");
    println!();
    println!(
        "| demo | metaray ms (build + trace) | POV-Ray ms (parse + trace) | POV-Ray / metaray |"
    );
    println!("|---|---:|---:|---:|");
    let dir = tempfile_dir()?;
    for &demo in &povray_demos {
        let settings = RenderSettings::new(640, 480);
        let scene = demo.scene(0.0, 640.0 / 480.0);
        let start = Instant::now();
        let bvh = build_demo(&scene)?;
        CpuBackend.render_frame(&scene, &bvh, &settings, &|_| {})?;
        let ours = start.elapsed().as_secs_f64() * 1e3;
        let pov = scene_to_pov(&scene, &settings, PovMode::Shaded)?;
        let theirs = run_povray(
            &dir,
            &pov,
            "frame.png",
            &settings,
            false,
            rayon::current_num_threads(),
        )? * 1e3;
        println!(
            "| {} | {ours:.0} | {theirs:.0} | {:.1}× |",
            demo.name(),
            theirs / ours
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Runs the Embree harness on `balls` (written as CSV) and returns its median build time.
fn embree_build_ms(
    harness: &std::path::Path,
    dir: &std::path::Path,
    balls: &[metaray::model::Ball],
    repeats: usize,
) -> Result<f64, Failure> {
    let csv = dir.join("balls.csv");
    std::fs::write(&csv, metaray::particles::to_csv(balls)).map_err(|e| Failure {
        code: 1,
        message: format!("{}: {e}", csv.display()),
    })?;
    let output = std::process::Command::new(harness)
        .arg(&csv)
        .arg(repeats.to_string())
        .output()
        .map_err(|e| bad_input(format!("--embree {}: {e}", harness.display())))?;
    let text = String::from_utf8_lossy(&output.stdout);
    text.trim().parse().map_err(|_| Failure {
        code: 1,
        message: format!("{}: unexpected output '{}'", harness.display(), text.trim()),
    })
}

fn tempfile_dir() -> Result<std::path::PathBuf, Failure> {
    let dir = std::env::temp_dir().join(format!("metaray-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| Failure {
        code: 1,
        message: format!("{}: {e}", dir.display()),
    })?;
    Ok(dir)
}

/// The disagreement tally over seeded random scenes, as the tests compute it.
pub fn intersector_agreement(scenes: usize) -> Agreement {
    let mut total = Agreement::default();
    for seed in 0..scenes as u64 {
        let mut rng = SplitMix64(seed * 7919 + 1);
        let kernel = Kernel::ALL[seed as usize % Kernel::ALL.len()];
        let balls = random_balls(&mut rng, 60, 8.0, 0.8, 2.0, 0.1);
        let Ok(bvh) = bvh::build(balls, kernel, 0.5, &BuildParams::fast()) else {
            continue;
        };
        let rays = random_rays(&mut rng, &bvh.bounds, 1000);
        total.add(compare_with_reference(
            &bvh,
            &rays,
            0.004,
            2e-3 * bvh.scene_scale(),
        ));
    }
    total
}

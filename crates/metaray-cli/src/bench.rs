//! `metaray bench`: build and trace figures, the intersector's disagreement rate and POV-Ray on
//! the same frame, printed as Markdown tables for docs/performance.md. All figures of one run
//! come from the same machine and moment, so their ratios are what to compare.

use crate::{bad_input, set_threads, Failure};
use clap::Args;
use metaray::backend::{Backend, FnSink};
use metaray::bvh::{self, BuildParams, Bvh};
use metaray::frame::{Aov, RenderSettings};
use metaray::job::RenderJob;
use metaray::kernel::Kernel;
use metaray::random::SplitMix64;
use metaray::render::CpuBackend;
use metaray::scene::{demo_seed, swirling_clusters, Demo, Scene};
use metaray::settings::Settings;
use metaray::testing::check::{compare_with_reference, random_balls, random_rays, Agreement};
use metaray::testing::povray::{povray_available, run_povray, scene_to_pov, PovMode};
use metaray::testing::workload::Workload;
use std::path::PathBuf;
use std::time::Instant;

/// What `bench` and `bench-gpu` share: which demos, at what size, on how many threads.
#[derive(Args)]
pub struct DemoBenchArgs {
    /// Demos to trace (bench) or animate (bench-gpu).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "paper-1k,paper-3k,paper-200k"
    )]
    pub demos: Vec<String>,
    /// Fraction of each demo's resolution (1 = the paper's sizes).
    #[arg(long, default_value_t = 1.0)]
    pub resolution_scale: f32,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl DemoBenchArgs {
    /// Sets the threads and checks the scale; returns the demos.
    pub fn resolve(&self) -> Result<Vec<Demo>, Failure> {
        set_threads(self.threads)?;
        check_resolution_scale(self.resolution_scale)?;
        parse_all(&self.demos, demo_named)
    }

    /// A demo's own settings at `resolution_scale` (at least `min` pixels a side).
    pub fn settings(&self, demo: Demo, min: u32) -> RenderSettings {
        let s = demo.render_settings();
        let scale = |v: u32| ((v as f32 * self.resolution_scale).round() as u32).max(min);
        RenderSettings {
            width: scale(s.width),
            height: scale(s.height),
            ..s
        }
    }
}

#[derive(Args)]
pub struct BenchArgs {
    #[command(flatten)]
    demo: DemoBenchArgs,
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
    /// Demos rendered by POV-Ray too, at 640×480, 1 ray per pixel, shadows and 3 mirror levels.
    #[arg(long, value_delimiter = ',', default_value = "paper-1k,paper-200k")]
    povray_demos: Vec<String>,
    /// Scenes shaped like users' data (`fluid-N`, `molecule-N`, with k/m suffixes) for the
    /// workload table: a 480×360 shaded frame of each.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "fluid-20k,fluid-200k,fluid-1m,molecule-50k"
    )]
    workloads: Vec<String>,
    /// Workloads rendered by POV-Ray too (same frame, same run).
    #[arg(long, value_delimiter = ',', default_value = "fluid-20k,molecule-20k")]
    povray_workloads: Vec<String>,
    /// Fluid workloads for the anisotropy table: Yu & Turk's pass, and the anisotropic frame
    /// against the isotropic one (480×360 shaded, the same run).
    #[arg(long, value_delimiter = ',', default_value = "fluid-20k,fluid-1m")]
    anisotropy: Vec<String>,
    /// Workloads for the path tracer's table: samples per second of a 320×240 frame at 4
    /// samples per pixel, depth 8, against the Whitted frame at 1 (the same run).
    #[arg(long, value_delimiter = ',', default_value = "fluid-20k,molecule-20k")]
    path_workloads: Vec<String>,
    /// Fluid workloads for the motion blur table: a 320×240 frame blurred (the fastest
    /// particle moving 2, then 8 particle radii while the shutter is open) against the still
    /// frame and against swept boxes, Whitted at 4 spp and path at 16, in turn (the same run).
    #[arg(long, value_delimiter = ',', default_value = "fluid-20k")]
    motion: Vec<String>,
    /// Print the motion blur table only.
    #[arg(long)]
    motion_only: bool,
    /// Render the film workload only: a generated splash written as SPlisHSPlasH's files
    /// (`--film-particles`, `--film-frames`), anisotropic glass with absorption under the HDR
    /// sky, 16 spp path traced, denoised, shutter 0.5, at `--film-size`; prints the time per
    /// frame by stage and frames per hour, then the samples a raw frame needs to reach the
    /// denoised frame's error against the committed 4096-spp reference (needs OIDN and the
    /// source tree's files).
    #[arg(long)]
    film: bool,
    /// Frames of the film workload.
    #[arg(long, default_value_t = 3)]
    film_frames: u32,
    /// Particles of the film workload.
    #[arg(long, default_value_t = 20_000)]
    film_particles: usize,
    /// Image size of the film workload, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720")]
    film_size: String,
    /// Keep the film workload's particle files and rendered frames (`film_0001.png`, …) in
    /// this folder (created) instead of a temporary one: the gallery's clip.
    #[arg(long)]
    film_keep: Option<PathBuf>,
    /// Skip the film table's comparison with the 4096-spp reference.
    #[arg(long)]
    no_reference: bool,
    /// Skip the POV-Ray comparison.
    #[arg(long)]
    no_povray: bool,
    /// Random scenes for the intersector agreement figure (1000 rays each).
    #[arg(long, default_value_t = 20)]
    agreement_scenes: usize,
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

/// Every name of a list flag parsed, or the first bad one's error.
fn parse_all<T>(
    names: &[String],
    parse: impl Fn(&str) -> Result<T, Failure>,
) -> Result<Vec<T>, Failure> {
    names.iter().map(|n| parse(n)).collect()
}

fn workload_named(name: &str) -> Result<Workload, Failure> {
    Workload::from_name(name).ok_or_else(|| {
        bad_input(format!(
            "--workloads {name}: unknown workload (expected fluid-N, molecule-N or sparse-N, N with k/m)"
        ))
    })
}

/// Nanoseconds a tight loop needs to evaluate `kernel` once per (ray, ball) pair: the floor of
/// any exact method that reads each pair once, measured in this binary on this machine.
fn kernel_floor_ns_per_pair(kernel: Kernel) -> f64 {
    const PAIRS: usize = 1 << 20;
    let mut rng = SplitMix64(5);
    let (mut dt, mut miss, mut strength) = (
        vec![0.0f32; PAIRS],
        vec![0.0f32; PAIRS],
        vec![0.0f32; PAIRS],
    );
    for i in 0..PAIRS {
        dt[i] = rng.range(-1.0, 1.0);
        miss[i] = rng.range(0.0, 1.0);
        strength[i] = rng.range(0.5, 1.5);
    }
    let mut sum = 0.0f32;
    let repeats = 16;
    let start = Instant::now();
    for r in 0..repeats {
        let shift = r as f32 * 1e-3;
        sum += dt
            .iter()
            .zip(&miss)
            .zip(&strength)
            .map(|((&d, &m), &s)| {
                let d = d + shift;
                let q = d * d + m;
                if q < 1.0 {
                    s * kernel.value(q)
                } else {
                    0.0
                }
            })
            .sum::<f32>();
    }
    let ns = start.elapsed().as_secs_f64() * 1e9 / (PAIRS * repeats) as f64;
    std::hint::black_box(sum);
    ns
}

/// A frame of `scene` rendered again with the tracer's work counted: its rays and the counts.
fn counted_frame(
    scene: &Scene,
    bvh: &Bvh,
    settings: &RenderSettings,
) -> Result<(u64, metaray::counts::TraceCounts), Failure> {
    let frame = metaray::counts::with_pair_counting(true, || {
        CpuBackend.render_frame(scene, bvh, settings, &|_| {})
    })?;
    Ok((frame.rays, frame.counts))
}

/// Peak resident memory of this process so far (VmHWM), in bytes.
fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// The workload table: density, build, trace, memory, the honest pair count against the
/// kernel floor, and POV-Ray on the same frame where asked.
fn workload_table(
    args: &BenchArgs,
    workloads: &[Workload],
    povray: &[Workload],
) -> Result<(), Failure> {
    let settings = RenderSettings::new(480, 360);
    let pov_available = !args.no_povray && povray_available();
    println!("## Workloads (480×360, 1 ray per pixel, shadows, 3 mirror levels, CPU backend)");
    println!();
    println!(
        "| scene | balls | neighbours / support | build ms | trace ms | Mrays/s | BVH bytes / ball | leaf visits / ray | pairs / ray | kernel floor ms | trace / floor | POV-Ray ms | POV-Ray / metaray |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let dir = tempfile_dir()?;
    for &workload in workloads {
        let scene = workload.scene(settings.width as f32 / settings.height as f32);
        let start = Instant::now();
        let bvh = build_demo(&scene)?;
        let frame = CpuBackend.render_frame(&scene, &bvh, &settings, &|_| {})?;
        let ours_ms = start.elapsed().as_secs_f64() * 1e3;
        let (counted_rays, counts) = counted_frame(&scene, &bvh, &settings)?;
        let floor_ms = counts.ray_ball_pairs as f64 * kernel_floor_ns_per_pair(scene.kernel) * 1e-6
            / rayon::current_num_threads() as f64;
        let balls = scene.balls.len() as f64;
        let (pov_ms, ratio) = if pov_available && povray.contains(&workload) {
            let theirs = povray_shaded_ms(&dir, &scene, &settings)?;
            (format!("{theirs:.0}"), format!("{:.1}×", theirs / ours_ms))
        } else {
            ("–".into(), "–".into())
        };
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.0} | {:.2} | {:.0} | {:.2} | {:.1} | {floor_ms:.1} | {:.1}× | {pov_ms} | {ratio} |",
            workload.name(),
            scene.balls.len(),
            metaray::model::mean_neighbours(&scene.balls),
            bvh.stats.total_ms(),
            frame.trace_ms,
            frame.rays as f64 / (frame.trace_ms * 1e3),
            bvh.stats.bytes as f64 / balls,
            counts.leaf_visits as f64 / counted_rays as f64,
            counts.ray_ball_pairs as f64 / counted_rays as f64,
            frame.trace_ms / floor_ms.max(1e-9),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    println!();
    if let (Some(peak), Some(largest)) = (
        peak_resident_bytes(),
        workloads.iter().map(|w| w.ball_count()).max(),
    ) {
        println!(
            "Peak resident memory of the whole run: {:.0} MiB ({:.0} bytes per ball of the largest scene, {largest} balls).",
            peak as f64 / (1 << 20) as f64,
            peak as f64 / largest as f64
        );
        println!();
    }
    println!("The kernel floor is the ray–ball pair count times the time a tight loop in this binary needs per kernel evaluation, over all threads: no exact method that reads each pair once can trace faster. POV-Ray / metaray compares whole frames (build + trace against parse + trace).");
    println!();
    Ok(())
}

/// Yu & Turk's pass on fluid workloads: its time, and the anisotropic frame (the pass, the
/// ellipsoids' build and trace) against the isotropic one, measured side by side: the times the
/// fastest of `repeats` runs, the two kinds alternating, and the ratios the median of the
/// `repeats` ratios of a run's two frames, which a slow spell of a shared machine slows alike
/// (the ratio of the fastest frames swung from 1.50× to 1.75× between runs of one binary). The
/// pairs and leaf visits per ray of both (counted in a frame of their own) split the ratio into
/// more work and dearer work.
fn anisotropy_table(workloads: &[Workload], repeats: usize) -> Result<(), Failure> {
    use metaray::model::anisotropy::{anisotropic_kernels, AnisotropyParams, Watch};
    let settings = RenderSettings::new(480, 360);
    println!("## Anisotropic kernels (Yu & Turk, default parameters; 480×360 shaded, CPU backend; times the fastest of {repeats}, alternating; ratios the median of the {repeats} runs' own)");
    println!();
    println!("| scene | balls | pass ms | isotropic frame ms (build + trace) | anisotropic frame ms (pass + build + trace) | pass / isotropic trace | anisotropic / isotropic frame | pairs / ray, isotropic → anisotropic | leaf visits / ray, isotropic → anisotropic | trace per pair, anisotropic / isotropic |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &workload in workloads {
        let scene = workload.scene(settings.width as f32 / settings.height as f32);
        let [mut iso_ms, mut aniso_ms, mut pass_ms, mut iso_trace_ms] = [f64::INFINITY; 4];
        // Each run's frame and trace ratios; the last run's trees, for the counted frames.
        let (mut frame_ratios, mut trace_ratios) = (Vec::new(), Vec::new());
        let mut last = None;
        for _ in 0..repeats.max(1) {
            let start = Instant::now();
            let bvh = build_demo(&scene)?;
            let iso_frame = CpuBackend.render_frame(&scene, &bvh, &settings, &|_| {})?;
            let iso_run_ms = start.elapsed().as_secs_f64() * 1e3;
            iso_ms = iso_ms.min(iso_run_ms);
            iso_trace_ms = iso_trace_ms.min(iso_frame.trace_ms);
            let start = Instant::now();
            let (balls, shapes) =
                anisotropic_kernels(&scene.balls, &AnisotropyParams::default(), Watch::none())?;
            pass_ms = pass_ms.min(start.elapsed().as_secs_f64() * 1e3);
            let ellipsoids = Scene {
                balls,
                shapes,
                ..scene.clone()
            };
            let aniso_bvh = build_demo(&ellipsoids)?;
            let frame = CpuBackend.render_frame(&ellipsoids, &aniso_bvh, &settings, &|_| {})?;
            let aniso_run_ms = start.elapsed().as_secs_f64() * 1e3;
            aniso_ms = aniso_ms.min(aniso_run_ms);
            frame_ratios.push(aniso_run_ms / iso_run_ms);
            trace_ratios.push(frame.trace_ms / iso_frame.trace_ms);
            last = Some((bvh, ellipsoids, aniso_bvh));
        }
        let (bvh, ellipsoids, aniso_bvh) = last.expect("at least one run");
        // Pairs, pairs per ray and leaf visits per ray.
        let work = |(rays, counts): (u64, metaray::counts::TraceCounts)| {
            let rays = rays.max(1) as f64;
            (
                counts.ray_ball_pairs as f64,
                counts.ray_ball_pairs as f64 / rays,
                counts.leaf_visits as f64 / rays,
            )
        };
        let (iso_pairs, iso_pairs_per_ray, iso_visits) =
            work(counted_frame(&scene, &bvh, &settings)?);
        let (aniso_pairs, aniso_pairs_per_ray, aniso_visits) =
            work(counted_frame(&ellipsoids, &aniso_bvh, &settings)?);
        let per_pair = median(trace_ratios) * iso_pairs.max(1.0) / aniso_pairs.max(1.0);
        println!(
            "| {} | {} | {pass_ms:.1} | {iso_ms:.0} | {aniso_ms:.0} | {:.2} | {:.2}× | {iso_pairs_per_ray:.1} → {aniso_pairs_per_ray:.1} | {iso_visits:.2} → {aniso_visits:.2} | {per_pair:.2}× |",
            workload.name(),
            scene.balls.len(),
            pass_ms / iso_trace_ms,
            median(frame_ratios)
        );
    }
    println!();
    Ok(())
}

/// The path integrator on workloads: pixel samples per second and rays per second, with the
/// Whitted frame of the same scene and size beside it.
fn path_table(workloads: &[Workload]) -> Result<(), Failure> {
    let whitted = RenderSettings::new(320, 240);
    let path = RenderSettings {
        spp: 4,
        max_depth: metaray::job::PATH_MAX_DEPTH,
        ..whitted
    };
    println!("## Path tracer (CPU backend; 320×240, diffuse balls, sky and two point lights; then the same balls as glass)");
    println!();
    println!("| scene | balls | path spp | path frame ms | samples / s | path Mrays/s | Whitted frame ms (1 spp, depth 3) | Whitted Mrays/s | path / Whitted per sample | glass frame ms | glass samples / s |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &workload in workloads {
        let scene = workload.scene(whitted.width as f32 / whitted.height as f32);
        let bvh = build_demo(&scene)?;
        let w = CpuBackend.render_frame(&scene, &bvh, &whitted, &|_| {})?;
        let mut traced = scene.clone();
        traced.integrator = metaray::integrator::path::INTEGRATOR.seeded(0);
        if let Some(ground) = traced.ground.as_mut() {
            ground.mirror = 0.0;
        }
        let p = CpuBackend.render_frame(&traced, &bvh, &path, &|_| {})?;
        // Glass water: refracted rays run through the bulk (and cross the cells proven
        // inside, `metaray::bvh::proven`, whose build the frame's time includes). A fresh tree,
        // so that each frame builds its own grid.
        traced.material.kind = metaray::scene::MaterialKind::Glass;
        let glass_bvh = build_demo(&traced)?;
        let g = CpuBackend.render_frame(&traced, &glass_bvh, &path, &|_| {})?;
        let samples = (path.width * path.height * path.spp) as f64;
        let per_sample = (p.trace_ms / path.spp as f64) / w.trace_ms;
        println!(
            "| {} | {} | {} | {:.0} | {:.0} | {:.2} | {:.0} | {:.2} | {per_sample:.2}× | {:.0} | {:.0} |",
            workload.name(),
            scene.balls.len(),
            path.spp,
            p.trace_ms,
            samples / (p.trace_ms / 1e3),
            p.rays as f64 / (p.trace_ms * 1e3),
            w.trace_ms,
            w.rays as f64 / (w.trace_ms * 1e3),
            g.trace_ms,
            samples / (g.trace_ms / 1e3),
        );
    }
    println!();
    Ok(())
}

/// Frames of each variant the motion table times (their median is reported).
const MOTION_REPEATS: usize = 3;

/// The median trace milliseconds of each of `variants` (scene, tree, settings), rendered
/// `repeats` times in turn, after one untimed frame: side by side in one run, so that the
/// machine's drift falls on all alike.
fn medians_of_alternating_frames<const N: usize>(
    variants: [(&Scene, &Bvh, RenderSettings); N],
    repeats: usize,
) -> Result<[f64; N], Failure> {
    let (scene, bvh, settings) = variants[0];
    CpuBackend.render_frame(scene, bvh, &settings, &|_| {})?;
    let mut times: [Vec<f64>; N] = std::array::from_fn(|_| Vec::with_capacity(repeats));
    for _ in 0..repeats {
        for (k, (scene, bvh, settings)) in variants.iter().enumerate() {
            times[k].push(
                CpuBackend
                    .render_frame(scene, bvh, settings, &|_| {})?
                    .trace_ms,
            );
        }
    }
    Ok(times.map(median))
}

/// The motion blur table: what a blurred frame costs against the still one, under both
/// integrators, with the generator's velocities scaled so that the fastest particle moves two
/// particle radii over the shutter.
fn motion_table(workloads: &[Workload]) -> Result<(), Failure> {
    let whitted = RenderSettings {
        spp: 4,
        ..RenderSettings::new(320, 240)
    };
    let path = RenderSettings {
        spp: 16,
        max_depth: metaray::job::PATH_MAX_DEPTH,
        ..whitted
    };
    println!("## Motion blur (CPU backend; 320×240; the fastest particle moves 2 or 8 particle radii while the shutter is open; still, blurred and blurred with swept boxes in turn, the median of 3 frames each)");
    println!();
    println!("| scene | fastest moves (radii) | balls | build ms still / moving | Whitted 4 spp ms still / blurred / swept boxes | Whitted blurred / still (swept) | path 16 spp ms still / blurred / swept boxes | path blurred / still (swept) |");
    println!("|---|---:|---:|---|---|---:|---|---:|");
    for &workload in workloads {
        let scene = workload.scene(whitted.width as f32 / whitted.height as f32);
        let velocities = workload.velocities(&scene);
        let fastest = velocities.iter().map(|v| v.length()).fold(0.0f32, f32::max);
        if fastest <= 0.0 {
            return Err(bad_input(format!(
                "--motion {}: its balls stand still (give fluid-N)",
                workload.name()
            )));
        }
        for radii in [2.0, 8.0] {
            let scale = radii * metaray::testing::workload::FLUID_PARTICLE_RADIUS / fastest;
            let mut moving = scene.clone();
            moving.motion = velocities.iter().map(|v| *v * scale).collect();
            let still_bvh = build_demo(&scene)?;
            let moving_bvh = build_demo(&moving)?;
            // The baseline: the same tree with each box over its balls' whole paths.
            let mut swept_bvh = moving_bvh.clone();
            swept_bvh.motion = moving_bvh.motion.as_ref().map(bvh::Motion::swept);
            let as_path = |scene: &Scene| {
                let mut traced = scene.clone();
                traced.integrator = metaray::integrator::path::INTEGRATOR.seeded(0);
                if let Some(ground) = traced.ground.as_mut() {
                    ground.mirror = 0.0;
                }
                traced
            };
            let variants = |settings: RenderSettings, scene: &Scene, moving: &Scene| {
                medians_of_alternating_frames(
                    [
                        (scene, &still_bvh, settings),
                        (moving, &moving_bvh, settings),
                        (moving, &swept_bvh, settings),
                    ],
                    MOTION_REPEATS,
                )
            };
            let [ws, wm, wx] = variants(whitted, &scene, &moving)?;
            let [ps, pm, px] = variants(path, &as_path(&scene), &as_path(&moving))?;
            println!(
                "| {} | {radii} | {} | {:.1} / {:.1} | {ws:.0} / {wm:.0} / {wx:.0} | {:.2}× ({:.2}×) | {ps:.0} / {pm:.0} / {px:.0} | {:.2}× ({:.2}×) |",
                workload.name(),
                scene.balls.len(),
                still_bvh.stats.total_ms(),
                moving_bvh.stats.total_ms(),
                wm / ws,
                wx / ws,
                pm / ps,
                px / ps,
            );
        }
    }
    println!();
    Ok(())
}

/// The source tree's files the film bench reads: the HDR sky and the denoising reference.
const SOURCE_ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// The film workload's settings over `particles` (a file or a `{}` sequence): the gallery's
/// glass water, at `spp` samples, denoised or not, blurred or not.
fn film_settings(particles: PathBuf, (width, height): (u32, u32), spp: u32) -> Settings {
    Settings {
        particles: Some(particles),
        particle_radius: Some(metaray::testing::workload::FLUID_PARTICLE_RADIUS),
        fov: Some(26.0),
        anisotropic: Some(true),
        integrator: Some("path".into()),
        material: Some("glass".into()),
        ior: Some(1.33),
        absorption: Some([1.6, 0.5, 0.25]),
        environment: Some(format!("{SOURCE_ROOT}/examples/sky.hdr")),
        clamp: Some(2.0),
        width: Some(width),
        height: Some(height),
        spp: Some(spp),
        ..Settings::default()
    }
}

/// The film table: the film workload's frames rendered and written as the CLI does, timed by
/// stage; then the denoiser's worth in samples on the SPlisHSPlasH water frame.
fn film_table(args: &BenchArgs) -> Result<(), Failure> {
    let size = args
        .film_size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .filter(|&(w, h)| w > 0 && h > 0)
        .ok_or_else(|| bad_input(format!("--film-size {}: give WIDTHxHEIGHT", args.film_size)))?;
    if args.film_frames == 0 || args.film_particles == 0 {
        return Err(bad_input(
            "--film-frames and --film-particles must be at least 1",
        ));
    }
    let dir = match &args.film_keep {
        Some(dir) => {
            std::fs::create_dir_all(dir)
                .map_err(|e| bad_input(format!("--film-keep {}: {e}", dir.display())))?;
            dir.clone()
        }
        None => tempfile_dir()?,
    };
    let interval = 1.0 / 24.0;
    let pattern = metaray::testing::workload::write_splash_sequence(
        &dir,
        args.film_particles,
        args.film_frames,
        interval,
    )
    .map_err(|e| bad_input(format!("{}: {e}", dir.display())))?;
    let given = Settings {
        denoise: Some(true),
        shutter: Some(0.5),
        frames: Some(format!("1..{}", args.film_frames + 1)),
        ..film_settings(pattern, size, 16)
    };
    let job = RenderJob::resolve(None, &given)?;
    let mut written = 0;
    let report = CpuBackend.render_frames(
        &job,
        &mut FnSink(|number, frame| {
            written += 1;
            metaray::image::write_frame(&dir.join(format!("film_{number:04}.png")), &frame)
        }),
    )?;
    let n = written.max(1) as f64;
    let s = &report.stages;
    let frame_ms = report.wall_ms / n;
    println!(
        "## Film workload (CPU backend; {}×{}; a generated splash of {} particles, {} frames written as SPlisHSPlasH's VTK files; anisotropic glass with absorption under the HDR sky, 16 spp path traced, denoised, shutter 0.5 of 1/24 s)",
        size.0, size.1, args.film_particles, written
    );
    println!();
    println!("| read ms | anisotropy and motion ms | build ms | trace ms | denoise ms | write ms | frame ms | frames per hour |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    println!(
        "| {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {frame_ms:.0} | {:.0} |",
        s.animate_ms / n,
        s.shape_ms / n,
        s.build_ms / n,
        s.trace_ms / n,
        s.denoise_ms / n,
        s.output_ms / n,
        3.6e6 / frame_ms
    );
    println!();
    if args.film_keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    if args.no_reference {
        return Ok(());
    }
    denoised_worth()
}

/// The samples a raw frame of the SPlisHSPlasH water (160×120) needs to be as close to its
/// 4096-spp reference as the denoised 16-spp frame (relative MSE).
fn denoised_worth() -> Result<(), Failure> {
    let water = PathBuf::from(format!(
        "{SOURCE_ROOT}/tests/data/ParticleData_Fluid_50.bgeo"
    ));
    let reference = metaray::testing::exr_rgb(std::path::Path::new(&format!(
        "{SOURCE_ROOT}/crates/metaray/tests/denoise/fluid-water-160x120-4096spp.exr"
    )))?;
    let error = |spp: u32, denoise: bool| -> Result<f64, Failure> {
        let given = Settings {
            denoise: Some(denoise),
            ..film_settings(water.clone(), (160, 120), spp)
        };
        let frame = metaray::testing::first_frame(&RenderJob::resolve(None, &given)?);
        match &frame.image {
            metaray::frame::FrameImage::Shaded(pixels) => {
                Ok(metaray::testing::relative_mse(pixels, &reference))
            }
            _ => Err(bad_input("the water frame is not shaded")),
        }
    };
    let denoised = error(16, true)?;
    println!("## Denoised against raw samples (ParticleData_Fluid_50 as glass water, 160×120, relative MSE against the committed 4096-spp reference)");
    println!();
    println!("| frame | relative MSE |");
    println!("|---|---:|");
    println!("| denoised, 16 spp | {denoised:.5} |");
    let mut spp = 16;
    let reached = loop {
        let raw = error(spp, false)?;
        println!("| raw, {spp} spp | {raw:.5} |");
        if raw <= denoised {
            break Some(spp);
        }
        if spp >= 1024 {
            break None;
        }
        spp *= 2;
    };
    println!();
    match reached {
        Some(spp) => println!(
            "The raw frame reaches the denoised 16-spp frame's error at {spp} spp ({}× the samples).",
            spp / 16
        ),
        None => println!("The raw frame does not reach the denoised 16-spp frame's error by 1024 spp."),
    }
    println!();
    Ok(())
}

pub fn run(args: BenchArgs) -> Result<(), Failure> {
    let demos = args.demo.resolve()?;
    if args.repeats == 0 {
        return Err(bad_input("--repeats 0: must be at least 1"));
    }
    let povray_demos = parse_all(&args.povray_demos, demo_named)?;
    let workloads = parse_all(&args.workloads, workload_named)?;
    let anisotropy = parse_all(&args.anisotropy, workload_named)?;
    let path_workloads = parse_all(&args.path_workloads, workload_named)?;
    let povray_workloads = parse_all(&args.povray_workloads, workload_named)?;
    println!(
        "metaray bench: {} threads, {}",
        rayon::current_num_threads(),
        CpuBackend.name()
    );
    println!();
    let motion = parse_all(&args.motion, workload_named)?;
    if args.motion_only {
        return motion_table(&motion);
    }
    if args.film {
        return film_table(&args);
    }
    println!(
        "## BVH build (swirling-cluster demo scenes, BuildParams::fast, median of {})",
        args.repeats
    );
    println!();
    println!("| balls | build ms | prepare / recurse / flatten / wide collapse ms (last run) | nodes | depth | SAH cost | MiB | Embree 3 ms (bare boxes) |");
    println!("|---:|---:|---|---:|---:|---:|---:|---:|");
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
            "| {count} | {:.2} | {:.1} / {:.1} / {:.1} / {:.1} | {} | {} | {:.1} | {:.1} | {embree} |",
            median(times),
            s.prepare_ms,
            s.build_ms,
            s.flatten_ms,
            s.collapse_ms,
            s.nodes,
            s.depth,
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
        let s = args.demo.settings(demo, 1);
        let (width, height) = (s.width, s.height);
        let scene = demo.scene(0.0, width as f32 / height as f32);
        let bvh = build_demo(&scene)?;
        let primary = RenderSettings {
            width,
            height,
            spp: 1,
            max_depth: 0,
            aov: Some(Aov::Mask),
            denoise: false,
            guides: false,
        };
        let shaded = RenderSettings {
            width,
            height,
            spp: s.spp,
            max_depth: s.max_depth,
            aov: None,
            denoise: false,
            guides: false,
        };
        let p = CpuBackend.render_frame(&scene, &bvh, &primary, &|_| {})?;
        let f = CpuBackend.render_frame(&scene, &bvh, &shaded, &|_| {})?;
        let mrays = |frame: &metaray::frame::Frame| frame.rays as f64 / (frame.trace_ms * 1e3);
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
    let mut workload_rows = workloads.clone();
    for w in &povray_workloads {
        if !workload_rows.contains(w) {
            workload_rows.push(*w);
        }
    }
    workload_table(&args, &workload_rows, &povray_workloads)?;
    anisotropy_table(&anisotropy, args.repeats)?;
    path_table(&path_workloads)?;
    motion_table(&motion)?;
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
        let theirs = povray_shaded_ms(&dir, &scene, &settings)?;
        println!(
            "| {} | {ours:.0} | {theirs:.0} | {:.1}× |",
            demo.name(),
            theirs / ours
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Milliseconds POV-Ray needs to parse and trace the shaded frame, on as many threads as ours.
fn povray_shaded_ms(
    dir: &std::path::Path,
    scene: &Scene,
    settings: &RenderSettings,
) -> Result<f64, Failure> {
    let pov = scene_to_pov(scene, settings, PovMode::Shaded)?;
    Ok(run_povray(
        dir,
        &pov,
        "frame.png",
        settings,
        false,
        rayon::current_num_threads(),
    )? * 1e3)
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

//! `metaray`: a thin command-line layer over the metaray library. The binary (`main.rs`) and the
//! Python package's console script both call [`run`].

mod bench;
mod gpu_bench;
mod output;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use glam::Vec3;
use metaray::bvh::BuildParams;
use metaray::job::{Origin, Overrides, RenderJob};
use metaray::scene_file::SceneFile;
use metaray::sequence::OutputPattern;
use metaray_gpu::BackendChoice;
use output::{progress_bar, FileSink};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "metaray",
    version = env!("METARAY_VERSION"),
    about = "Ray traces large, changing sets of metaballs directly (Gourmel et al. 2009)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render one frame of a demo or a particle file to PNG (or an AOV to PNG/PFM).
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    Render(Box<RenderArgs>),
    /// Measure BVH builds and tracing, and compare with POV-Ray; prints a table.
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    Bench(bench::BenchArgs),
    /// Animate the paper's demos on the GPU for a fixed number of frames; prints a table.
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    BenchGpu(gpu_bench::GpuBenchArgs),
    /// Open a window to fly around a demo, a particle file or a sequence: left drag orbits,
    /// right/middle drag pans, the wheel zooms, F frames all, space plays, ←/→ step, S saves a
    /// screenshot, Esc/Q quit. Takes render's scene flags.
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    View(Box<ViewArgs>),
}

#[derive(Args)]
struct ViewArgs {
    #[command(flatten)]
    render: RenderArgs,
    /// Where S saves the picture (default metaray-view-NNNN.png); with --frames or --script,
    /// render, save here and exit.
    #[arg(long, value_name = "PATH")]
    screenshot: Option<PathBuf>,
    /// With --screenshot: also save the window as shown, overlay included, at the end.
    #[arg(long, value_name = "PATH", requires = "screenshot")]
    screenshot_window: Option<PathBuf>,
    /// Input to replay, one event per line: drag left|right|middle DX DY, wheel LINES,
    /// key space|left|right|f|s|q|escape, wait FRAMES.
    #[arg(long, value_name = "FILE")]
    script: Option<PathBuf>,
}

#[derive(Args)]
struct RenderArgs {
    /// A scene file (TOML, see docs/scene-format.md); flags override what it says.
    #[arg(value_name = "SCENE.toml")]
    scene: Option<PathBuf>,
    /// Built-in scene: paper-1k (the default), paper-3k, paper-200k or sparse-1m.
    #[arg(long, value_name = "NAME", conflicts_with = "particles")]
    demo: Option<String>,
    /// Animation time of the demo in seconds (frame t is reproducible).
    #[arg(
        long,
        value_name = "SECONDS",
        allow_negative_numbers = true,
        conflicts_with = "frames"
    )]
    time: Option<f32>,
    /// Render an animation of the demo: frames A..B (B excluded) or A..B:STEP; frame n shows
    /// time n / fps. The output needs a {} or {:04} for the frame number.
    #[arg(long, value_name = "A..B[:STEP]")]
    frames: Option<String>,
    /// Frames per second of the animation's clock.
    #[arg(long, value_name = "FPS")]
    fps: Option<f32>,
    /// With the GPU backend, run the stages of each frame one after another instead of building
    /// frame N+1 on the CPU while the GPU traces frame N (for comparison).
    #[arg(long)]
    no_pipeline: bool,
    /// Renderer: cpu, gpu (any adapter, software ones included) or auto (a hardware GPU if
    /// there is one, else the CPU).
    #[arg(long, value_name = "NAME", default_value = "auto")]
    backend: String,
    /// Where each frame's BVH is built: cpu, gpu (on the GPU backend's device) or auto (on a
    /// hardware GPU's device, else the CPU).
    #[arg(long, value_name = "WHERE", default_value = "auto")]
    build: String,
    /// Particle file: .csv, .ply, .vtk/.vtp/.vtu, .bgeo[.gz], .pdb/.cif (see --format); a name
    /// with {} (out/fluid_{}.vtk) is a sequence: every file with a number there is a frame.
    #[arg(long, value_name = "FILE")]
    particles: Option<PathBuf>,
    /// After a sequence or animation, encode its PNG frames into this video with the system's
    /// ffmpeg (H.264 for .mp4/.mov/.mkv, VP9 for .webm) at --fps.
    #[arg(long, value_name = "FILE")]
    video: Option<PathBuf>,
    /// In a sequence, leave frames whose output exists alone (resumes an interrupted run).
    #[arg(long)]
    skip_existing: bool,
    /// In a sequence, what a missing or corrupt frame does: stop (the default) or skip it and go
    /// on; either way the exit code is 2 and the frames already written stay.
    #[arg(long, value_name = "POLICY")]
    on_error: Option<String>,
    /// Particle format when the extension does not say: csv, ply, vtk, bgeo or pdb.
    #[arg(long, value_name = "NAME", requires = "particles")]
    format: Option<String>,
    /// Radius for particle files that carry none.
    #[arg(long, value_name = "R", requires = "particles")]
    radius: Option<f32>,
    /// Attribute that holds the radii (default: radius, then pscale).
    #[arg(long, value_name = "NAME", requires = "particles")]
    radius_attr: Option<String>,
    /// Multiplier on every radius (default 1; 2 for PDB/mmCIF atoms).
    #[arg(long, value_name = "S", requires = "particles")]
    radius_scale: Option<f32>,
    /// SPH data (splashsurf's convention): the particle radius r; every support becomes
    /// 2 × --smoothing-length × r, the kernel defaults to cubic and the threshold is
    /// --surface-threshold times the field of a particle in the bulk at rest spacing 2r.
    #[arg(long, value_name = "R", conflicts_with_all = ["radius", "threshold"])]
    particle_radius: Option<f32>,
    /// With --particle-radius: the smoothing length in particle radii (default 2).
    #[arg(long, value_name = "S", requires = "particle_radius")]
    smoothing_length: Option<f32>,
    /// With --particle-radius: the surface's threshold in units of the rest field (default 0.6).
    #[arg(long, value_name = "T", requires = "particle_radius")]
    surface_threshold: Option<f32>,
    /// Color the balls by this attribute (vectors by their length) through --colormap.
    #[arg(long, value_name = "NAME", requires = "particles")]
    color_by: Option<String>,
    /// Colormap of --color-by: viridis (default), magma, inferno, plasma, cividis, turbo,
    /// coolwarm (blue to red), rdbu or gray.
    #[arg(long, value_name = "NAME", requires = "color_by")]
    colormap: Option<String>,
    /// Attribute values at the colormap's ends (default: the data's range).
    #[arg(long, value_name = "A,B", value_parser = parse_range, requires = "color_by", allow_negative_numbers = true)]
    range: Option<(f32, f32)>,
    /// Falloff kernel: povray, wyvill, wendland or cubic.
    #[arg(long, value_name = "NAME")]
    kernel: Option<String>,
    /// Iso-value of the surface (> 0).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    threshold: Option<f32>,
    /// Image width in pixels.
    #[arg(long, value_name = "PIXELS")]
    width: Option<u32>,
    /// Image height in pixels.
    #[arg(long, value_name = "PIXELS")]
    height: Option<u32>,
    /// Rays per pixel (stratified jitter).
    #[arg(long, value_name = "N")]
    spp: Option<u32>,
    /// Mirror/refraction bounces.
    #[arg(long, value_name = "N")]
    max_depth: Option<u32>,
    /// Camera position x,y,z.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_negative_numbers = true)]
    camera_pos: Option<Vec3>,
    /// Point the camera looks at, x,y,z.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_negative_numbers = true)]
    look_at: Option<Vec3>,
    /// Camera up direction x,y,z.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_negative_numbers = true)]
    up: Option<Vec3>,
    /// Vertical field of view in degrees.
    #[arg(long, value_name = "DEGREES")]
    fov: Option<f32>,
    /// A point light at x,y,z (repeatable; replaces the default lights).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_negative_numbers = true)]
    light: Vec<Vec3>,
    /// Height of the checkered ground plane (y up).
    #[arg(
        long,
        value_name = "HEIGHT",
        conflicts_with = "no_ground",
        allow_negative_numbers = true
    )]
    ground: Option<f32>,
    /// No ground plane.
    #[arg(long)]
    no_ground: bool,
    /// Constant background color r,g,b (linear, 0–1) instead of the sky gradient.
    #[arg(long, value_name = "R,G,B", value_parser = parse_color)]
    background: Option<Vec3>,
    /// Mirror reflectance of the metaballs (0–1).
    #[arg(long, value_name = "F")]
    mirror: Option<f32>,
    /// Fraction of light refracted through the metaballs (0–1); 0 disables refraction.
    #[arg(long, value_name = "F")]
    transparency: Option<f32>,
    /// Index of refraction used with --transparency.
    #[arg(long, value_name = "ETA")]
    ior: Option<f32>,
    /// Most balls per BVH leaf (1–16).
    #[arg(long, value_name = "N", default_value_t = BuildParams::fast().max_leaf_size)]
    leaf_size: usize,
    /// Most memory a frame's BVH build may need, in MiB (default: a quarter of RAM); a larger
    /// frame fails before building with a clear message instead of exhausting memory.
    #[arg(long, visible_alias = "max-memory", value_name = "MIB")]
    memory_budget: Option<u64>,
    /// Write an auxiliary buffer instead: mask (PNG), depth (PFM) or normal (PNG).
    #[arg(long, value_name = "BUFFER")]
    aov: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// No progress bar or informational lines (the summary line is still printed).
    #[arg(long, short)]
    quiet: bool,
    /// Count the tracer's work and add it to the summary line: leaf_visits and ray_ball_pairs
    /// (the (ray, ball) pairs where a ray crosses a support before its accepted hit). Counts the
    /// CPU tracer, so `auto` renders on the CPU; single frames only.
    #[arg(long)]
    stats: bool,
    /// Output file: .png, or .pfm for --aov depth; with --frames a pattern such as
    /// frames/f_{:04}.png.
    #[arg(short, long, value_name = "FILE", default_value = "")]
    output: String,
}

/// An error and the exit code it maps to: 2 for bad input, 1 for everything else.
struct Failure {
    code: u8,
    message: String,
}

fn bad_input(message: impl Into<String>) -> Failure {
    Failure {
        code: 2,
        message: message.into(),
    }
}

impl From<metaray::Error> for Failure {
    fn from(e: metaray::Error) -> Failure {
        let code = if e.is_bad_input() { 2 } else { 1 };
        let message = match &e {
            // A setting the flags gave is named by its flag.
            metaray::Error::Setting {
                name,
                origin: Origin::Given,
                value,
                reason,
            } => format!("{} {value}: {reason}", flag_of(name)),
            metaray::Error::InvalidParameter {
                name,
                value,
                reason,
            } if name == "output" => format!("-o {value}: {reason}"),
            metaray::Error::InvalidParameter {
                name,
                value,
                reason,
            } if name == "build" => format!("--build {value}: {reason}"),
            _ => e.to_string(),
        };
        Failure { code, message }
    }
}

/// The flag that sets a library setting.
fn flag_of(setting: &str) -> String {
    match setting {
        "lights" => "--light".into(),
        "on_error" => "--on-error".into(),
        other => format!("--{}", other.replace('_', "-")),
    }
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Failure {
        Failure {
            code: 1,
            message: format!("{e:#}"),
        }
    }
}

fn parse_components<const N: usize>(text: &str) -> Result<[f32; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut out = [0.0; N];
    for (slot, part) in out.iter_mut().zip(&parts) {
        let v: f32 = part
            .parse()
            .map_err(|_| format!("'{part}' is not a number"))?;
        if !v.is_finite() {
            return Err(format!("'{part}' is not finite"));
        }
        *slot = v;
    }
    Ok(out)
}

fn parse_vec3(text: &str) -> Result<Vec3, String> {
    parse_components::<3>(text).map(Vec3::from_array)
}

fn parse_range(text: &str) -> Result<(f32, f32), String> {
    let [a, b] = parse_components::<2>(text)?;
    if a >= b {
        return Err(format!("{a} is not below {b}"));
    }
    Ok((a, b))
}

fn parse_color(text: &str) -> Result<Vec3, String> {
    let c = parse_vec3(text)?;
    if c.min_element() < 0.0 {
        return Err("color components must be ≥ 0".into());
    }
    Ok(c)
}

/// Runs the command line `args` (the program name first) and returns the exit code: 0, 1 for
/// failures, 2 for bad input.
pub fn run<I, T>(args: I) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return 0;
            }
            // One line: clap's message (which names the flag) without its usage and tips.
            let rendered = e.render().to_string();
            let message: Vec<&str> = rendered
                .lines()
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("tip:"))
                .collect();
            eprintln!("{}", message.join(" "));
            return 2;
        }
    };
    let result = match cli.command {
        Command::Render(args) => render(*args),
        Command::Bench(args) => bench::run(args),
        Command::BenchGpu(args) => gpu_bench::run(args),
        Command::View(args) => view(*args),
    };
    match result {
        Ok(()) => 0,
        Err(failure) => {
            eprintln!("error: {}", failure.message.lines().next().unwrap_or(""));
            failure.code
        }
    }
}

fn set_threads(threads: Option<usize>) -> Result<(), Failure> {
    if let Some(n) = threads {
        if let Some(problem) = metaray::threads_problem(n) {
            return Err(bad_input(format!("--threads {n}: {problem}")));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("starting the thread pool")?;
    }
    Ok(())
}

impl RenderArgs {
    /// `--build`.
    fn build_choice(&self) -> Result<metaray_gpu::BuildChoice, Failure> {
        metaray_gpu::BuildChoice::from_name(&self.build).ok_or_else(|| {
            bad_input(format!(
                "--build {}: unknown place to build (expected {})",
                self.build,
                metaray::one_of(&metaray_gpu::BuildChoice::NAMES)
            ))
        })
    }

    /// What the flags set over the scene file.
    fn overrides(&self) -> Overrides {
        Overrides {
            demo: self.demo.clone(),
            time: self.time,
            particles: self.particles.clone(),
            balls: None,
            format: self.format.clone(),
            radius: self.radius,
            radius_attr: self.radius_attr.clone(),
            radius_scale: self.radius_scale,
            particle_radius: self.particle_radius,
            smoothing_length: self.smoothing_length,
            surface_threshold: self.surface_threshold,
            color_by: self.color_by.clone(),
            colormap: self.colormap.clone(),
            range: self.range,
            kernel: self.kernel.clone(),
            threshold: self.threshold,
            width: self.width,
            height: self.height,
            spp: self.spp,
            max_depth: self.max_depth,
            aov: self.aov.clone(),
            camera_pos: self.camera_pos,
            look_at: self.look_at,
            up: self.up,
            fov: self.fov,
            lights: self.light.clone(),
            ground: self.ground,
            no_ground: self.no_ground,
            background: self.background,
            mirror: self.mirror,
            transparency: self.transparency,
            ior: self.ior,
            frames: self.frames.clone(),
            fps: self.fps,
            leaf_size: Some(self.leaf_size),
            memory_budget_mib: self.memory_budget,
            on_error: self.on_error.clone(),
        }
    }
}

/// `metaray render`: resolves the job from the scene file and flags, checks the outputs, and runs
/// the job's frame loop on the chosen backend into the file sink.
fn render(args: RenderArgs) -> Result<(), Failure> {
    let file = args.scene.as_deref().map(SceneFile::read).transpose()?;
    let output = match (&args.output, file.as_ref().and_then(|f| f.output.path.clone())) {
        (given, _) if !given.is_empty() => given.clone(),
        (_, Some(from_file)) => from_file,
        _ => {
            return Err(bad_input(
                "the following required arguments were not provided: --output <FILE> (or [output] path in the scene file)",
            ))
        }
    };
    set_threads(args.threads)?;
    let mut choice = BackendChoice::from_name(&args.backend).ok_or_else(|| {
        bad_input(format!(
            "--backend {}: unknown backend (expected {})",
            args.backend,
            metaray::one_of(&BackendChoice::NAMES)
        ))
    })?;
    if args.stats {
        if choice == BackendChoice::Gpu {
            return Err(bad_input(
                "--stats counts the CPU tracer's work: use --backend cpu or auto",
            ));
        }
        choice = BackendChoice::Cpu;
    }
    let pattern = OutputPattern::parse(&output)?;
    output::check_video(&args, &pattern)?;
    let mut job = RenderJob::resolve(file.as_ref(), &args.overrides())?;
    let many = job.is_series();
    if args.video.is_some() && !many {
        return Err(bad_input("--video needs --frames or a particle sequence"));
    }
    if args.stats && many {
        return Err(bad_input(
            "--stats counts one frame: leave out --frames and sequence patterns",
        ));
    }
    if !many && pattern.is_numbered() {
        return Err(bad_input(format!(
            "-o {output}: a frame-number pattern needs --frames"
        )));
    }
    if job.frames.len() > 1 && !pattern.is_numbered() {
        return Err(bad_input(format!(
            "-o {output}: {} frames need a {{}} or {{:04}} in the output name for the frame number",
            job.frames.len()
        )));
    }
    let first = pattern.path(job.frames[0].number);
    if many {
        // A sequence's folder is created (as renderers do for their frame folders); its parent
        // must exist.
        output::create_output_folder(&output, &first)?;
    }
    let flag = match (&args.output, &args.scene) {
        (given, Some(scene)) if given.is_empty() => format!("{}: [output] path =", scene.display()),
        _ => "-o".to_string(),
    };
    output::check_output(&first, job.settings.aov, &flag)?;
    job.exr_layers = output::is_exr(&first);
    job.pipeline = !args.no_pipeline;

    let show_progress = !args.quiet && std::io::stderr().is_terminal();
    let bar = if many {
        progress_bar(job.frames.len() as u64, "frames", show_progress)
    } else {
        progress_bar(job.settings.height as u64, "rows", show_progress)
    };
    let (notice_bar, quiet) = (bar.clone(), args.quiet);
    let (backend, why_cpu) = metaray_gpu::open_backend_building(
        choice,
        args.build_choice()?,
        Box::new(move |e: &metaray::Error| {
            if !quiet {
                notice_bar.suspend(|| eprintln!("backend auto: {e}; rendering on the CPU instead"));
            }
        }),
    )?;
    let announce = (!args.quiet).then(|| {
        let why = why_cpu.map_or(String::new(), |e| {
            format!("backend auto: {e}; using the CPU\n")
        });
        format!("{why}backend: {}", backend.name())
    });
    let mut sink = FileSink::start(
        pattern.clone(),
        bar.clone(),
        args.skip_existing,
        many,
        announce,
    );
    if args.stats {
        metaray::trace::start_counting();
    }
    let result = backend.render_frames(&job, &mut sink);
    let counts = args.stats.then(metaray::trace::stop_counting);
    // Frames already handed over are written even when a later one failed.
    let written = sink.finish();
    bar.finish_and_clear();
    let report = match result {
        Ok(report) => report,
        Err(e) => {
            // When the writer failed (disk full), its error is the cause; the loop only saw the
            // writer gone.
            let written = written?;
            let kept = written.len();
            if many && kept > 0 && e.is_bad_input() {
                eprintln!(
                    "stopped after {kept} frames (kept); --on-error skip goes on past a bad frame"
                );
            }
            return Err(e.into());
        }
    };
    let written = written?;
    if !many {
        let stats = report.last_bvh.clone().unwrap_or_default();
        let counted = counts.map_or(String::new(), |c| {
            format!(
                " leaf_visits={} ray_ball_pairs={}",
                c.leaf_visits, c.ray_ball_pairs
            )
        });
        eprintln!(
            "summary: balls={} nodes={} depth={} build={} build_ms={:.2} trace_ms={:.2} rays={} mrays_per_s={:.3}{counted}",
            stats.balls,
            stats.nodes,
            stats.depth,
            if stats.on_device { "gpu" } else { "cpu" },
            stats.total_ms(),
            report.last_trace_ms,
            report.rays,
            report.rays as f64 / (report.last_trace_ms * 1e3).max(1e-9)
        );
        return Ok(());
    }
    if !args.quiet {
        eprintln!("{}", report.summary());
    }
    let n = report.rendered.len().max(1) as f64;
    let st = &report.stages;
    eprintln!(
        "summary: frames={} existing={} skipped={} seconds={:.2} fps={:.3} animate_ms={:.3} build_ms={:.3} \
         upload_ms={:.3} trace_ms={:.3} readback_ms={:.3} output_ms={:.3} rays={} mrays_per_s={:.3} pipelined={} \
         build={}",
        written.len(),
        report.existing.len(),
        report.skipped.len(),
        report.wall_ms / 1e3,
        report.fps(),
        st.animate_ms / n,
        st.build_ms / n,
        st.upload_ms / n,
        st.trace_ms / n,
        st.readback_ms / n,
        st.output_ms / n,
        report.rays,
        report.mrays_per_s(),
        report.pipelined,
        match &report.last_bvh {
            Some(b) if b.on_device && report.device_resident => "gpu-resident",
            Some(b) if b.on_device => "gpu",
            _ => "cpu",
        }
    );
    if !report.skipped.is_empty() {
        let numbers: Vec<String> = report.skipped.iter().map(|(n, _)| n.to_string()).collect();
        return Err(bad_input(format!(
            "{} of {} frames skipped (frames {}); the others are written",
            numbers.len(),
            job.frames.len(),
            numbers.join(", ")
        )));
    }
    let mut on_disk: Vec<u32> = written
        .into_iter()
        .chain(report.existing.iter().copied())
        .collect();
    on_disk.sort_unstable();
    on_disk.dedup();
    let files: Vec<PathBuf> = on_disk.iter().map(|&n| pattern.path(n)).collect();
    output::encode_video(&args, job.fps, &files)
}

/// `metaray view`: the same job as `metaray render` would resolve, shown in a window.
fn view(args: ViewArgs) -> Result<(), Failure> {
    let render = &args.render;
    let unused = [
        (!render.output.is_empty(), "-o"),
        (render.video.is_some(), "--video"),
        (render.skip_existing, "--skip-existing"),
        (render.stats, "--stats"),
    ];
    if let Some((_, flag)) = unused.iter().find(|(given, _)| *given) {
        return Err(bad_input(format!(
            "{flag}: metaray view writes no frames (--screenshot saves the picture)"
        )));
    }
    let frames = match &render.frames {
        None => 1,
        Some(text) => match text.parse::<u32>() {
            Ok(n) if n >= 1 && args.screenshot.is_some() => n,
            Ok(_) | Err(_) => {
                return Err(bad_input(format!(
                    "--frames {text}: metaray view takes a number of frames ≥ 1 to render before --screenshot saves the last"
                )))
            }
        },
    };
    let script = match &args.script {
        Some(path) => metaray_view::script::read(path).map_err(bad_input)?,
        None => Vec::new(),
    };
    for path in args.screenshot.iter().chain(&args.screenshot_window) {
        output::check_output(path, None, "--screenshot")?;
    }
    let file = render.scene.as_deref().map(SceneFile::read).transpose()?;
    set_threads(render.threads)?;
    let choice = BackendChoice::from_name(&render.backend).ok_or_else(|| {
        bad_input(format!(
            "--backend {}: unknown backend (expected {})",
            render.backend,
            metaray::one_of(&BackendChoice::NAMES)
        ))
    })?;
    let mut overrides = render.overrides();
    overrides.frames = None;
    let job = RenderJob::resolve(file.as_ref(), &overrides)?;
    let template = job.first_template()?;
    let quiet = render.quiet;
    let (backend, why_cpu) = metaray_gpu::open_backend_building(
        choice,
        render.build_choice()?,
        Box::new(move |e: &metaray::Error| {
            if !quiet {
                eprintln!("backend auto: {e}; rendering on the CPU instead");
            }
        }),
    )?;
    let cpu = choice == BackendChoice::Cpu || why_cpu.is_some();
    if !quiet {
        let why = why_cpu.map_or(String::new(), |e| {
            format!("backend auto: {e}; using the CPU\n")
        });
        eprintln!("{why}backend: {}", backend.name());
    }
    let summary = metaray_view::run(metaray_view::ViewOptions {
        job,
        template,
        backend: std::sync::Arc::from(backend),
        cpu,
        screenshot: args.screenshot.clone(),
        frames,
        window_shot: args.screenshot_window.clone(),
        script,
        quiet,
    })
    .map_err(|e| match e {
        metaray_view::ViewError::NoDisplay(reason) => bad_input(reason),
        metaray_view::ViewError::Failed(reason) => Failure {
            code: 1,
            message: reason,
        },
    })?;
    eprintln!("{}", summary.line());
    Ok(())
}

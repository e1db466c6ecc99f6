//! `metaray`: a thin command-line layer over the metaray library.

mod backend;
mod bench;
mod gpu_bench;

use anyhow::Context as _;
use backend::{is_device_failure, BackendChoice, ChosenBackend};
use clap::{Args, Parser, Subcommand};
use glam::Vec3;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use metaray::animation::{AnimationJob, AnimationReport};
use metaray::bvh::BuildParams;
use metaray::kernel::Kernel;
use metaray::render::{Aov, CpuBackend, Frame, RenderSettings};
use metaray::scene::{support_bounds, Background, Demo, Ground, PointLight, Scene};
use metaray::sequence::{FrameRange, InputSequence, OutputPattern};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "metaray",
    version,
    about = "Ray traces large, changing sets of metaballs directly (Gourmel et al. 2009)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render one frame of a demo or a particle file to PNG (or an AOV to PNG/PFM).
    Render(Box<RenderArgs>),
    /// Measure BVH builds and tracing, and compare with POV-Ray; prints a table.
    Bench(bench::BenchArgs),
    /// Animate the paper's demos on the GPU for a fixed number of frames; prints a table.
    BenchGpu(gpu_bench::GpuBenchArgs),
}

#[derive(Args)]
struct RenderArgs {
    /// A scene file (TOML, see docs/scene-format.md); flags override what it says.
    #[arg(value_name = "SCENE.toml")]
    scene: Option<PathBuf>,
    /// The scene file, once read.
    #[arg(skip)]
    scene_file: Option<metaray::scene_file::SceneFile>,
    /// Built-in scene: paper-1k (the default), paper-3k or paper-200k.
    #[arg(long, value_name = "NAME", conflicts_with = "particles")]
    demo: Option<String>,
    /// Animation time of the demo in seconds (frame t is reproducible).
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 0.0,
        allow_negative_numbers = true,
        conflicts_with = "frames"
    )]
    time: f32,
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
    #[arg(long, value_name = "POLICY", default_value = "stop")]
    on_error: String,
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
    /// Color the balls by this attribute (vectors by their length) through --colormap.
    #[arg(long, value_name = "NAME", requires = "particles")]
    color_by: Option<String>,
    /// Colormap of --color-by: viridis (default), magma, coolwarm or gray.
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
    /// Most own balls per BVH leaf (1–16).
    #[arg(long, value_name = "N", default_value_t = BuildParams::fast().max_leaf_size)]
    leaf_size: usize,
    /// Most memory for the BVH's duplicated leaf lists, in MiB (default: a quarter of RAM); a
    /// denser scene fails with a clear message instead of exhausting memory.
    #[arg(long, value_name = "MIB")]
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
        Failure {
            code,
            message: e.to_string(),
        }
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

fn main() -> ExitCode {
    // Mesa's Vulkan device-select layer probes for a Wayland display and prints an error line
    // where there is none (servers, CI); it only reorders adapters, which metaray ranks itself.
    // Set before any thread starts.
    if std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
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
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Render(args) => render(*args),
        Command::Bench(args) => bench::run(args),
        Command::BenchGpu(args) => gpu_bench::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("error: {}", failure.message.lines().next().unwrap_or(""));
            ExitCode::from(failure.code)
        }
    }
}

fn set_threads(threads: Option<usize>) -> Result<(), Failure> {
    if let Some(n) = threads {
        if n == 0 {
            return Err(bad_input("--threads 0: must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("starting the thread pool")?;
    }
    Ok(())
}

/// Checks that `value` lies in `[lo, hi]`, naming the flag otherwise.
fn check_range(flag: &str, value: f32, lo: f32, hi: f32) -> Result<f32, Failure> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(bad_input(format!(
            "--{flag} {value}: must be between {lo} and {hi}"
        )))
    }
}

/// Looks up an optional named value of flag `--flag`, refusing unknown names with the list of
/// known ones.
fn parse_named<T>(
    flag: &str,
    name: &Option<String>,
    lookup: impl Fn(&str) -> Option<T>,
    known: &[&str],
) -> Result<Option<T>, Failure> {
    name.as_deref()
        .map(|n| {
            lookup(n).ok_or_else(|| {
                bad_input(format!(
                    "--{flag} {n}: unknown {flag} (expected {})",
                    metaray::one_of(known)
                ))
            })
        })
        .transpose()
}

/// Reads a particle file and turns it into balls by the radius and color flags.
fn read_particle_file(
    args: &RenderArgs,
    path: &Path,
) -> Result<Vec<metaray::model::Ball>, Failure> {
    use metaray::particles::{colormap::Colormap, BallOptions, Format};
    let format = parse_named("format", &args.format, Format::from_name, &Format::NAMES)?;
    let colormap = parse_named(
        "colormap",
        &args.colormap,
        Colormap::from_name,
        &Colormap::NAMES,
    )?;
    let positive = |flag: &str, v: Option<f32>| -> Result<Option<f32>, Failure> {
        match v {
            Some(x) if !(x.is_finite() && x > 0.0) => Err(bad_input(format!(
                "--{flag} {x}: must be a finite number > 0"
            ))),
            other => Ok(other),
        }
    };
    let options = BallOptions {
        radius_attr: args.radius_attr.clone(),
        radius: positive("radius", args.radius)?,
        radius_scale: positive("radius-scale", args.radius_scale)?,
        color_by: args.color_by.clone(),
        colormap: colormap.unwrap_or(Colormap::Viridis),
        range: args.range,
    };
    let particles = metaray::particles::read_particles(path, format)?;
    Ok(metaray::particles::to_balls(path, &particles, &options)?)
}

/// Builds the scene and render settings from the flags: the demo's or file's defaults, then the
/// flags on top.
fn scene_from_args(
    args: &RenderArgs,
    particles: Option<&Path>,
) -> Result<(Scene, RenderSettings), Failure> {
    let aov = parse_named("aov", &args.aov, Aov::from_name, &Aov::NAMES)?;
    let kernel = parse_named("kernel", &args.kernel, Kernel::from_name, &Kernel::NAMES)?;
    let (mut scene, defaults) = match particles {
        Some(path) => {
            let balls = read_particle_file(args, path)?;
            let settings = RenderSettings::new(640, 480);
            (
                Scene::around(balls, Kernel::Povray, 0.5, 640.0 / 480.0),
                settings,
            )
        }
        None => {
            let name = args.demo.as_deref().unwrap_or("paper-1k");
            let demo = Demo::from_name(name).ok_or_else(|| {
                bad_input(format!(
                    "--demo {name}: unknown demo (expected {})",
                    metaray::one_of(&Demo::NAMES)
                ))
            })?;
            if !args.time.is_finite() {
                return Err(bad_input(format!("--time {}: must be finite", args.time)));
            }
            let settings = demo.render_settings();
            let aspect = args.width.unwrap_or(settings.width) as f32
                / args.height.unwrap_or(settings.height).max(1) as f32;
            (demo.scene(args.time, aspect), settings)
        }
    };
    let settings = RenderSettings {
        width: args.width.unwrap_or(defaults.width),
        height: args.height.unwrap_or(defaults.height),
        spp: args.spp.unwrap_or(defaults.spp),
        max_depth: args.max_depth.unwrap_or(defaults.max_depth),
        aov,
    };
    settings.validate()?;
    if particles.is_some() {
        // Re-frame for the requested aspect ratio.
        let bounds = metaray::scene::framing_bounds(&scene.balls);
        if !bounds.is_empty() {
            scene.camera = metaray::camera::Camera::framing(
                &bounds,
                settings.width as f32 / settings.height as f32,
            );
        }
    }
    if let Some(kernel) = kernel {
        scene.kernel = kernel;
    }
    if let Some(t) = args.threshold {
        if !(t.is_finite() && t > 0.0) {
            return Err(bad_input(format!(
                "--threshold {t}: must be a finite number > 0"
            )));
        }
        scene.threshold = t;
    }
    if let Some(p) = args.camera_pos {
        scene.camera.position = p;
    }
    if let Some(p) = args.look_at {
        scene.camera.look_at = p;
    }
    if let Some(u) = args.up {
        scene.camera.up = u;
    }
    if let Some(fov) = args.fov {
        scene.camera.fov_y_degrees = fov;
    }
    if !args.light.is_empty() {
        let intensity = Vec3::splat(1.0 / (args.light.len() as f32).sqrt());
        scene.lights = args
            .light
            .iter()
            .map(|&position| PointLight {
                position,
                intensity,
            })
            .collect();
    }
    if args.no_ground {
        scene.ground = None;
    } else if let Some(height) = args.ground {
        // The height moves; the checks keep the scene's size (a demo's is time-independent, so
        // an animation's frames match single frames at their times).
        scene.ground = Some(match scene.ground {
            Some(ground) => Ground { height, ..ground },
            None => Ground::at(height, support_bounds(&scene.balls).diagonal().max(1.0)),
        });
    }
    if let Some(c) = args.background {
        scene.background = Background::Constant(c);
    }
    if let Some(m) = args.mirror {
        scene.material.mirror = check_range("mirror", m, 0.0, 1.0)?;
    }
    if let Some(t) = args.transparency {
        scene.material.transparency = check_range("transparency", t, 0.0, 1.0)?;
    }
    if let Some(ior) = args.ior {
        scene.material.ior = check_range("ior", ior, 1.0, 4.0)?;
    }
    args.apply_scene_file_extras(&mut scene)?;
    scene.validate()?;
    Ok((scene, settings))
}

/// Refuses an output path whose folder is missing or whose extension does not fit the buffer,
/// before any time is spent rendering.
fn check_output(path: &Path, aov: Option<Aov>) -> Result<(), Failure> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let wanted = if aov == Some(Aov::Depth) {
        "pfm"
    } else {
        "png"
    };
    let exr_allowed = aov.is_none() && extension.as_deref() == Some("exr");
    if extension.as_deref() != Some(wanted) && !exr_allowed {
        return Err(bad_input(format!(
            "-o {}: this buffer is written as .{wanted}{}",
            path.display(),
            if aov.is_none() { " or .exr" } else { "" }
        )));
    }
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Err(bad_input(format!(
            "-o {}: folder {} does not exist",
            path.display(),
            parent.display()
        )));
    }
    Ok(())
}

fn is_exr(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

/// Writes a rendered frame: PNG/PFM as its buffer says, or OpenEXR with the depth and normal
/// layers, which take one more first-hit pass each.
fn write_output(
    choice: BackendChoice,
    chosen: &ChosenBackend,
    scene: &Scene,
    bvh: &metaray::bvh::Bvh,
    settings: &RenderSettings,
    output: &Path,
    frame: &Frame,
) -> Result<(), Failure> {
    if !is_exr(output) {
        return Ok(metaray::image::write_frame(output, frame)?);
    }
    let layered = metaray::render::with_exr_layers(frame.clone(), settings, |settings| {
        backend::render_frame(choice, chosen, scene, bvh, settings, &|_| {}, &|_| {})
    })?;
    Ok(metaray::image::write_frame(output, &layered)?)
}

fn build_params(args: &RenderArgs) -> BuildParams {
    let mut params = BuildParams {
        max_leaf_size: args.leaf_size,
        ..BuildParams::fast()
    };
    if let Some(mib) = args.memory_budget {
        params.memory_budget_bytes = mib.saturating_mul(1 << 20);
    }
    params
}

fn progress_bar(len: u64, unit: &str, visible: bool) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if visible {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {unit}, {{eta}} left"
        ))
        .expect("static template")
        .progress_chars("=> "),
    );
    bar
}

impl RenderArgs {
    /// Frames per second of the animation clock (default 24).
    fn fps(&self) -> f32 {
        self.fps.unwrap_or(24.0)
    }

    /// Reads the scene file and fills every setting that no flag gave.
    fn apply_scene_file(&mut self) -> Result<(), Failure> {
        let Some(path) = &self.scene else {
            return Ok(());
        };
        let file = metaray::scene_file::SceneFile::read(path)?;
        let p = &file.particles;
        if self.particles.is_none() && self.demo.is_none() {
            self.particles = p.file.clone();
            self.demo = p.demo.clone();
        }
        self.format = self.format.take().or(p.format.clone());
        self.radius = self.radius.or(p.radius);
        self.radius_attr = self.radius_attr.take().or(p.radius_attr.clone());
        self.radius_scale = self.radius_scale.or(p.radius_scale);
        self.kernel = self.kernel.take().or(file.surface.kernel.clone());
        self.threshold = self.threshold.or(file.surface.threshold);
        let m = &file.material;
        self.color_by = self.color_by.take().or(m.color_by.clone());
        self.colormap = self.colormap.take().or(m.colormap.clone());
        self.range = self.range.or(m.range.map(|[a, b]| (a, b)));
        self.mirror = self.mirror.or(m.mirror);
        self.transparency = self.transparency.or(m.transparency);
        self.ior = self.ior.or(m.ior);
        let i = &file.image;
        self.width = self.width.or(i.width);
        self.height = self.height.or(i.height);
        self.spp = self.spp.or(i.samples);
        self.max_depth = self.max_depth.or(i.max_depth);
        if let Some(c) = &file.camera {
            self.camera_pos = self.camera_pos.or(c.position.map(Vec3::from_array));
            self.look_at = self.look_at.or(c.look_at.map(Vec3::from_array));
            self.up = self.up.or(c.up.map(Vec3::from_array));
            self.fov = self.fov.or(c.fov);
        }
        if self.light.is_empty() {
            self.light = file
                .lights
                .iter()
                .map(|l| Vec3::from_array(l.position))
                .collect();
        }
        if self.output.is_empty() {
            self.output = file.output.path.clone().unwrap_or_default();
        }
        self.frames = self.frames.take().or(file.output.frames.clone());
        self.fps = self.fps.or(file.output.fps);
        if self.background.is_none() {
            self.background = file.environment.background.map(Vec3::from_array);
        }
        self.scene_file = Some(file);
        Ok(())
    }

    /// What only a scene file sets (material details, light intensities, ground and sky
    /// settings), applied after the flags.
    fn apply_scene_file_extras(&self, scene: &mut Scene) -> Result<(), Failure> {
        let Some(file) = &self.scene_file else {
            return Ok(());
        };
        let m = &file.material;
        let material = &mut scene.material;
        if let Some(v) = m.specular {
            material.specular = check_range("specular", v, 0.0, 10.0)?;
        }
        if let Some(v) = m.shininess {
            material.shininess = check_range("shininess", v, 0.0, 10_000.0)?;
        }
        if let Some(v) = m.ambient {
            material.ambient = check_range("ambient", v, 0.0, 1.0)?;
        }
        if let Some(c) = self.ball_color() {
            for b in &mut scene.balls {
                b.color = c;
            }
        }
        if self.light.len() == file.lights.len() {
            for (light, section) in scene.lights.iter_mut().zip(&file.lights) {
                if let Some(i) = section.intensity {
                    light.intensity = Vec3::from_array(i);
                }
            }
        }
        if !self.no_ground && self.ground.is_none() {
            use metaray::scene_file::GroundSection;
            match &file.ground {
                Some(GroundSection::Enabled(false)) => scene.ground = None,
                Some(GroundSection::Plane(plane)) => {
                    let size = support_bounds(&scene.balls).diagonal().max(1.0);
                    let mut ground = scene.ground.unwrap_or(Ground::at(0.0, size));
                    if let Some(h) = plane.height {
                        ground = Ground {
                            height: h,
                            ..ground
                        };
                    }
                    if let Some(c) = plane.check_size {
                        ground.check_size = check_range("check_size", c, 1e-6, 1e9)?;
                    }
                    if let Some([a, b]) = plane.colors {
                        ground.colors = [Vec3::from_array(a), Vec3::from_array(b)];
                    }
                    if let Some(m) = plane.mirror {
                        ground.mirror = check_range("ground mirror", m, 0.0, 1.0)?;
                    }
                    scene.ground = Some(ground);
                }
                _ => {}
            }
        }
        let e = &file.environment;
        if e.background.is_none() && self.background.is_none() {
            if let Background::Sky { horizon, zenith } = scene.background {
                scene.background = Background::Sky {
                    horizon: e.horizon.map_or(horizon, Vec3::from_array),
                    zenith: e.zenith.map_or(zenith, Vec3::from_array),
                };
            }
        }
        Ok(())
    }

    /// The color a scene file's `[material] color` gives every ball (unless `--color-by`).
    fn ball_color(&self) -> Option<[f32; 3]> {
        self.scene_file
            .as_ref()
            .and_then(|f| f.material.color)
            .filter(|_| self.color_by.is_none())
    }

    /// The camera of frame `frame` when the scene file keyframes it.
    fn keyframed_camera(
        &self,
        frame: f32,
        current: metaray::camera::Camera,
    ) -> metaray::camera::Camera {
        match &self.scene_file {
            Some(file)
                if file
                    .camera
                    .as_ref()
                    .is_some_and(|c| !c.keyframes.is_empty()) =>
            {
                file.camera_at(frame, current)
            }
            _ => current,
        }
    }
}

fn render(mut args: RenderArgs) -> Result<(), Failure> {
    args.apply_scene_file()?;
    if args.output.is_empty() {
        return Err(bad_input(
            "the following required arguments were not provided: --output <FILE> (or [output] path in the scene file)",
        ));
    }
    set_threads(args.threads)?;
    let mut choice = BackendChoice::parse(&args.backend)?;
    if args.stats {
        choice = match choice {
            BackendChoice::Gpu => {
                return Err(bad_input(
                    "--stats counts the CPU tracer's work: use --backend cpu or auto",
                ))
            }
            _ => BackendChoice::Cpu,
        };
    }
    let pattern = OutputPattern::parse(&args.output)?;
    check_video(&args, &pattern)?;
    let sequence = args.particles.as_deref().and_then(InputSequence::from_path);
    if args.video.is_some() && args.frames.is_none() && sequence.is_none() {
        return Err(bad_input("--video needs --frames or a particle sequence"));
    }
    if args.stats && (sequence.is_some() || args.frames.is_some()) {
        return Err(bad_input(
            "--stats counts one frame: leave out --frames and sequence patterns",
        ));
    }
    if let Some(sequence) = sequence {
        return render_sequence(&args, choice, &pattern, &sequence);
    }
    let (mut scene, settings) = scene_from_args(&args, args.particles.as_deref())?;
    if let Some(frames) = &args.frames {
        let range = FrameRange::parse(frames)?;
        return render_animation(&args, choice, &pattern, range, scene, settings);
    }
    // A keyframed camera at this time's frame, as an animation's frame at the same time.
    scene.camera = args.keyframed_camera(args.time * args.fps(), scene.camera);
    if pattern.is_numbered() {
        return Err(bad_input(format!(
            "-o {}: a frame-number pattern needs --frames",
            args.output
        )));
    }
    let output = pattern.path(0);
    check_output(&output, settings.aov)?;
    let bvh = scene.build_bvh(&build_params(&args))?;
    let chosen = backend::open(choice, args.quiet)?;
    let show_progress = !args.quiet && std::io::stderr().is_terminal();
    let bar = progress_bar(settings.height as u64, "rows", show_progress);
    let progress = |rows: u32| bar.set_position(rows as u64);
    if args.stats {
        metaray::trace::start_counting();
    }
    let frame = backend::render_frame(choice, &chosen, &scene, &bvh, &settings, &progress, &|e| {
        eprintln!("backend auto: {e}; rendering on the CPU instead")
    })?;
    let counts = args.stats.then(metaray::trace::stop_counting);
    bar.finish_and_clear();
    write_output(choice, &chosen, &scene, &bvh, &settings, &output, &frame)?;
    let stats = &bvh.stats;
    let counted = counts.map_or(String::new(), |c| {
        format!(
            " leaf_visits={} ray_ball_pairs={}",
            c.leaf_visits, c.ray_ball_pairs
        )
    });
    eprintln!(
        "summary: balls={} nodes={} dup_factor={:.3} build_ms={:.2} trace_ms={:.2} rays={} mrays_per_s={:.3}{counted}",
        stats.balls,
        stats.nodes,
        stats.duplication_factor,
        stats.total_ms(),
        frame.trace_ms,
        frame.rays,
        frame.rays as f64 / (frame.trace_ms * 1e3).max(1e-9)
    );
    Ok(())
}

/// Frames go to a writer thread through a short queue, so that encoding and writing overlap
/// the next frame's work; each file is written to a temporary name and renamed.
struct FrameWriter {
    sender: Option<std::sync::mpsc::SyncSender<(PathBuf, Frame)>>,
    thread: Option<std::thread::JoinHandle<Result<u32, metaray::Error>>>,
}

impl FrameWriter {
    fn start(bar: ProgressBar) -> FrameWriter {
        let (sender, receiver) = std::sync::mpsc::sync_channel::<(PathBuf, Frame)>(2);
        let thread = std::thread::spawn(move || {
            let mut written = 0;
            for (path, frame) in receiver {
                metaray::image::write_frame(&path, &frame)?;
                written += 1;
                bar.inc(1);
            }
            Ok(written)
        });
        FrameWriter {
            sender: Some(sender),
            thread: Some(thread),
        }
    }

    fn send(&self, path: PathBuf, frame: Frame) -> metaray::Result<()> {
        let sender = self.sender.as_ref().expect("sender lives until finish");
        sender
            .send((path.clone(), frame))
            .map_err(|_| metaray::Error::Image {
                path,
                reason: "the frame writer stopped after an earlier error".into(),
            })
    }

    /// Waits for the queue to drain; the first write error, if any.
    fn finish(mut self) -> Result<u32, Failure> {
        drop(self.sender.take());
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(result)) => Ok(result?),
            Some(Err(_)) => Err(Failure {
                code: 1,
                message: "the frame writer panicked".into(),
            }),
            None => Ok(0),
        }
    }
}

/// Refuses `--video` before any rendering when ffmpeg is missing or the outputs are not PNG.
fn check_video(args: &RenderArgs, pattern: &OutputPattern) -> Result<(), Failure> {
    let Some(video) = &args.video else {
        return Ok(());
    };
    if !pattern.is_numbered()
        || !pattern
            .path(0)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        return Err(bad_input(format!(
            "--video {}: needs numbered PNG frames (-o 'frames/f_{{:04}}.png')",
            video.display()
        )));
    }
    let found = std::process::Command::new("ffmpeg")
        .arg("-version")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        return Err(bad_input(format!(
            "--video {}: ffmpeg is not installed (on Debian: apt-get install ffmpeg); the frames alone can be rendered without --video",
            video.display()
        )));
    }
    Ok(())
}

/// Encodes the written frames, in order, into `--video` through ffmpeg's concat demuxer (which
/// takes any numbering, gaps and steps included); the video is written to a temporary name and
/// renamed.
fn encode_video(args: &RenderArgs, frames: &[PathBuf]) -> Result<(), Failure> {
    let Some(video) = &args.video else {
        return Ok(());
    };
    let list_path = video.with_extension("frames.txt");
    let duration = 1.0 / args.fps() as f64;
    let mut list = String::from("ffconcat version 1.0\n");
    for f in frames {
        let absolute = std::fs::canonicalize(f).context("finding a frame for the video")?;
        list += &format!(
            "file '{}'\nduration {duration}\n",
            absolute.display().to_string().replace('\'', "'\\''")
        );
    }
    std::fs::write(&list_path, list).context("writing the frame list for ffmpeg")?;
    let result = metaray::image::write_atomically(video, |temp| {
        let extension = video
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("mp4")
            .to_ascii_lowercase();
        let codec: &[&str] = if extension == "webm" {
            &["-c:v", "libvpx-vp9", "-b:v", "0", "-crf", "32"]
        } else {
            &["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"]
        };
        let output = std::process::Command::new("ffmpeg")
            .args([
                "-y",
                "-loglevel",
                "error",
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
            ])
            .arg(&list_path)
            .args(["-r", &args.fps().to_string()])
            .args(codec)
            .args(["-f", if extension == "webm" { "webm" } else { "mp4" }])
            .arg(temp)
            .output()
            .map_err(|e| metaray::Error::Io {
                path: video.clone(),
                source: e,
            })?;
        if output.status.success() {
            Ok(())
        } else {
            Err(metaray::Error::Image {
                path: video.clone(),
                reason: format!(
                    "ffmpeg failed: {}",
                    String::from_utf8_lossy(&output.stderr)
                        .lines()
                        .next()
                        .unwrap_or("no message")
                ),
            })
        }
    });
    let _ = std::fs::remove_file(&list_path);
    result?;
    if !args.quiet {
        eprintln!(
            "video: {} ({} frames at {} fps)",
            video.display(),
            frames.len(),
            args.fps()
        );
    }
    Ok(())
}

/// Creates the folder of a sequence's outputs when only its last component is missing.
fn create_output_folder(args: &RenderArgs, first: &Path) -> Result<(), Failure> {
    if let Some(folder) = first.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !folder.is_dir()
            && folder
                .parent()
                .is_none_or(|p| p.as_os_str().is_empty() || p.is_dir())
        {
            std::fs::create_dir(folder).map_err(|e| {
                bad_input(format!(
                    "-o {}: cannot create folder {}: {e}",
                    args.output,
                    folder.display()
                ))
            })?;
        }
    }
    Ok(())
}

/// Renders a particle sequence: one frame per numbered input file, in number order, each output
/// written to a temporary file and renamed. The first readable frame fixes the camera, lights and
/// ground so that the sequence does not jump. A frame that cannot be read is reported by file
/// name; `--on-error skip` goes on without it; the frames written stay either way.
fn render_sequence(
    args: &RenderArgs,
    choice: BackendChoice,
    pattern: &OutputPattern,
    sequence: &InputSequence,
) -> Result<(), Failure> {
    let skip_errors = match args.on_error.as_str() {
        "stop" => false,
        "skip" => true,
        other => {
            return Err(bad_input(format!(
                "--on-error {other}: unknown policy (expected skip or stop)"
            )))
        }
    };
    let found = sequence.find()?;
    // Without --frames the sequence is the files there are; with it, every number in the range
    // is a frame, and one without a file is a missing frame (reported like a corrupt one).
    let mut frames: Vec<(u32, Option<PathBuf>)> =
        found.iter().map(|(n, p)| (*n, Some(p.clone()))).collect();
    if let Some(text) = &args.frames {
        let range = FrameRange::parse(text)?;
        let wanted = range.frames();
        if !found.iter().any(|(n, _)| wanted.binary_search(n).is_ok()) {
            return Err(bad_input(format!(
                "--frames {text}: no file of {} has a number in that range",
                sequence.display()
            )));
        }
        frames = wanted
            .iter()
            .map(|&n| {
                (
                    n,
                    // `found` is sorted by number.
                    found
                        .binary_search_by_key(&n, |(m, _)| *m)
                        .ok()
                        .map(|i| found[i].1.clone()),
                )
            })
            .collect();
    }
    if frames.len() > 1 && !pattern.is_numbered() {
        return Err(bad_input(format!(
            "-o {}: {} frames need a {{}} or {{:04}} in the output name for the frame number",
            args.output,
            frames.len()
        )));
    }
    let first_output = pattern.path(frames[0].0);
    create_output_folder(args, &first_output)?;
    let params = build_params(args);
    let chosen = backend::open(choice, args.quiet)?;
    let show_progress = !args.quiet && std::io::stderr().is_terminal();
    let bar = progress_bar(frames.len() as u64, "frames", show_progress);
    let mut template: Option<(Scene, RenderSettings)> = None;
    let (mut rendered, mut existing, mut rays) = (0u32, 0u32, 0u64);
    let mut on_disk: Vec<PathBuf> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    let start = std::time::Instant::now();
    for (number, input) in &frames {
        let output = pattern.path(*number);
        let missing = || {
            bad_input(format!(
                "frame {number}: no file {} for it",
                sequence.display().replace("{}", &number.to_string())
            ))
        };
        if args.skip_existing && output.is_file() {
            on_disk.push(output);
            existing += 1;
            bar.inc(1);
            continue;
        }
        let prepared = match (&template, input) {
            (_, None) => Err(missing()),
            (None, Some(input)) => {
                scene_from_args(args, Some(input)).and_then(|(scene, settings)| {
                    check_output(&output, settings.aov)?;
                    Ok((scene, settings))
                })
            }
            (Some((scene, settings)), Some(input)) => {
                read_particle_file(args, input).map(|mut balls| {
                    // The first frame's scene was colored by the scene file; so is every frame.
                    if let Some(color) = args.ball_color() {
                        for ball in &mut balls {
                            ball.color = color;
                        }
                    }
                    let mut next = scene.clone();
                    next.balls = balls;
                    (next, *settings)
                })
            }
        };
        let (mut scene, settings) = match prepared {
            Ok(prepared) => prepared,
            Err(failure) if skip_errors && failure.code == 2 => {
                bar.suspend(|| eprintln!("skipped frame {number}: {}", failure.message));
                skipped.push(format!("{number}"));
                bar.inc(1);
                continue;
            }
            Err(failure) => {
                bar.finish_and_clear();
                if rendered > 0 {
                    eprintln!("stopped after {rendered} frames (kept); --on-error skip goes on past a bad frame");
                }
                return Err(failure);
            }
        };
        if template.is_none() {
            template = Some((scene.clone(), settings));
        }
        scene.camera = args.keyframed_camera(*number as f32, scene.camera);
        let bvh = scene.build_bvh(&params)?;
        let frame =
            backend::render_frame(choice, &chosen, &scene, &bvh, &settings, &|_| {}, &|e| {
                bar.suspend(|| eprintln!("backend auto: {e}; rendering frame {number} on the CPU"))
            })?;
        rays += frame.rays;
        write_output(choice, &chosen, &scene, &bvh, &settings, &output, &frame)?;
        on_disk.push(output);
        rendered += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    eprintln!(
        "summary: frames={rendered} existing={existing} skipped={} seconds={seconds:.2} fps={:.3} rays={rays}",
        skipped.len(),
        rendered as f64 / seconds.max(1e-9)
    );
    if skipped.is_empty() {
        encode_video(args, &on_disk)?;
    }
    if !skipped.is_empty() {
        return Err(bad_input(format!(
            "{} of {} frames skipped (frames {}); the others are written",
            skipped.len(),
            frames.len(),
            skipped.join(", ")
        )));
    }
    Ok(())
}

fn render_animation(
    args: &RenderArgs,
    choice: BackendChoice,
    pattern: &OutputPattern,
    range: FrameRange,
    mut template: Scene,
    settings: RenderSettings,
) -> Result<(), Failure> {
    if args.particles.is_some() {
        return Err(bad_input(
            "--frames with --particles needs a sequence: put {} where the file names number the frames",
        ));
    }
    if !(args.fps().is_finite() && args.fps() > 0.0) {
        return Err(bad_input(format!(
            "--fps {}: must be a number > 0",
            args.fps()
        )));
    }
    let frames = range.frames();
    if frames.len() > 1 && !pattern.is_numbered() {
        return Err(bad_input(format!(
            "-o {}: {} frames need a {{}} or {{:04}} in the output name for the frame number",
            args.output,
            frames.len()
        )));
    }
    // A sequence's folder is created (as renderers do for their frame folders); its parent must
    // exist.
    let first = pattern.path(frames[0]);
    create_output_folder(args, &first)?;
    check_output(&first, settings.aov)?;
    let name = args.demo.as_deref().unwrap_or("paper-1k");
    let demo =
        Demo::from_name(name).ok_or_else(|| bad_input(format!("--demo {name}: unknown demo")))?;
    // The template is the single frame's scene, resolved from the same flags and scene file;
    // each frame puts the demo's balls at its time into it.
    let ball_color = args.ball_color();
    template.balls = Vec::new();
    let cameras = args
        .scene_file
        .as_ref()
        .filter(|f| f.camera.as_ref().is_some_and(|c| !c.keyframes.is_empty()))
        .map(|_| {
            frames
                .iter()
                .map(|&n| args.keyframed_camera(n as f32, template.camera))
                .collect()
        });
    let job = AnimationJob {
        demo,
        template,
        ball_color,
        frames,
        fps: args.fps(),
        settings,
        build: build_params(args),
        cameras,
        exr_layers: is_exr(&first),
    };
    let chosen = backend::open(choice, args.quiet)?;
    let show_progress = !args.quiet && std::io::stderr().is_terminal();
    let bar = progress_bar(job.frames.len() as u64, "frames", show_progress);
    let writer = FrameWriter::start(bar.clone());
    let done = std::cell::RefCell::new(Vec::<u32>::new());
    let mut sink = |number: u32, frame: Frame| {
        done.borrow_mut().push(number);
        writer.send(pattern.path(number), frame)
    };
    let pipelined = !args.no_pipeline;
    let result = match &chosen {
        ChosenBackend::Cpu(cpu) => metaray::animation::render_animation(cpu, &job, &mut sink),
        ChosenBackend::Gpu(gpu) => metaray_gpu::render_animation(gpu, &job, pipelined, &mut sink),
    };
    let report = match result {
        Err(e) if choice == BackendChoice::Auto && is_device_failure(&e) => {
            eprintln!("backend auto: {e}; rendering the remaining frames on the CPU");
            let remaining = AnimationJob {
                frames: job
                    .frames
                    .iter()
                    .copied()
                    .filter(|n| !done.borrow().contains(n))
                    .collect(),
                ..job.clone()
            };
            metaray::animation::render_animation(&CpuBackend, &remaining, &mut sink)
        }
        other => other,
    };
    // Frames already handed over are written even when a later one failed.
    let written = writer.finish();
    let report: AnimationReport = report?;
    let written = written?;
    let mut numbers = done.borrow().clone();
    numbers.sort_unstable();
    numbers.dedup();
    let files: Vec<PathBuf> = numbers.iter().map(|&n| pattern.path(n)).collect();
    bar.finish_and_clear();
    if !args.quiet {
        eprintln!("{}", report.summary());
    }
    let n = report.frames.max(1) as f64;
    let st = &report.stages;
    eprintln!(
        "summary: frames={written} fps={:.3} animate_ms={:.3} build_ms={:.3} upload_ms={:.3} trace_ms={:.3} \
         readback_ms={:.3} output_ms={:.3} rays={} mrays_per_s={:.3} pipelined={}",
        report.fps(),
        st.animate_ms / n,
        st.build_ms / n,
        st.upload_ms / n,
        st.trace_ms / n,
        st.readback_ms / n,
        st.output_ms / n,
        report.rays,
        report.mrays_per_s(),
        report.pipelined
    );
    encode_video(args, &files)
}

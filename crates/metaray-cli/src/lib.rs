//! `metaray`: a thin command-line layer over the metaray library. The binary (`main.rs`) and the
//! Python package's console script both call [`run`].

mod bench;
mod gpu_bench;
mod output;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use indicatif::ProgressBar;
use metaray::error::SettingOrigin;
use metaray::job::RenderJob;
use metaray::scene_file::SceneFile;
use metaray::sequence::OutputPattern;
use metaray::settings::{self, Kind, Settings, Spec, Value};
use metaray_gpu::BackendChoice;
use output::{progress_bar, FileSink};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
    Bench(Box<bench::BenchArgs>),
    /// Animate the paper's demos on the GPU for a fixed number of frames; prints a table.
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    BenchGpu(gpu_bench::GpuBenchArgs),
    /// Open a window to fly around a demo, a particle file or a sequence: left drag orbits,
    /// right/middle drag pans, the wheel zooms, F frames all, space plays, ←/→ step, S saves a
    /// screenshot, D denoises the path-traced view, Esc/Q quit. Takes render's scene flags.
    // A value such as -1 is the flag's value, refused by its parser with the flag named.
    #[command(allow_negative_numbers = true)]
    View(Box<ViewArgs>),
    /// Print the settings table as the docs show it: `flags` (README's table), `keys SECTION`
    /// (a scene-file section's table; `top` for the top level) or `pyi` (the Python stub's
    /// keywords).
    Settings {
        /// flags, keys or pyi.
        #[arg(value_name = "TABLE")]
        table: String,
        /// With keys: the section.
        #[arg(value_name = "SECTION")]
        section: Option<String>,
    },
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
    #[command(flatten)]
    settings: SettingArgs,
}

/// The flags of every setting in the library's table ([`metaray::settings`]), built from it:
/// each parses its text with the table's parser, and the values land in a [`Settings`].
#[derive(Clone, Default)]
struct SettingArgs(Settings);

impl clap::FromArgMatches for SettingArgs {
    fn from_arg_matches(matches: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut args = SettingArgs::default();
        args.update_from_arg_matches(matches)?;
        Ok(args)
    }

    fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
        for spec in flagged() {
            let value = match spec.kind {
                Kind::Switch => matches.get_flag(spec.name).then_some(Value::Boolean(true)),
                kind if kind.repeats() => matches
                    .get_many::<Value>(spec.name)
                    .map(|values| Value::Array(values.cloned().collect())),
                _ => matches.get_one::<Value>(spec.name).cloned(),
            };
            if let Some(value) = value {
                self.0.set_from(spec.name, value).map_err(|e| {
                    clap::Error::raw(
                        clap::error::ErrorKind::ValueValidation,
                        format!("{}: {e}", spec.flag),
                    )
                })?;
            }
        }
        Ok(())
    }
}

impl clap::Args for SettingArgs {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        cmd.args(flagged().map(arg_of))
    }

    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

/// The table's entries that have a flag.
fn flagged() -> impl Iterator<Item = &'static Spec> {
    settings::all().iter().filter(|s| !s.flag.is_empty())
}

/// clap's argument of a table entry.
fn arg_of(spec: &'static Spec) -> clap::Arg {
    use clap::{Arg, ArgAction};
    let mut arg = Arg::new(spec.name)
        .long(spec.flag.trim_start_matches("--"))
        .help(spec.described());
    if let Some(c) = spec.short {
        arg = arg.short(c);
    }
    if !spec.alias.is_empty() {
        arg = arg.visible_alias(spec.alias.trim_start_matches("--"));
    }
    arg = match spec.kind {
        Kind::Switch => arg.action(ArgAction::SetTrue),
        kind => arg
            .value_name(spec.value_name)
            .allow_negative_numbers(true)
            // A list of numbers may start with a negative one (`--camera-pos -3,2,5`), which
            // clap would otherwise read as an unknown flag.
            .allow_hyphen_values(spec.value_name.contains(','))
            .value_parser(clap::builder::ValueParser::new(move |text: &str| {
                settings::parse_flag(spec, text)
            }))
            .action(if kind.repeats() {
                ArgAction::Append
            } else {
                ArgAction::Set
            }),
    };
    for other in spec.requires {
        arg = arg.requires(*other);
    }
    for other in spec.conflicts {
        arg = arg.conflicts_with(*other);
    }
    arg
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
                origin: SettingOrigin::Caller,
                value,
                reason,
            } => format!("{} {value}: {reason}", settings::flag_of(name)),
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

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Failure {
        Failure {
            code: 1,
            message: format!("{e:#}"),
        }
    }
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
        Command::Bench(args) => bench::run(*args),
        Command::BenchGpu(args) => gpu_bench::run(args),
        Command::View(args) => view(*args),
        Command::Settings { table, section } => print_settings(&table, section.as_deref()),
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
    /// The flags' settings.
    fn given(&self) -> &Settings {
        &self.settings.0
    }

    fn is_on(&self, switch: Option<bool>) -> bool {
        switch == Some(true)
    }

    /// `--backend`.
    fn backend_choice(&self) -> Result<BackendChoice, Failure> {
        let name = self.given().backend.as_deref().unwrap_or("auto");
        BackendChoice::from_name(name).ok_or_else(|| {
            bad_input(format!(
                "--backend {name}: unknown backend (expected {})",
                metaray::one_of(&BackendChoice::NAMES)
            ))
        })
    }

    /// `--build`.
    fn build_choice(&self) -> Result<metaray_gpu::BuildChoice, Failure> {
        let name = self.given().build.as_deref().unwrap_or("auto");
        metaray_gpu::BuildChoice::from_name(name).ok_or_else(|| {
            bad_input(format!(
                "--build {name}: unknown place to build (expected {})",
                metaray::one_of(&metaray_gpu::BuildChoice::NAMES)
            ))
        })
    }
}

/// `metaray settings`: the settings table as the docs show it.
fn print_settings(table: &str, section: Option<&str>) -> Result<(), Failure> {
    let text = match (table, section) {
        ("flags", None) => settings::flag_table(),
        ("pyi", None) => settings::python_keywords(),
        ("keys", Some(section)) => {
            let section = if section == "top" { "" } else { section };
            if !section.is_empty() && !settings::sections().contains(&section) {
                return Err(bad_input(format!(
                    "metaray settings keys {section}: no such section (expected top or {})",
                    metaray::one_of(&settings::sections())
                )));
            }
            settings::key_table(section)
        }
        ("keys", None) => return Err(bad_input("metaray settings keys needs a SECTION")),
        (other, _) => {
            return Err(bad_input(format!(
                "metaray settings {other}: unknown table (expected flags, keys SECTION or pyi)"
            )))
        }
    };
    print!("{text}");
    Ok(())
}

/// `metaray_gpu::open_backend_building` on its own thread, so that what does not need its
/// answer (reading the scene, the particles) runs meanwhile: for `metaray render` and
/// `metaray view`. Dropped unopened (bad input found
/// first), it still waits for the thread: a driver must not be loading while the process exits.
struct BackendProbe(Option<std::thread::JoinHandle<metaray::Result<OpenedWithReason>>>);

type OpenedWithReason = (metaray_gpu::OpenedBackend, Option<metaray::Error>);

impl BackendProbe {
    fn start(
        choice: BackendChoice,
        build: metaray_gpu::BuildChoice,
        notice: Box<dyn Fn(&metaray::Error) + Send + Sync>,
    ) -> BackendProbe {
        BackendProbe(Some(std::thread::spawn(move || {
            metaray_gpu::open_backend_building(choice, build, notice)
        })))
    }

    /// The backend, and under `auto` why it is the CPU.
    fn opened(mut self) -> Result<OpenedWithReason, Failure> {
        match self.0.take().map(|t| t.join()) {
            Some(Ok(opened)) => Ok(opened?),
            _ => Err(Failure {
                code: 1,
                message: "the backend probe panicked".into(),
            }),
        }
    }
}

impl Drop for BackendProbe {
    fn drop(&mut self) {
        if let Some(thread) = self.0.take() {
            let _ = thread.join();
        }
    }
}

/// A scene file, read within `--memory-budget` when the flag gives one (the file's own
/// `[render] memory_budget` is known only once it is read).
fn read_scene_file(path: &Path, given: &Settings) -> metaray::Result<SceneFile> {
    match given.memory_budget {
        Some(mib) => metaray::input::with_memory_budget(mib.saturating_mul(1 << 20), || {
            SceneFile::read(path)
        }),
        None => SceneFile::read(path),
    }
}

/// `metaray render`: resolves the job from the scene file and flags, checks the outputs, and runs
/// the job's frame loop on the chosen backend into the file sink.
fn render(args: RenderArgs) -> Result<(), Failure> {
    let given = args.given();
    let file = args
        .scene
        .as_deref()
        .map(|path| read_scene_file(path, given))
        .transpose()?;
    let from_file = file.as_ref().and_then(|f| f.values.output.clone());
    let output = match (&given.output, from_file) {
        (Some(given), _) if !given.is_empty() => given.clone(),
        (_, Some(from_file)) => from_file,
        _ => {
            return Err(bad_input(
                "the following required arguments were not provided: --output <FILE> (or [output] path in the scene file)",
            ))
        }
    };
    let (quiet, stats) = (args.is_on(given.quiet), args.is_on(given.stats));
    set_threads(given.threads)?;
    let mut choice = args.backend_choice()?;
    if stats {
        if choice == BackendChoice::Gpu {
            return Err(bad_input(
                "--stats counts the CPU tracer's work: use --backend cpu or auto",
            ));
        }
        choice = BackendChoice::Cpu;
    }
    let pattern = OutputPattern::parse(&output)?;
    output::check_video(given, &pattern)?;
    // The device probe (tens of milliseconds where a GPU driver loads) runs while the job
    // reads its input; the bar is made once the frame count is known.
    let bar_cell = Arc::new(std::sync::OnceLock::<ProgressBar>::new());
    let notice_bar = Arc::clone(&bar_cell);
    let probe = BackendProbe::start(
        choice,
        args.build_choice()?,
        Box::new(move |e: &metaray::Error| {
            if !quiet {
                let line = || eprintln!("backend auto: {e}; rendering on the CPU instead");
                match notice_bar.get() {
                    Some(bar) => bar.suspend(line),
                    None => line(),
                }
            }
        }),
    );
    let mut job = RenderJob::resolve(file.as_ref(), given)?;
    let many = job.is_series();
    if given.video.is_some() && !many {
        return Err(bad_input("--video needs --frames or a particle sequence"));
    }
    if stats && many {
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
    let flag = match (&given.output, &args.scene) {
        (None, Some(scene)) => format!("{}: [output] path =", scene.display()),
        _ => "-o".to_string(),
    };
    output::check_output(&first, job.settings.aov, &flag)?;
    job.exr_layers = output::is_exr(&first);
    job.pipeline = !args.is_on(given.no_pipeline);

    let show_progress = !quiet && std::io::stderr().is_terminal();
    let bar = if many {
        progress_bar(job.frames.len() as u64, "frames", show_progress)
    } else {
        progress_bar(job.settings.height as u64, "rows", show_progress)
    };
    let _ = bar_cell.set(bar.clone());
    let (backend, why_cpu) = probe.opened()?;
    let announce = (!quiet).then(|| {
        let why = why_cpu.map_or(String::new(), |e| {
            format!("backend auto: {e}; using the CPU\n")
        });
        format!("{why}backend: {}", backend.name())
    });
    let mut sink = FileSink::start(
        pattern.clone(),
        bar.clone(),
        args.is_on(given.skip_existing),
        many,
        announce,
    );
    // A frame's neighbour pass (SPH volumes, anisotropic kernels) can take seconds on millions
    // of particles before its first row: the bar's message shows how far it has come.
    let watcher = output::watch_pass(Arc::clone(&job.pass_progress), bar.clone());
    let result =
        metaray::counts::with_pair_counting(stats, || backend.render_frames(&job, &mut sink));
    drop(watcher);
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
        let counted = if stats {
            format!(
                " leaf_visits={} ray_ball_pairs={} proven_runs={}",
                report.counts.leaf_visits, report.counts.ray_ball_pairs, report.counts.proven_runs
            )
        } else {
            String::new()
        };
        let stats = report.last_bvh.clone().unwrap_or_default();
        let denoised = denoise_field(&report);
        eprintln!(
            "summary: balls={} nodes={} depth={} build={} build_ms={:.2} trace_ms={:.2} rays={} mrays_per_s={:.3}{denoised}{counted}",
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
    if !quiet {
        eprintln!("{}", report.summary());
    }
    let n = report.rendered.len().max(1) as f64;
    let st = &report.stages;
    eprintln!(
        "summary: frames={} existing={} skipped={} seconds={:.2} fps={:.3} animate_ms={:.3} build_ms={:.3} \
         upload_ms={:.3} trace_ms={:.3} readback_ms={:.3} output_ms={:.3} rays={} mrays_per_s={:.3} pipelined={} \
         build={}{}",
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
        },
        denoise_field(&report),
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
    output::encode_video(given, job.fps, &files)
}

/// `metaray view`: the same job as `metaray render` would resolve, shown in a window.
fn view(args: ViewArgs) -> Result<(), Failure> {
    let render = &args.render;
    let given = render.given();
    let unused = [
        (given.output.is_some(), "-o"),
        (given.video.is_some(), "--video"),
        (render.is_on(given.skip_existing), "--skip-existing"),
        (render.is_on(given.stats), "--stats"),
    ];
    if let Some((_, flag)) = unused.iter().find(|(given, _)| *given) {
        return Err(bad_input(format!(
            "{flag}: metaray view writes no frames (--screenshot saves the picture)"
        )));
    }
    let frames = match &given.frames {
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
    let file = render
        .scene
        .as_deref()
        .map(|path| read_scene_file(path, given))
        .transpose()?;
    set_threads(given.threads)?;
    let choice = render.backend_choice()?;
    let quiet = render.is_on(given.quiet);
    let probe = BackendProbe::start(
        choice,
        render.build_choice()?,
        Box::new(move |e: &metaray::Error| {
            if !quiet {
                eprintln!("backend auto: {e}; rendering on the CPU instead");
            }
        }),
    );
    let mut overrides = given.clone();
    overrides.frames = None;
    let job = RenderJob::resolve(file.as_ref(), &overrides)?;
    let template = job.first_template()?;
    let (backend, why_cpu) = probe.opened()?;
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

/// ` denoise_ms=…` (per frame) for the summary line of a job whose frames were denoised.
fn denoise_field(report: &metaray::backend::JobReport) -> String {
    let st = &report.stages;
    if st.denoise_ms > 0.0 {
        let n = report.rendered.len().max(1) as f64;
        format!(" denoise_ms={:.2}", st.denoise_ms / n)
    } else {
        String::new()
    }
}

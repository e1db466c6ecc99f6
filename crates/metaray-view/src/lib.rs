//! `metaray view`: a window to fly around a changing metaball scene.
//!
//! The window (winit) is drawn through a wgpu surface by egui's wgpu painter: the traced picture
//! fills it and an egui overlay shows the figures and a panel of live settings. A render thread
//! ([`worker`]) traces with the job's backend; on the CPU it first shows a preview at a fraction
//! of the resolution while the view changes (adapted so that a preview takes about 50 ms), then
//! the final picture, the same as
//! `metaray render` makes for that camera. A GPU backend renders the final picture at once; its
//! pixels come back through host memory to the window's texture (the tracer's device is not
//! the window's).
//!
//! Controls: left drag orbits, right or middle drag pans, the wheel zooms, `F` frames
//! everything, space plays or pauses a demo or sequence, ←/→ step a frame, `S` saves a
//! screenshot, `Esc`/`Q` quit. `--script` replays such input ([`script`]); `--screenshot PATH
//! --frames N` renders N frames, saves the last and exits.

mod events;
pub mod navigate;
mod overlay;
pub mod script;
pub mod session;
pub mod worker;

use metaray::backend::Backend;
use metaray::camera::Camera;
use metaray::frame::{Frame, FrameImage};
use metaray::job::RenderJob;
use metaray::kernel::Kernel;
use metaray::scene::Scene;
use script::{Button, Event, Key};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop, EventLoopProxy};
use winit::keyboard::{Key as WinitKey, NamedKey};
use winit::window::{Window, WindowId};
use worker::{FrameInfo, FrameList, LiveLook, Rendered, Reply, Request, Stage, Worker};

/// A still path-traced view stops refining at this many samples per pixel.
const MAX_SAMPLES: u32 = 4096;

/// What `metaray view` was asked for.
pub struct ViewOptions {
    /// The resolved job: its source, look, first camera and image settings.
    pub job: RenderJob,
    /// The scene every frame starts from (the job's template around its first frame).
    pub template: Scene,
    /// The backend that traces.
    pub backend: Arc<dyn Backend + Send + Sync>,
    /// True when the backend is the CPU (previews while the view moves).
    pub cpu: bool,
    /// Where `S` and the end of a scripted run save the picture.
    pub screenshot: Option<PathBuf>,
    /// With a screenshot: frames to render before saving the last and exiting.
    pub frames: u32,
    /// Where the end of a screenshot run also saves the window as shown, overlay included.
    pub window_shot: Option<PathBuf>,
    /// Input to replay.
    pub script: Vec<Event>,
    /// Print nothing but the summary line.
    pub quiet: bool,
}

/// How the view ended.
#[derive(Clone, Debug)]
pub struct ViewSummary {
    /// The frame shown last.
    pub frame: FrameInfo,
    /// Final pictures shown.
    pub pictures: u32,
    /// The camera at the end.
    pub camera: Camera,
    /// Frames that failed to load or render, with their messages.
    pub failures: Vec<(u32, String)>,
}

impl ViewSummary {
    /// One line, `view: key=value …`, as `metaray render` prints its summary.
    pub fn line(&self) -> String {
        let c = &self.camera;
        let v = |v: glam::Vec3| format!("{},{},{}", v.x, v.y, v.z);
        format!(
            "view: frame={} time={} pictures={} failed_frames={} balls={} camera-pos={} look-at={} up={} fov={} denoised={}",
            self.frame.number,
            self.frame.time,
            self.pictures,
            self.failures.len(),
            self.frame.balls,
            v(c.position),
            v(c.look_at),
            v(c.up),
            c.fov_y_degrees,
            self.frame.denoised
        )
    }
}

/// Why the view could not run.
#[derive(Debug)]
pub enum ViewError {
    /// No display to open a window on (exit code 2).
    NoDisplay(String),
    /// A screenshot could not be written, the window or its device failed (exit code 1).
    Failed(String),
}

impl std::fmt::Display for ViewError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ViewError::NoDisplay(reason) | ViewError::Failed(reason) => f.write_str(reason),
        }
    }
}

/// True when some display server is named in the environment (X11 or Wayland).
fn display_named() -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    ["DISPLAY", "WAYLAND_DISPLAY"]
        .iter()
        .any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// Opens the window and runs until it is closed (or a scripted run ends).
pub fn run(options: ViewOptions) -> Result<ViewSummary, ViewError> {
    if !display_named() {
        return Err(ViewError::NoDisplay(
            "no display found: DISPLAY and WAYLAND_DISPLAY are unset (run it in a desktop session, or under xvfb-run)"
                .into(),
        ));
    }
    let event_loop = EventLoop::<Box<Reply>>::with_user_event()
        .build()
        .map_err(|e| ViewError::NoDisplay(format!("no display found: {e}")))?;
    let proxy = event_loop.create_proxy();
    let mut app = App::new(options, proxy, &event_loop);
    event_loop
        .run_app(&mut app)
        .map_err(|e| ViewError::Failed(format!("the window's event loop failed: {e}")))?;
    if let Some(error) = app.error.take() {
        return Err(error);
    }
    Ok(app.summary())
}

/// The window's graphics: egui's wgpu painter and its input state.
struct Graphics {
    window: Arc<Window>,
    painter: egui_wgpu::winit::Painter,
    input: egui_winit::State,
    texture: Option<egui::TextureHandle>,
}

/// A drag in progress.
struct Drag {
    button: Button,
    last: (f64, f64),
}

struct App {
    options: ViewOptions,
    job: Arc<RenderJob>,
    frames: FrameList,
    proxy: Option<EventLoopProxy<Box<Reply>>>,
    display: winit::event_loop::OwnedDisplayHandle,
    worker: Option<Worker>,
    egui: egui::Context,
    graphics: Option<Graphics>,
    // The view.
    camera: Camera,
    look: LiveLook,
    frame: usize,
    playing: bool,
    /// Which picture is asked for and which is shown.
    session: session::Session,
    cancel: Arc<AtomicBool>,
    picture: Option<Arc<Frame>>,
    /// Under the path integrator: the mean of the passes shown of the current generation, and
    /// its samples per pixel.
    accumulated: Option<(Vec<glam::Vec3>, u32)>,
    /// The means of the same passes' denoising guides (albedo, normal), when they came with
    /// them (the path integrator's).
    accumulated_guides: Option<(Vec<glam::Vec3>, Vec<glam::Vec3>)>,
    /// Show the accumulated view denoised (the `D` key; on from the start under `--denoise`).
    denoised: bool,
    info: FrameInfo,
    message: Option<String>,
    failures: Vec<(u32, String)>,
    pictures: u32,
    cursor: (f64, f64),
    drag: Option<Drag>,
    // Scripted runs.
    script: std::collections::VecDeque<Event>,
    wait_frames: u32,
    /// Final pictures still to render before the screenshot (once the script is done).
    recording: Option<u32>,
    shown_times: std::collections::VecDeque<Instant>,
    /// Set when the window is to be captured at its next paint, and the view to end then.
    capture_and_exit: bool,
    /// Set once the window was captured: the event loop ends at its next turn.
    exit_requested: bool,
    error: Option<ViewError>,
}

impl App {
    fn new(
        options: ViewOptions,
        proxy: EventLoopProxy<Box<Reply>>,
        event_loop: &EventLoop<Box<Reply>>,
    ) -> App {
        let job = Arc::new(options.job.clone());
        let camera = options.template.camera;
        let look = LiveLook::of(&options.template);
        let egui = egui::Context::default();
        egui.set_fonts(overlay::fonts());
        App {
            frames: FrameList::new(job.clone()),
            job,
            proxy: Some(proxy),
            display: event_loop.owned_display_handle(),
            worker: None,
            egui,
            graphics: None,
            camera,
            look,
            frame: 0,
            playing: false,
            session: session::Session::new(options.cpu),
            cancel: Arc::new(AtomicBool::new(false)),
            picture: None,
            accumulated: None,
            accumulated_guides: None,
            denoised: options.job.settings.denoise,
            info: FrameInfo::default(),
            message: None,
            failures: Vec::new(),
            pictures: 0,
            cursor: (0.0, 0.0),
            drag: None,
            script: options.script.iter().copied().collect(),
            wait_frames: 0,
            recording: None,
            shown_times: Default::default(),
            capture_and_exit: false,
            exit_requested: false,
            error: None,
            options,
        }
    }

    fn summary(&self) -> ViewSummary {
        ViewSummary {
            frame: self.info.clone(),
            pictures: self.pictures,
            camera: self.camera,
            failures: self.failures.clone(),
        }
    }

    fn size(&self) -> (u32, u32) {
        match &self.graphics {
            Some(g) => {
                let size = g.window.inner_size();
                (size.width.max(1), size.height.max(1))
            }
            None => (self.job.settings.width, self.job.settings.height),
        }
    }

    /// Asks for a new picture of the view as it is now: a preview first on the CPU (and the only
    /// picture of each frame while playing), then the final one.
    fn changed(&mut self) {
        let ask = self.session.change(self.recording.is_some());
        self.send(ask);
    }

    /// Sends `ask` to the render thread, cancelling the picture in progress.
    fn send(&mut self, ask: session::Ask) {
        self.cancel.store(true, Ordering::Relaxed);
        self.cancel = Arc::new(AtomicBool::new(false));
        let (width, height) = self.size();
        if let Some(worker) = &self.worker {
            worker.send(Request {
                generation: ask.generation,
                frame: self.frame,
                camera: self.camera,
                look: self.look.clone(),
                width,
                height,
                stage: ask.stage,
                preview_divisor: ask.preview_divisor,
                cancel: self.cancel.clone(),
            });
        }
    }

    /// True while a script or a screenshot run drives the view.
    fn scripted(&self) -> bool {
        self.recording.is_none() && (!self.script.is_empty() || self.options.screenshot.is_some())
    }

    fn settled(&self) -> bool {
        self.session.settled()
    }

    fn reply(&mut self, event_loop: &ActiveEventLoop, reply: Reply) {
        match reply {
            Reply::Rendered(rendered) => {
                let current = self.session.rendered(
                    rendered.generation,
                    rendered.stage,
                    rendered.info.trace_ms,
                );
                if !current {
                    return;
                }
                self.info = rendered.info.clone();
                self.message = None;
                let (image, rgba) = self.accumulate(&rendered);
                self.info.samples = self.accumulated.as_ref().map_or(
                    if rendered.stage == Stage::Preview {
                        1
                    } else {
                        self.job.settings.spp
                    },
                    |(_, n)| *n,
                );
                self.show(&image, &rgba);
                self.shown_times.push_back(Instant::now());
                while self.shown_times.len() > 30 {
                    self.shown_times.pop_front();
                }
                if rendered.stage == Stage::Final {
                    self.pictures += 1;
                }
                if rendered.stage != Stage::Preview {
                    self.picture = Some(image);
                }
            }
            Reply::Failed {
                generation,
                number,
                message,
                ..
            } => {
                // A failed frame counts as settled: the view goes on from it.
                if !self.session.failed(generation) {
                    return;
                }
                if !self.options.quiet {
                    eprintln!("view: frame {number}: {message}");
                }
                self.failures.push((number, message.clone()));
                self.message = Some(format!("frame {number}: {message}"));
                if let Some(g) = &self.graphics {
                    g.window.request_redraw();
                }
            }
        }
        self.advance(event_loop);
    }

    /// What happens once a picture arrived: play on, refine, replay the script, record.
    fn advance(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(left) = self.recording {
            if !self.settled() {
                return;
            }
            if left <= 1 {
                self.finish(event_loop);
                return;
            }
            self.recording = Some(left - 1);
            self.frame = self.frames.next(self.frame);
            self.changed();
            return;
        }
        if self.playing {
            if self.wait_frames > 0 {
                self.wait_frames -= 1;
            }
            // A scripted run goes on with its script once the wait is over; a user's play
            // goes on until paused.
            if self.wait_frames == 0 && self.scripted() {
                self.step_script(event_loop);
                return;
            }
            self.frame = self.frames.next(self.frame);
            self.changed();
            return;
        }
        if self.session.wants_final() {
            let ask = self.session.ask(Stage::Final);
            self.send(ask);
            return;
        }
        if self.settled() && !self.scripted() && self.accumulates() {
            let samples = self.accumulated.as_ref().map_or(0, |(_, n)| *n);
            if let (Some(stage), true) = (self.session.next_refinement(), samples < MAX_SAMPLES) {
                let ask = self.session.ask(stage);
                self.send(ask);
            }
            return;
        }
        if self.settled() {
            self.step_script(event_loop);
        }
    }

    /// True when a still view accumulates samples: under an integrator of random samples (path),
    /// interactively
    /// (a script or a recording takes each frame's final picture as `metaray render` makes it).
    fn accumulates(&self) -> bool {
        self.job.look.integrator.spec().random_samples && self.recording.is_none() && !self.playing
    }

    /// Puts `image` (its RGBA `rgba`) on the screen.
    fn show(&mut self, image: &Frame, rgba: &[u8]) {
        if let Some(g) = &mut self.graphics {
            let size = [image.width as usize, image.height as usize];
            let image = egui::ColorImage::from_rgba_unmultiplied(size, rgba);
            let options = egui::TextureOptions::LINEAR;
            match &mut g.texture {
                Some(texture) => texture.set(image, options),
                None => g.texture = Some(self.egui.load_texture("picture", image, options)),
            }
            g.window.request_redraw();
        }
    }

    /// The picture to show for `rendered`, with its RGBA: under accumulation, the mean of the
    /// generation's final picture and its refinements so far (a final picture starts over),
    /// denoised when the view asks for it.
    fn accumulate(&mut self, rendered: &Rendered) -> (Arc<Frame>, Vec<u8>) {
        let FrameImage::Shaded(pixels) = &rendered.image.image else {
            return (rendered.image.clone(), rendered.rgba.clone());
        };
        let spp = self.job.settings.spp;
        let guides = rendered
            .image
            .noisy
            .as_ref()
            .map(|noisy| (noisy.albedo.clone(), noisy.normal.clone()));
        match rendered.stage {
            Stage::Preview => {
                self.accumulated = None;
                self.accumulated_guides = None;
                return (rendered.image.clone(), rendered.rgba.clone());
            }
            Stage::Final => {
                self.accumulated = Some((pixels.clone(), spp));
                self.accumulated_guides = guides;
            }
            Stage::Refine(_) => match &mut self.accumulated {
                Some((mean, n)) if mean.len() == pixels.len() => {
                    match (&mut self.accumulated_guides, guides) {
                        (Some((albedo, normal)), Some((pass_albedo, pass_normal))) => {
                            // The guides' means over the same samples as the radiance's.
                            let (mut a, mut b) = (*n, *n);
                            session::add_pass(albedo, &mut a, &pass_albedo, spp);
                            session::add_pass(normal, &mut b, &pass_normal, spp);
                        }
                        _ => self.accumulated_guides = None,
                    }
                    session::add_pass(mean, n, pixels, spp)
                }
                _ => {
                    self.accumulated = Some((pixels.clone(), spp));
                    self.accumulated_guides = guides;
                }
            },
        }
        self.accumulated_picture(rendered.image.as_ref())
    }

    /// The accumulated mean as a picture like `like` (its size and counts), denoised when the
    /// view asks for it and the passes brought their guides.
    fn accumulated_picture(&mut self, like: &Frame) -> (Arc<Frame>, Vec<u8>) {
        let (mean, _) = self.accumulated.as_ref().expect("an accumulated view");
        let mut pixels = mean.clone();
        self.info.denoised = false;
        if self.denoised {
            match &self.accumulated_guides {
                Some((albedo, normal)) => {
                    match metaray::denoise::denoise(like.width, like.height, mean, albedo, normal) {
                        Ok(denoised) => {
                            pixels = denoised;
                            self.info.denoised = true;
                        }
                        Err(e) => {
                            self.message = Some(e.to_string());
                            self.denoised = false;
                        }
                    }
                }
                None => {
                    self.message = Some("denoise: the path integrator's pictures only".to_string());
                    self.denoised = false;
                }
            }
        }
        let frame = Frame {
            image: FrameImage::Shaded(pixels),
            layers: None,
            noisy: None,
            ..like.clone()
        };
        let rgba = worker::rgba8(&frame);
        (Arc::new(frame), rgba)
    }

    /// The `D` key: shows the accumulated view denoised, or raw again.
    fn toggle_denoised(&mut self) {
        self.denoised = !self.denoised;
        let Some(shown) = self.picture.clone() else {
            return;
        };
        if self.accumulated.is_none() {
            return;
        }
        let (image, rgba) = self.accumulated_picture(&shown);
        self.show(&image, &rgba);
        self.picture = Some(image);
    }

    /// Applies the script's next event; at its end a screenshot run starts recording.
    fn step_script(&mut self, event_loop: &ActiveEventLoop) {
        match self.script.pop_front() {
            Some(Event::Wait(frames)) => {
                if self.playing {
                    self.wait_frames = frames;
                    self.frame = self.frames.next(self.frame);
                    self.changed();
                } else {
                    self.step_script(event_loop);
                }
            }
            Some(event) => self.apply(event_loop, event),
            None => {
                if self.options.screenshot.is_some() && self.recording.is_none() {
                    self.playing = false;
                    if self.settled() && self.options.frames <= 1 {
                        self.finish(event_loop);
                    } else {
                        self.recording = Some(self.options.frames.max(1));
                        // The first recorded frame is the one shown now, rendered final.
                        let ask = self.session.restart(Stage::Final);
                        self.send(ask);
                    }
                } else if self.playing {
                    // The script ended while playing: play on.
                    self.frame = self.frames.next(self.frame);
                    self.changed();
                }
            }
        }
    }

    /// The end of a screenshot run: the picture saved, then the window captured at its next
    /// paint when asked for, then the end.
    fn finish(&mut self, event_loop: &ActiveEventLoop) {
        self.save_screenshot();
        match &self.graphics {
            Some(g) if self.options.window_shot.is_some() && self.error.is_none() => {
                self.capture_and_exit = true;
                g.window.request_redraw();
            }
            _ => event_loop.exit(),
        }
    }

    fn save_screenshot(&mut self) {
        let Some(picture) = &self.picture else {
            return;
        };
        let path =
            self.options.screenshot.clone().unwrap_or_else(|| {
                PathBuf::from(format!("metaray-view-{:04}.png", self.info.number))
            });
        match metaray::image::write_frame(&path, picture) {
            Ok(()) => {
                if !self.options.quiet {
                    eprintln!("view: saved {}", path.display());
                }
            }
            Err(e) => self.error = Some(ViewError::Failed(e.to_string())),
        }
    }
}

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

pub mod navigate;
pub mod script;
pub mod worker;

use metaray::backend::Backend;
use metaray::camera::Camera;
use metaray::frame::Frame;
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
use worker::{FrameInfo, FrameList, LiveLook, Reply, Request, Stage, Worker};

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
            "view: frame={} time={} pictures={} failed_frames={} balls={} camera-pos={} look-at={} up={} fov={}",
            self.frame.number,
            self.frame.time,
            self.pictures,
            self.failures.len(),
            self.frame.balls,
            v(c.position),
            v(c.look_at),
            v(c.up),
            c.fov_y_degrees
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
    generation: u64,
    cancel: Arc<AtomicBool>,
    /// The stage asked for in the current generation.
    asked: Stage,
    /// Window pixels per preview pixel, adapted to the time previews take.
    preview_divisor: u32,
    /// The stage shown of the current generation (`None`: nothing yet).
    shown: Option<Stage>,
    picture: Option<Arc<Frame>>,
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
        egui.set_fonts(fonts());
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
            generation: 0,
            cancel: Arc::new(AtomicBool::new(false)),
            asked: Stage::Final,
            preview_divisor: 4,
            shown: None,
            picture: None,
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
        let stage = if self.options.cpu && self.recording.is_none() {
            Stage::Preview
        } else {
            Stage::Final
        };
        self.generation += 1;
        self.shown = None;
        self.ask(stage);
    }

    fn ask(&mut self, stage: Stage) {
        self.cancel.store(true, Ordering::Relaxed);
        self.cancel = Arc::new(AtomicBool::new(false));
        self.asked = stage;
        let (width, height) = self.size();
        if let Some(worker) = &self.worker {
            worker.send(Request {
                generation: self.generation,
                frame: self.frame,
                camera: self.camera,
                look: self.look.clone(),
                width,
                height,
                stage,
                preview_divisor: self.preview_divisor,
                cancel: self.cancel.clone(),
            });
        }
    }

    /// True while a script or a screenshot run drives the view.
    fn scripted(&self) -> bool {
        self.recording.is_none() && (!self.script.is_empty() || self.options.screenshot.is_some())
    }

    fn settled(&self) -> bool {
        self.shown == Some(Stage::Final)
    }

    fn reply(&mut self, event_loop: &ActiveEventLoop, reply: Reply) {
        match reply {
            Reply::Rendered(rendered) => {
                if rendered.generation != self.generation {
                    return;
                }
                self.info = rendered.info.clone();
                self.message = None;
                if let Some(g) = &mut self.graphics {
                    let size = [
                        rendered.image.width as usize,
                        rendered.image.height as usize,
                    ];
                    let image = egui::ColorImage::from_rgba_unmultiplied(size, &rendered.rgba);
                    let options = egui::TextureOptions::LINEAR;
                    match &mut g.texture {
                        Some(texture) => texture.set(image, options),
                        None => g.texture = Some(self.egui.load_texture("picture", image, options)),
                    }
                    g.window.request_redraw();
                }
                self.shown = Some(rendered.stage);
                self.shown_times.push_back(Instant::now());
                while self.shown_times.len() > 30 {
                    self.shown_times.pop_front();
                }
                match rendered.stage {
                    Stage::Final => {
                        self.picture = Some(rendered.image.clone());
                        self.pictures += 1;
                    }
                    Stage::Preview => {
                        self.preview_divisor =
                            worker::adapt_divisor(self.preview_divisor, rendered.info.trace_ms)
                    }
                }
            }
            Reply::Failed {
                generation,
                number,
                message,
                ..
            } => {
                if generation != self.generation {
                    return;
                }
                if !self.options.quiet {
                    eprintln!("view: frame {number}: {message}");
                }
                self.failures.push((number, message.clone()));
                self.message = Some(format!("frame {number}: {message}"));
                // A failed frame counts as settled: the view goes on from it.
                self.shown = Some(Stage::Final);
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
        if self.shown == Some(Stage::Preview) && self.asked == Stage::Preview {
            self.ask(Stage::Final);
            return;
        }
        if self.settled() {
            self.step_script(event_loop);
        }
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
                        self.generation += 1;
                        self.shown = None;
                        self.ask(Stage::Final);
                    }
                } else if self.playing {
                    // The script ended while playing: play on.
                    self.frame = self.frames.next(self.frame);
                    self.changed();
                }
            }
        }
    }

    /// An input, from the user or the script.
    fn apply(&mut self, event_loop: &ActiveEventLoop, event: Event) {
        let (_, height) = self.size();
        match event {
            Event::Drag(Button::Left, dx, dy) => {
                self.camera = navigate::orbit(&self.camera, dx, dy);
                self.changed();
            }
            Event::Drag(_, dx, dy) => {
                self.camera = navigate::pan(&self.camera, dx, dy, height);
                self.changed();
            }
            Event::Wheel(lines) => {
                self.camera = navigate::zoom(&self.camera, lines);
                self.changed();
            }
            Event::Key(key) => self.key(event_loop, key),
            Event::Wait(_) => {}
        }
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: Key) {
        match key {
            Key::Space => {
                self.playing = !self.playing && self.frames.count() != Some(1);
                self.changed();
            }
            Key::Left => {
                self.frame = self.frames.previous(self.frame);
                self.changed();
            }
            Key::Right => {
                self.frame = self.frames.next(self.frame);
                self.changed();
            }
            Key::F => {
                if let Some(framing) = self.info.framing {
                    self.camera = framing;
                    self.changed();
                }
            }
            Key::S => {
                self.save_screenshot();
                // The script goes on with the next event.
                if self.settled() {
                    self.step_script(event_loop);
                }
            }
            Key::Q | Key::Escape => event_loop.exit(),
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

    fn draw(&mut self) {
        let Some(g) = &mut self.graphics else {
            return;
        };
        let input = g.input.take_egui_input(&g.window);
        let fps = match (self.shown_times.front(), self.shown_times.back()) {
            (Some(a), Some(b)) if self.shown_times.len() > 1 && b > a => {
                (self.shown_times.len() - 1) as f64 / (*b - *a).as_secs_f64()
            }
            _ => 0.0,
        };
        let mut look = self.look.clone();
        let texture = g.texture.as_ref().map(|t| t.id());
        let info = self.info.clone();
        let message = self.message.clone();
        let backend = self.options.backend.name();
        let stage = self.shown;
        let playing = self.playing;
        let output = self.egui.run_ui(input, |ui| {
            let ctx = ui.ctx().clone();
            let screen = ctx.content_rect();
            if let Some(id) = texture {
                let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
                ctx.layer_painter(egui::LayerId::background()).image(
                    id,
                    screen,
                    uv,
                    egui::Color32::WHITE,
                );
            }
            egui::Area::new(egui::Id::unique("figures"))
                .fixed_pos(egui::pos2(8.0, 8.0))
                .show(&ctx, |ui| {
                    egui::Frame::popup(ui.style()).show(ui, |ui| {
                        ui.label(format!(
                            "frame {} (t = {:.2} s){}",
                            info.number,
                            info.time,
                            if playing { ", playing" } else { "" }
                        ));
                        ui.label(format!(
                            "{} balls, {:.1} neighbours per support",
                            info.balls, info.neighbours
                        ));
                        ui.label(format!(
                            "build {:.1} ms, trace {:.0} ms ({})",
                            info.build_ms,
                            info.trace_ms,
                            match stage {
                                Some(Stage::Preview) => "preview",
                                Some(Stage::Final) => "final",
                                None => "rendering",
                            }
                        ));
                        ui.label(format!("{fps:.1} pictures/s, {backend}"));
                        if let Some(message) = &message {
                            ui.colored_label(egui::Color32::from_rgb(255, 110, 90), message);
                        }
                    });
                });
            egui::Window::new("Scene")
                .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-8.0, 8.0))
                .default_open(false)
                .resizable(false)
                .show(&ctx, |ui| {
                    egui::Grid::new("settings").num_columns(2).show(ui, |ui| {
                        ui.label("kernel");
                        egui::ComboBox::from_id_salt("kernel")
                            .selected_text(look.kernel.name())
                            .show_ui(ui, |ui| {
                                for kernel in Kernel::ALL {
                                    ui.selectable_value(&mut look.kernel, kernel, kernel.name());
                                }
                            });
                        ui.end_row();
                        // The numbers' labels and ranges are the settings table's.
                        for (name, value) in &mut look.numbers {
                            let Some((lo, hi)) =
                                metaray::settings::spec(name).and_then(|s| s.panel)
                            else {
                                continue;
                            };
                            ui.label(name.replace('_', " "));
                            ui.add(
                                egui::Slider::new(value, lo..=hi)
                                    .logarithmic(lo > 0.0 && hi / lo > 100.0),
                            );
                            ui.end_row();
                        }
                        ui.label("light");
                        ui.add(egui::Slider::new(&mut look.light_scale, 0.0..=3.0));
                        ui.end_row();
                        ui.label("ground");
                        ui.checkbox(&mut look.ground, "");
                        ui.end_row();
                    });
                });
        });
        g.input
            .handle_platform_output(&g.window, output.platform_output.clone());
        let pixels_per_point = output.pixels_per_point;
        // egui asks for another frame soon while something animates (a menu opening).
        let repaint_soon = output
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .is_some_and(|v| v.repaint_delay < std::time::Duration::from_secs(1));
        let primitives = self.egui.tessellate(output.shapes, pixels_per_point);
        let mut textures = output.textures_delta;
        let captured: Arc<std::sync::Mutex<Option<Arc<egui::ColorImage>>>> = Arc::default();
        let capture = if self.capture_and_exit {
            let slot = captured.clone();
            vec![egui::ScreenshotCallback::new(move |image| {
                if let Ok(mut slot) = slot.lock() {
                    *slot = Some(image);
                }
            })]
        } else {
            Vec::new()
        };
        g.painter.paint_and_update_textures(
            egui::ViewportId::ROOT,
            pixels_per_point,
            [0.0, 0.0, 0.0, 1.0],
            &primitives,
            &mut textures,
            capture,
            &g.window,
        );
        if self.capture_and_exit {
            if let Some(state) = g.painter.render_state() {
                let _ = state.device.poll(wgpu::PollType::wait_indefinitely());
            }
            let image = captured.lock().ok().and_then(|mut slot| slot.take());
            self.save_window(image);
            return;
        }
        if look != self.look {
            self.look = look;
            self.changed();
        }
        if repaint_soon {
            if let Some(g) = &self.graphics {
                g.window.request_redraw();
            }
        }
    }

    /// Saves the captured window and ends the view.
    fn save_window(&mut self, image: Option<Arc<egui::ColorImage>>) {
        self.capture_and_exit = false;
        let Some(path) = self.options.window_shot.clone() else {
            return;
        };
        let saved = match image {
            Some(image) => {
                let [w, h] = image.resolution();
                let bytes: Vec<u8> = image.pixels().iter().flat_map(|c| c.to_array()).collect();
                metaray::image::write_atomically(&path, |temp| {
                    image::save_buffer_with_format(
                        temp,
                        &bytes,
                        w as u32,
                        h as u32,
                        image::ExtendedColorType::Rgba8,
                        image::ImageFormat::Png,
                    )
                    .map_err(|e| metaray::Error::Image {
                        path: path.clone(),
                        reason: e.to_string(),
                    })
                })
                .map_err(|e| e.to_string())
            }
            None => Err(format!(
                "{}: the window could not be captured (its surface format does not allow it)",
                path.display()
            )),
        };
        match saved {
            Ok(()) if !self.options.quiet => eprintln!("view: saved {}", path.display()),
            Ok(()) => {}
            Err(reason) => self.error = Some(ViewError::Failed(reason)),
        }
        self.exit_requested = true;
    }

    fn open_window(&mut self, event_loop: &ActiveEventLoop) -> Result<(), String> {
        let settings = &self.job.settings;
        let attributes = Window::default_attributes()
            .with_title("metaray view")
            .with_inner_size(winit::dpi::PhysicalSize::new(
                settings.width,
                settings.height,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| format!("could not open a window: {e}"))?,
        );
        let config = egui_wgpu::WgpuConfiguration {
            wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(
                egui_wgpu::WgpuSetupCreateNew::from_display_handle(self.display.clone()),
            ),
            ..Default::default()
        };
        let mut painter = pollster::block_on(egui_wgpu::winit::Painter::new(
            self.egui.clone(),
            config,
            false,
            egui_wgpu::RendererOptions::default(),
        ));
        pollster::block_on(painter.set_window(egui::ViewportId::ROOT, Some(window.clone())))
            .map_err(|e| format!("could not draw into the window: {e}"))?;
        let input = egui_winit::State::new(
            self.egui.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            painter.max_texture_side(),
        );
        self.graphics = Some(Graphics {
            window,
            painter,
            input,
            texture: None,
        });
        Ok(())
    }
}

impl ApplicationHandler<Box<Reply>> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.graphics.is_some() {
            return;
        }
        if let Err(reason) = self.open_window(event_loop) {
            self.error = Some(ViewError::Failed(reason));
            event_loop.exit();
            return;
        }
        if let Some(proxy) = self.proxy.take() {
            self.worker = Some(Worker::start(
                self.job.clone(),
                self.options.template.clone(),
                self.options.backend.clone(),
                move |reply| {
                    let _ = proxy.send_event(Box::new(reply));
                },
            ));
        }
        self.changed();
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, reply: Box<Reply>) {
        self.reply(event_loop, *reply);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(g) = &mut self.graphics else {
            return;
        };
        let response = g.input.on_window_event(&g.window, &event);
        if response.repaint {
            g.window.request_redraw();
        }
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::RedrawRequested => {
                self.draw();
                if self.exit_requested {
                    event_loop.exit();
                }
            }
            WindowEvent::Resized(size) => {
                if let (Some(w), Some(h)) = (
                    std::num::NonZeroU32::new(size.width),
                    std::num::NonZeroU32::new(size.height),
                ) {
                    g.painter.on_window_resized(egui::ViewportId::ROOT, w, h);
                    self.changed();
                }
            }
            _ if response.consumed => {}
            WindowEvent::CursorMoved { position, .. } => {
                let now = (position.x, position.y);
                self.cursor = now;
                if let Some(drag) = &mut self.drag {
                    let (dx, dy) = ((now.0 - drag.last.0) as f32, (now.1 - drag.last.1) as f32);
                    drag.last = now;
                    let button = drag.button;
                    if dx != 0.0 || dy != 0.0 {
                        self.apply(event_loop, Event::Drag(button, dx, dy));
                    }
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                let button = match button {
                    MouseButton::Left => Some(Button::Left),
                    MouseButton::Right => Some(Button::Right),
                    MouseButton::Middle => Some(Button::Middle),
                    _ => None,
                };
                match (state, button) {
                    (ElementState::Pressed, Some(button)) => {
                        self.drag = Some(Drag {
                            button,
                            last: self.cursor,
                        })
                    }
                    (ElementState::Released, _) => self.drag = None,
                    _ => {}
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                self.apply(event_loop, Event::Wheel(lines));
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let key = match event.logical_key.as_ref() {
                    WinitKey::Named(NamedKey::Space) => Some(Key::Space),
                    WinitKey::Named(NamedKey::ArrowLeft) => Some(Key::Left),
                    WinitKey::Named(NamedKey::ArrowRight) => Some(Key::Right),
                    WinitKey::Named(NamedKey::Escape) => Some(Key::Escape),
                    WinitKey::Character(c) => match c.to_ascii_lowercase().as_str() {
                        "f" => Some(Key::F),
                        "s" => Some(Key::S),
                        "q" => Some(Key::Q),
                        _ => None,
                    },
                    _ => None,
                };
                if let Some(key) = key {
                    self.key(event_loop, key);
                }
            }
            _ => {}
        }
    }

    fn exiting(&mut self, _: &ActiveEventLoop) {
        self.cancel.store(true, Ordering::Relaxed);
        if let Some(g) = &mut self.graphics {
            g.painter.destroy();
        }
    }
}

/// egui's usual fonts, from the font crate of the release before (0.38's is not on the registry
/// this project builds from).
fn fonts() -> egui::FontDefinitions {
    let mut fonts = egui::FontDefinitions::empty();
    for (name, bytes) in [
        ("Hack", epaint_default_fonts::HACK_REGULAR),
        ("Ubuntu-Light", epaint_default_fonts::UBUNTU_LIGHT),
    ] {
        fonts.font_data.insert(
            name.to_owned(),
            Arc::new(egui::FontData::from_static(bytes)),
        );
    }
    fonts.families.insert(
        egui::FontFamily::Proportional,
        vec!["Ubuntu-Light".into(), "Hack".into()],
    );
    fonts.families.insert(
        egui::FontFamily::Monospace,
        vec!["Hack".into(), "Ubuntu-Light".into()],
    );
    fonts
}

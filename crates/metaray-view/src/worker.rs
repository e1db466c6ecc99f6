//! The render thread: it loads a frame's balls (a read-ahead thread loads the next frames of a
//! sequence while the current one shows), builds its BVH and renders it with the backend, and
//! hands the picture to the window. A newer request cancels the one being rendered.

use metaray::backend::Backend;
use metaray::bvh::Bvh;
use metaray::camera::Camera;
use metaray::frame::{Frame, FrameImage};
use metaray::job::{JobFrame, RenderJob, Source};
use metaray::kernel::Kernel;
use metaray::model::BallSet;
use metaray::scene::{Ground, Scene};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};

/// How finished a picture is: a moving view shows previews, a still one refines to final.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// A fraction of the window's resolution (see [`Request::preview_divisor`]), one ray per
    /// pixel (CPU backends only).
    Preview,
    /// The window's resolution with the job's rays per pixel: what `metaray render` makes.
    Final,
    /// Under the path integrator, pass k ≥ 1 after the final picture: the job's rays per pixel
    /// again under another seed, which the viewer averages into what it shows.
    Refine(u32),
}

/// What a preview should take to trace, in milliseconds: about 20 pictures a second while the
/// view moves.
pub const PREVIEW_MS: f64 = 50.0;

/// The preview divisor after a preview that took `trace_ms` at `divisor`: coarser when it was
/// slow, finer when it was quick (from 2 to 16 window pixels per preview pixel).
pub fn adapt_divisor(divisor: u32, trace_ms: f64) -> u32 {
    if trace_ms > 2.0 * PREVIEW_MS && divisor < 16 {
        divisor * 2
    } else if trace_ms < PREVIEW_MS / 3.0 && divisor > 2 {
        divisor / 2
    } else {
        divisor
    }
}

/// What the panel changes live over the job's scene.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveLook {
    /// Falloff kernel.
    pub kernel: Kernel,
    /// The panel's numbers: the settings table's entries with a `panel` range
    /// ([`metaray::settings::Spec::panel`]), by name, in the table's order.
    pub numbers: Vec<(&'static str, f32)>,
    /// Factor on every light's intensity.
    pub light_scale: f32,
    /// Whether the ground plane shows (when the scene has one).
    pub ground: bool,
}

impl LiveLook {
    /// The look of the job's own scene.
    pub fn of(scene: &Scene) -> LiveLook {
        let mut copy = scene.clone();
        let numbers = metaray::settings::all()
            .iter()
            .filter(|spec| spec.panel.is_some())
            .filter_map(|spec| Some((spec.name, *(spec.scene?)(&mut copy))))
            .collect();
        LiveLook {
            kernel: scene.kernel,
            numbers,
            light_scale: 1.0,
            ground: scene.ground.is_some(),
        }
    }

    /// The panel's value of setting `name`.
    pub fn number(&self, name: &str) -> Option<f32> {
        self.numbers
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, v)| v)
    }

    /// `scene` with the panel's values.
    pub fn apply(&self, scene: &mut Scene) {
        scene.kernel = self.kernel;
        for &(name, value) in &self.numbers {
            if let Some(field) = metaray::settings::spec(name).and_then(|s| s.scene) {
                *field(scene) = value;
            }
        }
        for light in &mut scene.lights {
            light.intensity *= self.light_scale;
        }
    }
}

/// One picture to make.
pub struct Request {
    /// Increases with every change of the view; replies carry it back.
    pub generation: u64,
    /// Index of the frame in the viewer's frame list.
    pub frame: usize,
    /// The camera.
    pub camera: Camera,
    /// The live settings.
    pub look: LiveLook,
    /// Window size in pixels.
    pub width: u32,
    /// Window size in pixels.
    pub height: u32,
    /// Preview or final.
    pub stage: Stage,
    /// A preview's pixels are this many window pixels across (the viewer adapts it so that a
    /// preview takes about [`PREVIEW_MS`]).
    pub preview_divisor: u32,
    /// Set when a newer request replaces this one.
    pub cancel: Arc<AtomicBool>,
}

/// What the overlay shows of a frame.
#[derive(Clone, Debug, Default)]
pub struct FrameInfo {
    /// The frame's number (its file's or the animation's).
    pub number: u32,
    /// Its animation time in seconds.
    pub time: f32,
    /// Balls in the frame.
    pub balls: usize,
    /// Mean other centers inside a ball's support ([`metaray::model::mean_neighbours`]).
    pub neighbours: f64,
    /// BVH build in milliseconds.
    pub build_ms: f64,
    /// Trace in milliseconds.
    pub trace_ms: f64,
    /// Samples per pixel in the picture shown (accumulated under the path integrator).
    pub samples: u32,
    /// A camera that frames the whole frame (the `F` key).
    pub framing: Option<Camera>,
    /// The picture shown is the accumulated view denoised (the `D` key).
    pub denoised: bool,
}

/// A finished picture.
pub struct Rendered {
    /// The request's generation.
    pub generation: u64,
    /// The request's frame.
    pub frame: usize,
    /// The request's stage.
    pub stage: Stage,
    /// The rendered frame (saved as is by screenshots).
    pub image: Arc<Frame>,
    /// Its pixels as 8-bit sRGB RGBA, for the window.
    pub rgba: Vec<u8>,
    /// The overlay's figures.
    pub info: FrameInfo,
}

/// The render thread's answer to a request.
pub enum Reply {
    /// The picture.
    Rendered(Box<Rendered>),
    /// The frame could not be loaded or rendered; the viewer shows the message.
    Failed {
        /// The request's generation.
        generation: u64,
        /// The request's frame.
        frame: usize,
        /// The frame's number.
        number: u32,
        /// What went wrong, in one line.
        message: String,
    },
}

/// The frames a viewer steps through.
#[derive(Clone, Debug)]
pub struct FrameList {
    job: Arc<RenderJob>,
}

impl FrameList {
    /// The frames of `job`.
    pub fn new(job: Arc<RenderJob>) -> FrameList {
        FrameList { job }
    }

    /// How many frames there are: `None` for a demo, whose motion never ends.
    pub fn count(&self) -> Option<usize> {
        match self.job.source {
            Source::Demo(_) => None,
            _ => Some(self.job.frames.len()),
        }
    }

    /// Frame `k`: a demo's at `k / fps` after the job's first time; a file's or sequence's
    /// from the job's list.
    pub fn get(&self, k: usize) -> JobFrame {
        let first = &self.job.frames[0];
        match self.job.source {
            Source::Demo(_) => JobFrame {
                number: first.number + k as u32,
                time: first.time + k as f32 / self.job.fps,
                camera_frame: first.camera_frame + k as f32,
                file: None,
            },
            _ => self.job.frames[k.min(self.job.frames.len() - 1)].clone(),
        }
    }

    /// The frame after `k` (wrapping at the end of a sequence).
    pub fn next(&self, k: usize) -> usize {
        match self.count() {
            Some(n) => (k + 1) % n.max(1),
            None => k + 1,
        }
    }

    /// The frame before `k` (wrapping at the start of a sequence; a demo stops at 0).
    pub fn previous(&self, k: usize) -> usize {
        match self.count() {
            Some(n) if k == 0 => n.max(1) - 1,
            _ => k.saturating_sub(1),
        }
    }
}

type Loaded = Result<Arc<BallSet>, String>;

/// Frames loaded (or failed), shared by the render and read-ahead threads.
#[derive(Default)]
struct FrameCache {
    frames: Mutex<HashMap<usize, Loaded>>,
}

/// Frames kept in memory around the current one.
const CACHED_FRAMES: usize = 6;
/// Frames the read-ahead thread loads past the one shown.
const READ_AHEAD: usize = 2;

impl FrameCache {
    fn get(&self, k: usize) -> Option<Loaded> {
        self.frames.lock().ok()?.get(&k).cloned()
    }

    fn put(&self, k: usize, loaded: Loaded) {
        if let Ok(mut frames) = self.frames.lock() {
            if frames.len() >= CACHED_FRAMES {
                // Keep the frames nearest to the one just loaded.
                let farthest = frames.keys().copied().max_by_key(|&f| f.abs_diff(k));
                if let Some(farthest) = farthest {
                    frames.remove(&farthest);
                }
            }
            frames.insert(k, loaded);
        }
    }
}

/// Loads frame `k`'s balls as the job reads them.
fn load(
    job: &RenderJob,
    frames: &FrameList,
    swirl: &[metaray::scene::SwirlBall],
    k: usize,
) -> Loaded {
    let frame = frames.get(k);
    job.balls_of(&frame, swirl)
        .map(Arc::new)
        .map_err(|e| e.to_string().lines().next().unwrap_or("").to_string())
}

/// The running render and read-ahead threads.
pub struct Worker {
    requests: Sender<Request>,
}

impl Worker {
    /// Starts the threads; replies go to `reply` (which wakes the window).
    pub fn start(
        job: Arc<RenderJob>,
        template: Scene,
        backend: Arc<dyn Backend + Send + Sync>,
        reply: impl Fn(Reply) + Send + 'static,
    ) -> Worker {
        let (requests, incoming) = channel::<Request>();
        let cache = Arc::new(FrameCache::default());
        let frames = FrameList::new(job.clone());
        let swirl = Arc::new(job.swirl());
        let (prefetch, wanted) = channel::<usize>();
        {
            let (job, frames, swirl, cache) =
                (job.clone(), frames.clone(), swirl.clone(), cache.clone());
            std::thread::Builder::new()
                .name("metaray-view read-ahead".into())
                .spawn(move || read_ahead(&job, &frames, &swirl, &cache, wanted))
                .expect("start the read-ahead thread");
        }
        std::thread::Builder::new()
            .name("metaray-view render".into())
            .spawn(move || {
                let mut state = RenderState {
                    job,
                    template,
                    backend,
                    frames,
                    swirl,
                    cache,
                    prefetch,
                    bvh: None,
                };
                while let Ok(mut request) = incoming.recv() {
                    // Only the newest request matters.
                    while let Ok(newer) = incoming.try_recv() {
                        request = newer;
                    }
                    if let Some(answer) = state.render(&request) {
                        reply(answer);
                    }
                }
            })
            .expect("start the render thread");
        Worker { requests }
    }

    /// Queues a request (the render thread drops older ones).
    pub fn send(&self, request: Request) {
        let _ = self.requests.send(request);
    }
}

fn read_ahead(
    job: &RenderJob,
    frames: &FrameList,
    swirl: &[metaray::scene::SwirlBall],
    cache: &FrameCache,
    wanted: Receiver<usize>,
) {
    while let Ok(k) = wanted.recv() {
        if cache.get(k).is_none() {
            cache.put(k, load(job, frames, swirl, k));
        }
    }
}

/// The BVH of the last frame rendered, kept while only the camera moves.
struct BuiltFrame {
    frame: usize,
    kernel: Kernel,
    threshold: f32,
    bvh: Arc<Bvh>,
    info: FrameInfo,
}

struct RenderState {
    job: Arc<RenderJob>,
    template: Scene,
    backend: Arc<dyn Backend + Send + Sync>,
    frames: FrameList,
    swirl: Arc<Vec<metaray::scene::SwirlBall>>,
    cache: Arc<FrameCache>,
    prefetch: Sender<usize>,
    bvh: Option<BuiltFrame>,
}

impl RenderState {
    fn render(&mut self, request: &Request) -> Option<Reply> {
        let frame = self.frames.get(request.frame);
        let failed = |message: String| {
            Some(Reply::Failed {
                generation: request.generation,
                frame: request.frame,
                number: frame.number,
                message,
            })
        };
        let look = &request.look;
        let threshold = look
            .number(metaray::settings::name::threshold.as_str())
            .unwrap_or(self.template.threshold);
        let reuse = self.bvh.as_ref().is_some_and(|b| {
            b.frame == request.frame && b.kernel == look.kernel && b.threshold == threshold
        });
        if !reuse {
            let balls = match self.cache.get(request.frame) {
                Some(loaded) => loaded,
                None => {
                    let loaded = load(&self.job, &self.frames, &self.swirl, request.frame);
                    self.cache.put(request.frame, loaded.clone());
                    loaded
                }
            };
            if self.frames.count().is_some() {
                for ahead in 1..=READ_AHEAD {
                    let mut k = request.frame;
                    for _ in 0..ahead {
                        k = self.frames.next(k);
                    }
                    let _ = self.prefetch.send(k);
                }
            }
            let balls = match balls {
                Ok(balls) => balls,
                Err(message) => return failed(message),
            };
            let balls = match self.job.shaped(balls.as_ref().clone()) {
                Ok(balls) => balls,
                Err(e) => return failed(e.to_string()),
            };
            let neighbours = metaray::model::mean_neighbours(&balls.balls);
            let count = balls.balls.len();
            let mut scene = self.template.clone();
            scene.balls = balls.balls;
            scene.shapes = balls.shapes;
            // Under a shutter the still view accumulates blurred samples.
            if let Err(e) = self.job.move_over_shutter(&mut scene, &balls.velocities) {
                return failed(e.to_string());
            }
            look.apply(&mut scene);
            let bvh = match self.backend.build_bvh(&scene, &self.job.build) {
                Ok(bvh) => bvh,
                Err(e) => return failed(e.to_string()),
            };
            let aspect = request.width as f32 / request.height.max(1) as f32;
            let framing = (count > 0).then(|| Camera {
                fov_y_degrees: self.template.camera.fov_y_degrees,
                ..Camera::framing(&bvh.bounds, aspect)
            });
            let info = FrameInfo {
                number: frame.number,
                time: frame.time,
                balls: count,
                neighbours,
                build_ms: bvh.stats.total_ms(),
                trace_ms: 0.0,
                samples: 0,
                framing,
                denoised: false,
            };
            self.bvh = Some(BuiltFrame {
                frame: request.frame,
                kernel: look.kernel,
                threshold,
                bvh: Arc::new(bvh),
                info,
            });
        }
        let built = self.bvh.as_ref().expect("built above");
        let mut scene = self.scene(request, &built.bvh);
        if let Stage::Refine(pass) = request.stage {
            if scene.integrator.spec().random_samples {
                // Another seed: independent samples of the same estimator, so the mean
                // converges.
                let seed = scene.integrator.seed;
                scene.integrator = scene
                    .integrator
                    .with_seed(seed.wrapping_add(pass.wrapping_mul(0x9E37_79B9)));
            }
        }
        let mut settings = self.job.settings;
        // The denoiser's guides beside every path-traced picture, so that the accumulated view
        // can be denoised on a key (the view denoises the mean itself, not each pass).
        settings.guides = settings.aov.is_none() && scene.integrator.spec().guides;
        settings.denoise = false;
        settings.width = request.width.max(1);
        settings.height = request.height.max(1);
        if request.stage == Stage::Preview {
            let divisor = request.preview_divisor.max(1);
            settings.width = settings.width.div_ceil(divisor);
            settings.height = settings.height.div_ceil(divisor);
            settings.spp = 1;
        }
        if request.cancel.load(Ordering::Relaxed) {
            return None;
        }
        let rendered = self.backend.render_frame_until(
            &scene,
            &built.bvh,
            &settings,
            &|_| {},
            &request.cancel,
        );
        let image = match rendered {
            Ok(image) => image,
            Err(metaray::Error::Cancelled) => return None,
            Err(e) => return failed(e.to_string()),
        };
        let mut info = built.info.clone();
        info.trace_ms = image.trace_ms;
        Some(Reply::Rendered(Box::new(Rendered {
            generation: request.generation,
            frame: request.frame,
            stage: request.stage,
            rgba: rgba8(&image),
            image: Arc::new(image),
            info,
        })))
    }

    /// The scene of the request: the job's template (without balls: the backends trace the
    /// BVH's, so they are not copied for every camera move), the viewer's camera and the
    /// panel's settings.
    fn scene(&self, request: &Request, bvh: &Bvh) -> Scene {
        let look = &request.look;
        let mut scene = self.template.clone();
        scene.camera = request.camera;
        look.apply(&mut scene);
        if !look.ground {
            scene.ground = None;
        } else if scene.ground.is_none() {
            // A scene without a ground gets one just below its balls.
            let bounds = bvh.bounds;
            scene.ground = Some(Ground::at(bounds.min.y, bounds.diagonal().max(1.0)));
        }
        scene
    }
}

/// A frame's pixels as 8-bit sRGB RGBA (AOVs as `metaray render` writes them, in gray or color).
pub fn rgba8(frame: &Frame) -> Vec<u8> {
    use metaray::image::linear_to_srgb8;
    match &frame.image {
        FrameImage::Shaded(pixels) | FrameImage::Albedo(pixels) => pixels
            .iter()
            .flat_map(|p| {
                let [r, g, b] = p.to_array().map(linear_to_srgb8);
                [r, g, b, 255]
            })
            .collect(),
        FrameImage::Mask(mask) => mask.iter().flat_map(|&m| [m, m, m, 255]).collect(),
        FrameImage::Ao(ao) => ao
            .iter()
            .flat_map(|&a| {
                let v = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
                [v, v, v, 255]
            })
            .collect(),

        FrameImage::Depth(depth) => {
            let hits = depth.iter().copied().filter(|d| d.is_finite());
            let (near, far) = hits.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), d| {
                (lo.min(d), hi.max(d))
            });
            let span = (far - near).max(f32::MIN_POSITIVE);
            depth
                .iter()
                .flat_map(|&d| {
                    let v = if d.is_finite() {
                        (255.0 - (d - near) / span * 239.0) as u8
                    } else {
                        0
                    };
                    [v, v, v, 255]
                })
                .collect()
        }
        FrameImage::Normal(normals) => normals
            .iter()
            .flat_map(|n| {
                let [r, g, b] = ((*n + 1.0) * 0.5)
                    .to_array()
                    .map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8);
                [r, g, b, 255]
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn previews_get_coarser_when_slow_and_finer_when_quick() {
        assert_eq!(adapt_divisor(4, 3.0 * PREVIEW_MS), 8);
        assert_eq!(adapt_divisor(16, 10.0 * PREVIEW_MS), 16);
        assert_eq!(adapt_divisor(4, PREVIEW_MS), 4);
        assert_eq!(adapt_divisor(4, 1.0), 2);
        assert_eq!(adapt_divisor(2, 1.0), 2);
    }
}

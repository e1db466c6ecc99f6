//! Frames: the backend trait, the pixel sampler, and the CPU backend (rayon over rows).

use crate::bvh::Bvh;
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::shade::{radiance, ShadeContext};
use crate::trace::{closest_hit, is_inside, surface_sample};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// An auxiliary buffer written instead of the shaded image, from one ray per pixel center.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// 255 where the primary ray hits a metaball, 0 elsewhere.
    Mask,
    /// Distance along the primary ray (+inf for a miss).
    Depth,
    /// Outward unit normal at the primary hit.
    Normal,
}

impl Aov {
    /// Parses `mask`, `depth` or `normal`.
    pub fn from_name(name: &str) -> Option<Aov> {
        match name {
            "mask" => Some(Aov::Mask),
            "depth" => Some(Aov::Depth),
            "normal" => Some(Aov::Normal),
            _ => None,
        }
    }

    /// The names [`Aov::from_name`] takes.
    pub const NAMES: [&'static str; 3] = ["mask", "depth", "normal"];
}

/// How to render a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// Rays per pixel (stratified jitter; 1 means the pixel center).
    pub spp: u32,
    /// Mirror/refraction bounces after the primary hit.
    pub max_depth: u32,
    /// Write this buffer instead of the shaded image.
    pub aov: Option<Aov>,
}

impl RenderSettings {
    /// A shaded image of `width × height` with one ray per pixel and 3 mirror levels.
    pub fn new(width: u32, height: u32) -> RenderSettings {
        RenderSettings {
            width,
            height,
            spp: 1,
            max_depth: 3,
            aov: None,
        }
    }

    /// Bytes the frame's image buffers take at most (see [`IMAGE_BYTES_PER_PIXEL`]).
    pub fn image_bytes(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height) * IMAGE_BYTES_PER_PIXEL
    }

    /// Refuses empty images and absurd sample counts.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: u32, reason: &str| {
            Err(Error::InvalidParameter {
                name: name.into(),
                value: value.to_string(),
                reason: reason.into(),
            })
        };
        if self.width == 0 || self.width > 32768 {
            return bad("width", self.width, "must be between 1 and 32768");
        }
        if self.height == 0 || self.height > 32768 {
            return bad("height", self.height, "must be between 1 and 32768");
        }
        if self.spp == 0 || self.spp > 4096 {
            return bad("spp", self.spp, "must be between 1 and 4096");
        }
        if self.max_depth > 64 {
            return bad("max_depth", self.max_depth, "must be at most 64");
        }
        Ok(())
    }
}

/// Bytes per pixel of a frame's image buffers, at most: the radiance and its samples' sums
/// (12 + 12), an AOV (12), the encoded PNG or EXR layers (up to 28).
pub const IMAGE_BYTES_PER_PIXEL: u64 = 64;

/// Pixel data of a rendered frame, row-major from the top-left.
#[derive(Clone, Debug)]
pub enum FrameImage {
    /// Linear RGB radiance.
    Shaded(Vec<Vec3>),
    /// 0 or 255 per pixel.
    Mask(Vec<u8>),
    /// Distance along the primary ray, +inf for a miss.
    Depth(Vec<f32>),
    /// Outward unit normals (zero for a miss).
    Normal(Vec<Vec3>),
}

/// A rendered frame and what it cost.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Pixels across.
    pub width: u32,
    /// Pixels down.
    pub height: u32,
    /// The pixels.
    pub image: FrameImage,
    /// Rays traced (primary, secondary and shadow).
    pub rays: u64,
    /// Milliseconds spent tracing.
    pub trace_ms: f64,
    /// The depth and normal passes of the same frame, for OpenEXR output (see
    /// [`with_exr_layers`]).
    pub layers: Option<Box<(Frame, Frame)>>,
}

/// Renders the depth and normal passes of a shaded frame with `render` (the frame's settings
/// with that AOV) and attaches them, so that the frame can be written as OpenEXR with `Z` and
/// `N.*` channels.
pub fn with_exr_layers<E>(
    mut frame: Frame,
    settings: &RenderSettings,
    render: impl Fn(&RenderSettings) -> std::result::Result<Frame, E>,
) -> std::result::Result<Frame, E> {
    let pass = |aov| {
        render(&RenderSettings {
            aov: Some(aov),
            ..*settings
        })
    };
    frame.layers = Some(Box::new((pass(Aov::Depth)?, pass(Aov::Normal)?)));
    Ok(frame)
}

/// A renderer of frames; the CLI only talks to this trait, so backends are chosen at run time.
pub trait Backend {
    /// Human-readable name (for the CPU: thread count; for a GPU: adapter and API).
    fn name(&self) -> String;
    /// Renders one frame. `progress` is called with the number of rows completed so far.
    fn render_frame(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
    ) -> Result<Frame> {
        self.render_frame_until(scene, bvh, settings, progress, &AtomicBool::new(false))
    }

    /// Builds the BVH of `scene`: on the CPU unless the backend builds on its device.
    fn build_bvh(&self, scene: &Scene, params: &crate::bvh::BuildParams) -> Result<Bvh> {
        scene.build_bvh(params)
    }

    /// Renders one frame, stopping soon after `cancel` is set with [`crate::Error::Cancelled`]
    /// (the CPU checks it per row, a GPU per band). What a backend implements.
    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame>;

    /// Builds `scene`'s BVH ([`Backend::build_bvh`]) and renders it: what the job's loop does
    /// for a frame. A backend that builds on its device overrides it to keep the tree there.
    fn build_and_render(
        &self,
        scene: &Scene,
        params: &crate::bvh::BuildParams,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<(Frame, crate::bvh::BuildStats)> {
        let bvh = self.build_bvh(scene, params)?;
        let frame = self.render_frame_until(scene, &bvh, settings, progress, cancel)?;
        Ok((frame, bvh.stats))
    }

    /// Renders every frame of `job` into `sink`, in order. The default is the serial loop
    /// ([`crate::job::render_serially`]); a GPU backend pipelines demo animations.
    fn render_frames(
        &self,
        job: &crate::job::RenderJob,
        sink: &mut dyn crate::job::FrameSink,
    ) -> Result<crate::job::JobReport> {
        crate::job::render_serially(self, job, sink)
    }
}

/// `Err(Cancelled)` once `cancel` is set.
pub fn check_cancel(cancel: &AtomicBool) -> Result<()> {
    if cancel.load(Ordering::Relaxed) {
        Err(crate::Error::Cancelled)
    } else {
        Ok(())
    }
}

/// A backend that hands a frame, or the rest of a job, to the CPU when it fails on the device
/// (`--backend auto`); `notice` is told why.
pub struct CpuFallback<B> {
    /// The backend tried first.
    pub primary: B,
    /// Told of each device failure before the CPU takes over.
    pub notice: Box<dyn Fn(&crate::Error) + Send + Sync>,
}

impl<B: Backend> Backend for CpuFallback<B> {
    fn name(&self) -> String {
        self.primary.name()
    }

    fn build_bvh(&self, scene: &Scene, params: &crate::bvh::BuildParams) -> Result<Bvh> {
        match self.primary.build_bvh(scene, params) {
            Err(e) if e.is_device_failure() => {
                (self.notice)(&e);
                scene.build_bvh(params)
            }
            result => result,
        }
    }

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        match self
            .primary
            .render_frame_until(scene, bvh, settings, progress, cancel)
        {
            Err(e) if e.is_device_failure() => {
                (self.notice)(&e);
                CpuBackend.render_frame_until(scene, bvh, settings, progress, cancel)
            }
            result => result,
        }
    }

    fn build_and_render(
        &self,
        scene: &Scene,
        params: &crate::bvh::BuildParams,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<(Frame, crate::bvh::BuildStats)> {
        match self
            .primary
            .build_and_render(scene, params, settings, progress, cancel)
        {
            Err(e) if e.is_device_failure() => {
                (self.notice)(&e);
                CpuBackend.build_and_render(scene, params, settings, progress, cancel)
            }
            result => result,
        }
    }

    fn render_frames(
        &self,
        job: &crate::job::RenderJob,
        sink: &mut dyn crate::job::FrameSink,
    ) -> Result<crate::job::JobReport> {
        let mut tracked = TrackingSink {
            inner: sink,
            delivered: Vec::new(),
        };
        match self.primary.render_frames(job, &mut tracked) {
            Err(e) if e.is_device_failure() => {
                (self.notice)(&e);
                let delivered = tracked.delivered;
                let rest = job.with_frames(|f| !delivered.contains(&f.number));
                let mut report = CpuBackend.render_frames(&rest, tracked.inner)?;
                let mut rendered = delivered;
                rendered.append(&mut report.rendered);
                report.rendered = rendered;
                Ok(report)
            }
            result => result,
        }
    }
}

/// Passes frames on and remembers which.
struct TrackingSink<'a> {
    inner: &'a mut dyn crate::job::FrameSink,
    delivered: Vec<u32>,
}

impl crate::job::FrameSink for TrackingSink<'_> {
    fn exists(&self, number: u32) -> bool {
        self.inner.exists(number)
    }
    fn starting(&mut self, number: u32) {
        self.inner.starting(number)
    }
    fn rows_done(&self, rows: u32) {
        self.inner.rows_done(rows)
    }
    fn frame(&mut self, number: u32, frame: Frame) -> Result<()> {
        self.delivered.push(number);
        self.inner.frame(number, frame)
    }
    fn skipped(&mut self, number: u32, error: &crate::Error) {
        self.inner.skipped(number, error)
    }
}

/// The CPU backend: rayon over image rows.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

/// Sub-pixel position of sample `index` of `spp` in pixel `(x, y)`: stratified on a grid with
/// a hashed jitter inside each cell, so that frames are reproducible. One sample is the center.
pub fn pixel_sample(x: u32, y: u32, index: u32, spp: u32) -> (f32, f32) {
    if spp == 1 {
        return (0.5, 0.5);
    }
    let columns = sample_columns(spp);
    let rows = spp.div_ceil(columns);
    let (cx, cy) = (index % columns, index / columns);
    let h = hash3(x, y, index);
    let jx = (h & 0xFFFF) as f32 / 65536.0;
    let jy = (h >> 16) as f32 / 65536.0;
    (
        (cx as f32 + jx) / columns as f32,
        (cy as f32 + jy) / rows as f32,
    )
}

/// A 32-bit integer hash of three values (a PCG output permutation over a combined seed).
/// Columns of the sample grid: the smallest c with c² ≥ spp (an integer search, not a float
/// square root, so that the GPU twin gets the same grid).
pub fn sample_columns(spp: u32) -> u32 {
    let mut columns = 1;
    while columns * columns < spp {
        columns += 1;
    }
    columns
}

fn hash3(x: u32, y: u32, z: u32) -> u32 {
    let mut v =
        x.wrapping_mul(0x8da6_b343) ^ y.wrapping_mul(0xd816_3841) ^ z.wrapping_mul(0xcb1a_b31f);
    v = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((v >> ((v >> 28) + 4)) ^ v).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

impl Backend for CpuBackend {
    fn name(&self) -> String {
        format!("cpu ({} threads)", rayon::current_num_threads())
    }

    fn render_frame_until(
        &self,
        scene: &Scene,
        bvh: &Bvh,
        settings: &RenderSettings,
        progress: &(dyn Fn(u32) + Sync),
        cancel: &AtomicBool,
    ) -> Result<Frame> {
        settings.validate()?;
        scene.validate()?;
        let start = Instant::now();
        let (width, height) = (settings.width, settings.height);
        let frame = scene.camera.frame(width, height);
        let camera_inside = is_inside(bvh, frame.origin());
        let ctx = ShadeContext::new(scene, bvh, settings.max_depth);
        let rows_done = AtomicU64::new(0);
        let ray_count = AtomicU64::new(0);
        let finish_row = |rays: u64| {
            ray_count.fetch_add(rays, Ordering::Relaxed);
            progress(rows_done.fetch_add(1, Ordering::Relaxed) as u32 + 1);
        };
        let image = match settings.aov {
            None => FrameImage::Shaded(render_rows(
                width,
                height,
                cancel,
                &finish_row,
                &|x, y, rays| {
                    let mut sum = Vec3::ZERO;
                    for s in 0..settings.spp {
                        let (dx, dy) = pixel_sample(x, y, s, settings.spp);
                        let ray = frame.ray(x as f32 + dx, y as f32 + dy);
                        sum += radiance(&ctx, &ray, 0, camera_inside, rays);
                    }
                    sum / settings.spp as f32
                },
            )),
            Some(aov) => {
                let hits = render_rows(width, height, cancel, &finish_row, &|x, y, rays| {
                    *rays += 1;
                    let ray = frame.ray(x as f32 + 0.5, y as f32 + 0.5);
                    closest_hit(bvh, &ray, 0.0, f32::INFINITY, camera_inside).map(|hit| {
                        let p = ray.at(hit.t);
                        let normal = (-surface_sample(bvh, p).gradient).normalize_or_zero();
                        (hit.t, normal)
                    })
                });
                match aov {
                    Aov::Mask => FrameImage::Mask(
                        hits.iter()
                            .map(|h| if h.is_some() { 255 } else { 0 })
                            .collect(),
                    ),
                    Aov::Depth => FrameImage::Depth(
                        hits.iter()
                            .map(|h| h.map_or(f32::INFINITY, |(t, _)| t))
                            .collect(),
                    ),
                    Aov::Normal => FrameImage::Normal(
                        hits.iter()
                            .map(|h| h.map_or(Vec3::ZERO, |(_, n)| n))
                            .collect(),
                    ),
                }
            }
        };
        // Rows after a cancel were left black: the frame is not handed out.
        check_cancel(cancel)?;
        Ok(Frame {
            width,
            height,
            image,
            rays: ray_count.load(Ordering::Relaxed),
            trace_ms: start.elapsed().as_secs_f64() * 1e3,
            layers: None,
        })
    }
}

/// Renders every pixel with `render_pixel(x, y, &mut rays)`, rows in parallel, calling
/// `finish_row(rays)` after each row; once `cancel` is set, rows not yet started are filled with
/// `T::default()` instead (and not reported).
fn render_rows<T: Send + Default>(
    width: u32,
    height: u32,
    cancel: &AtomicBool,
    finish_row: &(dyn Fn(u64) + Sync),
    render_pixel: &(dyn Fn(u32, u32, &mut u64) -> T + Sync),
) -> Vec<T> {
    (0..height)
        .into_par_iter()
        .flat_map_iter(|y| {
            let mut rays = 0;
            if cancel.load(Ordering::Relaxed) {
                return (0..width).map(|_| T::default()).collect();
            }
            let row: Vec<T> = (0..width).map(|x| render_pixel(x, y, &mut rays)).collect();
            finish_row(rays);
            row
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_stratified_inside_the_pixel() {
        for spp in [1u32, 2, 4, 9, 16] {
            let mut cells = std::collections::HashSet::new();
            let columns = (spp as f32).sqrt().ceil() as u32;
            let rows = spp.div_ceil(columns);
            for s in 0..spp {
                let (dx, dy) = pixel_sample(3, 7, s, spp);
                assert!((0.0..1.0).contains(&dx) && (0.0..1.0).contains(&dy));
                assert!(cells.insert(((dx * columns as f32) as u32, (dy * rows as f32) as u32)));
            }
        }
        assert_eq!(pixel_sample(0, 0, 0, 1), (0.5, 0.5));
    }
}

//! Frames: the image settings, the pixel sampler, and the CPU's frame (rayon over rows).

use crate::bvh::proven::SAMPLES_PER_BALL;
use crate::bvh::Bvh;
use crate::counts::{add_counts, counting_pairs, take_counts, with_pair_counting, TraceCounts};
use crate::error::Result;
use crate::frame::{Aov, Frame, FrameImage, RenderSettings};
use crate::integrator::aov::{ambient_occlusion, first_albedo};
use crate::integrator::{CameraRays, ShadeContext};
use crate::scene::Scene;
use crate::trace::{closest_hit, surface_sample};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

pub use crate::error::check_cancel;

/// The CPU backend: rayon over image rows.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuBackend;

/// Renders one frame on the CPU (rayon over rows), stopping soon after `cancel` is set: the
/// CPU backend's frame.
pub fn render_on_cpu(
    scene: &Scene,
    bvh: &Bvh,
    settings: &RenderSettings,
    progress: &(dyn Fn(u32) + Sync),
    cancel: &AtomicBool,
) -> Result<Frame> {
    settings.validate()?;
    scene.validate()?;
    if settings.denoise {
        check_denoisable(scene, settings)?;
    }
    let start = Instant::now();
    let (width, height) = (settings.width, settings.height);
    let camera = CameraRays::new(scene, bvh, width, height, settings.spp);
    // Inside rays cross the space proven inside without sweeping it; a frame of few samples a
    // ball goes without its grid, which would cost more than it saves.
    let samples = u64::from(width) * u64::from(height) * u64::from(settings.spp);
    let worth_a_grid = samples >= SAMPLES_PER_BALL * bvh.balls.len() as u64;
    if (scene.material.refracts() || camera.inside) && worth_a_grid {
        bvh.prepare_proven_grid();
    }
    let ctx = ShadeContext::new(scene, bvh, settings.max_depth);
    let rows_done = AtomicU64::new(0);
    let counts = Mutex::new(TraceCounts::default());
    // The rows count their pairs when the caller does (`metaray render --stats`).
    let rows = Rows {
        width,
        height,
        cancel,
        count_pairs: counting_pairs(),
        finish_row: &|row: TraceCounts| {
            *counts.lock().unwrap_or_else(|e| e.into_inner()) += row;
            progress(rows_done.fetch_add(1, Ordering::Relaxed) as u32 + 1);
        },
    };
    // A denoised frame's guides (or a guided one's), beside its radiance.
    let mut guides: Option<(Vec<Vec3>, Vec<Vec3>)> = None;
    let guided = settings.denoise || (settings.guides && scene.integrator.spec().guides);
    let image = match settings.aov {
        None if guided => {
            let estimator = scene.integrator.spec().estimator;
            let spp = settings.spp;
            let pixels = rows.render(&|x, y| {
                let mut sums = [Vec3::ZERO; 3];
                for s in 0..spp {
                    let (radiance, g) = estimator
                        .radiance_and_guides(&ctx, &camera, (x, y), s)
                        .unwrap_or_default();
                    sums[0] += radiance;
                    sums[1] += g.albedo;
                    sums[2] += g.normal;
                }
                sums.map(|sum| sum / spp as f32)
            });
            let n = pixels.len();
            let mut radiance = Vec::with_capacity(n);
            let (mut albedo, mut normal) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for [r, a, n] in pixels {
                radiance.push(r);
                albedo.push(a);
                normal.push(n);
            }
            guides = Some((albedo, normal));
            FrameImage::Shaded(radiance)
        }
        None => {
            let estimator = scene.integrator.spec().estimator;
            FrameImage::Shaded(rows.render(&|x, y| {
                let sum: Vec3 = (0..settings.spp)
                    .map(|s| estimator.radiance(&ctx, &camera, (x, y), s))
                    .sum();
                sum / settings.spp as f32
            }))
        }
        Some(aov @ (Aov::Ao | Aov::Albedo)) => {
            // Over the frame's samples, jittered (and through the lens) as the path tracer's.
            let ao_distance = scene.ao_distance();
            let spp = settings.spp;
            if aov == Aov::Ao {
                FrameImage::Ao(rows.render(&|x, y| {
                    let sum: f32 = (0..spp)
                        .map(|s| {
                            let (ray, mut sampler) = camera.sampled((x, y), s);
                            ambient_occlusion(&ctx, &ray, camera.inside, ao_distance, &mut sampler)
                        })
                        .sum();
                    sum / spp as f32
                }))
            } else {
                FrameImage::Albedo(rows.render(&|x, y| {
                    let sum: Vec3 = (0..spp)
                        .map(|s| first_albedo(&ctx, &camera.sampled((x, y), s).0, camera.inside))
                        .sum();
                    sum / spp as f32
                }))
            }
        }
        Some(aov) => {
            let hits = rows.render(&|x, y| {
                crate::counts::count_ray();
                let ray = camera.frame.ray(x as f32 + 0.5, y as f32 + 0.5);
                closest_hit(bvh, &ray, 0.0, f32::INFINITY, camera.inside).map(|hit| {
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
                Aov::Ao | Aov::Albedo => unreachable!("rendered above"),
            }
        }
    };
    // Rows after a cancel were left black: the frame is not handed out.
    check_cancel(cancel)?;
    let counts = counts.into_inner().unwrap_or_else(|e| e.into_inner());
    let mut frame = Frame {
        width,
        height,
        image,
        rays: counts.rays,
        counts,
        trace_ms: start.elapsed().as_secs_f64() * 1e3,
        layers: None,
        noisy: None,
    };
    match guides {
        Some((albedo, normal)) if settings.denoise => {
            crate::denoise::denoise_frame(&mut frame, albedo, normal)?
        }
        Some((albedo, normal)) => crate::denoise::keep_guides(&mut frame, albedo, normal),
        None => {}
    }
    Ok(frame)
}

/// Refuses denoising before anything renders where it cannot be done: under an integrator
/// that makes no guides, or where OIDN cannot be opened.
pub fn check_denoisable(scene: &Scene, settings: &RenderSettings) -> Result<()> {
    let spec = scene.integrator.spec();
    if settings.aov.is_none() && !spec.guides {
        return Err(crate::error::Error::Denoiser {
            reason: format!(
                "the {} integrator makes no denoising guides (`path` does)",
                spec.name
            ),
            missing: true,
        });
    }
    crate::denoise::check_available()
}

/// The rows of a CPU frame, rendered in parallel.
struct Rows<'a> {
    width: u32,
    height: u32,
    /// Once set, rows not yet started are filled with `T::default()` instead (and not
    /// reported).
    cancel: &'a AtomicBool,
    /// Whether the rows count their (ray, ball) pairs.
    count_pairs: bool,
    /// Called with each row's counts when it is done.
    finish_row: &'a (dyn Fn(TraceCounts) + Sync),
}

impl Rows<'_> {
    /// Every pixel by `render_pixel(x, y)`, rows in parallel; each row's counts (taken from
    /// its thread's, [`crate::counts`]) go to `finish_row`.
    fn render<T: Send + Default>(&self, render_pixel: &(dyn Fn(u32, u32) -> T + Sync)) -> Vec<T> {
        let width = self.width;
        (0..self.height)
            .into_par_iter()
            .flat_map_iter(|y| {
                if self.cancel.load(Ordering::Relaxed) {
                    return (0..width).map(|_| T::default()).collect();
                }
                // What the thread counted before the row is not the row's: kept aside, and
                // given back after.
                let before = take_counts();
                let row: Vec<T> = with_pair_counting(self.count_pairs, || {
                    (0..width).map(|x| render_pixel(x, y)).collect()
                });
                (self.finish_row)(take_counts());
                add_counts(before);
                row
            })
            .collect()
    }
}

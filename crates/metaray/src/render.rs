//! Frames: the image settings, the pixel sampler, and the CPU's frame (rayon over rows).

use crate::bvh::Bvh;
use crate::error::Result;
use crate::frame::{Aov, Frame, FrameImage, RenderSettings};
use crate::integrator::aov::{ambient_occlusion, first_albedo};
use crate::integrator::path::{path_radiance, Sampler};
use crate::integrator::{whitted::radiance, ShadeContext};
use crate::scene::{Integrator, Scene};
use crate::trace::{closest_hit, is_inside, surface_sample};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

/// `Err(Cancelled)` once `cancel` is set.
pub fn check_cancel(cancel: &AtomicBool) -> Result<()> {
    if cancel.load(Ordering::Relaxed) {
        Err(crate::Error::Cancelled)
    } else {
        Ok(())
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
    let start = Instant::now();
    let (width, height) = (settings.width, settings.height);
    let frame = scene.camera.frame(width, height);
    let camera_inside = is_inside(bvh, frame.origin());
    let focus_distance = scene.focus_distance();
    // Sample `s` of pixel (x, y) under the path sampler: its jitter, its point on the lens, and
    // the sampler drawn that far (the path integrator's and the ao and albedo buffers' rays).
    let sample_ray = |x: u32, y: u32, s: u32, seed: u32| {
        let mut sampler = Sampler::new(x, y, s, seed);
        let (dx, dy) = sampler.next_2d();
        let (px, py) = (x as f32 + dx, y as f32 + dy);
        let ray = if scene.lens.aperture > 0.0 {
            let u = sampler.next_2d();
            frame.lens_ray(px, py, scene.lens.aperture, focus_distance, u)
        } else {
            frame.ray(px, py)
        };
        (ray, sampler)
    };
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
                    sum += match scene.integrator {
                        Integrator::Whitted => {
                            let (dx, dy) = pixel_sample(x, y, s, settings.spp);
                            let ray = frame.ray(x as f32 + dx, y as f32 + dy);
                            radiance(&ctx, &ray, 0, camera_inside, 1.0, rays)
                        }
                        Integrator::Path { seed } => {
                            let (ray, mut sampler) = sample_ray(x, y, s, seed);
                            path_radiance(&ctx, &ray, camera_inside, &mut sampler, rays)
                        }
                    };
                }
                sum / settings.spp as f32
            },
        )),
        Some(aov @ (Aov::Ao | Aov::Albedo)) => {
            // Over the frame's samples, jittered (and through the lens) as the path tracer's.
            let seed = match scene.integrator {
                Integrator::Path { seed } => seed,
                Integrator::Whitted => 0,
            };
            let ao_distance = scene.ao_distance();
            let spp = settings.spp;
            if aov == Aov::Ao {
                FrameImage::Ao(render_rows(
                    width,
                    height,
                    cancel,
                    &finish_row,
                    &|x, y, rays| {
                        let sum: f32 = (0..spp)
                            .map(|s| {
                                let (ray, mut sampler) = sample_ray(x, y, s, seed);
                                ambient_occlusion(
                                    &ctx,
                                    &ray,
                                    camera_inside,
                                    ao_distance,
                                    &mut sampler,
                                    rays,
                                )
                            })
                            .sum();
                        sum / spp as f32
                    },
                ))
            } else {
                FrameImage::Albedo(render_rows(
                    width,
                    height,
                    cancel,
                    &finish_row,
                    &|x, y, rays| {
                        let sum: Vec3 = (0..spp)
                            .map(|s| {
                                first_albedo(
                                    &ctx,
                                    &sample_ray(x, y, s, seed).0,
                                    camera_inside,
                                    rays,
                                )
                            })
                            .sum();
                        sum / spp as f32
                    },
                ))
            }
        }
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
                Aov::Ao | Aov::Albedo => unreachable!("rendered above"),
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

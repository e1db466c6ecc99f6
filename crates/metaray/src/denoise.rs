//! Denoising a path-traced frame with Intel Open Image Denoise 2: its `RT` filter over the
//! radiance, guided by the albedo and normal of each sample's first vertex that is not a perfect
//! mirror or refraction ([`crate::integrator::path::Guides`]), the guides prefiltered as OIDN's
//! manual advises for final frames. OIDN is opened at run time ([`metaray_oidn`]), so a build
//! without it renders everything but `denoise`, which is refused up front with how to get it.

use crate::error::{Error, Result};
use crate::frame::{Frame, FrameImage, Noisy};
use glam::Vec3;
use std::time::Instant;

/// Refuses a job that asks for denoising where OIDN cannot be opened, before anything renders:
/// the error says where it was looked for and how to install it.
pub fn check_available() -> Result<()> {
    metaray_oidn::load()
        .map(|_| ())
        .map_err(|e| Error::Denoiser {
            reason: e.to_string(),
            missing: true,
        })
}

/// The denoised radiance of a `width` × `height` frame from its raw radiance and guides (one
/// value a pixel, rows from the top).
pub fn denoise(
    width: u32,
    height: u32,
    radiance: &[Vec3],
    albedo: &[Vec3],
    normal: &[Vec3],
) -> Result<Vec<Vec3>> {
    let oidn = metaray_oidn::load().map_err(|e| Error::Denoiser {
        reason: e.to_string(),
        missing: true,
    })?;
    let flat = |v: &[Vec3]| -> Vec<f32> { v.iter().flat_map(|p| p.to_array()).collect() };
    let color = flat(radiance);
    let mut albedo = flat(albedo);
    let mut normal = flat(normal);
    let mut output = vec![0.0; color.len()];
    let mut images = metaray_oidn::Images {
        width: width as usize,
        height: height as usize,
        color: &color,
        albedo: Some(&mut albedo),
        normal: Some(&mut normal),
        clean_aux: true,
        quality: metaray_oidn::Quality::High,
        // The guides' prefilters at high quality took 4.9 s each on a 1280×720 frame (2 cores),
        // twice the main filter; at fast 2.8 s (docs/performance.md).
        prefilter_quality: metaray_oidn::Quality::Fast,
    };
    oidn.denoise(&mut images, &mut output)
        .map_err(|e| Error::Denoiser {
            reason: e.to_string(),
            missing: matches!(e, metaray_oidn::Error::NotFound { .. }),
        })?;
    Ok(output
        .chunks_exact(3)
        .map(|c| Vec3::new(c[0], c[1], c[2]))
        .collect())
}

/// Replaces a shaded frame's radiance by its denoised self, keeping the raw radiance and the
/// guides in [`Frame::noisy`].
pub fn denoise_frame(frame: &mut Frame, albedo: Vec<Vec3>, normal: Vec<Vec3>) -> Result<()> {
    let FrameImage::Shaded(radiance) = &mut frame.image else {
        return Err(Error::Denoiser {
            reason: "only a shaded frame is denoised, not an AOV".into(),
            missing: false,
        });
    };
    let start = Instant::now();
    let denoised = denoise(frame.width, frame.height, radiance, &albedo, &normal)?;
    let raw = std::mem::replace(radiance, denoised);
    frame.noisy = Some(Noisy {
        radiance: raw,
        albedo,
        normal,
        denoise_ms: start.elapsed().as_secs_f64() * 1e3,
    });
    Ok(())
}

/// Keeps a shaded frame's guides beside it, undenoised ([`RenderSettings::guides`]): `noisy`
/// holds the image as it is and the guides, for a caller that denoises later.
///
/// [`RenderSettings::guides`]: crate::frame::RenderSettings::guides
pub fn keep_guides(frame: &mut Frame, albedo: Vec<Vec3>, normal: Vec<Vec3>) {
    if let FrameImage::Shaded(radiance) = &frame.image {
        frame.noisy = Some(Noisy {
            radiance: radiance.clone(),
            albedo,
            normal,
            denoise_ms: 0.0,
        });
    }
}

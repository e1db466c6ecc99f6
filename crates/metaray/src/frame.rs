//! What a frame is: the settings it is rendered with ([`RenderSettings`], an [`Aov`] instead
//! of the shaded image) and its pixels ([`Frame`]). Plain data that the tracer, the writers and
//! every front end share.

use crate::error::{Error, Result};
use glam::Vec3;

/// An auxiliary buffer written instead of the shaded image, from one ray per pixel center.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// 255 where the primary ray hits a metaball, 0 elsewhere.
    Mask,
    /// Distance along the primary ray (+inf for a miss).
    Depth,
    /// Outward unit normal at the primary hit.
    Normal,
    /// Ambient occlusion: the cosine-weighted fraction of directions from the first hit that
    /// meet nothing within the scene's `ao_distance` (1 where the ray misses), over the
    /// frame's samples.
    Ao,
    /// The first hit's albedo: the balls' colour (white for glass), the ground's checker
    /// (black where the ray misses), over the frame's samples.
    Albedo,
}

impl Aov {
    /// Parses one of [`Aov::NAMES`].
    pub fn from_name(name: &str) -> Option<Aov> {
        match name {
            "mask" => Some(Aov::Mask),
            "depth" => Some(Aov::Depth),
            "normal" => Some(Aov::Normal),
            "ao" => Some(Aov::Ao),
            "albedo" => Some(Aov::Albedo),
            _ => None,
        }
    }

    /// The names [`Aov::from_name`] takes.
    pub const NAMES: [&'static str; 5] = ["mask", "depth", "normal", "ao", "albedo"];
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
    /// Denoise the shaded image ([`crate::denoise`]); the raw one is kept beside it
    /// ([`Frame::noisy`]).
    pub denoise: bool,
    /// Make the denoiser's guides beside the shaded image without denoising it: `Frame::noisy`
    /// then carries the raw image and its guides, for a caller that denoises later (a viewer
    /// that accumulates passes). The path integrator's frames only.
    pub guides: bool,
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
            denoise: false,
            guides: false,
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
    /// Ambient occlusion in [0, 1].
    Ao(Vec<f32>),
    /// Linear RGB albedo.
    Albedo(Vec<Vec3>),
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
    /// What the CPU's tracer did for it, merged from its rows' threads ([`crate::counts`]); zero
    /// from a device.
    pub counts: crate::counts::TraceCounts,
    /// Milliseconds spent tracing.
    pub trace_ms: f64,
    /// The passes of the same frame for OpenEXR output, in the order of [`EXR_LAYERS`] (see
    /// [`with_exr_layers`]).
    pub layers: Option<Box<[Frame; 4]>>,
    /// A denoised frame's raw radiance, and what denoising cost.
    pub noisy: Option<Noisy>,
}

/// What a denoised frame keeps of its raw self.
#[derive(Clone, Debug)]
pub struct Noisy {
    /// The radiance before denoising (linear RGB).
    pub radiance: Vec<Vec3>,
    /// The denoiser's albedo guide (means over the pixel's samples).
    pub albedo: Vec<Vec3>,
    /// The denoiser's normal guide (means over the pixel's samples).
    pub normal: Vec<Vec3>,
    /// Milliseconds in the denoiser (its prefilters included).
    pub denoise_ms: f64,
}

/// The AOVs an OpenEXR frame carries beside its colour: `Z`, `N.X/N.Y/N.Z`, `AO` and
/// `albedo.R/G/B` (the last two for a denoiser downstream).
pub const EXR_LAYERS: [Aov; 4] = [Aov::Depth, Aov::Normal, Aov::Ao, Aov::Albedo];

/// Renders the passes of [`EXR_LAYERS`] of a shaded frame with `render` (the frame's settings
/// with that AOV) and attaches them, so that the frame can be written as OpenEXR.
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
    let [depth, normal, ao, albedo] = EXR_LAYERS;
    frame.layers = Some(Box::new([
        pass(depth)?,
        pass(normal)?,
        pass(ao)?,
        pass(albedo)?,
    ]));
    Ok(frame)
}

//! Helpers for tests and benchmarks, not for rendering: seeded random scenes and rays, the
//! dense-stepping reference they are compared with, synthetic workloads shaped like users' data,
//! and POV-Ray as the reference renderer.

pub mod check;
pub mod povray;
pub mod workload;

/// The first frame `job` renders on the CPU, as its sink receives it (panics on an error: for
/// tests).
pub fn first_frame(job: &crate::job::RenderJob) -> crate::frame::Frame {
    use crate::backend::{Backend, FnSink};
    let mut frames = Vec::new();
    crate::render::CpuBackend
        .render_frames(
            job,
            &mut FnSink(|_, f| {
                frames.push(f);
                Ok(())
            }),
        )
        .expect("the job renders");
    frames.remove(0)
}

/// The relative MSE of `image` against `reference` (per channel, (x − y)² / (y² + 0.01)), the
/// measure of denoisers' papers: bright pixels do not drown the rest.
pub fn relative_mse(image: &[glam::Vec3], reference: &[glam::Vec3]) -> f64 {
    assert_eq!(image.len(), reference.len());
    let mut sum = 0.0;
    for (x, y) in image.iter().zip(reference) {
        for k in 0..3 {
            let (x, y) = (f64::from(x[k]), f64::from(y[k]));
            sum += (x - y).powi(2) / (y * y + 0.01);
        }
    }
    sum / (3 * image.len()) as f64
}

/// The linear RGB of an OpenEXR image (its `R`, `G` and `B` channels), such as a committed
/// reference.
pub fn exr_rgb(path: &std::path::Path) -> crate::Result<Vec<glam::Vec3>> {
    let channels = crate::image::read_exr_channels(path)?;
    let channel = |name: &str| {
        channels
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, values)| values)
            .ok_or_else(|| crate::Error::InvalidParameter {
                name: "reference".into(),
                value: path.display().to_string(),
                reason: format!("it has no {name} channel"),
            })
    };
    let (r, g, b) = (channel("R")?, channel("G")?, channel("B")?);
    Ok((0..r.len())
        .map(|i| glam::Vec3::new(r[i], g[i], b[i]))
        .collect())
}

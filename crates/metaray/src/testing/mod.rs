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

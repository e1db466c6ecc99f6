//! metaray: direct ray tracing of large, changing sets of metaballs.
//!
//! Implements, and goes past, Gourmel et al., "BVH for efficient raytracing of dynamic metaballs
//! on GPU" (SIGGRAPH 2009): a BVH rebuilt every frame (binned SAH after Wald 2007) over the balls'
//! supports; per ray, a sweep over the balls in the order the ray enters them, sampling the
//! field at entries, center projections (the paper's candidates) and exits, refined by a
//! bracketing secant. Instead of the paper's per-leaf duplicates, which dominate dense data, the
//! sweep reads only the balls before the hit ([`trace`]). Kernels include Wyvill's soft objects
//! (1986).
//!
//! ```
//! use metaray::{bvh, model::Ball, kernel::Kernel, geometry::Ray, trace};
//! use glam::Vec3;
//!
//! let balls = vec![Ball::new(Vec3::ZERO, 2.0, 1.0), Ball::new(Vec3::new(1.5, 0.0, 0.0), 2.0, 1.0)];
//! let bvh = bvh::build(balls, Kernel::Povray, 0.5, &bvh::BuildParams::fast()).unwrap();
//! let ray = Ray::new(Vec3::new(0.0, 0.0, 10.0), Vec3::NEG_Z);
//! let hit = trace::closest_hit(&bvh, &ray, 0.0, f32::INFINITY, false).unwrap();
//! assert!(hit.t > 8.0 && hit.t < 10.0);
//! ```

#![warn(missing_docs)]

pub mod backend;
pub mod budget;
pub mod bvh;
pub mod camera;
pub mod counts;
pub mod denoise;
pub mod error;
pub mod frame;
pub mod geometry;
pub mod image;
pub mod input;
pub mod integrator;
pub mod job;
pub mod kernel;
pub mod light;
pub mod model;
pub mod particles;
pub mod random;
pub mod render;
pub mod scene;
pub mod scene_file;
pub mod sequence;
pub mod settings;
pub mod shading;
#[cfg(feature = "testing")]
pub mod testing;
pub mod trace;

pub use error::{Error, Result};

/// Most worker threads a render may ask for: past this a pool spends seconds starting threads
/// and no machine has the cores.
pub const MAX_THREADS: usize = 1024;

/// Why `threads` worker threads cannot be used, or `None` when they can (1..=[`MAX_THREADS`]).
pub fn threads_problem(threads: usize) -> Option<String> {
    match threads {
        0 => Some("must be at least 1".into()),
        n if n > MAX_THREADS => Some(format!("at most {MAX_THREADS}")),
        _ => None,
    }
}

/// A list of names for a message: `"a, b or c"`.
///
/// ```
/// assert_eq!(metaray::one_of(&["povray", "wyvill", "cubic"]), "povray, wyvill or cubic");
/// assert_eq!(metaray::one_of(&["mask"]), "mask");
/// ```
pub fn one_of(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [only] => only.to_string(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

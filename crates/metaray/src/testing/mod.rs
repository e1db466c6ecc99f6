//! Helpers for tests and benchmarks, not for rendering: seeded random scenes and rays, the
//! dense-stepping reference they are compared with, synthetic workloads shaped like users' data,
//! and POV-Ray as the reference renderer.

pub mod check;
pub mod povray;
pub mod workload;

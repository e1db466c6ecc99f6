//! The built-in demos after the paper's figures: swirling clusters of balls whose motion is a
//! closed form of time (the GPU's twin is shaders/animate.wgsl), framed by a fixed camera.

use super::{default_lights, Ground, Scene};
use crate::camera::Camera;
use crate::geometry::Aabb;
use crate::kernel::Kernel;
use crate::model::Ball;
use crate::random::SplitMix64;
use glam::Vec3;

/// The built-in demos, after the three figures of Gourmel et al. 2009.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Demo {
    /// 1000 balls, 640×480, shadows and 3 mirror levels, 1 ray per pixel.
    Paper1k,
    /// 3000 balls, 1600×1200, 4 rays per pixel.
    Paper3k,
    /// 200 000 balls, 1600×1200, 4 rays per pixel.
    Paper200k,
    /// 1 000 000 balls of the same swirling clusters, 640×480, 1 ray per pixel, shadows without
    /// mirrors: past the paper's limit, the GPU build's target scene.
    Sparse1m,
}

impl Demo {
    /// All demos.
    pub const ALL: [Demo; 4] = [
        Demo::Paper1k,
        Demo::Paper3k,
        Demo::Paper200k,
        Demo::Sparse1m,
    ];

    /// Their names, in the order of [`Demo::ALL`] (for messages: see [`crate::one_of`]).
    pub const NAMES: [&'static str; 4] = ["paper-1k", "paper-3k", "paper-200k", "sparse-1m"];

    /// Name on the command line.
    pub fn name(self) -> &'static str {
        Demo::NAMES[self as usize]
    }

    /// Parses a name printed by [`Demo::name`].
    pub fn from_name(name: &str) -> Option<Demo> {
        Demo::ALL.into_iter().find(|d| d.name() == name)
    }

    /// Number of balls.
    pub fn ball_count(self) -> usize {
        match self {
            Demo::Paper1k => 1000,
            Demo::Paper3k => 3000,
            Demo::Paper200k => 200_000,
            Demo::Sparse1m => 1_000_000,
        }
    }

    /// The paper's image settings for this figure (shaded, no AOV).
    pub fn render_settings(self) -> crate::frame::RenderSettings {
        let (width, height, spp, max_depth) = match self {
            Demo::Paper1k => (640, 480, 1, 3),
            Demo::Paper3k | Demo::Paper200k => (1600, 1200, 4, 3),
            Demo::Sparse1m => (640, 480, 1, 0),
        };
        crate::frame::RenderSettings {
            width,
            height,
            spp,
            max_depth,
            aov: None,
            denoise: false,
            guides: false,
        }
    }

    /// The scene at `time` seconds: deterministic, so a frame is reproducible from its time.
    pub fn scene(self, time: f32, aspect: f32) -> Scene {
        let balls = swirling_clusters(self.ball_count(), demo_seed(self.ball_count()), time);
        self.scene_with_balls(balls, aspect)
    }

    /// The demo's motion parameters (animated by [`animate_swirl`] or on the GPU).
    pub fn swirl(self) -> Vec<SwirlBall> {
        swirl_parameters(self.ball_count(), demo_seed(self.ball_count()))
    }

    /// The demo's camera: it frames a fixed, time-independent box so that animations do not
    /// jitter.
    pub fn camera(self, aspect: f32) -> Camera {
        Camera::framing(&demo_bounds(self.ball_count()), aspect)
    }

    /// The demo's scene (camera, lights, ground) around balls animated elsewhere.
    pub fn scene_with_balls(self, balls: Vec<Ball>, aspect: f32) -> Scene {
        let mut scene = Scene::around(balls, Kernel::Povray, 0.5, aspect);
        let bounds = demo_bounds(self.ball_count());
        scene.camera = self.camera(aspect);
        scene.lights = default_lights(&bounds);
        scene.ground = Some(Ground::at(bounds.min.y, bounds.diagonal()));
        scene
    }
}

/// The seed the demos use for `count` balls.
pub fn demo_seed(count: usize) -> u64 {
    0x006d_6574_6172_6179 ^ count as u64
}

/// Edge length of the cube the demo blobs move in; grows with the count to keep density fixed.
fn demo_extent(count: usize) -> f32 {
    16.0 * (count as f32 / 1000.0).cbrt()
}

/// The fixed box a demo of `count` balls moves in (the camera frames it).
pub fn demo_bounds(count: usize) -> Aabb {
    let half = demo_extent(count) * 0.5 + 3.0;
    Aabb::new(
        Vec3::new(-half, -1.0, -half),
        Vec3::new(half, demo_extent(count) + 4.0, half),
    )
}

/// One demo ball's motion: a closed form of time, evaluated by [`animate_swirl`] on the CPU and
/// by `shaders/animate.wgsl` on the GPU.
///
/// Keep in sync with crates/metaray-gpu/shaders/animate.wgsl (`SwirlBall`); the GPU crate's
/// layout test checks it through naga.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(16))]
pub struct SwirlBall {
    /// The cluster's resting center.
    pub base: [f32; 3],
    /// Support radius of the ball.
    pub support_radius: f32,
    /// Angular frequencies of the cluster's Lissajous drift per axis.
    pub frequency: [f32; 3],
    /// Radius of the ball's orbit around the cluster center.
    pub orbit_radius: f32,
    /// Phases of the drift per axis.
    pub phase: [f32; 3],
    /// Polar angle of the orbit.
    pub inclination: f32,
    /// Linear RGB color.
    pub color: [f32; 3],
    /// Signed angular speed of the orbit (radians per second).
    pub angular_speed: f32,
    /// Azimuth at time 0.
    pub azimuth: f32,
    /// Signed strength.
    pub strength: f32,
    /// Padding to a multiple of 16 bytes.
    pub padding: [f32; 2],
}

/// Amplitude of the clusters' drift.
pub const DRIFT_AMPLITUDE: f32 = 1.5;

/// The motion of the demos' balls: clusters of ~40 balls that swirl around centers drifting on
/// Lissajous paths, so blobs merge and split over time.
pub fn swirl_parameters(count: usize, seed: u64) -> Vec<SwirlBall> {
    let mut rng = SplitMix64(seed);
    let extent = demo_extent(count);
    let clusters = (count / 40).max(1);
    let palette = [
        [0.85, 0.2, 0.15],
        [0.15, 0.55, 0.9],
        [0.95, 0.75, 0.15],
        [0.2, 0.75, 0.35],
        [0.75, 0.3, 0.8],
        [0.9, 0.9, 0.9],
    ];
    // Per cluster: base, frequency, phase, color.
    type Cluster = ([f32; 3], [f32; 3], [f32; 3], [f32; 3]);
    let centers: Vec<Cluster> = (0..clusters)
        .map(|k| {
            let base = [
                rng.range(-0.5, 0.5) * extent,
                rng.range(0.15, 0.85) * extent,
                rng.range(-0.5, 0.5) * extent,
            ];
            let frequency = [
                rng.range(0.2, 0.6),
                rng.range(0.2, 0.6),
                rng.range(0.2, 0.6),
            ];
            let phase = [
                rng.range(0.0, 6.3),
                rng.range(0.0, 6.3),
                rng.range(0.0, 6.3),
            ];
            (base, frequency, phase, palette[k % palette.len()])
        })
        .collect();
    (0..count)
        .map(|i| {
            let (base, frequency, phase, color) = centers[i % clusters];
            let orbit_radius = rng.range(0.2, 2.2);
            let inclination = rng.range(0.3, 2.8);
            let angular_speed = rng.range(0.4, 1.2) * if rng.next_f32() < 0.5 { -1.0 } else { 1.0 };
            let azimuth = rng.range(0.0, 6.3);
            let support_radius = rng.range(0.9, 1.3);
            SwirlBall {
                base,
                support_radius,
                frequency,
                orbit_radius,
                phase,
                inclination,
                color,
                angular_speed,
                azimuth,
                strength: 1.0,
                padding: [0.0; 2],
            }
        })
        .collect()
}

/// The balls of a swirl at `time`: the CPU reference of the GPU's `animate` shader.
pub fn animate_swirl(swirl: &[SwirlBall], time: f32) -> Vec<Ball> {
    swirl.iter().map(|s| swirl_ball_at(s, time)).collect()
}

/// One ball of a swirl at `time`.
#[inline]
pub fn swirl_ball_at(s: &SwirlBall, time: f32) -> Ball {
    let drift = Vec3::new(
        (s.frequency[0] * time + s.phase[0]).sin(),
        (s.frequency[1] * time + s.phase[1]).sin() * 0.5,
        (s.frequency[2] * time + s.phase[2]).sin(),
    ) * DRIFT_AMPLITUDE;
    let azimuth = s.azimuth + s.angular_speed * time;
    let offset = Vec3::new(
        s.inclination.sin() * azimuth.cos(),
        s.inclination.cos(),
        s.inclination.sin() * azimuth.sin(),
    ) * s.orbit_radius;
    // Balls stay above the ground plane at y = 0 (their centers, not their supports).
    let center =
        (Vec3::from_array(s.base) + drift + offset).max(Vec3::new(f32::MIN, 0.0, f32::MIN));
    Ball::new(center, s.support_radius, s.strength).with_color(s.color)
}

/// The demos' balls at `time` (see [`swirl_parameters`]).
pub fn swirling_clusters(count: usize, seed: u64, time: f32) -> Vec<Ball> {
    animate_swirl(&swirl_parameters(count, seed), time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demos_are_deterministic_and_animated() {
        let a = Demo::Paper1k.scene(1.5, 4.0 / 3.0);
        let b = Demo::Paper1k.scene(1.5, 4.0 / 3.0);
        let c = Demo::Paper1k.scene(2.0, 4.0 / 3.0);
        assert_eq!(a.balls.len(), 1000);
        assert_eq!(a.balls, b.balls);
        assert_ne!(a.balls, c.balls);
        assert!(a.validate().is_ok());
        assert_eq!(Demo::from_name("paper-200k"), Some(Demo::Paper200k));
        assert_eq!(Demo::from_name("sparse-1m"), Some(Demo::Sparse1m));
    }
}

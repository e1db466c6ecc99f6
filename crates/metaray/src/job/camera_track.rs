//! The camera of each frame: the source's framing with the job's fields, or keyframes.

use crate::camera::Camera;
use crate::settings::CameraKeyframe;
use glam::Vec3;

/// The camera of each frame.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraTrack {
    /// Fields replacing the source's camera (a demo's fixed framing, or one framing the first
    /// frame's balls).
    pub position: Option<Vec3>,
    /// Target.
    pub look_at: Option<Vec3>,
    /// Up direction.
    pub up: Option<Vec3>,
    /// Field of view.
    pub fov: Option<f32>,
    /// Keyframes over frame numbers (interpolated linearly, held outside); empty: fixed.
    pub keyframes: Vec<CameraKeyframe>,
}

impl CameraTrack {
    /// The fixed camera: `source` with the track's fields.
    pub fn fixed(&self, source: Camera) -> Camera {
        Camera {
            position: self.position.unwrap_or(source.position),
            look_at: self.look_at.unwrap_or(source.look_at),
            up: self.up.unwrap_or(source.up),
            fov_y_degrees: self.fov.unwrap_or(source.fov_y_degrees),
        }
    }

    /// The camera at (fractional) frame `frame`: the keyframes interpolated linearly between
    /// two, held before the first and after the last; `fixed` without keyframes, and for the
    /// up vector and field of view a keyframe leaves out.
    pub fn at(&self, frame: f32, fixed: Camera) -> Camera {
        if self.keyframes.is_empty() {
            return fixed;
        }
        let mut keys = self.keyframes.clone();
        keys.sort_by_key(|k| k.frame);
        let camera_of = |k: &CameraKeyframe| Camera {
            position: Vec3::from_array(k.position),
            look_at: Vec3::from_array(k.look_at),
            up: k.up.map_or(fixed.up, Vec3::from_array),
            fov_y_degrees: k.fov.unwrap_or(fixed.fov_y_degrees),
        };
        match keys.iter().position(|k| k.frame as f32 > frame) {
            Some(0) => camera_of(&keys[0]),
            None => camera_of(keys.last().expect("keyframes are not empty")),
            Some(i) => {
                let (a, b) = (&keys[i - 1], &keys[i]);
                let t = (frame - a.frame as f32) / (b.frame - a.frame) as f32;
                let (ca, cb) = (camera_of(a), camera_of(b));
                Camera {
                    position: ca.position.lerp(cb.position, t),
                    look_at: ca.look_at.lerp(cb.look_at, t),
                    up: ca.up.lerp(cb.up, t),
                    fov_y_degrees: ca.fov_y_degrees + (cb.fov_y_degrees - ca.fov_y_degrees) * t,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_interpolate_and_hold() {
        let key = |frame, position: [f32; 3], look_at, fov| CameraKeyframe {
            frame,
            position,
            look_at,
            up: None,
            fov,
        };
        let track = CameraTrack {
            position: None,
            look_at: None,
            up: None,
            fov: Some(30.0),
            keyframes: vec![
                key(10, [10.0, 0.0, 0.0], [0.0, 2.0, 0.0], Some(50.0)),
                key(0, [0.0, 0.0, 10.0], [0.0, 0.0, 0.0], None),
            ],
        };
        let source = Camera::framing(&crate::geometry::Aabb::new(Vec3::ZERO, Vec3::ONE), 1.0);
        let fixed = track.fixed(source);
        assert_eq!(fixed.fov_y_degrees, 30.0);
        let mid = track.at(5.0, fixed);
        assert_eq!(mid.position, Vec3::new(5.0, 0.0, 5.0));
        assert_eq!(mid.look_at, Vec3::new(0.0, 1.0, 0.0));
        assert_eq!(mid.fov_y_degrees, 40.0);
        assert_eq!(track.at(-3.0, fixed).position, Vec3::new(0.0, 0.0, 10.0));
        assert_eq!(track.at(99.0, fixed).fov_y_degrees, 50.0);
        let still = CameraTrack {
            keyframes: Vec::new(),
            ..track
        };
        assert_eq!(still.at(5.0, fixed), fixed);
    }
}

//! How mouse input moves the camera: orbit around the point looked at, pan in the image plane,
//! zoom toward it. Pure functions of the camera, so that a test can predict where a scripted
//! drag puts the camera and render that camera with `metaray render`.

use glam::{Quat, Vec3};
use metaray::camera::Camera;

/// Radians of orbit per pixel of drag.
pub const ORBIT_RADIANS_PER_PIXEL: f32 = 0.01;

/// Factor on the distance to the point looked at per wheel line (toward it for positive lines).
pub const ZOOM_PER_LINE: f32 = 0.9;

/// Closest angle, in radians, that an orbit lets the view direction come to the up direction.
const POLE_MARGIN: f32 = 0.02;

/// The camera orbited around its `look_at` by a drag of `(dx, dy)` pixels: right turns the
/// scene to the right (the eye moves left around the up axis), down tilts it toward the viewer
/// (the eye moves up). The eye keeps its distance; it stops short of the poles.
pub fn orbit(camera: &Camera, dx: f32, dy: f32) -> Camera {
    let up = camera.up.normalize();
    let offset = camera.position - camera.look_at;
    let yawed = Quat::from_axis_angle(up, -dx * ORBIT_RADIANS_PER_PIXEL) * offset;
    // The polar angle from the up axis, moved by the vertical drag and kept off the poles.
    let polar = yawed.normalize().dot(up).clamp(-1.0, 1.0).acos();
    let wanted = (polar - dy * ORBIT_RADIANS_PER_PIXEL)
        .clamp(POLE_MARGIN, std::f32::consts::PI - POLE_MARGIN);
    let right = up.cross(yawed).normalize_or_zero();
    let tilted = if right == Vec3::ZERO {
        yawed
    } else {
        Quat::from_axis_angle(right, polar - wanted) * yawed
    };
    Camera {
        position: camera.look_at + tilted,
        ..*camera
    }
}

/// The camera moved in its image plane by a drag of `(dx, dy)` pixels in an image `height`
/// pixels tall, so that the point under the cursor at the distance looked at stays under it.
pub fn pan(camera: &Camera, dx: f32, dy: f32, height: u32) -> Camera {
    let forward = (camera.look_at - camera.position).normalize();
    let right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    let distance = (camera.look_at - camera.position).length();
    let world_per_pixel =
        2.0 * distance * (camera.fov_y_degrees.to_radians() * 0.5).tan() / height.max(1) as f32;
    let shift = (-dx * right + dy * up) * world_per_pixel;
    Camera {
        position: camera.position + shift,
        look_at: camera.look_at + shift,
        ..*camera
    }
}

/// The camera moved toward its `look_at` by `lines` wheel lines (away for negative lines).
pub fn zoom(camera: &Camera, lines: f32) -> Camera {
    let offset = camera.position - camera.look_at;
    Camera {
        position: camera.look_at + offset * ZOOM_PER_LINE.powf(lines),
        ..*camera
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera {
            position: Vec3::new(0.0, 2.0, 10.0),
            look_at: Vec3::new(0.0, 1.0, 0.0),
            up: Vec3::Y,
            fov_y_degrees: 40.0,
        }
    }

    #[test]
    fn orbit_keeps_the_distance_and_turns_by_the_drag() {
        let before = camera();
        let after = orbit(&before, 50.0, 0.0);
        let distance = |c: &Camera| (c.position - c.look_at).length();
        assert!((distance(&after) - distance(&before)).abs() < 1e-4);
        let (a, b) = (
            before.position - before.look_at,
            after.position - after.look_at,
        );
        let turned = Vec3::new(a.x, 0.0, a.z)
            .normalize()
            .dot(Vec3::new(b.x, 0.0, b.z).normalize())
            .acos();
        assert!((turned - 0.5).abs() < 1e-4, "{turned}");
        // A drag to the right moves the eye to the left (-x seen from +z).
        assert!(after.position.x < 0.0);
        // Height above the target unchanged by a horizontal drag.
        assert!((after.position.y - before.position.y).abs() < 1e-4);
    }

    #[test]
    fn orbit_stops_short_of_the_poles() {
        let mut c = camera();
        for _ in 0..100 {
            c = orbit(&c, 0.0, 100.0);
            c.validate().unwrap();
        }
        let view = (c.look_at - c.position).normalize();
        assert!(view.dot(Vec3::Y).abs() < (1.0 - POLE_MARGIN * POLE_MARGIN * 0.4));
    }

    #[test]
    fn pan_moves_eye_and_target_together_and_zoom_keeps_the_target() {
        let before = camera();
        let after = pan(&before, 10.0, -5.0, 480);
        assert!(
            ((after.position - after.look_at) - (before.position - before.look_at)).length() < 1e-5
        );
        // The scene follows the cursor: a drag to the right moves the camera to the left.
        assert!(after.look_at.x < 0.0);
        let closer = zoom(&before, 2.0);
        assert_eq!(closer.look_at, before.look_at);
        let ratio = (closer.position - closer.look_at).length()
            / (before.position - before.look_at).length();
        assert!((ratio - 0.81).abs() < 1e-5);
    }
}

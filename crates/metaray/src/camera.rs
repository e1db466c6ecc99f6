//! Pinhole camera: right-handed, y up, vertical field of view.

use crate::error::{Error, Result};
use crate::geometry::{Aabb, Ray};
use glam::Vec3;

/// The farthest a camera's position, target or focus may lie from the origin: their squared
/// lengths stay inside f32 (a focus distance of 1e20 gave a white image).
pub const MAX_COORDINATE: f32 = 1e15;

/// A pinhole camera looking from `position` towards `look_at`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye point.
    pub position: Vec3,
    /// Point at the image center.
    pub look_at: Vec3,
    /// Approximate up direction (made orthogonal to the view direction).
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y_degrees: f32,
}

/// A thin lens in front of the pinhole (the path integrator's depth of field): rays leave
/// from a disc of radius `aperture` about the eye and meet where the pinhole ray through the
/// same image point meets the plane of focus, `focus_distance` ahead along the view direction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lens {
    /// The lens's radius in world units; 0 is a pinhole.
    pub aperture: f32,
    /// Distance to the plane in focus; `None`: the distance to `look_at`.
    pub focus_distance: Option<f32>,
}

/// The camera's orthonormal frame and image-plane scale, computed once per frame.
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame {
    origin: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    half_height: f32,
    half_width: f32,
    width: f32,
    height: f32,
}

impl Camera {
    /// Checks that the camera defines a view: finite, distinct eye and target, up not parallel
    /// to the view direction, 0 < fov < 180.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, value: String, reason: &str| {
            Err(Error::InvalidParameter {
                name: name.into(),
                value,
                reason: reason.into(),
            })
        };
        for (name, v) in [
            ("camera_pos", self.position),
            ("look_at", self.look_at),
            ("up", self.up),
        ] {
            if !v.is_finite() {
                return bad(name, format!("{v}"), "must be finite");
            }
            // Beyond this, squared lengths overflow f32 and the view direction is lost (1e30
            // was reported as "up is parallel").
            if v.abs().max_element() > MAX_COORDINATE {
                return bad(
                    name,
                    format!("{v}"),
                    "is too far from the origin (at most 1e15)",
                );
            }
        }
        let forward = self.look_at - self.position;
        if forward.length_squared() <= 0.0 {
            return bad(
                "look_at",
                format!("{}", self.look_at),
                "equals the camera position",
            );
        }
        if forward.normalize().cross(self.up).length_squared() < 1e-12 {
            return bad(
                "up",
                format!("{}", self.up),
                "is parallel to the view direction",
            );
        }
        if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees < 180.0) {
            return bad(
                "fov",
                self.fov_y_degrees.to_string(),
                "must be between 0 and 180 degrees",
            );
        }
        Ok(())
    }

    /// A camera framing a box from the front (+z), slightly above, with a 40° field of view.
    pub fn framing(bounds: &Aabb, aspect: f32) -> Camera {
        let fov_y_degrees = 40.0f32;
        let center = bounds.center();
        let radius = (bounds.diagonal() * 0.5).max(1e-3);
        // Fit the bounding sphere into the narrower of the two fields of view.
        let half_fov_y = (fov_y_degrees.to_radians() * 0.5).tan();
        let half_fov = half_fov_y.min(half_fov_y * aspect).atan();
        let distance = radius / half_fov.sin() * 1.05;
        let direction = Vec3::new(0.0, 0.35, 1.0).normalize();
        Camera {
            position: center + direction * distance,
            look_at: center,
            up: Vec3::Y,
            fov_y_degrees,
        }
    }

    /// The per-frame frame for an image of `width × height` pixels.
    pub fn frame(&self, width: u32, height: u32) -> CameraFrame {
        let forward = (self.look_at - self.position).normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        let half_height = (self.fov_y_degrees.to_radians() * 0.5).tan();
        let aspect = width as f32 / height as f32;
        CameraFrame {
            origin: self.position,
            forward,
            right,
            up,
            half_height,
            half_width: half_height * aspect,
            width: width as f32,
            height: height as f32,
        }
    }
}

impl CameraFrame {
    /// The primary ray through image position `(x, y)` in pixels, `(0, 0)` the top-left corner
    /// of the top-left pixel; pixel centers are at half-integers.
    #[inline]
    pub fn ray(&self, x: f32, y: f32) -> Ray {
        let u = (2.0 * x / self.width - 1.0) * self.half_width;
        let v = (1.0 - 2.0 * y / self.height) * self.half_height;
        Ray::new(self.origin, self.forward + self.right * u + self.up * v)
    }

    /// The ray through image position `(x, y)` from the point of the thin lens that `u`
    /// (two uniform numbers) picks, with the plane of focus at `focus_distance`: concentric
    /// disc sampling (Shirley & Chiu), so that strata on the square stay strata on the disc.
    pub fn lens_ray(
        &self,
        x: f32,
        y: f32,
        aperture: f32,
        focus_distance: f32,
        u: (f32, f32),
    ) -> Ray {
        let pinhole = self.ray(x, y);
        let focus = pinhole.at(focus_distance / pinhole.direction.dot(self.forward));
        let (a, b) = (2.0 * u.0 - 1.0, 2.0 * u.1 - 1.0);
        let (r, phi) = if a == 0.0 && b == 0.0 {
            (0.0, 0.0)
        } else if a.abs() > b.abs() {
            (a, std::f32::consts::FRAC_PI_4 * (b / a))
        } else {
            (
                b,
                std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b),
            )
        };
        let origin = self.origin + (self.right * phi.cos() + self.up * phi.sin()) * (r * aperture);
        Ray::new(origin, focus - origin)
    }

    /// The frame a fraction `s` of the way from `self` to `other` (the camera's motion over a
    /// shutter, short enough for each vector to move linearly): every vector and the image
    /// plane's half sizes blended.
    pub fn lerp(&self, other: &CameraFrame, s: f32) -> CameraFrame {
        CameraFrame {
            origin: self.origin.lerp(other.origin, s),
            forward: self.forward.lerp(other.forward, s),
            right: self.right.lerp(other.right, s),
            up: self.up.lerp(other.up, s),
            half_height: self.half_height + (other.half_height - self.half_height) * s,
            half_width: self.half_width + (other.half_width - self.half_width) * s,
            width: self.width,
            height: self.height,
        }
    }

    /// The eye point.
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Unit right vector of the image plane.
    pub fn right(&self) -> Vec3 {
        self.right
    }

    /// Unit up vector of the image plane.
    pub fn up(&self) -> Vec3 {
        self.up
    }

    /// tan(fov_x / 2): the image plane's half width at distance 1.
    pub fn half_width(&self) -> f32 {
        self.half_width
    }

    /// tan(fov_y / 2): the image plane's half height at distance 1.
    pub fn half_height(&self) -> f32 {
        self.half_height
    }

    /// Horizontal field of view in degrees (POV-Ray's `angle`).
    pub fn fov_x_degrees(&self) -> f32 {
        2.0 * self.half_width.atan().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn center_ray_points_at_target_and_frame_is_right_handed() {
        let camera = Camera {
            position: Vec3::new(0.0, 0.0, 5.0),
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_degrees: 60.0,
        };
        let frame = camera.frame(64, 32);
        let center = frame.ray(32.0, 16.0);
        assert!((center.direction - Vec3::NEG_Z).length() < 1e-6);
        // Right edge of the image is +x when looking down −z with y up.
        assert!(frame.ray(64.0, 16.0).direction.x > 0.0);
        assert!(frame.ray(32.0, 0.0).direction.y > 0.0);
        let top = frame.ray(32.0, 0.0).direction;
        assert!((top.y.atan2(-top.z).to_degrees() - 30.0).abs() < 1e-3);
    }

    /// Every ray of a thin lens through an image point leaves from the lens's disc and passes
    /// through the pinhole ray's point on the plane of focus; the lens covers its disc.
    #[test]
    fn lens_rays_meet_on_the_plane_of_focus() {
        let camera = Camera {
            position: Vec3::new(1.0, 2.0, 5.0),
            look_at: Vec3::new(0.0, 0.5, 0.0),
            up: Vec3::Y,
            fov_y_degrees: 50.0,
        };
        let frame = camera.frame(64, 48);
        let (aperture, focus) = (0.3, 4.0);
        let mut rng = crate::random::SplitMix64(2);
        let mut farthest = 0.0f32;
        for _ in 0..500 {
            let (x, y) = (rng.range(0.0, 64.0), rng.range(0.0, 48.0));
            let pinhole = frame.ray(x, y);
            let target = pinhole.at(focus / pinhole.direction.dot(frame.forward()));
            let ray = frame.lens_ray(x, y, aperture, focus, (rng.next_f32(), rng.next_f32()));
            let offset = ray.origin - frame.origin();
            assert!(offset.dot(frame.forward()).abs() < 1e-5);
            assert!(offset.length() <= aperture * (1.0 + 1e-5));
            farthest = farthest.max(offset.length());
            let t = (target - ray.origin).dot(ray.direction);
            assert!(
                (ray.at(t) - target).length() < 1e-4,
                "{} from the focus",
                (ray.at(t) - target).length()
            );
        }
        assert!(farthest > 0.95 * aperture);
    }

    #[test]
    fn degenerate_cameras_are_refused() {
        let good = Camera {
            position: Vec3::Z,
            look_at: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_degrees: 45.0,
        };
        assert!(good.validate().is_ok());
        assert!(Camera {
            up: Vec3::Z,
            ..good
        }
        .validate()
        .is_err());
        assert!(Camera {
            look_at: Vec3::Z,
            ..good
        }
        .validate()
        .is_err());
        assert!(Camera {
            fov_y_degrees: 180.0,
            ..good
        }
        .validate()
        .is_err());
        assert!(Camera {
            position: Vec3::splat(f32::NAN),
            ..good
        }
        .validate()
        .is_err());
    }
}

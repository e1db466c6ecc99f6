//! Motion blur's clock: how long each frame's shutter stays open and where it lies around the
//! frame's time, and a frame's balls as the moving tree takes them ([`crate::bvh::motion`]):
//! where they are at the shutter's centre, and how far they move while it is open.

use crate::error::{Error, Result};
use crate::model::Ball;
use glam::Vec3;

/// Where the open shutter lies around a frame's time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ShutterPosition {
    /// Centred on it (Blender's default).
    #[default]
    Center,
    /// Opening at it.
    Start,
    /// Closing at it.
    End,
}

impl ShutterPosition {
    /// The position of a `shutter_position` name.
    pub fn from_name(name: &str) -> Option<ShutterPosition> {
        match name {
            "center" => Some(ShutterPosition::Center),
            "start" => Some(ShutterPosition::Start),
            "end" => Some(ShutterPosition::End),
            _ => None,
        }
    }
}

/// Every frame's open shutter, in simulated seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shutter {
    /// How long it stays open: the `shutter` fraction of the frame interval.
    pub open_seconds: f32,
    /// From a frame's time to the open shutter's centre.
    pub centre_offset: f32,
    /// The simulated seconds between two frames.
    pub frame_interval: f32,
}

impl Shutter {
    /// The shutter open for `fraction` (in (0, 1]) of `frame_interval` seconds, at `position`.
    pub fn new(fraction: f32, frame_interval: f32, position: ShutterPosition) -> Shutter {
        let open_seconds = fraction * frame_interval;
        let centre_offset = match position {
            ShutterPosition::Center => 0.0,
            ShutterPosition::Start => 0.5 * open_seconds,
            ShutterPosition::End => -0.5 * open_seconds,
        };
        Shutter {
            open_seconds,
            centre_offset,
            frame_interval,
        }
    }

    /// The simulated times at which the shutter of the frame at `time` opens and closes.
    pub fn opening_and_closing(&self, time: f32) -> (f32, f32) {
        let centre = time + self.centre_offset;
        (
            centre - 0.5 * self.open_seconds,
            centre + 0.5 * self.open_seconds,
        )
    }

    /// Moves `balls` (at the frame's time, moving at `velocities` units per second) to where
    /// they are at the shutter's centre, and returns each one's displacement over the shutter.
    pub fn motion(&self, balls: &mut [Ball], velocities: &[Vec3]) -> Result<Vec<Vec3>> {
        if velocities.is_empty() {
            return Err(Error::InvalidParameter {
                name: "shutter".into(),
                value: format!("{} s open", self.open_seconds),
                reason: "motion blur needs each ball's velocity, and these balls have none".into(),
            });
        }
        if velocities.len() != balls.len() {
            return Err(Error::InvalidParameter {
                name: "velocities".into(),
                value: velocities.len().to_string(),
                reason: format!("there must be one per ball ({} balls)", balls.len()),
            });
        }
        for (ball, v) in balls.iter_mut().zip(velocities) {
            ball.center = (ball.center() + *v * self.centre_offset).to_array();
        }
        Ok(velocities.iter().map(|v| *v * self.open_seconds).collect())
    }

    /// A closed-form motion's velocities over the shutter of the frame at `time`: each ball's
    /// chord from where `at` puts it when the shutter opens to where when it closes, per second.
    pub fn chord_velocities(&self, time: f32, at: impl Fn(f32) -> Vec<Ball>) -> Vec<Vec3> {
        let (opening, closing) = self.opening_and_closing(time);
        at(opening)
            .iter()
            .zip(&at(closing))
            .map(|(a, b)| (b.center() - a.center()) / self.open_seconds)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shutter_lies_where_its_position_says() {
        let at = |p| Shutter::new(0.5, 0.04, p).opening_and_closing(1.0);
        let close = |(a, b): (f32, f32), (c, d): (f32, f32)| {
            assert!(
                (a - c).abs() < 1e-6 && (b - d).abs() < 1e-6,
                "{a} {b} vs {c} {d}"
            )
        };
        close(at(ShutterPosition::Center), (0.99, 1.01));
        close(at(ShutterPosition::Start), (1.0, 1.02));
        close(at(ShutterPosition::End), (0.98, 1.0));
    }

    #[test]
    fn balls_move_to_the_shutters_centre() {
        let shutter = Shutter::new(1.0, 0.5, ShutterPosition::Start);
        let mut balls = vec![Ball::new(Vec3::ZERO, 1.0, 1.0)];
        let moved = shutter.motion(&mut balls, &[Vec3::X * 2.0]).unwrap();
        assert_eq!(balls[0].center(), Vec3::X * 0.5);
        assert_eq!(moved, vec![Vec3::X]);
        assert!(shutter.motion(&mut balls, &[]).is_err());
    }
}

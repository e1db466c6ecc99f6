//! Balls from numpy arrays: the centres, radii, strengths and colours of `metaray.render`, and
//! the ellipsoids its `scales` and `rotations` give, checked as a particle file's columns are.

use crate::{bad, to_py_err};
use glam::Vec3;
use metaray::model::{Ball, BallSet, Ellipsoid};
use metaray::Error;
use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// Balls from the arrays: `positions` (N, 3), `radii` (N,) support radii, optional `strength`
/// (N,) and `colors` (N, 3) linear RGB.
pub(crate) fn balls_from_arrays(
    positions: PyReadonlyArray2<'_, f32>,
    radii: PyReadonlyArray1<'_, f32>,
    strength: Option<PyReadonlyArray1<'_, f32>>,
    colors: Option<PyReadonlyArray2<'_, f32>>,
) -> PyResult<Vec<Ball>> {
    let shape = positions.shape();
    if shape[1] != 3 {
        return Err(bad(format!(
            "positions: expected shape (N, 3), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    let n = shape[0];
    let check_len = |name: &str, len: usize| {
        if len == n {
            Ok(())
        } else {
            Err(bad(format!(
                "{name}: {len} values for {n} positions (expected one per position)"
            )))
        }
    };
    check_len("radii", radii.len())?;
    let p = positions.as_array();
    let r = radii.as_array();
    let s = strength.as_ref().map(|s| s.as_array());
    if let Some(s) = &s {
        check_len("strength", s.len())?;
    }
    let c = colors.as_ref().map(|c| c.as_array());
    if let Some(c) = &c {
        if c.shape() != [n, 3] {
            return Err(bad(format!(
                "colors: expected shape ({n}, 3), got {:?}",
                c.shape()
            )));
        }
    }
    let balls: Vec<Ball> = (0..n)
        .map(|i| {
            let ball = Ball::new(
                Vec3::new(p[[i, 0]], p[[i, 1]], p[[i, 2]]),
                r[i],
                s.as_ref().map_or(1.0, |s| s[i]),
            );
            match &c {
                Some(c) => ball.with_color([c[[i, 0]], c[[i, 1]], c[[i, 2]]]),
                None => ball,
            }
        })
        .collect();
    for (i, ball) in balls.iter().enumerate() {
        ball.validate(i).map_err(|e| match e {
            Error::InvalidBall { index, reason } => bad(format!("ball {index}: {reason}")),
            other => to_py_err(other),
        })?;
    }
    Ok(balls)
}

/// The balls' ellipsoids from `scales` (N, 3), the semi-axes in radii, and `rotations` (N, 4),
/// unit quaternions w, x, y, z (normalised) turning each ball's frame into the world: the meaning
/// of a particle file's `sx, sy, sz` and `qw, qx, qy, qz`. Neither: spheres.
pub(crate) fn shapes_from_arrays(
    balls: Vec<Ball>,
    scales: Option<PyReadonlyArray2<'_, f32>>,
    rotations: Option<PyReadonlyArray2<'_, f32>>,
) -> PyResult<BallSet> {
    if scales.is_none() && rotations.is_none() {
        return Ok(BallSet::spheres(balls));
    }
    let n = balls.len();
    fn view<'a>(
        name: &str,
        a: &'a Option<PyReadonlyArray2<'_, f32>>,
        shape: [usize; 2],
    ) -> PyResult<Option<numpy::ndarray::ArrayView2<'a, f32>>> {
        match a {
            Some(a) if a.shape() != shape => Err(bad(format!(
                "{name}: expected shape ({}, {}), got {:?}",
                shape[0],
                shape[1],
                a.shape()
            ))),
            _ => Ok(a.as_ref().map(|a| a.as_array())),
        }
    }
    let s = view("scales", &scales, [n, 3])?;
    let q = view("rotations", &rotations, [n, 4])?;
    let mut set = BallSet {
        balls,
        shapes: Vec::with_capacity(n),
        velocities: Vec::new(),
    };
    for (i, ball) in set.balls.iter_mut().enumerate() {
        let scale = s
            .as_ref()
            .map_or(Vec3::ONE, |s| Vec3::new(s[[i, 0]], s[[i, 1]], s[[i, 2]]));
        let (w, x, y, z) = q.as_ref().map_or((1.0, 0.0, 0.0, 0.0), |q| {
            (q[[i, 0]], q[[i, 1]], q[[i, 2]], q[[i, 3]])
        });
        let shown = metaray::error::shown;
        let shape = Ellipsoid::checked(ball.support_radius, scale, [w, x, y, z]).map_err(
            |(part, why)| {
                bad(match part {
                    metaray::model::ShapePart::Scales => format!(
                        "scales[{i}] = ({}, {}, {}): {why}",
                        shown(scale.x),
                        shown(scale.y),
                        shown(scale.z)
                    ),
                    metaray::model::ShapePart::Rotation => format!(
                        "rotations[{i}] = ({}, {}, {}, {}): {why}",
                        shown(w),
                        shown(x),
                        shown(y),
                        shown(z)
                    ),
                })
            },
        )?;
        set.shapes.push(shape);
        ball.support_radius *= scale.max_element();
    }
    set.validate().map_err(to_py_err)?;
    Ok(set)
}

/// The balls' velocities (units per second, for motion blur) from `velocities` (N, 3), each
/// finite.
pub(crate) fn velocities_from_array(
    velocities: PyReadonlyArray2<'_, f32>,
    n: usize,
) -> PyResult<Vec<Vec3>> {
    if velocities.shape() != [n, 3] {
        return Err(bad(format!(
            "velocities: expected shape ({n}, 3), got {:?}",
            velocities.shape()
        )));
    }
    let v = velocities.as_array();
    (0..n)
        .map(|i| {
            let velocity = Vec3::new(v[[i, 0]], v[[i, 1]], v[[i, 2]]);
            if velocity.is_finite() {
                Ok(velocity)
            } else {
                let shown = metaray::error::shown;
                Err(bad(format!(
                    "velocities[{i}] = ({}, {}, {}): not finite",
                    shown(velocity.x),
                    shown(velocity.y),
                    shown(velocity.z)
                )))
            }
        })
        .collect()
}

//! Rays and axis-aligned boxes.

use glam::{Vec3, Vec3A, Vec4};

/// An axis-aligned bounding box. An empty box has `min > max`. The corners are SIMD vectors:
/// the builder unions millions of boxes and traversal slab-tests them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3A,
    /// Upper corner.
    pub max: Vec3A,
}

impl Default for Aabb {
    fn default() -> Self {
        Aabb::EMPTY
    }
}

impl Aabb {
    /// The box that contains nothing; the identity of [`Aabb::union`].
    pub const EMPTY: Aabb = Aabb {
        min: Vec3A::splat(f32::INFINITY),
        max: Vec3A::splat(f32::NEG_INFINITY),
    };

    /// The box between two corners.
    #[inline]
    pub fn new(min: Vec3, max: Vec3) -> Aabb {
        Aabb {
            min: min.into(),
            max: max.into(),
        }
    }

    /// The box around a sphere.
    #[inline]
    pub fn around_sphere(center: impl Into<Vec3A>, radius: f32) -> Aabb {
        let center = center.into();
        Aabb {
            min: center - Vec3A::splat(radius),
            max: center + Vec3A::splat(radius),
        }
    }

    /// True when the box holds no point.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    /// Smallest box holding both.
    #[inline]
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    /// Grows the box to hold a point.
    #[inline]
    pub fn grow(&mut self, p: impl Into<Vec3A>) {
        let p = p.into();
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Edge lengths (zero for an empty box).
    #[inline]
    pub fn extent(&self) -> Vec3 {
        (self.max - self.min).max(Vec3A::ZERO).into()
    }

    /// Center point.
    #[inline]
    pub fn center(&self) -> Vec3 {
        ((self.min + self.max) * 0.5).into()
    }

    /// Lower corner as a plain vector.
    #[inline]
    pub fn lower(&self) -> Vec3 {
        self.min.into()
    }

    /// Upper corner as a plain vector.
    #[inline]
    pub fn upper(&self) -> Vec3 {
        self.max.into()
    }

    /// Length of the diagonal (zero for an empty box).
    #[inline]
    pub fn diagonal(&self) -> f32 {
        if self.is_empty() {
            0.0
        } else {
            self.extent().length()
        }
    }

    /// Surface area, the SAH's measure of how likely a ray is to hit the box.
    #[inline]
    pub fn surface_area(&self) -> f32 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.max - self.min;
        2.0 * (e.x * e.y + e.y * e.z + e.z * e.x)
    }

    /// True when the point lies in the closed box.
    #[inline]
    pub fn contains(&self, p: impl Into<Vec3A>) -> bool {
        let p = p.into();
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// True when `other` lies inside this box.
    #[inline]
    pub fn contains_box(&self, other: &Aabb) -> bool {
        other.is_empty() || (other.min.cmpge(self.min).all() && other.max.cmple(self.max).all())
    }

    /// True when the open ball of `radius` around `center` meets the box (closest-point test).
    #[inline]
    pub fn overlaps_sphere(&self, center: impl Into<Vec3A>, radius: f32) -> bool {
        let center = center.into();
        let closest = center.clamp(self.min, self.max);
        (closest - center).length_squared() < radius * radius
    }

    /// Slab test: the parametric interval `[t_enter, t_exit]` of the ray inside the box, clipped
    /// to `[t_min, t_max]`, or `None`.
    #[inline]
    pub fn ray_interval(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
        let t0 = (self.min - ray.origin_simd) * ray.inv_direction;
        let t1 = (self.max - ray.origin_simd) * ray.inv_direction;
        let enter = t0.min(t1).max_element().max(t_min);
        let exit = t0.max(t1).min_element().min(t_max);
        (enter <= exit).then_some((enter, exit))
    }
}

/// A ray `origin + t·direction` with a unit direction.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    /// Start point.
    pub origin: Vec3,
    /// Unit direction.
    pub direction: Vec3,
    /// Component-wise reciprocal of the direction, for slab tests.
    pub inv_direction: Vec3A,
    /// The origin as a SIMD vector, for slab tests.
    pub origin_simd: Vec3A,
    /// The direction as a SIMD vector, for the per-ball chord tests.
    pub direction_simd: Vec3A,
    /// When in the shutter the ray sees the balls, in `[-0.5, 0.5]` of the shutter (0, its
    /// centre, is the still frame's instant): a moving ball is at `center + time·displacement`
    /// ([`crate::bvh::Motion`]). Rays a sample spawns keep its time ([`Ray::spawn`]).
    pub time: f32,
}

impl Ray {
    /// A ray; `direction` is normalized here.
    #[inline]
    pub fn new(origin: Vec3, direction: Vec3) -> Ray {
        let direction = direction.normalize();
        Ray {
            origin,
            direction,
            inv_direction: Vec3A::from(direction).recip(),
            origin_simd: origin.into(),
            direction_simd: direction.into(),
            time: 0.0,
        }
    }

    /// This ray at shutter time `time` (see [`Ray::time`]).
    #[inline]
    pub fn at_time(self, time: f32) -> Ray {
        Ray { time, ..self }
    }

    /// A ray from `origin` along `direction` at this ray's time: the shadow, reflected and
    /// refracted rays of a sample see the balls where its camera ray did.
    #[inline]
    pub fn spawn(&self, origin: Vec3, direction: Vec3) -> Ray {
        Ray::new(origin, direction).at_time(self.time)
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.direction * t
    }
}

/// The square roots of four lanes, correctly rounded as `f32::sqrt` is: the optimiser makes it
/// one `sqrtps` (glam has no lane-wise root, and the crate takes no `unsafe` for the intrinsic).
#[inline]
pub fn sqrt4(v: Vec4) -> Vec4 {
    Vec4::from_array(v.to_array().map(f32::sqrt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_test_handles_axis_parallel_rays() {
        let b = Aabb::new(Vec3::splat(-1.0), Vec3::splat(1.0));
        let r = Ray::new(Vec3::new(-5.0, 0.0, 0.0), Vec3::X);
        assert_eq!(b.ray_interval(&r, 0.0, f32::INFINITY), Some((4.0, 6.0)));
        let miss = Ray::new(Vec3::new(-5.0, 2.0, 0.0), Vec3::X);
        assert_eq!(b.ray_interval(&miss, 0.0, f32::INFINITY), None);
        let inside = Ray::new(Vec3::ZERO, Vec3::Y);
        assert_eq!(
            b.ray_interval(&inside, 0.0, f32::INFINITY),
            Some((0.0, 1.0))
        );
    }

    #[test]
    fn sphere_box_overlap() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        assert!(b.overlaps_sphere(Vec3::new(1.5, 0.5, 0.5), 0.6));
        assert!(!b.overlaps_sphere(Vec3::new(1.5, 1.5, 1.5), 0.8));
        assert!(b.overlaps_sphere(Vec3::new(1.5, 1.5, 1.5), 0.9));
    }
}

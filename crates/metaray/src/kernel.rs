//! Finite-support metaball kernels and their analytic gradients.
//!
//! Every kernel is written as a function of `q = x²`, where `x = |p − c| / R` is the distance to
//! the ball's center in units of its support radius. Working in `q` avoids a square root for the
//! polynomial kernels (all but Wendland and the cubic spline) and keeps the gradient finite at the
//! center. Each kernel satisfies `K(0) = 1` and `K(x ≥ 1) = 0`.
//!
//! Adding a kernel is one enum arm in [`Kernel::value_and_slope`] (plus its name in
//! [`Kernel::ALL`] / [`Kernel::name`]) and a line in the tests below.

/// A metaball falloff function with compact support.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
#[repr(u32)]
pub enum Kernel {
    /// `(1 − x²)²`: exactly POV-Ray's `blob` component, so scenes render alike in both.
    #[default]
    Povray = 0,
    /// Wyvill's soft objects (1986): `1 − 4/9·x⁶ + 17/9·x⁴ − 22/9·x²`.
    Wyvill = 1,
    /// Wendland's C2 function: `(1 − x)⁴·(4x + 1)`.
    Wendland = 2,
    /// The SPH M4 cubic spline (Monaghan), support `R = 2h`, scaled so that `K(0) = 1`.
    Cubic = 3,
}

impl Kernel {
    /// Every kernel, in the order of their numeric codes.
    pub const ALL: [Kernel; 4] = [
        Kernel::Povray,
        Kernel::Wyvill,
        Kernel::Wendland,
        Kernel::Cubic,
    ];

    /// Their names, in the order of [`Kernel::ALL`] (for messages: see [`crate::one_of`]).
    pub const NAMES: [&'static str; 4] = ["povray", "wyvill", "wendland", "cubic"];

    /// The name used on the command line and in scene files.
    pub fn name(self) -> &'static str {
        Kernel::NAMES[self as usize]
    }

    /// Parses a kernel name as printed by [`Kernel::name`].
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }

    /// `K(q)` and `dK/dq` at `q = x²`. Both are zero for `q ≥ 1`.
    ///
    /// The slope is with respect to `q`, so the gradient of `s·K(|p − c|²/R²)` with respect to
    /// `p` is `s · dK/dq · 2(p − c)/R²`.
    #[inline]
    pub fn value_and_slope(self, q: f32) -> (f32, f32) {
        if q >= 1.0 {
            return (0.0, 0.0);
        }
        match self {
            Kernel::Povray => {
                let u = 1.0 - q;
                (u * u, -2.0 * u)
            }
            Kernel::Wyvill => {
                let value = 1.0 + q * (-22.0 / 9.0 + q * (17.0 / 9.0 - q * (4.0 / 9.0)));
                let slope = -22.0 / 9.0 + q * (34.0 / 9.0 - q * (4.0 / 3.0));
                (value, slope)
            }
            Kernel::Wendland => {
                let x = q.sqrt();
                let u = 1.0 - x;
                let u3 = u * u * u;
                // dK/dx = −20·x·(1 − x)³, and dK/dq = dK/dx / (2x).
                (u3 * u * (4.0 * x + 1.0), -10.0 * u3)
            }
            Kernel::Cubic => {
                let x = q.sqrt();
                if x < 0.5 {
                    // 1 − 6x² + 6x³; dK/dx = −12x + 18x² so dK/dq = −6 + 9x.
                    (1.0 - 6.0 * q + 6.0 * q * x, -6.0 + 9.0 * x)
                } else {
                    // 2(1 − x)³; dK/dx = −6(1 − x)² so dK/dq = −3(1 − x)²/x.
                    let u = 1.0 - x;
                    (2.0 * u * u * u, -3.0 * u * u / x)
                }
            }
        }
    }

    /// `K(q)` alone.
    #[inline]
    pub fn value(self, q: f32) -> f32 {
        self.value_and_slope(q).0
    }

    /// The kernel's largest curvature at distance `x` in its unit support: the larger of the
    /// radial second derivative |k″(x)| and the tangential one |k′(x)/x| of k(x) = K(x²), the
    /// eigenvalues of its Hessian. So the Hessian of `s·K(|M·(p − c)|²)` has a norm of at most
    /// `|s|·‖M‖²·curvature(x)` ([`crate::bvh::proven`]). Zero outside the support; every kernel
    /// is C¹ at its edge, so the bound holds across it too.
    pub fn curvature(self, x: f64) -> f64 {
        if x >= 1.0 {
            return 0.0;
        }
        let (tangential, radial) = match self {
            Kernel::Povray => (-4.0 * (1.0 - x * x), -4.0 + 12.0 * x * x),
            Kernel::Wyvill => {
                let q = x * x;
                (
                    -44.0 / 9.0 + q * (68.0 / 9.0 - q * (24.0 / 9.0)),
                    -44.0 / 9.0 + q * (204.0 / 9.0 - q * (120.0 / 9.0)),
                )
            }
            Kernel::Wendland => {
                let u = 1.0 - x;
                (-20.0 * u * u * u, u * u * (80.0 * x - 20.0))
            }
            Kernel::Cubic if x < 0.5 => (-12.0 + 18.0 * x, -12.0 + 36.0 * x),
            Kernel::Cubic => {
                let u = 1.0 - x;
                (-6.0 * u * u / x, 12.0 * u)
            }
        };
        tangential.abs().max(radial.abs())
    }

    /// The distance x (in units of the support radius) at which the kernel falls to `level`,
    /// K(x²) = level, for 0 < level < 1: a lone ball of strength s at threshold T is an exact
    /// sphere of radius R·x at level T/s (`None` when the ball never reaches the threshold).
    ///
    /// In closed form for `povray`, x = √(1 − √level), and for the cubic's outer piece
    /// (level ≤ ¼), x = 1 − ∛(level/2); Wyvill's cubic in x² and Wendland's quintic by
    /// bisection, each kernel being decreasing on [0, 1].
    pub fn level_radius(self, level: f32) -> Option<f32> {
        if !(level > 0.0 && level < 1.0) {
            return None;
        }
        let level_f64 = f64::from(level);
        match self {
            Kernel::Povray => return Some((1.0 - level_f64.sqrt()).sqrt() as f32),
            Kernel::Cubic if level <= 0.25 => return Some((1.0 - (level_f64 / 2.0).cbrt()) as f32),
            _ => {}
        }
        let (mut inside, mut outside) = (0.0f64, 1.0f64);
        for _ in 0..48 {
            let x = 0.5 * (inside + outside);
            if self.value((x * x) as f32) > level {
                inside = x;
            } else {
                outside = x;
            }
        }
        Some((0.5 * (inside + outside)) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed forms of the issue, written in `x`, as an independent check of the `q` forms.
    fn reference(kernel: Kernel, x: f64) -> f64 {
        if x >= 1.0 {
            return 0.0;
        }
        match kernel {
            Kernel::Povray => (1.0 - x * x).powi(2),
            Kernel::Wyvill => {
                1.0 - 4.0 / 9.0 * x.powi(6) + 17.0 / 9.0 * x.powi(4) - 22.0 / 9.0 * x * x
            }
            Kernel::Wendland => (1.0 - x).powi(4) * (4.0 * x + 1.0),
            Kernel::Cubic => {
                // Monaghan's M4 with q = 2x, normalised by its value 1 at the origin.
                let q = 2.0 * x;
                if q < 1.0 {
                    1.0 - 1.5 * q * q + 0.75 * q * q * q
                } else {
                    0.25 * (2.0 - q).powi(3)
                }
            }
        }
    }

    #[test]
    fn level_radii_invert_the_kernels() {
        for kernel in Kernel::ALL {
            for level in [0.01f32, 0.1, 0.25, 0.3, 0.5, 0.9, 0.999] {
                let x = kernel.level_radius(level).unwrap();
                let back = reference(kernel, f64::from(x));
                assert!(
                    (back - f64::from(level)).abs() < 2e-6,
                    "{kernel:?} at {level}: K({x}²) = {back}"
                );
            }
            assert_eq!(kernel.level_radius(1.0), None);
            assert_eq!(kernel.level_radius(0.0), None);
        }
    }

    #[test]
    fn kernels_match_closed_forms_and_bounds() {
        for kernel in Kernel::ALL {
            assert!((kernel.value(0.0) - 1.0).abs() < 1e-6, "{kernel:?} K(0)");
            assert_eq!(kernel.value(1.0), 0.0);
            assert_eq!(kernel.value(4.0), 0.0);
            for i in 0..=1000 {
                let x = i as f64 / 1000.0;
                let got = kernel.value((x * x) as f32) as f64;
                let want = reference(kernel, x);
                assert!(
                    (got - want).abs() < 2e-6,
                    "{kernel:?} at x={x}: {got} vs {want}"
                );
                assert!(
                    (-1e-6..=1.0 + 1e-6).contains(&got),
                    "{kernel:?} leaves [0, 1]"
                );
            }
            assert_eq!(Kernel::from_name(kernel.name()), Some(kernel));
        }
    }

    #[test]
    fn slopes_match_finite_differences() {
        for kernel in Kernel::ALL {
            for i in 1..999 {
                let x = i as f64 / 1000.0;
                let h = 1e-6;
                let q = x * x;
                let numeric = (reference(kernel, (q + h).sqrt())
                    - reference(kernel, (q - h).sqrt()))
                    / (2.0 * h);
                let (_, slope) = kernel.value_and_slope(q as f32);
                assert!(
                    (slope as f64 - numeric).abs() < 1e-3 * (1.0 + numeric.abs()),
                    "{kernel:?} slope at x={x}: {slope} vs {numeric}"
                );
            }
        }
    }

    #[test]
    fn curvatures_match_finite_differences() {
        for kernel in Kernel::ALL {
            for i in 1..1000 {
                let x = i as f64 / 1000.0;
                let h = 1e-4;
                let (below, at, above) = (
                    reference(kernel, x - h),
                    reference(kernel, x),
                    reference(kernel, x + h),
                );
                let radial = (above - 2.0 * at + below) / (h * h);
                let tangential = (above - below) / (2.0 * h) / x;
                let numeric = radial.abs().max(tangential.abs());
                let got = kernel.curvature(x);
                assert!(
                    (got - numeric).abs() < 1e-3 * (1.0 + numeric),
                    "{kernel:?} curvature at x={x}: {got} vs {numeric}"
                );
            }
            assert_eq!(kernel.curvature(1.0), 0.0);
        }
    }

    #[test]
    fn kernels_are_monotone_decreasing() {
        for kernel in Kernel::ALL {
            let mut previous = f32::INFINITY;
            for i in 0..=200 {
                let q = i as f32 / 200.0;
                let v = kernel.value(q);
                assert!(v <= previous + 1e-6, "{kernel:?} rises at q={q}");
                previous = v;
            }
        }
    }
}

//! Colormaps for `--color-by`: piecewise-linear through nine samples of each map (at 0, 1/8,
//! …, 1), in linear RGB as the renderer uses it.

/// A named colormap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colormap {
    /// matplotlib's viridis (perceptually uniform, the default).
    Viridis,
    /// matplotlib's magma.
    Magma,
    /// A blue–white–red diverging map, for signed quantities.
    Coolwarm,
    /// Black to white.
    Gray,
}

/// sRGB samples at t = 0, 1/8, …, 1 (matplotlib's tables for viridis and magma).
const VIRIDIS: [[f32; 3]; 9] = [
    [0.267, 0.005, 0.329],
    [0.283, 0.141, 0.458],
    [0.254, 0.265, 0.530],
    [0.207, 0.372, 0.553],
    [0.164, 0.471, 0.558],
    [0.128, 0.567, 0.551],
    [0.135, 0.659, 0.518],
    [0.267, 0.749, 0.441],
    [0.993, 0.906, 0.144],
];
const MAGMA: [[f32; 3]; 9] = [
    [0.001, 0.000, 0.014],
    [0.113, 0.065, 0.277],
    [0.317, 0.072, 0.485],
    [0.513, 0.148, 0.507],
    [0.716, 0.215, 0.475],
    [0.904, 0.308, 0.393],
    [0.986, 0.535, 0.382],
    [0.996, 0.767, 0.534],
    [0.987, 0.991, 0.750],
];
const COOLWARM: [[f32; 3]; 9] = [
    [0.230, 0.299, 0.754],
    [0.353, 0.472, 0.893],
    [0.486, 0.623, 0.976],
    [0.619, 0.741, 0.998],
    [0.865, 0.865, 0.865],
    [0.958, 0.729, 0.621],
    [0.968, 0.557, 0.435],
    [0.887, 0.360, 0.281],
    [0.706, 0.016, 0.150],
];

impl Colormap {
    /// Names accepted by `--colormap`.
    pub const NAMES: [&'static str; 4] = ["viridis", "magma", "coolwarm", "gray"];

    /// The map named `name`.
    pub fn from_name(name: &str) -> Option<Colormap> {
        match name {
            "viridis" => Some(Colormap::Viridis),
            "magma" => Some(Colormap::Magma),
            "coolwarm" => Some(Colormap::Coolwarm),
            "gray" | "grey" => Some(Colormap::Gray),
            _ => None,
        }
    }

    /// The linear-RGB color at `t` (clamped to [0, 1]; NaN maps to 0).
    pub fn sample(self, t: f32) -> [f32; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let srgb = match self {
            Colormap::Gray => [t; 3],
            Colormap::Viridis => interpolate(&VIRIDIS, t),
            Colormap::Magma => interpolate(&MAGMA, t),
            Colormap::Coolwarm => interpolate(&COOLWARM, t),
        };
        srgb.map(srgb_to_linear)
    }
}

fn interpolate(table: &[[f32; 3]; 9], t: f32) -> [f32; 3] {
    let x = t * 8.0;
    let i = (x.floor() as usize).min(7);
    let f = x - i as f32;
    let (a, b) = (table[i], table[i + 1]);
    [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * f)
}

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_hit_their_ends_and_clamp() {
        let v0 = Colormap::Viridis.sample(0.0);
        assert!((v0[0] - srgb_to_linear(0.267)).abs() < 1e-6);
        assert_eq!(Colormap::Viridis.sample(-3.0), v0);
        assert_eq!(Colormap::Viridis.sample(f32::NAN), v0);
        assert_eq!(Colormap::Gray.sample(1.0), [1.0; 3]);
        let mid = Colormap::Magma.sample(0.5);
        assert!((mid[0] - srgb_to_linear(0.716)).abs() < 1e-5);
        // Viridis rises in lightness: green grows monotonically.
        let greens: Vec<f32> = (0..=16)
            .map(|i| Colormap::Viridis.sample(i as f32 / 16.0)[1])
            .collect();
        assert!(greens.windows(2).all(|w| w[1] >= w[0]));
        assert_eq!(Colormap::from_name("grey"), Some(Colormap::Gray));
        assert_eq!(Colormap::from_name("jet"), None);
    }
}

//! Colormaps for `--color-by`: the maps people know by their usual names, evaluated by the
//! `colorous` crate (ports of d3-scale-chromatic, itself matplotlib's and Crameri's tables), and
//! returned in linear RGB as the renderer uses it.

/// A named colormap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colormap {
    /// matplotlib's viridis (perceptually uniform, the default).
    Viridis,
    /// matplotlib's magma.
    Magma,
    /// matplotlib's inferno.
    Inferno,
    /// matplotlib's plasma.
    Plasma,
    /// cividis (readable with colour-vision deficiencies).
    Cividis,
    /// Google's turbo (an improved jet).
    Turbo,
    /// Blue (low) through white to red (high), ColorBrewer's RdBu reversed: for signed values.
    Coolwarm,
    /// ColorBrewer's RdBu as d3 orders it: red (low) through white to blue (high).
    RdBu,
    /// Black to white.
    Gray,
}

impl Colormap {
    /// Names accepted by `--colormap` (`grey` and `rdbu`'s case variants too).
    pub const NAMES: [&'static str; 9] = [
        "viridis", "magma", "inferno", "plasma", "cividis", "turbo", "coolwarm", "rdbu", "gray",
    ];

    /// The map named `name` (case-insensitive).
    pub fn from_name(name: &str) -> Option<Colormap> {
        Some(match name.to_ascii_lowercase().as_str() {
            "viridis" => Colormap::Viridis,
            "magma" => Colormap::Magma,
            "inferno" => Colormap::Inferno,
            "plasma" => Colormap::Plasma,
            "cividis" => Colormap::Cividis,
            "turbo" => Colormap::Turbo,
            "coolwarm" => Colormap::Coolwarm,
            "rdbu" => Colormap::RdBu,
            "gray" | "grey" => Colormap::Gray,
            _ => return None,
        })
    }

    /// The linear-RGB color at `t` (clamped to [0, 1]; NaN maps to 0).
    pub fn sample(self, t: f32) -> [f32; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } as f64;
        let (gradient, t) = match self {
            Colormap::Gray => return [srgb_to_linear(t as f32); 3],
            Colormap::Viridis => (colorous::VIRIDIS, t),
            Colormap::Magma => (colorous::MAGMA, t),
            Colormap::Inferno => (colorous::INFERNO, t),
            Colormap::Plasma => (colorous::PLASMA, t),
            Colormap::Cividis => (colorous::CIVIDIS, t),
            Colormap::Turbo => (colorous::TURBO, t),
            Colormap::Coolwarm => (colorous::RED_BLUE, 1.0 - t),
            Colormap::RdBu => (colorous::RED_BLUE, t),
        };
        let c = gradient.eval_continuous(t);
        [c.r, c.g, c.b].map(|v| srgb_to_linear(v as f32 / 255.0))
    }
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

    /// The 8-bit sRGB color of a sample, for comparison with published tables.
    fn srgb8(map: Colormap, t: f32) -> [u8; 3] {
        map.sample(t)
            .map(|c| (crate::image::linear_to_srgb8(c) as i32) as u8)
    }

    /// Within 2 of 255 (the tables are sampled at 256 points and interpolated).
    fn close(a: [u8; 3], b: [u8; 3]) -> bool {
        a.iter()
            .zip(&b)
            .all(|(x, y)| (*x as i32 - *y as i32).abs() <= 2)
    }

    #[test]
    fn maps_match_the_published_tables() {
        // matplotlib's _cm_listed tables, 8-bit: viridis(0) #440154, viridis(0.5) #21918c,
        // viridis(1) #fde725, viridis(0.75) #5ec962 (the greens the hand-made table skipped);
        // magma(0) #000004, magma(1) #fcfdbf; inferno(1) #fcffa4; plasma(0) #0d0887.
        let cases: [(Colormap, f32, [u8; 3]); 8] = [
            (Colormap::Viridis, 0.0, [0x44, 0x01, 0x54]),
            (Colormap::Viridis, 0.5, [0x21, 0x91, 0x8c]),
            (Colormap::Viridis, 0.75, [0x5e, 0xc9, 0x62]),
            (Colormap::Viridis, 1.0, [0xfd, 0xe7, 0x25]),
            (Colormap::Magma, 0.0, [0x00, 0x00, 0x04]),
            (Colormap::Magma, 1.0, [0xfc, 0xfd, 0xbf]),
            (Colormap::Inferno, 1.0, [0xfc, 0xff, 0xa4]),
            (Colormap::Plasma, 0.0, [0x0d, 0x08, 0x87]),
        ];
        for (map, t, want) in cases {
            let got = srgb8(map, t);
            assert!(
                close(got, want),
                "{map:?}({t}) = {got:02x?}, want {want:02x?}"
            );
        }
        // Coolwarm runs blue to red, RdBu red to blue, both white in the middle.
        let (low, high) = (
            srgb8(Colormap::Coolwarm, 0.0),
            srgb8(Colormap::Coolwarm, 1.0),
        );
        assert!(low[2] > low[0] && high[0] > high[2], "{low:?} {high:?}");
        assert_eq!(srgb8(Colormap::RdBu, 0.0), high);
        let mid = srgb8(Colormap::Coolwarm, 0.5);
        assert!(mid.iter().all(|&c| c > 230), "{mid:?}");
    }

    #[test]
    fn samples_clamp_and_names_resolve() {
        let v0 = Colormap::Viridis.sample(0.0);
        assert_eq!(Colormap::Viridis.sample(-3.0), v0);
        assert_eq!(Colormap::Viridis.sample(f32::NAN), v0);
        assert_eq!(Colormap::Gray.sample(1.0), [1.0; 3]);
        // Viridis rises in lightness: green grows monotonically.
        let greens: Vec<f32> = (0..=32)
            .map(|i| Colormap::Viridis.sample(i as f32 / 32.0)[1])
            .collect();
        assert!(greens.windows(2).all(|w| w[1] >= w[0]));
        for name in Colormap::NAMES {
            assert!(Colormap::from_name(name).is_some(), "{name}");
        }
        assert_eq!(Colormap::from_name("Grey"), Some(Colormap::Gray));
        assert_eq!(Colormap::from_name("RdBu"), Some(Colormap::RdBu));
        assert_eq!(Colormap::from_name("jet"), None);
    }
}

//! Colours: the material look of each phase, the diverging temperature map around the
//! melting point, and the sRGB transfer curve.
//!
//! Colours are `[f32; 3]` RGB. Named colours in this module are sRGB values in `0..=1`
//! (what you see on screen); lighting works on linear values ([`srgb_to_linear`]).

use crate::materials::Phase;

/// How particles are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColorMode {
    /// By material state: ice blue-white, snow white, water blue, rigid grey.
    #[default]
    Phase,
    /// By temperature, with a legend bar in degrees Celsius.
    Temperature,
}

impl std::str::FromStr for ColorMode {
    type Err = String;

    fn from_str(s: &str) -> Result<ColorMode, String> {
        match s {
            "phase" => Ok(ColorMode::Phase),
            "temperature" => Ok(ColorMode::Temperature),
            other => Err(format!(
                "unknown colour mode '{other}'; expected 'phase' or 'temperature'"
            )),
        }
    }
}

/// How a surface reflects light, besides its colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Finish {
    /// Strength of the specular highlight, 0..1.
    pub specular: f32,
    /// Phong exponent of the highlight (larger is tighter).
    pub shininess: f32,
    /// Wrap of the diffuse term, 0 = Lambert; larger lets light bleed round the terminator,
    /// which reads as translucency.
    pub wrap: f32,
    /// Strength of the bright rim at grazing angles (a Fresnel-like term), 0..1.
    pub rim: f32,
    /// Linear RGB factor on the ambient light: the colour of the shaded side. Deep blue
    /// on ice reads as light scattered inside it.
    pub shade_tint: [f32; 3],
}

/// The sRGB colour and finish of a phase.
pub fn phase_look(phase: Phase) -> ([f32; 3], Finish) {
    match phase {
        Phase::Ice => (
            ICE,
            Finish {
                specular: 0.45,
                shininess: 60.0,
                wrap: 0.6,
                rim: 0.35,
                shade_tint: [0.50, 0.74, 1.0],
            },
        ),
        Phase::Snow => (
            SNOW,
            Finish {
                specular: 0.0,
                shininess: 1.0,
                wrap: 0.2,
                rim: 0.0,
                shade_tint: [0.86, 0.91, 1.0],
            },
        ),
        Phase::Water => (
            WATER,
            Finish {
                specular: 0.7,
                shininess: 90.0,
                wrap: 0.1,
                rim: 0.25,
                shade_tint: [0.85, 0.92, 1.0],
            },
        ),
        Phase::Rigid => (
            RIGID,
            Finish {
                specular: 0.3,
                shininess: 20.0,
                wrap: 0.0,
                rim: 0.0,
                shade_tint: [1.0, 1.0, 1.0],
            },
        ),
    }
}

/// The finish of particles coloured by temperature: plain, so the colour reads true.
pub const TEMPERATURE_FINISH: Finish = Finish {
    specular: 0.15,
    shininess: 40.0,
    wrap: 0.3,
    rim: 0.0,
    shade_tint: [1.0, 1.0, 1.0],
};

/// Ice: a pale, slightly cyan blue-white (sRGB).
pub const ICE: [f32; 3] = [0.70, 0.86, 0.98];
/// Snow: white with the faintest cool tint (sRGB).
pub const SNOW: [f32; 3] = [0.96, 0.96, 0.98];
/// Water: a clear mid blue (sRGB).
pub const WATER: [f32; 3] = [0.10, 0.40, 0.86];
/// Rigid material: neutral grey (sRGB).
pub const RIGID: [f32; 3] = [0.56, 0.57, 0.60];

/// The sRGB colour of a PLY phase code; unknown codes are magenta so they stand out.
pub fn phase_code_color(code: u8) -> [f32; 3] {
    match Phase::from_code(code) {
        Some(p) => phase_look(p).0,
        None => [1.0, 0.0, 1.0],
    }
}

/// A diverging temperature scale: blue below the melting point, near-white at it, red
/// above. Each side is stretched over its own range, so the melting point is always the
/// middle of the map. Temperatures in K.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemperatureScale {
    /// Coldest temperature of the map, K; below `melting_point`.
    pub min: f64,
    /// Melting point, K: the white middle of the map.
    pub melting_point: f64,
    /// Hottest temperature of the map, K; above `melting_point`.
    pub max: f64,
}

/// Control points of the map from -1 (coldest) to +1 (hottest), sRGB. Lightness falls
/// monotonically from the near-white middle to both ends.
const DIVERGING: [(f32, [f32; 3]); 7] = [
    (-1.0, [0.10, 0.19, 0.55]),
    (-0.6, [0.24, 0.45, 0.82]),
    (-0.25, [0.60, 0.78, 0.95]),
    (0.0, [0.95, 0.95, 0.93]),
    (0.25, [0.98, 0.76, 0.58]),
    (0.6, [0.88, 0.40, 0.24]),
    (1.0, [0.58, 0.05, 0.10]),
];

/// The sRGB colour of the diverging map at `s` in -1..=1 (clamped).
pub fn diverging(s: f32) -> [f32; 3] {
    let s = if s.is_finite() {
        s.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    for w in DIVERGING.windows(2) {
        let (a, ca) = w[0];
        let (b, cb) = w[1];
        if s <= b {
            let f = (s - a) / (b - a);
            return [
                ca[0] + (cb[0] - ca[0]) * f,
                ca[1] + (cb[1] - ca[1]) * f,
                ca[2] + (cb[2] - ca[2]) * f,
            ];
        }
    }
    DIVERGING[DIVERGING.len() - 1].1
}

impl TemperatureScale {
    /// A scale covering `lo..=hi` K (as seen in the data), each side of the melting point
    /// at least 1 K wide.
    pub fn covering(lo: f64, hi: f64, melting_point: f64) -> TemperatureScale {
        let lo = if lo.is_finite() { lo } else { melting_point };
        let hi = if hi.is_finite() { hi } else { melting_point };
        TemperatureScale {
            min: lo.min(melting_point - 1.0),
            melting_point,
            max: hi.max(melting_point + 1.0),
        }
    }

    /// Position of temperature `t` (K) on the map, -1 (min) ..= 1 (max).
    pub fn position(&self, t: f64) -> f32 {
        let s = if t < self.melting_point {
            (t - self.melting_point) / (self.melting_point - self.min)
        } else {
            (t - self.melting_point) / (self.max - self.melting_point)
        };
        s.clamp(-1.0, 1.0) as f32
    }

    /// The temperature (K) at map position `s` in -1..=1: the inverse of [`Self::position`].
    pub fn temperature_at(&self, s: f32) -> f64 {
        let s = s.clamp(-1.0, 1.0) as f64;
        if s < 0.0 {
            self.melting_point + s * (self.melting_point - self.min)
        } else {
            self.melting_point + s * (self.max - self.melting_point)
        }
    }

    /// The scale with each side widened to a whole number of legend steps
    /// ([`nice_step`]), so that both ends of the legend carry a round label.
    pub fn rounded(&self) -> TemperatureScale {
        let widen = |span: f64| {
            let step = nice_step(span);
            (span / step - 1e-3).ceil().max(1.0) * step
        };
        TemperatureScale {
            min: self.melting_point - widen(self.melting_point - self.min),
            melting_point: self.melting_point,
            max: self.melting_point + widen(self.max - self.melting_point),
        }
    }

    /// The sRGB colour of temperature `t`, K.
    pub fn color(&self, t: f64) -> [f32; 3] {
        diverging(self.position(t))
    }
}

/// The legend step for one side of the scale spanning `span` (K): 1, 2 or 5 times a
/// power of ten, dividing the span (rounded up) into one to three steps with the least
/// overshoot; more steps where two choices overshoot alike.
pub fn nice_step(span: f64) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let k0 = span.log10().floor() as i32;
    let mut best = (f64::INFINITY, 0.0, 10f64.powi(k0 + 1));
    for k in k0 - 1..=k0 + 1 {
        for m in [1.0, 2.0, 5.0] {
            let step = m * 10f64.powi(k);
            let n = (span / step - 1e-3).ceil().max(1.0);
            if n > 3.0 {
                continue;
            }
            let over = (n * step - span) / span;
            if over < best.0 - 1e-6 || (over < best.0 + 1e-6 && n > best.1) {
                best = (over, n, step);
            }
        }
    }
    best.2
}

/// Convert one sRGB channel (0..1) to linear light.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Convert one linear channel (clamped to 0..1) to sRGB (0..1).
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Convert an sRGB colour to linear light.
pub fn to_linear(c: [f32; 3]) -> [f32; 3] {
    [
        srgb_to_linear(c[0]),
        srgb_to_linear(c[1]),
        srgb_to_linear(c[2]),
    ]
}

/// An sRGB colour (0..1) as bytes.
pub fn to_bytes(c: [f32; 3]) -> [u8; 3] {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    [q(c[0]), q(c[1]), q(c[2])]
}

/// A table that turns linear light (0..1) into sRGB bytes quickly.
pub(crate) struct EncodeTable {
    table: Vec<u8>,
}

impl EncodeTable {
    const STEPS: usize = 4096;

    pub(crate) fn new() -> EncodeTable {
        let table = (0..=Self::STEPS)
            .map(|i| {
                let v = linear_to_srgb(i as f32 / Self::STEPS as f32);
                (v * 255.0 + 0.5) as u8
            })
            .collect();
        EncodeTable { table }
    }

    /// The sRGB byte of a linear value.
    pub(crate) fn encode(&self, linear: f32) -> u8 {
        let i = (linear.clamp(0.0, 1.0) * Self::STEPS as f32 + 0.5) as usize;
        self.table[i.min(Self::STEPS)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lightness(c: [f32; 3]) -> f32 {
        0.2126 * srgb_to_linear(c[0])
            + 0.7152 * srgb_to_linear(c[1])
            + 0.0722 * srgb_to_linear(c[2])
    }

    #[test]
    fn diverging_map_is_blue_white_red_with_lightness_peaking_in_the_middle() {
        let cold = diverging(-1.0);
        let mid = diverging(0.0);
        let hot = diverging(1.0);
        assert!(cold[2] > cold[0] + 0.3, "cold end is blue: {cold:?}");
        assert!(hot[0] > hot[2] + 0.3, "hot end is red: {hot:?}");
        assert!(
            mid.iter().all(|&c| c > 0.9),
            "middle is near white: {mid:?}"
        );
        let mut prev = lightness(diverging(-1.0));
        for i in 1..=50 {
            let l = lightness(diverging(-1.0 + i as f32 / 50.0));
            assert!(l >= prev - 1e-6, "lightness rises towards the middle");
            prev = l;
        }
        for i in 1..=50 {
            let l = lightness(diverging(i as f32 / 50.0));
            assert!(l <= prev + 1e-6, "lightness falls towards the hot end");
            prev = l;
        }
    }

    #[test]
    fn scale_puts_the_melting_point_in_the_middle_and_inverts() {
        let s = TemperatureScale::covering(263.15, 293.15, 273.15);
        assert_eq!(s.position(273.15), 0.0);
        assert_eq!(s.position(263.15), -1.0);
        assert_eq!(s.position(293.15), 1.0);
        assert_eq!(s.position(400.0), 1.0);
        assert!((s.position(268.15) + 0.5).abs() < 1e-6);
        assert!((s.position(283.15) - 0.5).abs() < 1e-6);
        for t in [265.0, 273.15, 280.0, 290.0] {
            assert!((s.temperature_at(s.position(t)) - t).abs() < 1e-4);
        }
        let flat = TemperatureScale::covering(270.0, 270.0, 273.15);
        assert_eq!(flat.max, 274.15);
        assert_eq!(flat.min, 270.0);
    }

    #[test]
    fn nice_steps_and_rounded_scales_end_on_round_values() {
        assert_eq!(nice_step(10.0), 5.0);
        assert_eq!(nice_step(60.0), 20.0);
        assert_eq!(nice_step(5.0), 5.0);
        assert_eq!(nice_step(2.0), 1.0);
        assert_eq!(nice_step(1.0), 0.5);
        assert_eq!(nice_step(9.7), 5.0);
        let r = TemperatureScale::covering(263.15f32 as f64, 292.0, 273.15).rounded();
        assert!(
            (r.min - 263.15).abs() < 1e-9 && (r.max - 293.15).abs() < 1e-9,
            "{r:?}"
        );
    }

    #[test]
    fn srgb_round_trips_and_the_table_agrees() {
        for i in 0..=20 {
            let v = i as f32 / 20.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5);
        }
        let t = EncodeTable::new();
        assert_eq!(t.encode(0.0), 0);
        assert_eq!(t.encode(1.0), 255);
        assert_eq!(t.encode(2.0), 255);
        assert_eq!(t.encode(srgb_to_linear(0.5)), 128);
    }

    #[test]
    fn phase_colours_are_what_they_say() {
        let [r, g, b] = phase_code_color(Phase::Water as u8);
        assert!(b > r + 0.5 && b > g);
        let [r, _, b] = phase_code_color(Phase::Ice as u8);
        assert!(b > r && r > 0.6);
        assert_eq!(phase_code_color(9), [1.0, 0.0, 1.0]);
        assert_eq!("temperature".parse(), Ok(ColorMode::Temperature));
        assert!("heat".parse::<ColorMode>().is_err());
    }
}

//! What is drawn over a rendered picture: the temperature legend bar with its ticks in
//! degrees Celsius, the key of phase colours, and the time caption.

use super::colormap::{TemperatureScale, diverging, nice_step, phase_look, to_bytes};
use super::font::{self, draw_text_shadowed, put, text_height, text_width};
use super::input::ParticleFrame;
use super::raster::{Coloring, Renderer};
use image::RgbImage;

/// Kelvin at 0 °C.
const CELSIUS_ZERO: f64 = 273.15;
/// Text colour of labels.
const LABEL: [u8; 3] = [245, 246, 250];
/// Outline of the legend bar and of swatches.
const OUTLINE: [u8; 3] = [28, 32, 40];

/// Scale of the bitmap font for a picture `height` pixels tall.
pub fn font_scale(height: u32) -> u32 {
    ((height as f32 / 200.0).round() as u32).max(1)
}

/// Where the temperature legend sits in a picture, pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendLayout {
    /// Left edge of the colour bar.
    pub x: u32,
    /// Top edge of the colour bar (the hottest colour).
    pub y: u32,
    /// Width of the colour bar.
    pub width: u32,
    /// Height of the colour bar.
    pub height: u32,
    /// Font scale of the labels.
    pub scale: u32,
    /// Tick labels and the bar row (from `y`) each belongs to.
    pub ticks: Vec<(String, u32)>,
}

fn label(celsius: f64, step: f64) -> String {
    let v = if celsius.abs() < step * 1e-6 {
        0.0
    } else {
        celsius
    };
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil().max(0.0) as usize
    };
    format!("{v:.decimals$}")
}

/// Ticks (°C) on one side of the melting point, `from` to `to` in °C.
fn side_ticks(from: f64, to: f64) -> (Vec<f64>, f64) {
    let (lo, hi) = (from.min(to), from.max(to));
    let step = nice_step(hi - lo);
    let mut ticks = Vec::new();
    let slack = step * 1e-3;
    let mut k = ((lo - slack) / step).ceil();
    while k * step <= hi + slack {
        ticks.push(k * step);
        k += 1.0;
    }
    (ticks, step)
}

/// The legend of a temperature scale in a `width`×`height` picture: a vertical bar at the
/// right edge, hottest at the top, labelled in °C.
pub fn legend_layout(width: u32, height: u32, scale: &TemperatureScale) -> LegendLayout {
    let s = font_scale(height);
    let bar_h = (height as f32 * 0.5) as u32;
    let bar_w = (width / 45).max(4 * s).max(3);
    let y = (height - bar_h.min(height)) / 2;
    let tm = scale.melting_point - CELSIUS_ZERO;
    let (cold, cold_step) = side_ticks(scale.min - CELSIUS_ZERO, tm);
    let (hot, hot_step) = side_ticks(tm, scale.max - CELSIUS_ZERO);
    let row_of = |c: f64| {
        let p = scale.position(c + CELSIUS_ZERO);
        ((1.0 - p) * 0.5 * (bar_h.max(1) - 1) as f32).round() as u32
    };
    // The melting point first, then the ends, then the rest; skip labels that would
    // overlap one already placed. All labels get the decimals of the finer step.
    let step = cold_step.min(hot_step);
    let mut candidates: Vec<f64> = vec![tm];
    candidates.extend(cold.first().into_iter().chain(hot.last()));
    candidates.extend(cold.iter().chain(&hot));
    let gap = text_height(s) + 2 * s;
    let mut ticks: Vec<(String, u32)> = Vec::new();
    for c in candidates {
        let row = row_of(c);
        let text = label(c, step);
        if ticks
            .iter()
            .any(|(t, r)| *t == text || r.abs_diff(row) < gap)
        {
            continue;
        }
        ticks.push((text, row));
    }
    ticks.sort_by_key(|(_, r)| *r);
    let label_w = ticks
        .iter()
        .map(|(t, _)| text_width(t, s))
        .max()
        .unwrap_or(0)
        .max(text_width("°C", s));
    let margin = 8 * s;
    let x = width.saturating_sub(margin + label_w + 4 * s + bar_w);
    LegendLayout {
        x,
        y,
        width: bar_w,
        height: bar_h,
        scale: s,
        ticks,
    }
}

fn draw_legend(img: &mut RgbImage, scale: &TemperatureScale) {
    let l = legend_layout(img.width(), img.height(), scale);
    let s = l.scale as i64;
    let (x, y, w, h) = (l.x as i64, l.y as i64, l.width as i64, l.height as i64);
    for r in 0..h {
        let p = 1.0 - 2.0 * (r as f32 + 0.5) / h as f32;
        let c = to_bytes(diverging(p));
        for i in 0..w {
            put(img, x + i, y + r, c);
        }
    }
    for i in -1..=w {
        put(img, x + i, y - 1, OUTLINE);
        put(img, x + i, y + h, OUTLINE);
    }
    for r in -1..=h {
        put(img, x - 1, y + r, OUTLINE);
        put(img, x + w, y + r, OUTLINE);
    }
    let th = text_height(l.scale) as i64;
    for (text, row) in &l.ticks {
        let ry = y + *row as i64;
        for i in 0..2 * s {
            for k in 0..s.max(1) {
                put(img, x + w + 1 + i, ry + k - s / 2, OUTLINE);
            }
        }
        draw_text_shadowed(img, x + w + 4 * s, ry - th / 2, text, l.scale, LABEL);
    }
    let title = "°C";
    let tx = x + w / 2 - text_width(title, l.scale) as i64 / 2;
    draw_text_shadowed(img, tx, y - th - 5 * s, title, l.scale, LABEL);
}

fn draw_key(img: &mut RgbImage, r: &Renderer) {
    let s = font_scale(img.height());
    let th = text_height(s) as i64;
    let margin = 8 * s as i64;
    let mut y = img.height() as i64 - margin - th;
    for phase in r.key.iter().rev() {
        let c = to_bytes(phase_look(*phase).0);
        for dy in -1..=th {
            for dx in -1..=th {
                let edge = dy == -1 || dy == th || dx == -1 || dx == th;
                put(img, margin + dx, y + dy, if edge { OUTLINE } else { c });
            }
        }
        draw_text_shadowed(img, margin + th + 4 * s as i64, y, phase.name(), s, LABEL);
        y -= th + 4 * s as i64;
    }
}

/// A duration for a caption: seconds, minutes or hours.
fn duration(seconds: f64) -> String {
    if seconds < 10.0 {
        format!("{seconds:.2} s")
    } else if seconds < 120.0 {
        format!("{seconds:.1} s")
    } else if seconds < 7200.0 {
        format!("{:.1} min", seconds / 60.0)
    } else {
        format!("{:.1} h", seconds / 3600.0)
    }
}

/// The caption of a frame: its time, and the thermal clock's where that runs faster.
pub fn caption(frame: &ParticleFrame) -> Option<String> {
    let t = frame.time?;
    let mut text = format!("t = {}", duration(t));
    if let Some(th) = frame.thermal_time
        && (th - t).abs() > 1e-3 * t.abs().max(1e-9)
    {
        text.push_str(&format!("   thermal {}", duration(th)));
    }
    Some(text)
}

/// A length for a label: mm, cm or m.
fn length(metres: f32) -> String {
    let (v, unit) = if metres < 0.00999 {
        (metres * 1000.0, "mm")
    } else if metres < 0.999 {
        (metres * 100.0, "cm")
    } else {
        (metres, "m")
    };
    if (v - v.round()).abs() < 1e-3 {
        format!("{v:.0} {unit}")
    } else {
        format!("{v:.1} {unit}")
    }
}

/// Draw the overlays of `r` onto a picture of `frame`.
pub(crate) fn draw(img: &mut RgbImage, r: &Renderer, frame: &ParticleFrame) {
    match &r.coloring {
        Coloring::Temperature(scale) => draw_legend(img, scale),
        Coloring::Phase => draw_key(img, r),
    }
    if let Some(text) = caption(frame) {
        let s = font_scale(img.height());
        let m = 8 * s as i64;
        font::draw_text_shadowed(img, m, m, &text, s, LABEL);
    }
    if let Some(tile) = r.ground_tile() {
        let s = font_scale(img.height());
        let m = 8 * s as i64;
        let text = format!("tiles {}", length(tile));
        let x = img.width() as i64 - m - text_width(&text, s) as i64;
        let y = img.height() as i64 - m - text_height(s) as i64;
        font::draw_text_shadowed(img, x, y, &text, s, LABEL);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice_include_the_melting_point_and_do_not_overlap() {
        let scale = TemperatureScale::covering(263.15, 283.15, 273.15);
        let l = legend_layout(800, 600, &scale);
        let labels: Vec<&str> = l.ticks.iter().map(|(t, _)| t.as_str()).collect();
        assert_eq!(labels, ["10", "5", "0", "-5", "-10"]);
        let zero = l.ticks.iter().find(|(t, _)| t == "0").map(|(_, r)| *r);
        assert!(zero.is_some_and(|r| r.abs_diff((l.height - 1) / 2) <= 1));
        assert_eq!(l.ticks.first().map(|(_, r)| *r), Some(0));
        assert!(l.x + l.width < 800 && l.x > 600);
        // Single-precision temperatures must not lose the ticks of a round range.
        let f32ish = TemperatureScale::covering(263.15f32 as f64, 274.15, 273.15);
        let l = legend_layout(800, 600, &f32ish);
        let labels: Vec<&str> = l.ticks.iter().map(|(t, _)| t.as_str()).collect();
        assert_eq!(labels, ["1.0", "0.5", "0.0", "-5.0", "-10.0"]);
        let hot = TemperatureScale::covering(268.15, 333.15, 273.15).rounded();
        let l = legend_layout(480, 360, &hot);
        let labels: Vec<&str> = l.ticks.iter().map(|(t, _)| t.as_str()).collect();
        assert!(labels.contains(&"0") && labels.contains(&"60") && labels.contains(&"-5"));
        for w in l.ticks.windows(2) {
            assert!(w[1].1 - w[0].1 >= text_height(l.scale));
        }
    }

    #[test]
    fn captions_show_both_clocks() {
        let f = ParticleFrame {
            time: Some(3.0),
            thermal_time: Some(3000.0),
            ..ParticleFrame::default()
        };
        assert_eq!(
            caption(&f).as_deref(),
            Some("t = 3.00 s   thermal 50.0 min")
        );
        let f = ParticleFrame {
            time: Some(30.0),
            thermal_time: Some(30.0),
            ..ParticleFrame::default()
        };
        assert_eq!(caption(&f).as_deref(), Some("t = 30.0 s"));
        assert_eq!(caption(&ParticleFrame::default()), None);
        assert_eq!(label(-0.0000001, 0.5), "0.0");
        assert_eq!(length(0.01), "1 cm");
        assert_eq!(length(0.005), "5 mm");
        assert_eq!(length(0.02), "2 cm");
        assert_eq!(length(0.25), "25 cm");
        assert_eq!(length(2.0), "2 m");
        assert_eq!(length(0.0025), "2.5 mm");
    }
}

//! A tiny 5×7 bitmap font for labels on pictures: digits, lower-case letters, the few
//! capitals and signs that labels need, drawn at an integer scale.

use image::RgbImage;

/// Glyph cell width in font pixels, including one column of spacing.
pub const ADVANCE: u32 = 6;
/// Glyph height in font pixels.
pub const HEIGHT: u32 = 7;

/// Each glyph as seven rows of five columns; `#` is ink.
const GLYPHS: &[(char, [&str; 7])] = &[
    (
        ' ',
        [
            ".....", ".....", ".....", ".....", ".....", ".....", ".....",
        ],
    ),
    (
        '0',
        [
            ".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###.",
        ],
    ),
    (
        '1',
        [
            "..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###.",
        ],
    ),
    (
        '2',
        [
            ".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####",
        ],
    ),
    (
        '3',
        [
            "#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###.",
        ],
    ),
    (
        '4',
        [
            "...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#.",
        ],
    ),
    (
        '5',
        [
            "#####", "#....", "####.", "....#", "....#", "#...#", ".###.",
        ],
    ),
    (
        '6',
        [
            "..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###.",
        ],
    ),
    (
        '7',
        [
            "#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#...",
        ],
    ),
    (
        '8',
        [
            ".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###.",
        ],
    ),
    (
        '9',
        [
            ".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##..",
        ],
    ),
    (
        '-',
        [
            ".....", ".....", ".....", ".###.", ".....", ".....", ".....",
        ],
    ),
    (
        '+',
        [
            ".....", "..#..", "..#..", "#####", "..#..", "..#..", ".....",
        ],
    ),
    (
        '.',
        [
            ".....", ".....", ".....", ".....", ".....", ".##..", ".##..",
        ],
    ),
    (
        ',',
        [
            ".....", ".....", ".....", ".....", ".##..", "..#..", ".#...",
        ],
    ),
    (
        '=',
        [
            ".....", ".....", "#####", ".....", "#####", ".....", ".....",
        ],
    ),
    (
        ':',
        [
            ".....", ".##..", ".##..", ".....", ".##..", ".##..", ".....",
        ],
    ),
    (
        '(',
        [
            "...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#.",
        ],
    ),
    (
        ')',
        [
            ".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#...",
        ],
    ),
    (
        '/',
        [
            ".....", "....#", "...#.", "..#..", ".#...", "#....", ".....",
        ],
    ),
    (
        '%',
        [
            "##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##",
        ],
    ),
    (
        '°',
        [
            ".##..", "#..#.", "#..#.", ".##..", ".....", ".....", ".....",
        ],
    ),
    (
        'C',
        [
            ".###.", "#...#", "#....", "#....", "#....", "#...#", ".###.",
        ],
    ),
    (
        'K',
        [
            "#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#",
        ],
    ),
    (
        'T',
        [
            "#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#..",
        ],
    ),
    (
        'a',
        [
            ".....", ".....", ".###.", "....#", ".####", "#...#", ".####",
        ],
    ),
    (
        'b',
        [
            "#....", "#....", "#.##.", "##..#", "#...#", "#...#", "####.",
        ],
    ),
    (
        'c',
        [
            ".....", ".....", ".###.", "#....", "#....", "#...#", ".###.",
        ],
    ),
    (
        'd',
        [
            "....#", "....#", ".##.#", "#..##", "#...#", "#...#", ".####",
        ],
    ),
    (
        'e',
        [
            ".....", ".....", ".###.", "#...#", "#####", "#....", ".###.",
        ],
    ),
    (
        'f',
        [
            "..##.", ".#..#", ".#...", "###..", ".#...", ".#...", ".#...",
        ],
    ),
    (
        'g',
        [
            ".....", ".####", "#...#", "#...#", ".####", "....#", ".###.",
        ],
    ),
    (
        'h',
        [
            "#....", "#....", "#.##.", "##..#", "#...#", "#...#", "#...#",
        ],
    ),
    (
        'i',
        [
            "..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###.",
        ],
    ),
    (
        'j',
        [
            "...#.", ".....", "..##.", "...#.", "...#.", "#..#.", ".##..",
        ],
    ),
    (
        'k',
        [
            "#....", "#....", "#..#.", "#.#..", "##...", "#.#..", "#..#.",
        ],
    ),
    (
        'l',
        [
            ".##..", "..#..", "..#..", "..#..", "..#..", "..#..", ".###.",
        ],
    ),
    (
        'm',
        [
            ".....", ".....", "##.#.", "#.#.#", "#.#.#", "#...#", "#...#",
        ],
    ),
    (
        'n',
        [
            ".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#",
        ],
    ),
    (
        'o',
        [
            ".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###.",
        ],
    ),
    (
        'p',
        [
            ".....", ".....", "####.", "#...#", "####.", "#....", "#....",
        ],
    ),
    (
        'q',
        [
            ".....", ".....", ".##.#", "#..##", ".####", "....#", "....#",
        ],
    ),
    (
        'r',
        [
            ".....", ".....", "#.##.", "##..#", "#....", "#....", "#....",
        ],
    ),
    (
        's',
        [
            ".....", ".....", ".###.", "#....", ".###.", "....#", "####.",
        ],
    ),
    (
        't',
        [
            ".#...", ".#...", "###..", ".#...", ".#...", ".#..#", "..##.",
        ],
    ),
    (
        'u',
        [
            ".....", ".....", "#...#", "#...#", "#...#", "#..##", ".##.#",
        ],
    ),
    (
        'v',
        [
            ".....", ".....", "#...#", "#...#", "#...#", ".#.#.", "..#..",
        ],
    ),
    (
        'w',
        [
            ".....", ".....", "#...#", "#...#", "#.#.#", "#.#.#", ".#.#.",
        ],
    ),
    (
        'x',
        [
            ".....", ".....", "#...#", ".#.#.", "..#..", ".#.#.", "#...#",
        ],
    ),
    (
        'y',
        [
            ".....", ".....", "#...#", "#...#", ".####", "....#", ".###.",
        ],
    ),
    (
        'z',
        [
            ".....", ".....", "#####", "...#.", "..#..", ".#...", "#####",
        ],
    ),
];

/// Drawn for characters the font lacks: a hollow box.
const MISSING: [&str; 7] = [
    "#####", "#...#", "#...#", "#...#", "#...#", "#...#", "#####",
];

fn rows(c: char) -> &'static [&'static str; 7] {
    let find = |c: char| GLYPHS.iter().find(|(g, _)| *g == c).map(|(_, r)| r);
    find(c)
        .or_else(|| find(c.to_ascii_lowercase()))
        .unwrap_or(&MISSING)
}

/// Whether font pixel (`col`, `row`) of character `c` is ink.
pub fn ink(c: char, col: u32, row: u32) -> bool {
    let r = rows(c);
    r.get(row as usize)
        .and_then(|line| line.as_bytes().get(col as usize))
        .is_some_and(|&b| b == b'#')
}

/// Width in image pixels of `text` drawn at `scale`.
pub fn text_width(text: &str, scale: u32) -> u32 {
    let n = text.chars().count() as u32;
    (n * ADVANCE).saturating_sub(1) * scale
}

/// Height in image pixels of a line of text drawn at `scale`.
pub fn text_height(scale: u32) -> u32 {
    HEIGHT * scale
}

/// Draw `text` with its top-left corner at (`x`, `y`) image pixels, each font pixel a
/// `scale`×`scale` square of `color`. Parts outside the image are clipped.
pub fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, color: [u8; 3]) {
    let s = scale.max(1) as i64;
    for (k, c) in text.chars().enumerate() {
        let x0 = x + k as i64 * ADVANCE as i64 * s;
        for row in 0..HEIGHT {
            for col in 0..5 {
                if !ink(c, col, row) {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        put(
                            img,
                            x0 + col as i64 * s + dx,
                            y + row as i64 * s + dy,
                            color,
                        );
                    }
                }
            }
        }
    }
}

/// Draw `text` in `color` over a dark drop shadow offset by one font pixel, so it reads on
/// light and dark backgrounds alike.
pub fn draw_text_shadowed(
    img: &mut RgbImage,
    x: i64,
    y: i64,
    text: &str,
    scale: u32,
    color: [u8; 3],
) {
    let o = scale.max(1) as i64;
    draw_text(img, x + o, y + o, text, scale, [20, 24, 32]);
    draw_text(img, x, y, text, scale, color);
}

/// Set one pixel if it lies inside the image.
pub(crate) fn put(img: &mut RgbImage, x: i64, y: i64, color: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u64) < img.width() as u64 && (y as u64) < img.height() as u64 {
        img.put_pixel(x as u32, y as u32, image::Rgb(color));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_five_by_seven_and_unique() {
        for (c, r) in GLYPHS {
            for line in r {
                assert_eq!(line.len(), 5, "glyph {c:?}");
                assert!(line.bytes().all(|b| b == b'#' || b == b'.'), "glyph {c:?}");
            }
        }
        for (i, (a, ra)) in GLYPHS.iter().enumerate() {
            for (b, rb) in &GLYPHS[i + 1..] {
                assert_ne!(a, b);
                assert_ne!(ra, rb, "glyphs {a:?} and {b:?} look the same");
            }
        }
    }

    #[test]
    fn draws_the_ink_of_a_glyph_at_scale() {
        let mut img = RgbImage::new(40, 20);
        draw_text(&mut img, 1, 2, "-1", 2, [255, 0, 0]);
        // The minus is three font pixels on row 3: 3*2 by 1*2 image pixels.
        assert_eq!(img.get_pixel(1 + 2, 2 + 6).0, [255, 0, 0]);
        assert_eq!(img.get_pixel(1, 2 + 6).0, [0, 0, 0]);
        let lit = img.pixels().filter(|p| p.0[0] == 255).count();
        let ones = GLYPHS
            .iter()
            .find(|(c, _)| *c == '1')
            .map(|(_, r)| r.iter().map(|l| l.matches('#').count()).sum::<usize>())
            .unwrap_or(0);
        assert_eq!(lit, (3 + ones) * 4);
        assert_eq!(text_width("-1", 2), 22);
        assert_eq!(text_height(3), 21);
    }

    #[test]
    fn falls_back_to_lower_case_and_to_a_box() {
        assert!(ink('S', 1, 2));
        assert!(ink('\u{2603}', 0, 0) && !ink('\u{2603}', 2, 3));
        draw_text(&mut RgbImage::new(4, 4), -10, -10, "clipped", 3, [1, 2, 3]);
    }
}

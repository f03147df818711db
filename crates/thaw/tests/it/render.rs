//! The renderer: pictures of tiny scenes with a known camera cover the pixels they should,
//! in the colours they should; the legend sits where it belongs; the files of a run
//! directory (PNG frames, GIF, preview) come out with the right counts and sizes.

use glam::Vec3;
use image::RgbImage;
use std::path::{Path, PathBuf};
use thaw::render::colormap::{diverging, srgb_to_linear};
use thaw::render::overlay::legend_layout;
use thaw::render::{
    Camera, ColorMode, Coloring, FrameRange, ParticleFrame, PreviewOptions, RenderError,
    RenderOptions, Renderer, TemperatureScale, render_dir, write_preview,
};

const W: u32 = 160;
const H: u32 = 120;
const FOV: f32 = 40.0;
/// Sphere radius of the test particles, m.
const R: f32 = 0.05;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("thaw-it-render-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A camera on +z, 1 m from the origin, looking at it.
fn front_camera() -> Camera {
    Camera {
        position: Vec3::new(0.0, 0.0, 1.0),
        target: Vec3::ZERO,
        field_of_view: FOV,
    }
}

fn renderer(coloring: Coloring, overlays: bool) -> Renderer {
    let mut r = Renderer::new(W, H, R, (Vec3::splat(-0.3), Vec3::splat(0.3)));
    r.camera = front_camera();
    r.coloring = coloring;
    r.overlays = overlays;
    r
}

fn frame(particles: &[(Vec3, u8, f32)]) -> ParticleFrame {
    ParticleFrame {
        number: 0,
        time: None,
        thermal_time: None,
        position: particles.iter().map(|p| p.0).collect(),
        phase: particles.iter().map(|p| p.1).collect(),
        temperature: particles.iter().map(|p| p.2).collect(),
        object: Vec::new(),
    }
}

/// Where the centre of a sphere at `p` lands on the picture, pixels, and its radius there.
fn projected(p: Vec3) -> (f32, f32, f32) {
    let t = (FOV.to_radians() / 2.0).tan();
    let z = 1.0 - p.z;
    let aspect = W as f32 / H as f32;
    let x = (p.x / (z * t * aspect) + 1.0) * 0.5 * W as f32;
    let y = (1.0 - p.y / (z * t)) * 0.5 * H as f32;
    let r = R / (z * z - R * R).sqrt() / t * 0.5 * H as f32;
    (x, y, r)
}

fn px(img: &RgbImage, x: f32, y: f32) -> [u8; 3] {
    img.get_pixel(x as u32, y as u32).0
}

fn inside(x: u32, y: u32, c: (f32, f32, f32), grow: f32) -> bool {
    let (dx, dy) = (x as f32 + 0.5 - c.0, y as f32 + 0.5 - c.1);
    (dx * dx + dy * dy).sqrt() <= c.2 + grow
}

const ICE: u8 = 0;
const WATER: u8 = 2;
const RIGID: u8 = 3;

#[test]
fn spheres_cover_their_projected_discs_in_their_phase_colours() {
    let ice = Vec3::new(-0.15, 0.05, 0.0);
    let water = Vec3::new(0.15, 0.05, 0.0);
    let rigid = Vec3::new(0.0, -0.17, 0.0);
    let r = renderer(Coloring::Phase, false);
    let empty = r.render(&frame(&[]));
    let img = r.render(&frame(&[
        (ice, ICE, 263.0),
        (water, WATER, 280.0),
        (rigid, RIGID, 290.0),
    ]));
    assert_eq!((img.width(), img.height()), (W, H));
    let discs = [projected(ice), projected(water), projected(rigid)];
    let (mut covered, mut expected) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let changed = img.get_pixel(x, y) != empty.get_pixel(x, y);
            let near = discs.iter().any(|&d| inside(x, y, d, 1.5));
            assert!(
                !changed || near,
                "pixel ({x}, {y}) drawn outside every sphere"
            );
            if discs.iter().any(|&d| inside(x, y, d, -1.5)) {
                expected += 1;
                covered += changed as u32;
            }
        }
    }
    assert!(expected > 400, "the spheres are several pixels wide");
    assert_eq!(
        covered, expected,
        "every pixel well inside a sphere is drawn"
    );
    // The background is a vertical gradient, darker at the top.
    let (top, bottom) = (empty.get_pixel(5, 2).0, empty.get_pixel(5, H - 3).0);
    assert!(top.iter().zip(bottom).all(|(t, b)| *t < b));
    assert_eq!(empty.get_pixel(0, 40), empty.get_pixel(W - 1, 40));

    // Colours, read near each sphere's centre (lit, off the highlight).
    let at = |d: (f32, f32, f32)| px(&img, d.0 - 0.3 * d.2, d.1 + 0.2 * d.2);
    let [r_, g_, b_] = at(discs[0]).map(i32::from);
    assert!(
        r_ > 130 && g_ > 170 && b_ > 200,
        "ice is light: {:?}",
        at(discs[0])
    );
    assert!(
        b_ > r_ + 20 && b_ >= g_,
        "ice is bluish white: {:?}",
        at(discs[0])
    );
    let [r_, g_, b_] = at(discs[1]).map(i32::from);
    assert!(
        b_ > r_ + 100 && b_ > g_ + 50,
        "water is blue: {:?}",
        at(discs[1])
    );
    let [r_, g_, b_] = at(discs[2]).map(i32::from);
    let spread = r_.max(g_).max(b_) - r_.min(g_).min(b_);
    assert!(
        spread < 25 && r_ > 60 && r_ < 200,
        "rigid is grey: {:?}",
        at(discs[2])
    );
}

#[test]
fn the_nearer_sphere_hides_the_farther() {
    let r = renderer(Coloring::Phase, false);
    let near_water = frame(&[
        (Vec3::new(0.0, 0.0, 0.2), WATER, 280.0),
        (Vec3::new(0.0, 0.0, -0.2), ICE, 263.0),
    ]);
    // The same spheres listed the other way round: order must not matter.
    let reversed = frame(&[
        (Vec3::new(0.0, 0.0, -0.2), ICE, 263.0),
        (Vec3::new(0.0, 0.0, 0.2), WATER, 280.0),
    ]);
    for f in [near_water, reversed] {
        let img = r.render(&f);
        let [red, _, blue] = px(&img, W as f32 / 2.0, H as f32 / 2.0).map(i32::from);
        assert!(blue > red + 100, "water in front: {red} {blue}");
    }
    let ice_front = frame(&[
        (Vec3::new(0.0, 0.0, -0.2), WATER, 280.0),
        (Vec3::new(0.0, 0.0, 0.2), ICE, 263.0),
    ]);
    let [red, _, _] = px(&r.render(&ice_front), W as f32 / 2.0, H as f32 / 2.0);
    assert!(red > 130, "ice in front: red {red}");
}

#[test]
fn fixed_rigid_objects_are_see_through_in_front_of_others_and_opaque_alone() {
    let mut r = renderer(Coloring::Phase, false);
    // Object 0 a fixed rigid one, object 1 the water behind it.
    r.see_through = vec![true, false];
    let mut f = frame(&[
        (Vec3::new(0.0, 0.0, 0.2), RIGID, 290.0),
        (Vec3::new(0.0, 0.0, -0.2), WATER, 280.0),
    ]);
    f.object = vec![0, 1];
    let centre = |img: &RgbImage| px(img, W as f32 / 2.0, H as f32 / 2.0).map(i32::from);
    let [red, green, blue] = centre(&r.render(&f));
    assert!(
        blue > red + 60 && blue > green + 30,
        "the water shows through: {red} {green} {blue}"
    );
    let mut opaque = r.clone();
    opaque.see_through.clear();
    let [red, _, blue] = centre(&opaque.render(&f));
    assert!(
        blue < red + 25,
        "an opaque rigid one hides it: {red} {blue}"
    );
    // With nothing behind it, the see-through sphere is drawn as an opaque one.
    let mut alone = frame(&[(Vec3::new(0.0, 0.0, 0.2), RIGID, 290.0)]);
    alone.object = vec![0];
    assert_eq!(r.render(&alone), opaque.render(&alone));
}

/// Pixel of world point `p` seen by `r`'s camera.
fn pixel_of(r: &Renderer, p: Vec3) -> (f32, f32) {
    let b = r.camera.basis();
    let q = p - r.camera.position;
    let z = q.dot(b.forward);
    let t = r.camera.tan_half_fov();
    let aspect = r.width as f32 / r.height as f32;
    let x = (q.dot(b.right) / (z * t * aspect) + 1.0) * 0.5 * r.width as f32;
    let y = (1.0 - q.dot(b.up) / (z * t)) * 0.5 * r.height as f32;
    (x, y)
}

#[test]
fn the_ground_fills_the_lower_picture_with_a_shadow_beside_the_particles() {
    let mut r = renderer(Coloring::Phase, false);
    r.ground = Some(-0.1);
    r.camera.position = Vec3::new(0.0, 0.25, 1.0);
    let mut plain = r.clone();
    plain.ground = None;
    let mut block = Vec::new();
    for i in -1..=1 {
        for k in -1..=1 {
            block.push((
                Vec3::new(i as f32, 0.0, k as f32) * 0.1 - Vec3::Y * 0.05,
                ICE,
                263.0,
            ));
        }
    }
    let img = r.render(&frame(&block));
    let sky = plain.render(&frame(&[]));
    let floor = r.render(&frame(&[]));
    assert_eq!(
        floor.get_pixel(W / 2, 1),
        sky.get_pixel(W / 2, 1),
        "sky at the top"
    );
    assert_ne!(
        floor.get_pixel(W / 2, H - 2),
        sky.get_pixel(W / 2, H - 2),
        "ground below"
    );
    // Beside the block, away from the light (which comes from the upper left), the ground
    // lies in its shadow; far from it, it does not.
    let lum = |p: [u8; 3]| {
        p.iter()
            .map(|&c| srgb_to_linear(c as f32 / 255.0))
            .sum::<f32>()
    };
    let (x, y) = pixel_of(&r, Vec3::new(0.19, -0.1, 0.0));
    let (shadowed, open) = (lum(px(&img, x, y)), lum(px(&floor, x, y)));
    assert!(
        shadowed < 0.85 * open,
        "shadow beside the block: {shadowed} vs {open}"
    );
    let (x, y) = pixel_of(&r, Vec3::new(-0.3, -0.1, 0.45));
    let (lit, open) = (lum(px(&img, x, y)), lum(px(&floor, x, y)));
    assert!(
        lit > 0.97 * open,
        "no shadow on the lit side: {lit} vs {open}"
    );
}

#[test]
fn temperature_pictures_follow_the_map_and_carry_a_legend_at_the_right() {
    let scale = TemperatureScale::covering(263.15, 283.15, 273.15);
    let (w, h) = (320, 240);
    let mut r = renderer(Coloring::Temperature(scale), true);
    r.width = w;
    r.height = h;
    let cold = Vec3::new(-0.15, 0.0, 0.0);
    let hot = Vec3::new(0.15, 0.0, 0.0);
    let f = frame(&[(cold, ICE, 263.15), (hot, WATER, 283.15)]);
    let img = r.render(&f);
    let mut bare = r.clone();
    bare.overlays = false;
    let without = bare.render(&f);

    // The particles: the cold one blue, the hot one red, whatever their phase.
    let centre = |p: Vec3| {
        let (x, y, _) = projected(p);
        let (sx, sy) = (w as f32 / W as f32, h as f32 / H as f32);
        px(&without, x * sx, y * sy).map(i32::from)
    };
    let [red, _, blue] = centre(cold);
    assert!(blue > red + 60, "cold is blue: {:?}", centre(cold));
    let [red, _, blue] = centre(hot);
    assert!(red > blue + 60, "hot is red: {:?}", centre(hot));

    // The legend: a bar at the right edge, vertically centred, hottest at the top.
    let l = legend_layout(w, h, &scale);
    assert!(
        l.x > w * 3 / 4 && l.x + l.width < w,
        "bar at the right: {l:?}"
    );
    let mid = l.y + l.height / 2;
    assert!(mid.abs_diff(h / 2) <= 2, "bar centred: {l:?}");
    let bx = l.x + l.width / 2;
    let close = |a: [u8; 3], b: [f32; 3]| {
        a.iter()
            .zip(b)
            .all(|(&a, b)| (a as f32 - b * 255.0).abs() <= 6.0)
    };
    for row in [1, l.height / 4, l.height / 2, l.height - 2] {
        let p = img.get_pixel(bx, l.y + row).0;
        let want = diverging(1.0 - 2.0 * (row as f32 + 0.5) / l.height as f32);
        assert!(close(p, want), "legend row {row}: {p:?}, map {want:?}");
        assert_ne!(
            p,
            without.get_pixel(bx, l.y + row).0,
            "drawn over the picture"
        );
    }
    // The labels are light text beside the bar.
    let labels = (l.x + l.width + 2..w)
        .flat_map(|x| (l.y..l.y + l.height).map(move |y| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c > 235))
        .count();
    assert!(labels > 20, "tick labels are drawn ({labels} light pixels)");
    // The rest of the picture is untouched by the legend.
    for y in 0..h {
        for x in 0..l.x.saturating_sub(30) {
            assert_eq!(img.get_pixel(x, y), without.get_pixel(x, y), "({x}, {y})");
        }
    }
}

/// Write a binary PLY frame with the properties thaw's renderer reads.
fn write_frame(dir: &Path, n: u64, time: f64, particles: &[(Vec3, u8, f32)]) {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\ncomment thaw test frame {n} time {time:e} s thermal_time {:e} s\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float temperature\nproperty uchar phase\nend_header\n",
        time * 100.0,
        particles.len()
    )
    .into_bytes();
    for (p, phase, t) in particles {
        for v in [p.x, p.y, p.z, *t] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.push(*phase);
    }
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::write(frames.join(format!("particles_{n:05}.ply")), b).unwrap();
}

/// A run directory of `frames` frames: a small block melting from the bottom up.
fn tiny_run(name: &str, frames: u64) -> PathBuf {
    let dir = scratch(name);
    let d = 0.01;
    for n in 0..frames {
        let mut ps = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    let p = Vec3::new(i as f32 - 1.5, j as f32 + 0.5, k as f32 - 1.5) * d;
                    let phase = if (j as u64) < n { WATER } else { ICE };
                    ps.push((p, phase, 263.0 + 5.0 * n as f32));
                }
            }
        }
        write_frame(&dir, n, n as f64 * 0.1, &ps);
    }
    std::fs::write(
        dir.join("scene.toml"),
        "format = 1\n[simulation]\nparticle_spacing = 0.01\nframe_rate = 10.0\n[ground]\nheight = 0.0\n",
    )
    .unwrap();
    dir
}

fn decode_gif(path: &Path) -> (u16, u16, usize, Vec<u16>) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = (d.width(), d.height());
    let mut delays = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        assert_eq!((f.width, f.height), (w, h), "every frame is full size");
        delays.push(f.delay);
    }
    (w, h, delays.len(), delays)
}

#[test]
fn render_dir_writes_a_png_per_frame_and_a_gif_that_decodes() {
    let dir = tiny_run("sequence", 5);
    let gif = dir.join("melt.gif");
    let options = RenderOptions {
        width: 96,
        height: 64,
        frames: "1..3".parse().unwrap(),
        gif: Some(gif.clone()),
        ..RenderOptions::default()
    };
    let mut calls = Vec::new();
    let s = render_dir(&dir, &options, |done, total| calls.push((done, total))).unwrap();
    assert_eq!(s.frames, 3);
    assert_eq!(calls, [(1, 3), (2, 3), (3, 3)]);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let mut names: Vec<String> = std::fs::read_dir(dir.join("render"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["frame_00001.png", "frame_00002.png", "frame_00003.png"]
    );
    let png = image::open(dir.join("render/frame_00002.png")).unwrap();
    assert_eq!((png.width(), png.height()), (96, 64));
    let (w, h, n, delays) = decode_gif(&gif);
    assert_eq!((w, h, n), (96, 64, 3));
    assert!(
        delays.iter().all(|&d| d == 10),
        "0.1 s per frame at 10 frames/s: {delays:?}"
    );

    // Frames differ as the block melts.
    let a = image::open(dir.join("render/frame_00001.png"))
        .unwrap()
        .to_rgb8();
    let b = image::open(dir.join("render/frame_00003.png"))
        .unwrap()
        .to_rgb8();
    assert_ne!(a, b);

    let temp = RenderOptions {
        color: ColorMode::Temperature,
        png: false,
        gif: Some(dir.join("t.gif")),
        width: 64,
        height: 48,
        ..RenderOptions::default()
    };
    assert_eq!(render_dir(&dir, &temp, |_, _| {}).unwrap().frames, 5);
    assert_eq!(decode_gif(&dir.join("t.gif")).2, 5);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_preview_is_a_subsampled_gif_and_the_last_frame_as_png() {
    let dir = tiny_run("preview", 9);
    let options = PreviewOptions {
        gif_size: (80, 60),
        png_size: (100, 70),
        max_frames: 4,
        supersample: 1,
    };
    let p = write_preview(&dir, &options).unwrap();
    assert_eq!(p.gif, dir.join("preview.gif"));
    assert_eq!(p.frames, 4);
    let (w, h, n, delays) = decode_gif(&p.gif);
    assert_eq!((w, h, n), (80, 60, 4));
    // 9 frames at 10 frames/s shown as 4: each stands for (9 - 1) / 3 frames.
    assert!(delays.iter().all(|&d| d == 27), "{delays:?}");
    let png = image::open(&p.png).unwrap().to_rgb8();
    assert_eq!((png.width(), png.height()), (100, 70));
    // The last frame is all water: its picture has water-blue pixels and no ice ones.
    let blue = png
        .pixels()
        .filter(|p| p.0[2] as i32 > p.0[0] as i32 + 100)
        .count();
    assert!(blue > 50, "water in the last frame ({blue} blue pixels)");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_is_an_input_error_that_says_what_is_wrong() {
    let missing = std::env::temp_dir().join("thaw-it-render-no-such-dir");
    let e = render_dir(&missing, &RenderOptions::default(), |_, _| {}).unwrap_err();
    assert!(matches!(e, RenderError::Input(_)) && e.is_input(), "{e}");
    assert!(e.to_string().contains("not a directory"), "{e}");

    let empty = scratch("empty");
    std::fs::create_dir_all(empty.join("frames")).unwrap();
    let e = write_preview(&empty, &PreviewOptions::default()).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("no frames"), "{e}");

    let dir = tiny_run("range", 2);
    let options = RenderOptions {
        frames: FrameRange {
            first: Some(7),
            last: None,
        },
        ..RenderOptions::default()
    };
    let e = render_dir(&dir, &options, |_, _| {}).unwrap_err();
    assert!(e.is_input() && e.to_string().contains("0 to 1"), "{e}");
    std::fs::write(dir.join("frames/particles_00001.ply"), b"not a ply").unwrap();
    let e = render_dir(&dir, &RenderOptions::default(), |_, _| {}).unwrap_err();
    assert!(
        e.is_input() && e.to_string().contains("particles_00001.ply"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&empty).unwrap();
}

/// The run directory of the built-in `ice-in-glass` scene at frame 0 (no simulation), with
/// the scene's `[render]` camera taken out so the automatic camera frames it.
fn glass_run(name: &str) -> PathBuf {
    let src = thaw::scene::builtin_scene_source("ice-in-glass").unwrap();
    let src = src.split("[render]").next().unwrap();
    let scene = thaw::scene::parse_scene_str(src, "ice-in-glass.toml", Path::new(".")).unwrap();
    assert!(scene.file.render.is_none());
    let sim = thaw::Simulation::new(scene, &thaw::SetupOptions::default()).unwrap();
    let dir = scratch(name);
    let mut w = thaw::output::RunWriter::create(&dir, &sim, Default::default()).unwrap();
    w.write_frame(&sim, &sim.stats(0)).unwrap();
    w.flush().unwrap();
    dir
}

/// `f` without the particles of phase `phase`.
fn without_phase(f: &ParticleFrame, phase: u8) -> ParticleFrame {
    let keep: Vec<usize> = (0..f.position.len())
        .filter(|&i| f.phase[i] != phase)
        .collect();
    ParticleFrame {
        position: keep.iter().map(|&i| f.position[i]).collect(),
        phase: keep.iter().map(|&i| f.phase[i]).collect(),
        temperature: keep.iter().map(|&i| f.temperature[i]).collect(),
        object: keep.iter().map(|&i| f.object[i]).collect(),
        ..f.clone()
    }
}

/// Pixels of `img` that change when the particles of `phase` are taken out of the picture
/// (`bare`) and that have the look `like` asks for.
fn shown(img: &RgbImage, bare: &RgbImage, like: impl Fn([i32; 3]) -> bool) -> usize {
    img.pixels()
        .zip(bare.pixels())
        .filter(|(a, b)| a != b && like(a.0.map(i32::from)))
        .count()
}

fn icy(p: [i32; 3]) -> bool {
    let [r, g, b] = p;
    r >= 110 && g >= 150 && b >= 170 && b >= r + 15
}

fn watery(p: [i32; 3]) -> bool {
    let [r, g, b] = p;
    b > r + 80 && b > g + 40
}

/// Ice cubes floating in a glass of water, drawn with the automatic camera: the ice and
/// the water show (the glass is fixed and would hide them), in the preview as in
/// `thaw render`.
#[test]
fn the_automatic_camera_shows_ice_and_water_in_a_glass() {
    let dir = glass_run("glass");
    let info = thaw::render::RunInfo::read(&dir);
    assert!(info.warnings.is_empty(), "{:?}", info.warnings);
    let frames = thaw::render::list_frames(&dir).unwrap();
    let survey = thaw::render::Survey::of(&frames, &frames[0], &info).unwrap();
    let (w, h) = (320, 240);
    let mut r = survey.renderer(&info, ColorMode::Phase, w, h);
    r.overlays = false;
    let f = ParticleFrame::read(&frames[0]).unwrap();
    let img = r.render(&f);
    let ice = shown(&img, &r.render(&without_phase(&f, ICE)), icy);
    let water = shown(&img, &r.render(&without_phase(&f, WATER)), watery);
    let total = (w * h) as usize;
    eprintln!("ice-in-glass, automatic camera: {ice} ice and {water} water pixels of {total}");
    assert!(ice > total / 200, "ice shows: {ice} pixels of {total}");
    assert!(water > total / 40, "water shows: {water} pixels of {total}");

    // The preview (drawn by the same renderer) shows them too, in the PNG and the GIF.
    let options = PreviewOptions {
        gif_size: (160, 120),
        png_size: (w, h),
        max_frames: 2,
        supersample: 2,
    };
    let p = write_preview(&dir, &options).unwrap();
    let png = image::open(&p.png).unwrap().to_rgb8();
    let blue = png.pixels().filter(|p| watery(p.0.map(i32::from))).count();
    assert!(blue > total / 40, "water in the preview: {blue} pixels");
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts
        .read_info(std::fs::File::open(&p.gif).unwrap())
        .unwrap();
    let f = d.read_next_frame().unwrap().unwrap();
    let blue = f
        .buffer
        .chunks(4)
        .filter(|p| watery([p[0], p[1], p[2]].map(i32::from)))
        .count();
    assert!(blue > 160 * 120 / 40, "water in the GIF: {blue} pixels");
    std::fs::remove_dir_all(&dir).unwrap();
}

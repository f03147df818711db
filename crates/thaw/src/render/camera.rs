//! The pinhole camera: where it stands, what it looks at, its field of view, and how it
//! frames a scene automatically.

use crate::scene::RenderSpec;
use glam::Vec3;

/// Vertical field of view used when a scene gives none, degrees.
pub const DEFAULT_FIELD_OF_VIEW: f32 = 35.0;
/// Azimuth of the automatic view, degrees from +z towards +x.
const AUTO_AZIMUTH: f32 = 35.0;
/// Elevation of the automatic view above the horizontal, degrees.
const AUTO_ELEVATION: f32 = 26.0;
/// Fraction of the picture's half-width and half-height the framed bounds may fill.
const AUTO_FILL: f32 = 0.72;
/// The view into a container or glass looks this much more steeply than the line from its
/// rim, over the contents' top, to its centre, degrees.
const INTO_MARGIN: f32 = 15.0;
/// Steepest automatic view into a container or glass, degrees above the horizontal.
const MAX_INTO_ELEVATION: f32 = 70.0;
/// The automatic view of the moving particles among fixed objects also frames the fixed
/// ones up to this fraction of the moving ones' largest extent beyond them on each side:
/// a glass or a plate of about their size whole, a wide table not.
const CONTEXT: f32 = 0.5;

/// A perspective camera with +y up. Positions in m, the field of view in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position, m.
    pub position: Vec3,
    /// Point the camera looks at, m.
    pub target: Vec3,
    /// Vertical field of view, degrees; 1..=170.
    pub field_of_view: f32,
}

/// A camera's orthonormal frame: `forward` points from the eye to the target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Basis {
    pub right: Vec3,
    pub up: Vec3,
    pub forward: Vec3,
}

impl Camera {
    /// The camera's orthonormal frame. Looking straight up or down, "up" on the picture is
    /// -z; a camera at its own target looks along -z.
    pub fn basis(&self) -> Basis {
        let forward = (self.target - self.position)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        let world_up = if forward.cross(Vec3::Y).length() < 1e-4 {
            Vec3::NEG_Z
        } else {
            Vec3::Y
        };
        let right = forward.cross(world_up).normalize();
        let up = right.cross(forward);
        Basis { right, up, forward }
    }

    /// Tangent of half the vertical field of view.
    pub fn tan_half_fov(&self) -> f32 {
        (self.field_of_view.clamp(1.0, 170.0).to_radians() * 0.5).tan()
    }

    /// A camera that frames the box `min..max` (m) from an elevated three-quarter view in
    /// a picture of the given aspect ratio (width / height).
    pub fn framing(min: Vec3, max: Vec3, aspect: f32, field_of_view: f32) -> Camera {
        let toward_eye = view_direction(AUTO_ELEVATION);
        Camera::framing_from(min, max, aspect, field_of_view, toward_eye)
    }

    /// A camera that frames the particles that move, `moving` (m: water, ice, snow, rigid
    /// bodies that are not fixed), among fixed objects whose particles lie in `fixed` (m),
    /// with as much of the fixed ones as lies within half the moving ones' largest extent
    /// of them ([`context_box`]). Where the fixed ones surround the moving ones on all
    /// sides and rise above them (a glass, a tank), it looks down into them over the rim:
    /// more steeply the deeper the contents lie below it (see [`elevation_into`]).
    pub fn framing_into(
        moving: (Vec3, Vec3),
        fixed: (Vec3, Vec3),
        aspect: f32,
        field_of_view: f32,
    ) -> Camera {
        let (lo, hi) = context_box(moving, fixed);
        let toward_eye = view_direction(elevation_into(moving, fixed));
        Camera::framing_from(lo, hi, aspect, field_of_view, toward_eye)
    }

    /// A camera on the ray from the centre of `min..max` along `toward_eye`, just far
    /// enough back that every corner of the box fits the picture with a margin.
    pub fn framing_from(
        min: Vec3,
        max: Vec3,
        aspect: f32,
        field_of_view: f32,
        toward_eye: Vec3,
    ) -> Camera {
        let target = (min + max) * 0.5;
        let toward_eye = toward_eye.try_normalize().unwrap_or(Vec3::Z);
        let probe = Camera {
            position: target + toward_eye,
            target,
            field_of_view,
        };
        let b = probe.basis();
        let ty = probe.tan_half_fov() * AUTO_FILL;
        let tx = ty * aspect.max(1e-3);
        let size = (max - min).length().max(1e-6);
        let mut distance = size * 0.05;
        for i in 0..8 {
            let corner = Vec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            );
            let rel = corner - target;
            let along = rel.dot(toward_eye);
            let need = along + (rel.dot(b.right).abs() / tx).max(rel.dot(b.up).abs() / ty);
            distance = distance.max(need);
        }
        Camera {
            position: target + toward_eye * distance,
            target,
            field_of_view,
        }
    }

    /// The camera of a scene's `[render]` table: its keys where given, the automatic
    /// framing of `min..max` (m) for the rest.
    pub fn from_spec(spec: Option<&RenderSpec>, min: Vec3, max: Vec3, aspect: f32) -> Camera {
        Camera::from_spec_or(spec, |fov| Camera::framing(min, max, aspect, fov))
    }

    /// The camera of a scene's `[render]` table: its keys where given, and for the rest
    /// those of `auto(field_of_view)`, the automatic camera for the table's field of view
    /// (degrees).
    pub fn from_spec_or(spec: Option<&RenderSpec>, auto: impl FnOnce(f32) -> Camera) -> Camera {
        let v = |a: [f64; 3]| Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let fov = spec
            .and_then(|s| s.field_of_view)
            .map(|f| (f as f32).clamp(1.0, 170.0))
            .unwrap_or(DEFAULT_FIELD_OF_VIEW);
        let auto = auto(fov);
        let position = spec.and_then(|s| s.position).map(v);
        let target = spec.and_then(|s| s.target).map(v);
        match (position, target) {
            (Some(p), Some(t)) => Camera {
                position: p,
                target: t,
                field_of_view: fov,
            },
            (Some(p), None) => Camera {
                position: p,
                target: auto.target,
                field_of_view: fov,
            },
            (None, Some(t)) => {
                let shift = t - auto.target;
                Camera {
                    position: auto.position + shift,
                    target: t,
                    field_of_view: fov,
                }
            }
            (None, None) => auto,
        }
    }
}

/// Unit vector from the target towards the eye of the automatic view at the automatic
/// azimuth and `elevation` degrees above the horizontal.
fn view_direction(elevation: f32) -> Vec3 {
    let (az, el) = (AUTO_AZIMUTH.to_radians(), elevation.to_radians());
    Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos())
}

/// The box the automatic view of `moving` among `fixed` (boxes, m) frames: `moving`, and
/// the part of `fixed` within [`CONTEXT`] times `moving`'s largest extent of it.
pub fn context_box(moving: (Vec3, Vec3), fixed: (Vec3, Vec3)) -> (Vec3, Vec3) {
    let (lo, hi) = moving;
    let reach = Vec3::splat(CONTEXT * (hi - lo).max_element().max(0.0));
    let near_lo = fixed.0.max(lo - reach);
    let near_hi = fixed.1.min(hi + reach);
    if near_lo.cmple(near_hi).all() {
        (lo.min(near_lo), hi.max(near_hi))
    } else {
        moving
    }
}

/// Elevation of the automatic view of `moving` among `fixed` (boxes, m), degrees: the
/// usual one, unless the fixed box surrounds the moving one across x and z and rises above
/// it; then the angle of the line from the rim, `r` above the moving box's top, to the
/// centre of the fixed box (its half-width `w` away), `atan(r / w)`, plus a margin, between
/// the usual elevation and 70°.
pub fn elevation_into(moving: (Vec3, Vec3), fixed: (Vec3, Vec3)) -> f32 {
    let ((m0, m1), (f0, f1)) = (moving, fixed);
    let surrounds = f0.x <= m0.x && f0.z <= m0.z && f1.x >= m1.x && f1.z >= m1.z;
    let rim = f1.y - m1.y;
    let half = 0.5 * (f1.x - f0.x).min(f1.z - f0.z);
    if !(surrounds && rim > 0.0 && half > 0.0) {
        return AUTO_ELEVATION;
    }
    (rim.atan2(half).to_degrees() + INTO_MARGIN).clamp(AUTO_ELEVATION, MAX_INTO_ELEVATION)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn project(cam: &Camera, aspect: f32, p: Vec3) -> (f32, f32) {
        let b = cam.basis();
        let rel = p - cam.position;
        let z = rel.dot(b.forward);
        let t = cam.tan_half_fov();
        (rel.dot(b.right) / (z * t * aspect), rel.dot(b.up) / (z * t))
    }

    #[test]
    fn basis_is_orthonormal_and_right_handed() {
        let cam = Camera {
            position: Vec3::new(1.0, 2.0, 3.0),
            target: Vec3::ZERO,
            field_of_view: 40.0,
        };
        let b = cam.basis();
        assert!((b.right.length() - 1.0).abs() < 1e-5);
        assert!(b.right.dot(b.up).abs() < 1e-5);
        assert!(b.up.y > 0.0, "up points up");
        assert!((b.right.cross(b.up) + b.forward).length() < 1e-5);
        let down = Camera {
            position: Vec3::new(0.0, 5.0, 0.0),
            target: Vec3::ZERO,
            field_of_view: 40.0,
        };
        assert!(down.basis().right.is_finite());
    }

    #[test]
    fn framing_fits_every_corner_with_a_margin_and_looks_down() {
        let (min, max) = (Vec3::new(-0.02, 0.0, -0.02), Vec3::new(0.02, 0.04, 0.02));
        for aspect in [0.5, 4.0 / 3.0, 3.0] {
            let cam = Camera::framing(min, max, aspect, 35.0);
            assert!(cam.position.y > cam.target.y, "an elevated view");
            let mut widest: f32 = 0.0;
            for i in 0..8 {
                let c = Vec3::new(
                    if i & 1 == 0 { min.x } else { max.x },
                    if i & 2 == 0 { min.y } else { max.y },
                    if i & 4 == 0 { min.z } else { max.z },
                );
                let (x, y) = project(&cam, aspect, c);
                assert!(x.abs() <= AUTO_FILL + 1e-4 && y.abs() <= AUTO_FILL + 1e-4);
                widest = widest.max(x.abs()).max(y.abs());
            }
            assert!(
                widest > AUTO_FILL - 0.01,
                "the bounds fill the frame: {widest}"
            );
        }
    }

    #[test]
    fn render_table_overrides_the_automatic_camera() {
        let (min, max) = (Vec3::splat(-1.0), Vec3::splat(1.0));
        let spec = RenderSpec {
            position: Some([0.0, 0.0, 10.0]),
            target: None,
            field_of_view: Some(20.0),
        };
        let cam = Camera::from_spec(Some(&spec), min, max, 1.0);
        assert_eq!(cam.position, Vec3::new(0.0, 0.0, 10.0));
        assert_eq!(cam.target, Vec3::ZERO);
        assert_eq!(cam.field_of_view, 20.0);
        let only_target = RenderSpec {
            target: Some([1.0, 0.0, 0.0]),
            ..RenderSpec::default()
        };
        let cam = Camera::from_spec(Some(&only_target), min, max, 1.0);
        assert_eq!(cam.target, Vec3::X);
        assert_eq!(cam.field_of_view, DEFAULT_FIELD_OF_VIEW);
        assert_eq!(
            Camera::from_spec(None, min, max, 1.0),
            Camera::framing(min, max, 1.0, 35.0)
        );
    }

    #[test]
    fn the_view_into_a_glass_looks_down_over_its_rim() {
        // Water up to 5 cm in a glass 8 cm tall and 7.6 cm wide: the line from the rim
        // over the water to the glass's centre is atan(3 / 3.8) = 38° steep.
        let water = (Vec3::new(-0.03, 0.008, -0.03), Vec3::new(0.03, 0.05, 0.03));
        let glass = (
            Vec3::new(-0.038, 0.0, -0.038),
            Vec3::new(0.038, 0.08, 0.038),
        );
        let el = elevation_into(water, glass);
        assert!((el - (38.29 + INTO_MARGIN)).abs() < 0.1, "{el}");
        // A table beside or under the water, or a rim below its top: the usual view.
        let table = (Vec3::new(-0.5, -0.1, -0.5), Vec3::new(0.5, 0.0, 0.5));
        assert_eq!(elevation_into(water, table), AUTO_ELEVATION);
        let beside = (Vec3::new(0.1, 0.0, -0.038), Vec3::new(0.2, 0.08, 0.038));
        assert_eq!(elevation_into(water, beside), AUTO_ELEVATION);
        // A deep, narrow tube: no steeper than 70°.
        let tube = (Vec3::new(-0.031, 0.0, -0.031), Vec3::new(0.031, 1.0, 0.031));
        assert_eq!(elevation_into(water, tube), MAX_INTO_ELEVATION);

        // The glass is framed whole; of a wide table, only what lies near the water.
        assert_eq!(context_box(water, glass), glass);
        let (lo, hi) = context_box(water, table);
        let want = (Vec3::new(-0.06, -0.022, -0.06), Vec3::new(0.06, 0.05, 0.06));
        assert!(
            lo.abs_diff_eq(want.0, 1e-6) && hi.abs_diff_eq(want.1, 1e-6),
            "{lo} {hi}"
        );
        let far = (Vec3::splat(1.0), Vec3::splat(2.0));
        assert_eq!(context_box(water, far), water);

        let cam = Camera::framing_into(water, glass, 4.0 / 3.0, 35.0);
        let down = (cam.target - cam.position).normalize();
        assert!((down.y + el.to_radians().sin()).abs() < 1e-4, "{down}");
        assert_eq!(cam.target, (glass.0 + glass.1) * 0.5);
        for i in 0..8 {
            let c = Vec3::new(
                if i & 1 == 0 { glass.0.x } else { glass.1.x },
                if i & 2 == 0 { glass.0.y } else { glass.1.y },
                if i & 4 == 0 { glass.0.z } else { glass.1.z },
            );
            let (x, y) = project(&cam, 4.0 / 3.0, c);
            assert!(
                x.abs() <= AUTO_FILL + 1e-4 && y.abs() <= AUTO_FILL + 1e-4,
                "{c}: {x} {y}"
            );
        }
        // A [render] table still decides where it speaks.
        let spec = RenderSpec {
            position: Some([0.05, 0.22, 0.075]),
            target: Some([0.0, 0.04, 0.0]),
            field_of_view: None,
        };
        let fixed = Camera::from_spec_or(Some(&spec), |fov| {
            Camera::framing_into(water, glass, 1.0, fov)
        });
        assert_eq!(fixed.position, Vec3::new(0.05, 0.22, 0.075));
        assert_eq!(fixed.target, Vec3::new(0.0, 0.04, 0.0));
    }
}

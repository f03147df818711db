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
        let (az, el) = (AUTO_AZIMUTH.to_radians(), AUTO_ELEVATION.to_radians());
        let toward_eye = Vec3::new(az.sin() * el.cos(), el.sin(), az.cos() * el.cos());
        Camera::framing_from(min, max, aspect, field_of_view, toward_eye)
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
        let v = |a: [f64; 3]| Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let fov = spec
            .and_then(|s| s.field_of_view)
            .map(|f| (f as f32).clamp(1.0, 170.0))
            .unwrap_or(DEFAULT_FIELD_OF_VIEW);
        let auto = Camera::framing(min, max, aspect, fov);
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
}

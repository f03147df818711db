//! Geometry of scene objects: primitives, triangle meshes and the voxeliser that fills
//! them with particles.

pub mod mesh;
pub mod voxelize;

pub use mesh::TriMesh;
pub use voxelize::{VoxelGrid, Voxelization, voxelize_scene};

use glam::DVec3;

/// An axis-aligned box, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    /// The empty box (union identity).
    pub fn empty() -> Aabb {
        Aabb {
            min: DVec3::splat(f64::INFINITY),
            max: DVec3::splat(f64::NEG_INFINITY),
        }
    }

    /// Smallest box holding both.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    /// Grow to hold a point.
    pub fn include(&mut self, p: DVec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Edge lengths (zero for an empty box).
    pub fn size(&self) -> DVec3 {
        (self.max - self.min).max(DVec3::ZERO)
    }

    /// True if no point lies inside.
    pub fn is_empty(&self) -> bool {
        !(self.min.x <= self.max.x && self.min.y <= self.max.y && self.min.z <= self.max.z)
    }
}

/// A solid region of space: what an object of the scene occupies.
#[derive(Clone, Debug)]
pub enum Shape {
    /// Axis-aligned box.
    Box { min: DVec3, max: DVec3 },
    /// Ball.
    Sphere { center: DVec3, radius: f64 },
    /// Right circular cylinder from the centre of its `base` disc to that of its `top`;
    /// hollow (a tube, open at both ends) inside `inner_radius` when that is positive.
    Cylinder {
        base: DVec3,
        top: DVec3,
        radius: f64,
        inner_radius: f64,
    },
    /// A closed (or nearly closed) triangle mesh, already scaled and translated.
    Mesh(TriMesh),
}

impl Shape {
    /// Bounding box of the shape.
    pub fn bounds(&self) -> Aabb {
        match self {
            Shape::Box { min, max } => Aabb {
                min: *min,
                max: *max,
            },
            Shape::Sphere { center, radius } => Aabb {
                min: *center - DVec3::splat(*radius),
                max: *center + DVec3::splat(*radius),
            },
            Shape::Cylinder {
                base, top, radius, ..
            } => {
                // Exact box of a cylinder: the discs' extents along each axis.
                let axis = (*top - *base).normalize_or_zero();
                let ext = DVec3::new(
                    (1.0 - axis.x * axis.x).max(0.0).sqrt(),
                    (1.0 - axis.y * axis.y).max(0.0).sqrt(),
                    (1.0 - axis.z * axis.z).max(0.0).sqrt(),
                ) * *radius;
                Aabb {
                    min: base.min(*top) - ext,
                    max: base.max(*top) + ext,
                }
            }
            Shape::Mesh(m) => m.bounds(),
        }
    }

    /// The shape's volume, m^3 (for a mesh: of its bounding box, an upper bound).
    pub fn volume_estimate(&self) -> f64 {
        match self {
            Shape::Box { min, max } => (*max - *min).element_product(),
            Shape::Sphere { radius, .. } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
            Shape::Cylinder {
                base,
                top,
                radius,
                inner_radius,
            } => {
                std::f64::consts::PI
                    * (radius * radius - inner_radius * inner_radius)
                    * (*top - *base).length()
            }
            Shape::Mesh(m) => m.bounds().size().element_product(),
        }
    }

    /// Inside test for the analytic primitives (points on the surface count as inside).
    /// Meshes are voxelised by ray voting instead and return `None`.
    pub fn contains(&self, p: DVec3, tol: f64) -> Option<bool> {
        Some(match self {
            Shape::Box { min, max } => {
                p.cmpge(*min - DVec3::splat(tol)).all() && p.cmple(*max + DVec3::splat(tol)).all()
            }
            Shape::Sphere { center, radius } => (p - *center).length() <= radius + tol,
            Shape::Cylinder {
                base,
                top,
                radius,
                inner_radius,
            } => {
                let axis = *top - *base;
                let len = axis.length();
                let a = axis / len;
                let s = (p - *base).dot(a);
                let radial = (p - *base - a * s).length();
                s >= -tol
                    && s <= len + tol
                    && radial <= radius + tol
                    && (*inner_radius <= 0.0 || radial >= inner_radius - tol)
            }
            Shape::Mesh(_) => return None,
        })
    }
}

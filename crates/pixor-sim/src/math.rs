//! Small 3-vector helpers and the ray type every intersection routine takes.

pub type Vec3 = [f64; 3];

pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn normalize(a: Vec3) -> Vec3 {
    scale(a, 1.0 / dot(a, a).sqrt())
}

/// Rotates `v` about +z by `yaw` (counter-clockwise seen from above).
pub fn rotate_z(v: Vec3, yaw: f64) -> Vec3 {
    let (sin, cos) = yaw.sin_cos();
    [cos * v[0] - sin * v[1], sin * v[0] + cos * v[1], v[2]]
}

/// A half-line `origin + t · direction`, t ≥ 0, with a unit direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub direction: Vec3,
}

impl Ray {
    pub fn at(&self, t: f64) -> Vec3 {
        add(self.origin, scale(self.direction, t))
    }
}

/// Where a ray meets a surface: distance along the ray and the outward unit normal there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    pub t: f64,
    pub normal: Vec3,
}

/// An axis-aligned bounding box, the cheap first test before a shape's own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: std::array::from_fn(|k| self.min[k].min(other.min[k])),
            max: std::array::from_fn(|k| self.max[k].max(other.max[k])),
        }
    }

    /// The ray's parameter interval inside the box, if it enters before `t_max`.
    pub fn clip(&self, ray: &Ray, t_max: f64) -> Option<(f64, f64)> {
        let (mut near, mut far) = (0.0f64, t_max);
        for k in 0..3 {
            let inverse = 1.0 / ray.direction[k];
            let mut t0 = (self.min[k] - ray.origin[k]) * inverse;
            let mut t1 = (self.max[k] - ray.origin[k]) * inverse;
            if t0 > t1 {
                std::mem::swap(&mut t0, &mut t1);
            }
            // NaN (a zero direction component with the origin on a slab plane) keeps the bound.
            near = if t0 > near { t0 } else { near };
            far = if t1 < far { t1 } else { far };
            if near > far {
                return None;
            }
        }
        Some((near, far))
    }

    pub fn corners_xy(&self) -> [[f64; 2]; 4] {
        [
            [self.min[0], self.min[1]],
            [self.max[0], self.min[1]],
            [self.max[0], self.max[1]],
            [self.min[0], self.max[1]],
        ]
    }
}

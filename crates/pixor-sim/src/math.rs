//! Small 3-vector helpers and the ray type every intersection routine takes.

/// A point or vector in the LiDAR frame (x forward, y left, z up), metres.
pub type Vec3 = [f64; 3];

/// `a + b`.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a · s`, componentwise.
pub fn scale(a: Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// The dot product.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a` scaled to unit length; NaN for the zero vector.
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
    /// Where the ray starts.
    pub origin: Vec3,
    /// Unit direction: only then is the parameter `t` of hits a distance in metres.
    pub direction: Vec3,
}

impl Ray {
    /// The point `origin + t · direction`.
    pub fn at(&self, t: f64) -> Vec3 {
        add(self.origin, scale(self.direction, t))
    }
}

/// Where a ray meets a surface: distance along the ray and the outward unit normal there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Ray parameter of the hit: the distance for a unit direction.
    pub t: f64,
    /// Outward unit normal of the surface at the hit.
    pub normal: Vec3,
}

/// An axis-aligned bounding box, the cheap first test before a shape's own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// The lowest corner.
    pub min: Vec3,
    /// The highest corner.
    pub max: Vec3,
}

impl Aabb {
    /// The box around nothing, from which [`Aabb::union`] starts.
    pub const EMPTY: Aabb = Aabb {
        min: [f64::INFINITY; 3],
        max: [f64::NEG_INFINITY; 3],
    };

    /// The smallest box holding both boxes.
    pub fn union(&self, other: &Aabb) -> Aabb {
        Aabb {
            min: std::array::from_fn(|k| self.min[k].min(other.min[k])),
            max: std::array::from_fn(|k| self.max[k].max(other.max[k])),
        }
    }

    /// The ray's parameter interval inside the box, within `[0, t_max]`; `None` when the
    /// ray misses the box there.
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

    /// The footprint's corners (x, y), counter-clockwise from (min x, min y).
    pub fn corners_xy(&self) -> [[f64; 2]; 4] {
        [
            [self.min[0], self.min[1]],
            [self.max[0], self.min[1]],
            [self.max[0], self.max[1]],
            [self.min[0], self.max[1]],
        ]
    }
}

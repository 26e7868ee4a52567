//! The primitives objects are built from, each with its exact ray intersection.

use crate::math::{add, dot, normalize, scale, sub, Aabb, Ray, SurfaceHit, Vec3};

/// Intersections closer than this are ignored (the sensor is never inside a shape).
const T_EPSILON: f64 = 1e-9;

/// A solid primitive in the LiDAR frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with orthonormal `axes` and `half` extents along them.
    Box {
        /// The box's centre.
        centre: Vec3,
        /// Its orthonormal axes.
        axes: [Vec3; 3],
        /// Half its extent along each axis.
        half: Vec3,
    },
    /// A capped cylinder around the unit `axis` through `centre`, `half_length` each way.
    Cylinder {
        /// The middle of the axis segment.
        centre: Vec3,
        /// The axis, of unit length.
        axis: Vec3,
        /// The cylinder's radius.
        radius: f64,
        /// Half its length along `axis`.
        half_length: f64,
    },
    /// An axis-aligned ellipsoid with semi-axes `radii`.
    Ellipsoid {
        /// The ellipsoid's centre.
        centre: Vec3,
        /// Semi-axes along x, y and z.
        radii: Vec3,
    },
}

impl Shape {
    /// A box standing on its bottom face, turned by `yaw` about z; `size` is (length
    /// along the heading, width, height).
    pub fn upright_box(bottom_centre: Vec3, size: Vec3, yaw: f64) -> Shape {
        let (sin, cos) = yaw.sin_cos();
        Shape::Box {
            centre: add(bottom_centre, [0.0, 0.0, size[2] / 2.0]),
            axes: [[cos, sin, 0.0], [-sin, cos, 0.0], [0.0, 0.0, 1.0]],
            half: scale(size, 0.5),
        }
    }

    /// A vertical cylinder standing on `bottom_centre`.
    pub fn post(bottom_centre: Vec3, radius: f64, height: f64) -> Shape {
        Shape::Cylinder {
            centre: add(bottom_centre, [0.0, 0.0, height / 2.0]),
            axis: [0.0, 0.0, 1.0],
            radius,
            half_length: height / 2.0,
        }
    }

    /// The first surface the ray crosses at t > 0, with the outward normal there. A ray
    /// starting inside the shape meets nothing (the sensor is never inside a shape).
    pub fn intersect(&self, ray: &Ray) -> Option<SurfaceHit> {
        match *self {
            Shape::Box { centre, axes, half } => intersect_box(ray, centre, &axes, half),
            Shape::Cylinder {
                centre,
                axis,
                radius,
                half_length,
            } => intersect_cylinder(ray, centre, axis, radius, half_length),
            Shape::Ellipsoid { centre, radii } => intersect_ellipsoid(ray, centre, radii),
        }
    }

    /// The tightest axis-aligned box around the shape.
    pub fn aabb(&self) -> Aabb {
        let reach: Vec3 = match *self {
            Shape::Box { axes, half, .. } => {
                std::array::from_fn(|k| (0..3).map(|i| (axes[i][k] * half[i]).abs()).sum())
            }
            Shape::Cylinder {
                axis,
                radius,
                half_length,
                ..
            } => std::array::from_fn(|k| {
                (axis[k] * half_length).abs() + radius * (1.0 - axis[k] * axis[k]).max(0.0).sqrt()
            }),
            Shape::Ellipsoid { radii, .. } => radii,
        };
        let centre = match *self {
            Shape::Box { centre, .. }
            | Shape::Cylinder { centre, .. }
            | Shape::Ellipsoid { centre, .. } => centre,
        };
        Aabb {
            min: sub(centre, reach),
            max: add(centre, reach),
        }
    }
}

/// Slab test in the box's own axes.
fn intersect_box(ray: &Ray, centre: Vec3, axes: &[Vec3; 3], half: Vec3) -> Option<SurfaceHit> {
    let offset = sub(ray.origin, centre);
    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut near_axis = (0, 1.0);
    for (k, axis) in axes.iter().enumerate() {
        let origin = dot(offset, *axis);
        let direction = dot(ray.direction, *axis);
        if direction.abs() < 1e-15 {
            if origin.abs() > half[k] {
                return None;
            }
            continue;
        }
        let t0 = (-half[k] - origin) / direction;
        let t1 = (half[k] - origin) / direction;
        // Entering through the face the ray looks at: the -axis face when moving along +axis.
        let (enter, leave, side) = if t0 < t1 {
            (t0, t1, -1.0)
        } else {
            (t1, t0, 1.0)
        };
        if enter > near {
            near = enter;
            near_axis = (k, side);
        }
        far = far.min(leave);
    }
    if near > far || near <= T_EPSILON {
        return None;
    }
    Some(SurfaceHit {
        t: near,
        normal: scale(axes[near_axis.0], near_axis.1),
    })
}

fn intersect_cylinder(
    ray: &Ray,
    centre: Vec3,
    axis: Vec3,
    radius: f64,
    half_length: f64,
) -> Option<SurfaceHit> {
    let offset = sub(ray.origin, centre);
    let (origin_along, direction_along) = (dot(offset, axis), dot(ray.direction, axis));
    let origin_across = sub(offset, scale(axis, origin_along));
    let direction_across = sub(ray.direction, scale(axis, direction_along));
    let mut best: Option<SurfaceHit> = None;
    let mut consider = |hit: SurfaceHit| {
        if hit.t > T_EPSILON && best.is_none_or(|b| hit.t < b.t) {
            best = Some(hit);
        }
    };
    let a = dot(direction_across, direction_across);
    if a > 1e-15 {
        let b = dot(origin_across, direction_across);
        let c = dot(origin_across, origin_across) - radius * radius;
        let discriminant = b * b - a * c;
        if discriminant >= 0.0 {
            let t = (-b - discriminant.sqrt()) / a;
            if (origin_along + t * direction_along).abs() <= half_length {
                let radial = add(origin_across, scale(direction_across, t));
                consider(SurfaceHit {
                    t,
                    normal: scale(radial, 1.0 / radius),
                });
            }
        }
    }
    if direction_along.abs() > 1e-15 {
        for side in [-1.0, 1.0] {
            let t = (side * half_length - origin_along) / direction_along;
            let radial = add(origin_across, scale(direction_across, t));
            // Only the cap the ray looks at can be an entry.
            if dot(radial, radial) <= radius * radius && side * direction_along < 0.0 {
                consider(SurfaceHit {
                    t,
                    normal: scale(axis, side),
                });
            }
        }
    }
    best
}

fn intersect_ellipsoid(ray: &Ray, centre: Vec3, radii: Vec3) -> Option<SurfaceHit> {
    // In coordinates scaled by the radii the ellipsoid is the unit sphere; t is unchanged.
    let origin: Vec3 = std::array::from_fn(|k| (ray.origin[k] - centre[k]) / radii[k]);
    let direction: Vec3 = std::array::from_fn(|k| ray.direction[k] / radii[k]);
    let a = dot(direction, direction);
    let b = dot(origin, direction);
    let c = dot(origin, origin) - 1.0;
    let discriminant = b * b - a * c;
    if discriminant < 0.0 {
        return None;
    }
    let t = (-b - discriminant.sqrt()) / a;
    if t <= T_EPSILON {
        return None;
    }
    let local = add(origin, scale(direction, t));
    let normal = normalize(std::array::from_fn(|k| local[k] / radii[k]));
    Some(SurfaceHit { t, normal })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DISTANCE_TOLERANCE: f64 = 1e-9;

    fn ray_towards(direction: Vec3) -> Ray {
        Ray {
            origin: [0.0; 3],
            direction: normalize(direction),
        }
    }

    #[test]
    fn ray_hits_a_turned_box_at_the_analytic_distance() {
        // A 2 m cube turned 45° about z, centred 10 m ahead: the horizontal ray along x
        // meets its nearest vertical edge, at 10 - sqrt(2).
        let cube = Shape::upright_box(
            [10.0, 0.0, -1.0],
            [2.0, 2.0, 2.0],
            std::f64::consts::FRAC_PI_4,
        );
        let hit = cube.intersect(&ray_towards([1.0, 0.0, 0.0])).unwrap();
        assert!(
            (hit.t - (10.0 - 2f64.sqrt())).abs() < DISTANCE_TOLERANCE,
            "{}",
            hit.t
        );
        // A ray 30° below the horizon meets the plane z = -1 at t = 1 / sin 30° = 2, at
        // x = sqrt(3); a box spanning x 1.5..1.9 with its top there is entered through the top.
        let slab = Shape::upright_box([1.7, 0.0, -2.0], [0.4, 1.0, 1.0], 0.0);
        let down = ray_towards([30f64.to_radians().cos(), 0.0, -30f64.to_radians().sin()]);
        let hit = slab.intersect(&down).unwrap();
        assert!((hit.t - 2.0).abs() < DISTANCE_TOLERANCE, "{}", hit.t);
        assert_eq!(hit.normal, [0.0, 0.0, 1.0]);
        assert!(slab.intersect(&ray_towards([-1.0, 0.0, -0.5])).is_none());
    }

    #[test]
    fn cylinder_and_ellipsoid_distances() {
        let post = Shape::post([5.0, 0.0, -2.0], 0.5, 4.0);
        let hit = post.intersect(&ray_towards([1.0, 0.0, 0.0])).unwrap();
        assert!((hit.t - 4.5).abs() < DISTANCE_TOLERANCE);
        assert!((hit.normal[0] + 1.0).abs() < 1e-12);
        // Looking down onto the top cap at z = 2 from above.
        let down = Ray {
            origin: [5.0, 0.0, 10.0],
            direction: [0.0, 0.0, -1.0],
        };
        assert!((post.intersect(&down).unwrap().t - 8.0).abs() < DISTANCE_TOLERANCE);
        let blob = Shape::Ellipsoid {
            centre: [0.0, 8.0, 0.0],
            radii: [1.0, 3.0, 1.0],
        };
        let hit = blob.intersect(&ray_towards([0.0, 1.0, 0.0])).unwrap();
        assert!((hit.t - 5.0).abs() < DISTANCE_TOLERANCE);
        let aabb = blob.aabb();
        assert_eq!((aabb.min, aabb.max), ([-1.0, 5.0, -1.0], [1.0, 11.0, 1.0]));
    }
}

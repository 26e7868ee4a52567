//! Scene objects: a class, the parts a ray can hit, and for road users the label box.

use pixor_kitti::LidarBox;

use crate::material::Material;
use crate::math::{add, rotate_z, scale, Aabb, Ray, SurfaceHit, Vec3};
use crate::shapes::Shape;

/// What an object is; the first three are labelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectClass {
    /// A car, labelled `Car`.
    Car,
    /// A person on foot, labelled `Pedestrian`.
    Pedestrian,
    /// A rider and bicycle as one object, labelled `Cyclist`.
    Cyclist,
    /// A building block.
    Building,
    /// A tree, bush or hedge.
    Vegetation,
    /// A street lamp or sign post.
    Pole,
}

impl ObjectClass {
    /// The KITTI `type` of a labelled class; `None` for the others.
    pub fn kitti_type(self) -> Option<&'static str> {
        match self {
            ObjectClass::Car => Some("Car"),
            ObjectClass::Pedestrian => Some("Pedestrian"),
            ObjectClass::Cyclist => Some("Cyclist"),
            _ => None,
        }
    }
}

/// One primitive of an object and its surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    /// The primitive, in the LiDAR frame.
    pub shape: Shape,
    /// What its surface returns.
    pub material: Material,
}

/// Something a ray can hit: what it is, its parts and, for road users, its label box.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// What the object is.
    pub class: ObjectClass,
    /// Its primitives, in the LiDAR frame.
    pub parts: Vec<Part>,
    /// The bounding box of all parts, for the cheap rejection test.
    pub aabb: Aabb,
    /// The tight 3D box around the parts, for labelled classes.
    pub label_box: Option<LidarBox>,
}

/// An object's first hit: where, and the material of the part hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectHit {
    /// Where the ray meets the part.
    pub hit: SurfaceHit,
    /// The part's material.
    pub material: Material,
}

impl SceneObject {
    /// An object of these parts, its [`SceneObject::aabb`] computed from them.
    pub fn new(class: ObjectClass, parts: Vec<Part>, label_box: Option<LidarBox>) -> SceneObject {
        let aabb = parts
            .iter()
            .fold(Aabb::EMPTY, |b, p| b.union(&p.shape.aabb()));
        SceneObject {
            class,
            parts,
            aabb,
            label_box,
        }
    }

    /// The nearest part the ray meets; porous parts only when `include_porous`. Tests
    /// every part: callers reject with [`SceneObject::aabb`] first.
    pub fn intersect(&self, ray: &Ray, include_porous: bool) -> Option<ObjectHit> {
        let mut best: Option<ObjectHit> = None;
        for part in &self.parts {
            if !include_porous && part.material.porosity > 0.0 {
                continue;
            }
            if let Some(hit) = part.shape.intersect(ray) {
                if best.is_none_or(|b| hit.t < b.hit.t) {
                    best = Some(ObjectHit {
                        hit,
                        material: part.material,
                    });
                }
            }
        }
        best
    }
}

/// Builds parts in an object's own frame (x along its heading, z up from its footprint
/// centre on the ground) and places them in the LiDAR frame.
pub struct LocalFrame {
    /// The object's ground point, the local origin, in the LiDAR frame.
    pub origin: Vec3,
    /// The object's heading: local +x, counter-clockwise from LiDAR +x.
    pub yaw: f64,
    /// The parts built so far, already in the LiDAR frame.
    pub parts: Vec<Part>,
}

impl LocalFrame {
    /// A frame at `origin` turned by `yaw`, with no parts yet.
    pub fn new(origin: Vec3, yaw: f64) -> LocalFrame {
        LocalFrame {
            origin,
            yaw,
            parts: Vec::new(),
        }
    }

    fn place(&self, local: Vec3) -> Vec3 {
        add(self.origin, rotate_z(local, self.yaw))
    }

    /// A box spanning local [min, max], axis-aligned in the object's frame.
    pub fn block(&mut self, min: Vec3, max: Vec3, material: Material) {
        let centre = scale(add(min, max), 0.5);
        let half: Vec3 = std::array::from_fn(|k| (max[k] - min[k]) / 2.0);
        let axes =
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]].map(|a| rotate_z(a, self.yaw));
        self.push(
            Shape::Box {
                centre: self.place(centre),
                axes,
                half,
            },
            material,
        );
    }

    /// A thin plate from local point `a` to `b` (in the x-z plane), `width` across y.
    /// `a` and `b` must differ in x or z, or the plate's axes are NaN.
    pub fn plate(&mut self, a: Vec3, b: Vec3, width: f64, thickness: f64, material: Material) {
        let run = [b[0] - a[0], 0.0, b[2] - a[2]];
        let length = (run[0] * run[0] + run[2] * run[2]).sqrt();
        let along = scale(run, 1.0 / length);
        let normal = [-along[2], 0.0, along[0]];
        let axes = [along, [0.0, 1.0, 0.0], normal].map(|a| rotate_z(a, self.yaw));
        let centre = scale(add(a, b), 0.5);
        self.push(
            Shape::Box {
                centre: self.place(centre),
                axes,
                half: [length / 2.0, width / 2.0, thickness / 2.0],
            },
            material,
        );
    }

    /// A cylinder across the object (a wheel): axis along local y.
    pub fn wheel(&mut self, centre: Vec3, radius: f64, width: f64, material: Material) {
        self.push(
            Shape::Cylinder {
                centre: self.place(centre),
                axis: rotate_z([0.0, 1.0, 0.0], self.yaw),
                radius,
                half_length: width / 2.0,
            },
            material,
        );
    }

    /// A vertical cylinder (a leg, a trunk) standing at local `bottom`.
    pub fn post(&mut self, bottom: Vec3, radius: f64, height: f64, material: Material) {
        self.push(Shape::post(self.place(bottom), radius, height), material);
    }

    /// An ellipsoid with its vertical semi-axis upright (heads, crowns, bushes).
    pub fn blob(&mut self, centre: Vec3, radii: Vec3, material: Material) {
        let radii = if (radii[0] - radii[1]).abs() < 1e-12 {
            radii
        } else {
            // Axis-aligned ellipsoids cannot turn with the object; use the mean footprint.
            let r = (radii[0] + radii[1]) / 2.0;
            [r, r, radii[2]]
        };
        self.push(
            Shape::Ellipsoid {
                centre: self.place(centre),
                radii,
            },
            material,
        );
    }

    /// Adds a part whose shape is already in the LiDAR frame.
    pub fn push(&mut self, shape: Shape, material: Material) {
        self.parts.push(Part { shape, material });
    }
}

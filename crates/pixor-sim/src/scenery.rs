//! Unlabelled scenery: buildings, trees, bushes, hedges and poles.

use rand::Rng;

use crate::material::Material;
use crate::math::Vec3;
use crate::object::{LocalFrame, ObjectClass, SceneObject};

/// A block `frontage` long (along `yaw`) and `depth` deep, of random height, standing
/// on `ground`, the centre of its footprint.
pub fn building<R: Rng>(
    rng: &mut R,
    ground: Vec3,
    yaw: f64,
    frontage: f64,
    depth: f64,
) -> SceneObject {
    let height = rng.gen_range(4.0..18.0);
    let facade = Material::diffuse(rng.gen_range(0.12..0.45));
    let mut frame = LocalFrame::new(ground, yaw);
    // Sunk a little so that sloping ground never shows a gap under the wall.
    frame.block(
        [-frontage / 2.0, -depth / 2.0, -0.5],
        [frontage / 2.0, depth / 2.0, height],
        facade,
    );
    SceneObject::new(ObjectClass::Building, frame.parts, None)
}

/// A tree on `ground`: a bark trunk under a porous, ellipsoidal crown.
pub fn tree<R: Rng>(rng: &mut R, ground: Vec3) -> SceneObject {
    let trunk_height = rng.gen_range(1.8..3.5);
    let crown = [rng.gen_range(1.0..2.5), 0.0, rng.gen_range(1.2..3.0)];
    let mut frame = LocalFrame::new(ground, 0.0);
    frame.post(
        [0.0, 0.0, -0.2],
        rng.gen_range(0.1..0.25),
        trunk_height + 0.2,
        Material::BARK,
    );
    frame.blob(
        [0.0, 0.0, trunk_height + 0.7 * crown[2]],
        [crown[0], crown[0], crown[2]],
        Material::FOLIAGE,
    );
    SceneObject::new(ObjectClass::Vegetation, frame.parts, None)
}

/// A porous, ellipsoidal bush on `ground`.
pub fn bush<R: Rng>(rng: &mut R, ground: Vec3) -> SceneObject {
    let radius = rng.gen_range(0.4..1.4);
    let height = rng.gen_range(0.4..1.2);
    let mut frame = LocalFrame::new(ground, 0.0);
    frame.blob(
        [0.0, 0.0, height * 0.6],
        [radius, radius, height],
        Material::FOLIAGE,
    );
    SceneObject::new(ObjectClass::Vegetation, frame.parts, None)
}

/// A porous hedge `length` long along `yaw`, centred on `ground`.
pub fn hedge<R: Rng>(rng: &mut R, ground: Vec3, yaw: f64, length: f64) -> SceneObject {
    let height = rng.gen_range(0.8..2.0);
    let width = rng.gen_range(0.6..1.2);
    let mut frame = LocalFrame::new(ground, yaw);
    frame.block(
        [-length / 2.0, -width / 2.0, -0.2],
        [length / 2.0, width / 2.0, height],
        Material::FOLIAGE,
    );
    SceneObject::new(ObjectClass::Vegetation, frame.parts, None)
}

/// A street lamp or sign post, with a sign plate half the time.
pub fn pole<R: Rng>(rng: &mut R, ground: Vec3, yaw: f64) -> SceneObject {
    let height = rng.gen_range(3.0..9.0);
    let mut frame = LocalFrame::new(ground, yaw);
    frame.post(
        [0.0, 0.0, -0.2],
        rng.gen_range(0.05..0.12),
        height + 0.2,
        Material::METAL_POLE,
    );
    if rng.gen_bool(0.5) {
        let z = rng.gen_range(2.0..height.min(3.2));
        frame.block(
            [-0.03, -0.35, z - 0.3],
            [0.03, 0.35, z + 0.3],
            Material::RETROREFLECTOR,
        );
    }
    SceneObject::new(ObjectClass::Pole, frame.parts, None)
}

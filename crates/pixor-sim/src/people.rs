//! Pedestrians and cyclists: legs, torso, arms and head (and a bicycle) inside KITTI-sized boxes.

use pixor_kitti::LidarBox;
use rand::Rng;

use crate::material::Material;
use crate::math::Vec3;
use crate::object::{LocalFrame, ObjectClass, SceneObject};
use crate::sampling::clamped_normal;

const SKIN: Material = Material {
    albedo: 0.3,
    extra_dropout: 0.0,
    porosity: 0.0,
    scatter_depth: 0.0,
};

fn label_box(ground: Vec3, yaw: f64, [l, w, h]: [f64; 3]) -> Option<LidarBox> {
    Some(LidarBox {
        x: ground[0],
        y: ground[1],
        z: ground[2] + h / 2.0,
        w,
        l,
        h,
        yaw: pixor_kitti::normalize_angle(yaw),
    })
}

/// A walking pedestrian; sizes around KITTI's `Pedestrian` means (h 1.76, w 0.66, l 0.84).
pub fn pedestrian<R: Rng>(rng: &mut R, ground: Vec3, yaw: f64) -> SceneObject {
    let h = clamped_normal(rng, 1.74, 0.1, (1.5, 1.95));
    let w = clamped_normal(rng, 0.64, 0.06, (0.5, 0.8));
    let l = clamped_normal(rng, 0.8, 0.15, (0.5, 1.1));
    let clothing = Material::diffuse(rng.gen_range(0.08..0.5));
    let stride = rng.gen_range(0.0..(l / 2.0 - 0.1));
    let leg_height = 0.47 * h;
    let torso_height = 0.33 * h;
    let mut frame = LocalFrame::new(ground, yaw);
    for (x, y) in [(stride, 0.1), (-stride, -0.1)] {
        frame.post([x, y, 0.0], 0.07, leg_height, clothing);
    }
    frame.block(
        [-0.12, -(w / 2.0 - 0.1), leg_height],
        [0.12, w / 2.0 - 0.1, leg_height + torso_height],
        clothing,
    );
    for side in [1.0, -1.0] {
        let swing = -side * stride * 0.5;
        frame.post(
            [swing, side * (w / 2.0 - 0.05), leg_height],
            0.045,
            torso_height,
            clothing,
        );
    }
    frame.blob([0.0, 0.0, h - 0.12], [0.1, 0.1, 0.12], SKIN);
    SceneObject::new(
        ObjectClass::Pedestrian,
        frame.parts,
        label_box(ground, yaw, [l, w, h]),
    )
}

/// A rider on a bicycle; sizes around KITTI's `Cyclist` means (l 1.76, w 0.6, h 1.73).
pub fn cyclist<R: Rng>(rng: &mut R, ground: Vec3, yaw: f64) -> SceneObject {
    let h = clamped_normal(rng, 1.72, 0.08, (1.5, 1.95));
    let w = clamped_normal(rng, 0.6, 0.06, (0.45, 0.8));
    let l = clamped_normal(rng, 1.76, 0.08, (1.55, 1.95));
    let clothing = Material::diffuse(rng.gen_range(0.08..0.5));
    let metal = Material::METAL_POLE;
    let wheel_radius = 0.34;
    let axle = l / 2.0 - wheel_radius - 0.01;
    let hip = 0.55 * h;
    let mut frame = LocalFrame::new(ground, yaw);
    for x in [axle, -axle] {
        frame.wheel([x, 0.0, wheel_radius], wheel_radius, 0.04, Material::TYRE);
    }
    frame.plate(
        [-axle, 0.0, wheel_radius],
        [0.2, 0.0, 0.8],
        0.04,
        0.04,
        metal,
    );
    frame.block([-0.25, -0.02, 0.78], [0.35, 0.02, 0.82], metal);
    frame.block(
        [axle - 0.12, -(w / 2.0 - 0.02), 0.98],
        [axle - 0.08, w / 2.0 - 0.02, 1.02],
        metal,
    );
    for side in [1.0, -1.0] {
        frame.post([-0.05, side * 0.12, 0.3], 0.065, hip - 0.3, clothing);
    }
    frame.plate(
        [-0.25, 0.0, hip],
        [0.1, 0.0, h - 0.3],
        w - 0.2,
        0.22,
        clothing,
    );
    frame.blob([0.15, 0.0, h - 0.13], [0.1, 0.1, 0.12], SKIN);
    SceneObject::new(
        ObjectClass::Cyclist,
        frame.parts,
        label_box(ground, yaw, [l, w, h]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn people_fit_inside_their_label_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100 {
            for object in [
                pedestrian(&mut rng, [0.0; 3], 0.0),
                cyclist(&mut rng, [0.0; 3], 0.0),
            ] {
                let b = object.label_box.unwrap();
                let (min, max) = (object.aabb.min, object.aabb.max);
                let slack = 1e-9;
                assert!(
                    min[0] >= -b.l / 2.0 - slack && max[0] <= b.l / 2.0 + slack,
                    "{:?} {b:?}",
                    object.aabb
                );
                assert!(
                    min[1] >= -b.w / 2.0 - slack && max[1] <= b.w / 2.0 + slack,
                    "{:?} {b:?}",
                    object.aabb
                );
                assert!(
                    min[2] >= -slack && max[2] <= b.h + slack,
                    "{:?} {b:?}",
                    object.aabb
                );
            }
        }
    }
}

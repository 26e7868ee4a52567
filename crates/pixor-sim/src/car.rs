//! Car shapes: body, bumpers, sills and wheels with arch gaps, a glass greenhouse with
//! raked windscreens and a roof, all inside the label box.

use pixor_kitti::LidarBox;
use rand::Rng;

use crate::material::Material;
use crate::math::Vec3;
use crate::object::{LocalFrame, ObjectClass, SceneObject};
use crate::sampling::clamped_normal;

/// The KITTI-like range (min, max) of car lengths [`CarSpec::random`] draws, metres.
pub const CAR_LENGTH: (f64, f64) = (3.2, 4.9);
/// The KITTI-like range (min, max) of car widths [`CarSpec::random`] draws, metres.
pub const CAR_WIDTH: (f64, f64) = (1.4, 1.9);
/// The KITTI-like range (min, max) of car heights [`CarSpec::random`] draws, metres.
pub const CAR_HEIGHT: (f64, f64) = (1.4, 1.7);

/// Body style: where the greenhouse sits and how long the boot is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarStyle {
    /// Bonnet length as a fraction of the car's length.
    pub bonnet: f64,
    /// Boot deck length (behind the rear window) as a fraction of the length.
    pub boot: f64,
    /// Belt line (bottom of the windows) as a fraction of the height.
    pub belt: f64,
    /// Albedo of the paint, 0..1 (see [`Material::albedo`]).
    pub paint_albedo: f64,
}

/// The size and style of one car; [`car`] builds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarSpec {
    /// Length in metres, the label's `l`.
    pub length: f64,
    /// Width in metres, the label's `w`.
    pub width: f64,
    /// Height in metres, the label's `h`.
    pub height: f64,
    /// Where the windows sit, and the paint.
    pub style: CarStyle,
}

impl CarSpec {
    /// Sizes drawn around the KITTI `Car` means (l 3.88, w 1.63, h 1.53 m), kept in range.
    pub fn random<R: Rng>(rng: &mut R) -> CarSpec {
        let hatchback = rng.gen_bool(0.4);
        CarSpec {
            length: clamped_normal(rng, 3.95, 0.4, CAR_LENGTH),
            width: clamped_normal(rng, 1.65, 0.1, CAR_WIDTH),
            height: clamped_normal(rng, 1.52, 0.08, CAR_HEIGHT),
            style: CarStyle {
                bonnet: rng.gen_range(0.22..0.3),
                boot: if hatchback {
                    rng.gen_range(0.02..0.05)
                } else {
                    rng.gen_range(0.12..0.2)
                },
                belt: rng.gen_range(0.56..0.64),
                // Dark cars return little, white ones a lot.
                paint_albedo: rng.gen_range(0.08..0.6),
            },
        }
    }
}

/// A car standing at `ground` (the LiDAR-frame point under its centre), heading `yaw`,
/// labelled with exactly `spec`'s box. `spec` is not checked: the parts are laid out for
/// sizes in the `CAR_*` ranges.
pub fn car(spec: &CarSpec, ground: Vec3, yaw: f64) -> SceneObject {
    let CarSpec {
        length: l,
        width: w,
        height: h,
        style,
    } = *spec;
    let paint = Material::diffuse(style.paint_albedo);
    let (half_l, half_w) = (l / 2.0, w / 2.0);
    let wheel_radius = 0.3 + 0.04 * (l - CAR_LENGTH.0) / (CAR_LENGTH.1 - CAR_LENGTH.0);
    let front_axle = half_l - 0.19 * l;
    let rear_axle = -half_l + 0.21 * l;
    // Clearance between tyre and wheel arch.
    let arch = 0.06;
    let arch_top = 2.0 * wheel_radius + 0.05;
    let belt = style.belt * h;
    let mut frame = LocalFrame::new(ground, yaw);

    frame.block(
        [-half_l + 0.02, -half_w, arch_top],
        [half_l - 0.02, half_w, belt],
        paint,
    );
    let sill = [
        rear_axle + wheel_radius + arch,
        front_axle - wheel_radius - arch,
    ];
    frame.block(
        [sill[0], -half_w + 0.03, 0.2],
        [sill[1], half_w - 0.03, arch_top],
        paint,
    );
    let front_bumper = front_axle + wheel_radius + arch;
    frame.block(
        [front_bumper, -half_w + 0.04, 0.25],
        [half_l - 0.04, half_w - 0.04, arch_top],
        paint,
    );
    let rear_bumper = rear_axle - wheel_radius - arch;
    frame.block(
        [-half_l + 0.04, -half_w + 0.04, 0.28],
        [rear_bumper, half_w - 0.04, arch_top],
        paint,
    );
    for end in [1.0, -1.0] {
        // Number plates: retro-reflective, flush with the bumpers.
        let x = end * (half_l - 0.03);
        frame.block(
            [x - 0.01, -0.26, 0.38],
            [x + 0.01, 0.26, 0.5],
            Material::RETROREFLECTOR,
        );
    }
    for axle in [front_axle, rear_axle] {
        for side in [1.0, -1.0] {
            let centre = [axle, side * (half_w - 0.13), wheel_radius];
            frame.wheel(centre, wheel_radius, 0.2, Material::TYRE);
        }
    }

    // The greenhouse: windscreen base behind the bonnet, rear window down to the boot.
    let screen_base = half_l - style.bonnet * l;
    let glass_height = h - belt;
    let roof_front = screen_base - 1.2 * glass_height;
    let boot_front = -half_l + style.boot * l;
    let roof_rear = (boot_front + 0.9 * glass_height).min(roof_front - 0.6);
    let glass_w = w - 0.2;
    frame.block(
        [roof_rear, -half_w + 0.1, belt],
        [roof_front, half_w - 0.1, h - 0.04],
        Material::GLASS,
    );
    frame.block(
        [roof_rear, -half_w + 0.12, h - 0.04],
        [roof_front, half_w - 0.12, h],
        paint,
    );
    frame.plate(
        [screen_base, 0.0, belt + 0.02],
        [roof_front, 0.0, h - 0.03],
        glass_w,
        0.04,
        Material::GLASS,
    );
    frame.plate(
        [roof_rear, 0.0, h - 0.03],
        [boot_front, 0.0, belt + 0.02],
        glass_w,
        0.04,
        Material::GLASS,
    );

    let label_box = LidarBox {
        x: ground[0],
        y: ground[1],
        z: ground[2] + h / 2.0,
        w,
        l,
        h,
        yaw: pixor_kitti::normalize_angle(yaw),
    };
    SceneObject::new(ObjectClass::Car, frame.parts, Some(label_box))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_cars_have_kitti_sizes_and_fit_their_label_box() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let spec = CarSpec::random(&mut rng);
            assert!(
                (CAR_LENGTH.0..=CAR_LENGTH.1).contains(&spec.length),
                "{spec:?}"
            );
            assert!(
                (CAR_WIDTH.0..=CAR_WIDTH.1).contains(&spec.width),
                "{spec:?}"
            );
            assert!(
                (CAR_HEIGHT.0..=CAR_HEIGHT.1).contains(&spec.height),
                "{spec:?}"
            );
            // Axis-aligned (yaw 0) at the origin, the parts' bounds are the label box.
            let object = car(&spec, [0.0, 0.0, 0.0], 0.0);
            let (min, max) = (object.aabb.min, object.aabb.max);
            let slack = 1e-9;
            assert!(min[0] >= -spec.length / 2.0 - slack && max[0] <= spec.length / 2.0 + slack);
            assert!(min[1] >= -spec.width / 2.0 - slack && max[1] <= spec.width / 2.0 + slack);
            assert!(
                min[2] >= -slack && max[2] <= spec.height + slack,
                "{min:?} {max:?}"
            );
            // Shaped like a car: the greenhouse is shorter than the body.
            assert!(object.parts.len() > 8);
            assert!(max[2] - min[2] > spec.height - 0.01);
        }
    }
}

//! KITTI labels of a simulated sweep: every car, pedestrian and cyclist the camera sees,
//! with truncation and 2D box from the calib's projection and occlusion from blocked rays.

use pixor_kitti::{Calib, Label};

use crate::raycast::{ObjectRays, Sweep};
use crate::scene::Scene;

/// Occlusion levels from the fraction of an object's rays that something else stopped:
/// up to 10 % → 0 (fully visible), up to 50 % → 1 (partly), more → 2 (largely); 3 when no
/// ray within range met the object at all.
pub const OCCLUSION_THRESHOLDS: [f64; 2] = [0.1, 0.5];

/// Objects in the image with fewer returns than this are written as `DontCare` regions:
/// their box is known, but nothing in the sweep shows it.
pub const MIN_LABEL_POINTS: u32 = 10;

/// KITTI's occlusion code for an object's rays, by [`OCCLUSION_THRESHOLDS`].
pub fn occlusion_level(rays: &ObjectRays) -> i32 {
    match rays.blocked_fraction() {
        None => pixor_kitti::OCCLUDED_UNKNOWN,
        Some(f) if f <= OCCLUSION_THRESHOLDS[0] => 0,
        Some(f) if f <= OCCLUSION_THRESHOLDS[1] => 1,
        Some(_) => 2,
    }
}

/// One label per object, in scene order, with the scene object it describes.
///
/// Objects outside image 2 are not labelled (as in KITTI, whose annotators labelled what
/// the camera shows); those inside it with fewer than [`MIN_LABEL_POINTS`] returns
/// become `DontCare` lines carrying only their 2D box.
///
/// `sweep` must be the sweep of `scene`: its [`Sweep::object_rays`] is indexed by scene
/// object, and one shorter than `scene.objects` panics.
pub fn label_sweep(
    scene: &Scene,
    sweep: &Sweep,
    calib: &Calib,
    image_size: (u32, u32),
) -> Vec<(usize, Label)> {
    let mut labels = Vec::new();
    for (index, object) in scene.objects.iter().enumerate() {
        let (Some(kind), Some(lidar_box)) = (object.class.kitti_type(), object.label_box) else {
            continue;
        };
        let Some(mut label) = calib.lidar_to_label(&lidar_box, kind, None, image_size) else {
            continue;
        };
        let rays = &sweep.object_rays[index];
        if rays.points < MIN_LABEL_POINTS {
            label = dont_care(label.bbox);
        } else {
            label.occluded = occlusion_level(rays);
        }
        labels.push((index, label));
    }
    labels
}

/// A KITTI `DontCare` region, with the placeholder values the devkit writes.
fn dont_care(bbox: [f64; 4]) -> Label {
    Label {
        kind: "DontCare".to_string(),
        truncated: -1.0,
        occluded: -1,
        alpha: -10.0,
        bbox,
        h: -1.0,
        w: -1.0,
        l: -1.0,
        location: [-1000.0; 3],
        rotation_y: -10.0,
        score: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn occlusion_thresholds() {
        let rays = |meeting, stopped| ObjectRays {
            meeting,
            stopped,
            points: stopped,
        };
        assert_eq!(occlusion_level(&rays(100, 100)), 0);
        assert_eq!(occlusion_level(&rays(100, 90)), 0);
        assert_eq!(occlusion_level(&rays(100, 89)), 1);
        assert_eq!(occlusion_level(&rays(100, 50)), 1);
        assert_eq!(occlusion_level(&rays(100, 49)), 2);
        assert_eq!(occlusion_level(&rays(0, 0)), 3);
    }
}

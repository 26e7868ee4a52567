//! LiDAR-frame 3D boxes and their conversion to and from KITTI camera-frame labels.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::{Calib, Label};

/// KITTI's occlusion code for "unknown", given to labels made from detections.
pub const OCCLUDED_UNKNOWN: i32 = 3;

/// A 3D box in the LiDAR frame (x forward, y left, z up), metres and radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarBox {
    /// Centre x (the centre of the box, not of its bottom face).
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Centre z, half the height above the bottom face.
    pub z: f64,
    /// Extent across the heading.
    pub w: f64,
    /// Extent along the heading.
    pub l: f64,
    /// Extent along z.
    pub h: f64,
    /// Heading, counter-clockwise from +x.
    pub yaw: f64,
}

/// What PIXOR does not predict about a car: its height and where the ground is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarPrior {
    /// Box height in metres.
    pub height: f64,
    /// Ground height in LiDAR z, metres: the box bottom sits here.
    pub ground_z: f64,
}

impl Default for CarPrior {
    /// `height` 1.56 m: the car anchor height of VoxelNet (Zhou & Tuzel, CVPR 2018),
    /// close to the KITTI training-set mean for `Car` (the 20 Car labels of the shared
    /// frames average 1.53 m). `ground_z` -1.73 m: the KITTI recording platform mounts the
    /// Velodyne 1.73 m above the road (Geiger et al., IJRR 2013, sensor setup), so flat
    /// ground lies at z = -1.73 in the LiDAR frame.
    fn default() -> Self {
        CarPrior {
            height: 1.56,
            ground_z: -1.73,
        }
    }
}

impl LidarBox {
    /// A 3D box from a BEV detection, standing on the prior's ground with its height;
    /// `yaw` is wrapped by [`normalize_angle`]. Unchecked: non-finite values pass through.
    pub fn from_bev(x: f64, y: f64, yaw: f64, w: f64, l: f64, prior: &CarPrior) -> LidarBox {
        LidarBox {
            x,
            y,
            z: prior.ground_z + prior.height / 2.0,
            w,
            l,
            h: prior.height,
            yaw: normalize_angle(yaw),
        }
    }
}

/// Wraps an angle into [-pi, pi); non-finite angles stay non-finite.
pub fn normalize_angle(angle: f64) -> f64 {
    let shifted = (angle + PI).rem_euclid(TAU);
    // rem_euclid may round up to exactly TAU for tiny negative inputs.
    let shifted = if shifted >= TAU { 0.0 } else { shifted };
    shifted - PI
}

impl Calib {
    /// A label's 3D box in the LiDAR frame (the convention of the shared data's NOTICE.md):
    /// centre = `rect_to_velo(location)` raised by h/2 in LiDAR z, yaw = -rotation_y - pi/2.
    pub fn label_to_lidar(&self, label: &Label) -> LidarBox {
        let bottom = self.rect_to_velo(label.location);
        LidarBox {
            x: bottom[0],
            y: bottom[1],
            z: bottom[2] + label.h / 2.0,
            w: label.w,
            l: label.l,
            h: label.h,
            yaw: normalize_angle(-label.rotation_y - FRAC_PI_2),
        }
    }

    /// The KITTI label of a LiDAR box, the inverse of [`Calib::label_to_lidar`] plus what a
    /// label holds besides the 3D box: alpha, the image 2 box clipped to `image_size`
    /// (width, height), truncation from that clipping, and occlusion "unknown".
    ///
    /// `None` when the box centre is behind the camera or the box is not in the image;
    /// see [`Calib::project_label_box`] for boxes that reach behind the camera.
    pub fn lidar_to_label(
        &self,
        b: &LidarBox,
        kind: &str,
        score: Option<f64>,
        image_size: (u32, u32),
    ) -> Option<Label> {
        let location = self.velo_to_rect([b.x, b.y, b.z - b.h / 2.0]);
        let rotation_y = normalize_angle(-b.yaw - FRAC_PI_2);
        let mut label = Label {
            kind: kind.to_string(),
            truncated: 0.0,
            occluded: OCCLUDED_UNKNOWN,
            alpha: normalize_angle(rotation_y - location[0].atan2(location[2])),
            bbox: [0.0; 4],
            h: b.h,
            w: b.w,
            l: b.l,
            location,
            rotation_y,
            score,
        };
        let image_box = self.project_label_box(&label, image_size)?;
        label.bbox = image_box.bbox;
        label.truncated = image_box.truncated;
        Some(label)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_into_half_open_range() {
        let cases = [
            (0.0, 0.0),
            (PI, -PI),
            (-PI, -PI),
            (3.0 * PI / 2.0, -PI / 2.0),
            (-5.0 * PI / 2.0, -PI / 2.0),
            (7.0, 7.0 - TAU),
        ];
        for (input, expected) in cases {
            let got = normalize_angle(input);
            assert!(
                (got - expected).abs() < 1e-12,
                "normalize_angle({input}) = {got}, expected {expected}"
            );
            assert!((-PI..PI).contains(&got));
        }
        assert!((-PI..PI).contains(&normalize_angle(-1e-300)));
        assert!(normalize_angle(f64::NAN).is_nan());
    }

    #[test]
    fn bev_box_stands_on_the_prior_ground() {
        let prior = CarPrior::default();
        let b = LidarBox::from_bev(10.0, -2.0, 4.0, 1.6, 3.9, &prior);
        assert!((b.z - b.h / 2.0 - prior.ground_z).abs() < 1e-12);
        assert_eq!((b.h, b.w, b.l), (prior.height, 1.6, 3.9));
        assert!((b.yaw - (4.0 - TAU)).abs() < 1e-12);
    }
}

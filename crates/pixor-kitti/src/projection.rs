//! The image 2 box of a 3D label: its corners projected with P2, clipped to the image.

use crate::calib::MIN_DEPTH;
use crate::{Calib, Label};

/// Corner pairs of the 12 box edges in [`Label::corners_rect`] order.
const BOX_EDGES: [(usize, usize); 12] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// A 3D box's footprint in image 2, pixels (left, top, right, bottom).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageBox {
    /// The bounding rectangle clipped to the image, 0..width-1 by 0..height-1.
    pub bbox: [f64; 4],
    /// The bounding rectangle before clipping.
    pub unclipped: [f64; 4],
    /// 1 - clipped area / unclipped area; 0 when the box is entirely inside.
    pub truncated: f64,
}

impl Label {
    /// The 8 corners of the 3D box in rect coordinates, in the KITTI devkit's order:
    /// bottom face 0-3, then the top face 4-7 above the same corners (rect y points down).
    pub fn corners_rect(&self) -> [[f64; 3]; 8] {
        let (half_l, half_w) = (self.l / 2.0, self.w / 2.0);
        let along = [
            half_l, half_l, -half_l, -half_l, half_l, half_l, -half_l, -half_l,
        ];
        let across = [
            half_w, -half_w, -half_w, half_w, half_w, -half_w, -half_w, half_w,
        ];
        let (sin, cos) = self.rotation_y.sin_cos();
        let [x, y, z] = self.location;
        std::array::from_fn(|i| {
            let up = if i < 4 { 0.0 } else { -self.h };
            [
                x + cos * along[i] + sin * across[i],
                y + up,
                z - sin * along[i] + cos * across[i],
            ]
        })
    }
}

impl Calib {
    /// Projects the label's 3D box into image 2 and clips it to `image_size` (width, height).
    ///
    /// `None` when a value is not finite, the box centre is at most [`MIN_DEPTH`] in front
    /// of the camera, or the projection misses the image.
    ///
    /// A box that reaches behind the camera is first cut by the plane depth = `MIN_DEPTH`
    /// (the in-front corners plus the points where the 12 edges cross that plane), so the
    /// rectangle is that of the visible part of the box. Points so close to the camera
    /// plane project far outside the image, so such a box gets a truncation near 1, as
    /// it would with an ideal pinhole camera.
    pub fn project_label_box(&self, label: &Label, image_size: (u32, u32)) -> Option<ImageBox> {
        let corners = label.corners_rect();
        if !corners.iter().flatten().all(|v| v.is_finite()) {
            return None;
        }
        let bottom_to_centre = [
            label.location[0],
            label.location[1] - label.h / 2.0,
            label.location[2],
        ];
        if self.project_homogeneous(bottom_to_centre)[2] <= MIN_DEPTH {
            return None;
        }
        let projected = corners.map(|c| self.project_homogeneous(c));
        let in_front = |h: &[f64; 3]| h[2] > MIN_DEPTH;
        let mut pixels: Vec<[f64; 2]> = projected
            .iter()
            .filter(|h| in_front(h))
            .map(|h| [h[0] / h[2], h[1] / h[2]])
            .collect();
        for (a, b) in BOX_EDGES {
            let (ha, hb) = (projected[a], projected[b]);
            if in_front(&ha) != in_front(&hb) {
                // Homogeneous coordinates are linear along the edge, so interpolate them.
                let t = (MIN_DEPTH - ha[2]) / (hb[2] - ha[2]);
                let h: [f64; 3] = std::array::from_fn(|k| ha[k] + t * (hb[k] - ha[k]));
                pixels.push([h[0] / MIN_DEPTH, h[1] / MIN_DEPTH]);
            }
        }
        let unclipped = bounding_rectangle(&pixels)?;
        let (max_u, max_v) = (f64::from(image_size.0) - 1.0, f64::from(image_size.1) - 1.0);
        let bbox = [
            unclipped[0].max(0.0),
            unclipped[1].max(0.0),
            unclipped[2].min(max_u),
            unclipped[3].min(max_v),
        ];
        if !(bbox[2] >= bbox[0] && bbox[3] >= bbox[1]) {
            return None;
        }
        let unclipped_area = area(&unclipped);
        let truncated = if unclipped_area > 0.0 {
            (1.0 - area(&bbox) / unclipped_area).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some(ImageBox {
            bbox,
            unclipped,
            truncated,
        })
    }
}

fn bounding_rectangle(pixels: &[[f64; 2]]) -> Option<[f64; 4]> {
    let first = pixels.first()?;
    let start = [first[0], first[1], first[0], first[1]];
    Some(pixels.iter().fold(start, |r, p| {
        [
            r[0].min(p[0]),
            r[1].min(p[1]),
            r[2].max(p[0]),
            r[3].max(p[1]),
        ]
    }))
}

fn area(rect: &[f64; 4]) -> f64 {
    (rect[2] - rect[0]) * (rect[3] - rect[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    const PIXEL_TOLERANCE: f64 = 1e-9;

    /// A pinhole with focal length 100 px and principal point (50, 50); identity extrinsics.
    fn pinhole() -> Calib {
        Calib {
            p2: [
                [100.0, 0.0, 50.0, 0.0],
                [0.0, 100.0, 50.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
            r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            tr_velo_to_cam: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ],
        }
    }

    fn cube(location: [f64; 3], size: f64) -> Label {
        Label {
            kind: "Car".into(),
            truncated: 0.0,
            occluded: 0,
            alpha: 0.0,
            bbox: [0.0; 4],
            h: size,
            w: size,
            l: size,
            location,
            rotation_y: 0.0,
            score: None,
        }
    }

    #[test]
    fn axis_aligned_cube_projects_to_its_near_face() {
        // Cube of side 2 centred at (0, 0, 10): its near face at z = 9 spans ±1 m, so
        // ±100/9 px around the principal point.
        let image_box = pinhole()
            .project_label_box(&cube([0.0, 1.0, 10.0], 2.0), (1000, 1000))
            .unwrap();
        let half = 100.0 / 9.0;
        let expected = [50.0 - half, 50.0 - half, 50.0 + half, 50.0 + half];
        for (got, want) in image_box.bbox.iter().zip(expected) {
            assert!(
                (got - want).abs() < PIXEL_TOLERANCE,
                "{:?} vs {expected:?}",
                image_box.bbox
            );
        }
        assert_eq!(image_box.truncated, 0.0);
    }

    #[test]
    fn clipping_sets_truncation_from_the_area_lost() {
        // The same cube in a 51x1000 image keeps only u <= 50: half its width.
        let image_box = pinhole()
            .project_label_box(&cube([0.0, 1.0, 10.0], 2.0), (51, 1000))
            .unwrap();
        assert!((image_box.bbox[2] - 50.0).abs() < PIXEL_TOLERANCE);
        assert!(
            (image_box.truncated - 0.5).abs() < PIXEL_TOLERANCE,
            "{}",
            image_box.truncated
        );
    }

    #[test]
    fn box_reaching_behind_the_camera_is_cut_at_the_near_plane() {
        // Side 4 centred at depth 1: the back face is at depth -1, the centre in front.
        let image_box = pinhole()
            .project_label_box(&cube([0.0, 2.0, 1.0], 4.0), (1000, 1000))
            .unwrap();
        assert!(
            image_box.unclipped[0] < -1e4 && image_box.unclipped[2] > 1e4,
            "{:?}",
            image_box.unclipped
        );
        assert_eq!(image_box.bbox, [0.0, 0.0, 999.0, 999.0]);
        assert!(image_box.truncated > 0.99);
    }

    #[test]
    fn boxes_behind_or_beside_the_image_have_no_projection() {
        let calib = pinhole();
        assert!(calib
            .project_label_box(&cube([0.0, 1.0, -10.0], 2.0), (1000, 1000))
            .is_none());
        assert!(calib
            .project_label_box(&cube([-50.0, 1.0, 10.0], 2.0), (1000, 1000))
            .is_none());
        assert!(calib
            .project_label_box(&cube([0.0, 1.0, 10.0], 2.0), (0, 0))
            .is_none());
        assert!(calib
            .project_label_box(&cube([f64::NAN, 1.0, 10.0], 2.0), (1000, 1000))
            .is_none());
    }
}

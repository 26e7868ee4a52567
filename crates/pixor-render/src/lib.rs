//! Bird's-eye-view pictures of a LiDAR sweep, like the result figures of the PIXOR paper.
//!
//! [`render_bev`] draws a [`Scene`] into an [`image::RgbImage`], in this order:
//! - the ground: dark, and grey where the camera does not see it ([`CameraView`],
//!   only when a calib is given; KITTI labels nothing there);
//! - faint range circles around the sensor, every 10 m by default ([`RenderOptions`]);
//! - the points, one pixel per detector grid cell, the highest point of a cell shading it
//!   by height or reflectance ([`Shade`]);
//! - ground truth in blue ([`GroundTruth`]: cars strong, other classes lighter), drawn
//!   wider than the detections so that a perfect detection leaves a blue rim;
//! - detections in red on top.
//!
//! Boxes are outlines with a mark from the centre to the front edge, so the heading
//! shows. The mapping between metres and pixels is [`BevView`]: heading up, sensor at
//! the bottom, one pixel per detector cell. Everything here is a pure function of its
//! inputs; reading files and writing the PNG are the caller's.

#![deny(missing_docs)]

mod boxes;
mod camera;
pub mod palette;
mod points;
mod rings;
mod view;

pub use boxes::{draw_box, Stroke};
pub use camera::{draw_out_of_view, CameraView};
pub use points::{draw_points, shade_value, Shade};
pub use rings::draw_range_rings;
pub use view::{BevView, MAX_SIDE};

use image::RgbImage;
use pixor_geometry::BevBox;

/// Line width of detections, in pixels.
pub const DETECTION_WIDTH: f64 = 2.0;
/// Line width of ground-truth cars: wider than [`DETECTION_WIDTH`] so both show where
/// they coincide.
pub const GROUND_TRUTH_WIDTH: f64 = 4.0;
/// Line width of ground truth of other classes.
pub const GROUND_TRUTH_OTHER_WIDTH: f64 = 2.0;

/// What this crate refuses: only views that cannot be drawn.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// [`BevView::new`] was given a range that is not finite with min < max, a resolution
    /// that is not positive, or a picture side outside 1..=[`MAX_SIDE`]; the reason says
    /// which.
    #[error("invalid view: {0}")]
    InvalidView(String),
}

/// One labelled object in the LiDAR frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// The label's box on the LiDAR ground plane.
    pub bev: BevBox,
    /// A `Car` label (drawn strong) rather than another class (drawn lighter).
    pub is_car: bool,
}

/// Everything one picture shows.
#[derive(Debug, Clone, Default)]
pub struct Scene<'a> {
    /// `[x, y, z, reflectance]` in the LiDAR frame, as in a velodyne file.
    pub points: &'a [[f32; 4]],
    /// Detected boxes in the LiDAR frame, drawn red on top of everything.
    pub detections: &'a [BevBox],
    /// Labelled objects, drawn blue under the detections.
    pub ground_truth: &'a [GroundTruth],
    /// Without a camera, no ground is greyed.
    pub camera: Option<&'a CameraView>,
}

/// Range circles every this many metres unless told otherwise: the paper's range bins
/// (0-30, 30-50, 50-70 m) fall on them.
pub const RING_SPACING_M: f64 = 10.0;

/// How a scene is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// What the grey of a point says; [`Shade::Height`] by default.
    pub shade: Shade,
    /// Metres between range circles; `None` for none.
    pub ring_spacing: Option<f64>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            shade: Shade::Height,
            ring_spacing: Some(RING_SPACING_M),
        }
    }
}

/// Draws `scene` over `view`; the picture is `view.size()` pixels.
///
/// Refuses nothing: what falls outside the view, invalid boxes and NaN points are left
/// out. Costs one pass over the points and boxes, plus, with a camera, one projection
/// per pixel.
pub fn render_bev(scene: &Scene, view: &BevView, options: &RenderOptions) -> RgbImage {
    let (width, height) = view.size();
    let mut image = RgbImage::from_pixel(width, height, palette::BACKGROUND);
    if let Some(camera) = scene.camera {
        draw_out_of_view(&mut image, view, camera);
    }
    if let Some(spacing) = options.ring_spacing {
        draw_range_rings(&mut image, view, spacing);
    }
    draw_points(&mut image, scene.points, view, options.shade);
    for truth in scene.ground_truth.iter().filter(|t| !t.is_car) {
        draw_box(
            &mut image,
            &truth.bev,
            view,
            Stroke {
                colour: palette::GROUND_TRUTH_OTHER,
                width: GROUND_TRUTH_OTHER_WIDTH,
            },
        );
    }
    for truth in scene.ground_truth.iter().filter(|t| t.is_car) {
        draw_box(
            &mut image,
            &truth.bev,
            view,
            Stroke {
                colour: palette::GROUND_TRUTH_CAR,
                width: GROUND_TRUTH_WIDTH,
            },
        );
    }
    for detection in scene.detections {
        draw_box(
            &mut image,
            detection,
            view,
            Stroke {
                colour: palette::DETECTION,
                width: DETECTION_WIDTH,
            },
        );
    }
    image
}

#[cfg(test)]
mod tests;

//! The camera's field of view on the ground, from a KITTI calib and the image size.

use image::RgbImage;
use pixor_kitti::{Calib, CarPrior};

use crate::palette::OUT_OF_VIEW;
use crate::BevView;

/// The left colour camera (image 2) of a frame: what part of the ground it sees.
#[derive(Debug, Clone)]
pub struct CameraView {
    /// The frame's calibration: LiDAR to camera and the image 2 projection.
    pub calib: Calib,
    /// Image 2 size (width, height) in pixels.
    pub image_size: (u32, u32),
    /// LiDAR z of the ground, where the BEV pixels are taken to lie.
    pub ground_z: f64,
}

impl CameraView {
    /// A camera over KITTI's flat ground ([`CarPrior`]'s `ground_z`, 1.73 m below the LiDAR).
    pub fn new(calib: Calib, image_size: (u32, u32)) -> CameraView {
        CameraView {
            calib,
            image_size,
            ground_z: CarPrior::default().ground_z,
        }
    }

    /// Whether the camera sees the ground point (x, y): in front of it (positive depth)
    /// and projecting into the image's columns.
    ///
    /// The image rows are not checked: a BEV pixel stands for the whole vertical column
    /// above it, and the nearest metres of ground lie below the image's bottom edge
    /// although the objects standing there are in view (and labelled).
    pub fn sees(&self, x: f64, y: f64) -> bool {
        let rect = self.calib.velo_to_rect([x, y, self.ground_z]);
        match self.calib.project_rect(rect) {
            Some([u, _]) => u >= 0.0 && u < f64::from(self.image_size.0),
            None => false,
        }
    }
}

/// Greys every pixel whose centre the camera does not see ([`CameraView::sees`]): one
/// projection per pixel of the view.
pub fn draw_out_of_view(image: &mut RgbImage, view: &BevView, camera: &CameraView) {
    let (width, height) = view.size();
    for row in 0..height {
        for column in 0..width {
            let [x, y] = view.pixel_centre(column, row);
            if !camera.sees(x, y) {
                image.put_pixel(column, row, OUT_OF_VIEW);
            }
        }
    }
}

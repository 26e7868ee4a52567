//! The point layer: each pixel shows the highest point above it, shaded by its height
//! or its reflectance.

use image::RgbImage;

use crate::palette::point_colour;
use crate::BevView;

/// What the grey of a point says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Shade {
    /// Height within the view's z range: bottom dark, top bright.
    #[default]
    Height,
    /// Reflectance, 0 dark to 1 bright.
    Intensity,
}

/// The shade value of a point `[x, y, z, reflectance]`: 0..1 for a height inside the
/// view's z range or a reflectance in 0..1, unclamped otherwise
/// ([`crate::palette::point_colour`] clamps).
pub fn shade_value(point: &[f32; 4], view: &BevView, shade: Shade) -> f64 {
    match shade {
        Shade::Height => (f64::from(point[2]) - view.z[0]) / (view.z[1] - view.z[0]),
        Shade::Intensity => f64::from(point[3]),
    }
}

/// Paints every point inside the view (x, y and z; NaN never is) in its pixel.
///
/// Where several points share a pixel the highest wins, as seen from above. Costs one
/// pass over the points and a height buffer of 8 bytes per pixel of the view.
pub fn draw_points(image: &mut RgbImage, points: &[[f32; 4]], view: &BevView, shade: Shade) {
    let (width, height) = view.size();
    let mut top_z = vec![f64::NEG_INFINITY; width as usize * height as usize];
    for point in points {
        let z = f64::from(point[2]);
        if !(z >= view.z[0] && z < view.z[1]) {
            continue;
        }
        let Some((column, row)) = view.pixel_of(f64::from(point[0]), f64::from(point[1])) else {
            continue;
        };
        let index = row as usize * width as usize + column as usize;
        if z > top_z[index] {
            top_z[index] = z;
            image.put_pixel(column, row, point_colour(shade_value(point, view, shade)));
        }
    }
}

//! Faint circles of equal distance from the sensor, to read ranges off the picture.

use image::RgbImage;
use imageproc::drawing::draw_hollow_circle_mut;

use crate::palette::RANGE_RING;
use crate::BevView;

/// The most circles drawn; spacings so small that more would be needed are refused
/// quietly (nothing drawn), since they would only hide the points.
const MAX_RINGS: f64 = 200.0;

/// Draws a circle every `spacing` metres around the sensor (LiDAR origin), out to the
/// view's farthest corner. Nothing for a spacing that is not positive and finite.
pub fn draw_range_rings(image: &mut RgbImage, view: &BevView, spacing: f64) {
    let farthest = [view.x[0], view.x[1]]
        .iter()
        .flat_map(|x| [view.y[0], view.y[1]].map(|y| x.hypot(y)))
        .fold(0.0, f64::max);
    if !(spacing.is_finite() && spacing > 0.0) || farthest / spacing > MAX_RINGS {
        return;
    }
    let [column, row] = view.to_pixel(0.0, 0.0);
    let centre = (column.round() as i32, row.round() as i32);
    let mut radius = spacing;
    while radius <= farthest {
        draw_hollow_circle_mut(
            image,
            centre,
            (radius / view.resolution).round() as i32,
            RANGE_RING,
        );
        radius += spacing;
    }
}

//! Oriented boxes drawn as outlines with a heading mark from the centre to the front.

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_line_segment_mut, draw_polygon_mut};
use imageproc::point::Point;
use pixor_geometry::BevBox;

use crate::BevView;

/// How one box is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stroke {
    /// Colour of the outline and the heading mark.
    pub colour: Rgb<u8>,
    /// Line width in pixels.
    pub width: f64,
}

/// Draws the outline of `bev` and a line from its centre to the middle of its front
/// edge. Invalid boxes (see [`BevBox::is_valid`]) and boxes entirely outside the view
/// are skipped.
pub fn draw_box(image: &mut RgbImage, bev: &BevBox, view: &BevView, stroke: Stroke) {
    if !bev.is_valid() || !near_view(bev, view, stroke) {
        return;
    }
    let corners = bev.corners().map(|[x, y]| view.to_pixel(x, y));
    for i in 0..4 {
        thick_segment(image, corners[i], corners[(i + 1) % 4], stroke);
    }
    // Corners 0 and 3 are front-left and front-right.
    let front = [
        0.5 * (corners[0][0] + corners[3][0]),
        0.5 * (corners[0][1] + corners[3][1]),
    ];
    thick_segment(image, view.to_pixel(bev.x, bev.y), front, stroke);
}

/// Whether any of the box, with its line width, can fall inside the picture; keeps
/// far-away coordinates out of the integer rasterizer.
fn near_view(bev: &BevBox, view: &BevView, stroke: Stroke) -> bool {
    let margin = bev.circumradius() + stroke.width * view.resolution;
    bev.x + margin >= view.x[0]
        && bev.x - margin <= view.x[1]
        && bev.y + margin >= view.y[0]
        && bev.y - margin <= view.y[1]
}

/// A segment `stroke.width` pixels wide with round ends, as a filled quadrilateral and
/// two discs, so that consecutive edges join without notches.
fn thick_segment(image: &mut RgbImage, start: [f64; 2], end: [f64; 2], stroke: Stroke) {
    let half = 0.5 * stroke.width;
    let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
    let length = dx.hypot(dy);
    let radius = (half - 0.5).round().max(0.0) as i32;
    for p in [start, end] {
        draw_filled_circle_mut(image, pixel_point(p), radius, stroke.colour);
    }
    if length == 0.0 {
        return;
    }
    let (nx, ny) = (-dy / length * half, dx / length * half);
    let quad = [
        [start[0] + nx, start[1] + ny],
        [end[0] + nx, end[1] + ny],
        [end[0] - nx, end[1] - ny],
        [start[0] - nx, start[1] - ny],
    ]
    .map(|p| {
        let (x, y) = pixel_point(p);
        Point::new(x, y)
    });
    if quad[0] == quad[3] {
        // Thinner than a pixel once rounded: a plain line.
        let as_f32 = |p: [f64; 2]| (p[0] as f32 - 0.5, p[1] as f32 - 0.5);
        draw_line_segment_mut(image, as_f32(start), as_f32(end), stroke.colour);
    } else {
        draw_polygon_mut(image, &quad, stroke.colour);
    }
}

/// The pixel whose square holds a continuous pixel coordinate.
fn pixel_point(p: [f64; 2]) -> (i32, i32) {
    (p[0].floor() as i32, p[1].floor() as i32)
}

//! The pictured region and its mapping between LiDAR metres and image pixels.

use crate::RenderError;

/// A bird's-eye-view region of the LiDAR frame drawn at a fixed ground resolution.
///
/// The picture looks down with the sensor's heading (+x) up and its left (+y) to the
/// left, so the sensor sits at the bottom edge when `x` starts at 0. Ranges are
/// half-open `[min, max)` like the detector's ROI, and a pixel is the detector's grid
/// cell at the same resolution: row 0 holds the largest x, column 0 the largest y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevView {
    /// `[min, max)` along LiDAR x (forward), metres: the picture's rows.
    pub x: [f64; 2],
    /// `[min, max)` along LiDAR y (left), metres: the picture's columns.
    pub y: [f64; 2],
    /// Heights shaded by [`crate::Shade::Height`]; points outside are not drawn.
    pub z: [f64; 2],
    /// Metres per pixel.
    pub resolution: f64,
}

/// The largest picture side accepted, in pixels (a 0.1 m grid of 1.6 km).
pub const MAX_SIDE: u32 = 16_384;

impl BevView {
    /// The PIXOR paper's KITTI ROI: x 0..70 m, y -40..40 m, z -2.5..1 m at 0.1 m.
    pub const PAPER: BevView = BevView {
        x: [0.0, 70.0],
        y: [-40.0, 40.0],
        z: [-2.5, 1.0],
        resolution: 0.1,
    };

    /// A view after checking that its ranges are finite and non-empty and that the
    /// picture it gives has a sensible size: [`RenderError::InvalidView`] for a range
    /// that is not finite with min < max, a resolution that is not positive and finite,
    /// or a side that rounds to 0 or more than [`MAX_SIDE`] pixels.
    pub fn new(
        x: [f64; 2],
        y: [f64; 2],
        z: [f64; 2],
        resolution: f64,
    ) -> Result<BevView, RenderError> {
        let invalid = |reason: String| Err(RenderError::InvalidView(reason));
        for (axis, r) in [("x", x), ("y", y), ("z", z)] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return invalid(format!("{axis} range {r:?} is not finite with min < max"));
            }
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return invalid(format!("resolution {resolution} m is not positive"));
        }
        let view = BevView {
            x,
            y,
            z,
            resolution,
        };
        let (width, height) = (cells(y, resolution), cells(x, resolution));
        let allowed = 1.0..=f64::from(MAX_SIDE);
        if !(allowed.contains(&width) && allowed.contains(&height)) {
            return invalid(format!(
                "the picture would be {width}x{height} pixels (allowed 1..={MAX_SIDE} a side)"
            ));
        }
        Ok(view)
    }

    /// Picture size in pixels as (width, height) = (y cells, x cells).
    pub fn size(&self) -> (u32, u32) {
        (
            cells(self.y, self.resolution) as u32,
            cells(self.x, self.resolution) as u32,
        )
    }

    /// Continuous pixel coordinates (column, row) of a LiDAR ground point; pixel
    /// `(c, r)` covers `[c, c + 1) x [r, r + 1)`.
    pub fn to_pixel(&self, x: f64, y: f64) -> [f64; 2] {
        let (width, height) = self.size();
        [
            f64::from(width) - (y - self.y[0]) / self.resolution,
            f64::from(height) - (x - self.x[0]) / self.resolution,
        ]
    }

    /// The pixel holding a LiDAR ground point, `None` outside the view.
    ///
    /// Cells are counted from the minimum as the voxelizer does, `floor((v - min) / res)`,
    /// so a point lands in the pixel of the detector's grid cell it fills.
    pub fn pixel_of(&self, x: f64, y: f64) -> Option<(u32, u32)> {
        let (width, height) = self.size();
        let cell_x = ((x - self.x[0]) / self.resolution).floor();
        let cell_y = ((y - self.y[0]) / self.resolution).floor();
        let inside = |cell: f64, n: u32| cell >= 0.0 && cell < f64::from(n);
        if !(inside(cell_x, height) && inside(cell_y, width)) {
            return None;
        }
        Some((width - 1 - cell_y as u32, height - 1 - cell_x as u32))
    }

    /// The LiDAR ground coordinates (x, y) of a pixel's centre, for a pixel inside the
    /// picture (past it the `u32` arithmetic can overflow).
    pub fn pixel_centre(&self, column: u32, row: u32) -> [f64; 2] {
        let (width, height) = self.size();
        [
            self.x[0] + (f64::from(height - row) - 0.5) * self.resolution,
            self.y[0] + (f64::from(width - column) - 0.5) * self.resolution,
        ]
    }
}

/// Pixels along one axis, `round((max - min) / res)` as in the detector's grid.
fn cells(range: [f64; 2], resolution: f64) -> f64 {
    ((range[1] - range[0]) / resolution).round()
}

#[cfg(test)]
mod tests {
    use super::*;

    const PIXEL_TOLERANCE: f64 = 1e-9;

    #[test]
    fn paper_view_is_800_wide_and_700_high() {
        assert_eq!(BevView::PAPER.size(), (800, 700));
    }

    #[test]
    fn roi_corners_map_to_the_picture_corners() {
        let view = BevView::PAPER;
        // Just inside each ROI corner; by hand: column = 799 - floor((y + 40) / 0.1),
        // row = 699 - floor(x / 0.1).
        let cases = [
            ((69.95, 39.95), (0, 0)),
            ((69.95, -39.95), (799, 0)),
            ((0.05, 39.95), (0, 699)),
            ((0.05, -39.95), (799, 699)),
            ((0.0, -40.0), (799, 699)),
        ];
        for ((x, y), pixel) in cases {
            assert_eq!(view.pixel_of(x, y), Some(pixel), "({x}, {y})");
        }
        // The ranges are half-open: the maxima and anything beyond are outside.
        for (x, y) in [
            (70.0, 0.0),
            (35.0, 40.0),
            (-0.01, 0.0),
            (35.0, -40.01),
            (f64::NAN, 0.0),
        ] {
            assert_eq!(view.pixel_of(x, y), None, "({x}, {y})");
        }
        // Continuous coordinates: the corners of the ROI are the corners of the picture.
        let corners = [
            ((70.0, 40.0), [0.0, 0.0]),
            ((0.0, -40.0), [800.0, 700.0]),
            ((35.0, 0.0), [400.0, 350.0]),
        ];
        for ((x, y), expected) in corners {
            let got = view.to_pixel(x, y);
            assert!(
                (got[0] - expected[0]).abs() < PIXEL_TOLERANCE
                    && (got[1] - expected[1]).abs() < PIXEL_TOLERANCE,
                "({x}, {y}) -> {got:?}"
            );
        }
    }

    #[test]
    fn pixel_centres_invert_pixel_of() {
        let view = BevView::PAPER;
        let [x, y] = view.pixel_centre(0, 0);
        assert!(
            (x - 69.95).abs() < PIXEL_TOLERANCE && (y - 39.95).abs() < PIXEL_TOLERANCE,
            "({x}, {y})"
        );
        for (column, row) in [(0, 0), (799, 699), (123, 456)] {
            let [x, y] = view.pixel_centre(column, row);
            assert_eq!(view.pixel_of(x, y), Some((column, row)));
        }
    }

    #[test]
    fn degenerate_views_are_refused() {
        assert!(BevView::new([0.0, 70.0], [-40.0, 40.0], [-2.5, 1.0], 0.1).is_ok());
        assert!(BevView::new([70.0, 0.0], [-40.0, 40.0], [-2.5, 1.0], 0.1).is_err());
        assert!(BevView::new([0.0, 70.0], [-40.0, 40.0], [-2.5, f64::NAN], 0.1).is_err());
        assert!(BevView::new([0.0, 70.0], [-40.0, 40.0], [-2.5, 1.0], 0.0).is_err());
        assert!(BevView::new([0.0, 70.0], [-40.0, 40.0], [-2.5, 1.0], 1e-4).is_err());
    }
}

//! The oriented bird's-eye-view box: centre, heading, size, and its corners.

/// An oriented box in the bird's-eye view, in metres and radians.
///
/// `(x, y)` is the centre; `yaw` is the heading, counter-clockwise from +x; `l` is
/// the length along the heading and `w` the width across it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BevBox {
    /// Centre x, metres.
    pub x: f64,
    /// Centre y, metres.
    pub y: f64,
    /// Heading in radians, counter-clockwise from +x; any finite value (not wrapped).
    pub yaw: f64,
    /// Width across the heading, metres.
    pub w: f64,
    /// Length along the heading, metres.
    pub l: f64,
}

impl BevBox {
    /// The box with these fields, unchecked: see [`BevBox::is_valid`].
    pub fn new(x: f64, y: f64, yaw: f64, w: f64, l: f64) -> Self {
        BevBox { x, y, yaw, w, l }
    }

    /// Every field finite and both sizes non-negative. IoU treats any other box as
    /// overlapping nothing (see [`crate::iou`]).
    pub fn is_valid(&self) -> bool {
        [self.x, self.y, self.yaw, self.w, self.l]
            .iter()
            .all(|v| v.is_finite())
            && self.w >= 0.0
            && self.l >= 0.0
    }

    /// The four corners relative to the centre, in world axes, counter-clockwise
    /// from front-left: (+l/2, +w/2), (-l/2, +w/2), (-l/2, -w/2), (+l/2, -w/2) in the
    /// box's own frame.
    pub fn corner_offsets(&self) -> [[f64; 2]; 4] {
        let (sin, cos) = self.yaw.sin_cos();
        self.corner_offsets_at(sin, cos)
    }

    /// [`BevBox::corner_offsets`] with the heading's sine and cosine already known.
    pub(crate) fn corner_offsets_at(&self, sin: f64, cos: f64) -> [[f64; 2]; 4] {
        let (half_l, half_w) = (0.5 * self.l, 0.5 * self.w);
        let along = [half_l * cos, half_l * sin];
        let across = [-half_w * sin, half_w * cos];
        [
            [along[0] + across[0], along[1] + across[1]],
            [-along[0] + across[0], -along[1] + across[1]],
            [-along[0] - across[0], -along[1] - across[1]],
            [along[0] - across[0], along[1] - across[1]],
        ]
    }

    /// The four corners in world coordinates, counter-clockwise from front-left
    /// (the order of [`BevBox::corner_offsets`]).
    pub fn corners(&self) -> [[f64; 2]; 4] {
        self.corner_offsets()
            .map(|[dx, dy]| [self.x + dx, self.y + dy])
    }

    /// `w * l`; meaningful for a valid box.
    pub fn area(&self) -> f64 {
        self.w * self.l
    }

    /// Radius of the circle through the four corners, centred on the box. [`crate::iou`]
    /// gives 0 without clipping when the centres are farther apart than the sum of both
    /// boxes' radii.
    pub fn circumradius(&self) -> f64 {
        0.5 * self.w.hypot(self.l)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_run_counter_clockwise_with_the_box_area() {
        let b = BevBox::new(3.0, -2.0, 0.7, 1.6, 3.9);
        let c = b.corners();
        let twice_area: f64 = (0..4)
            .map(|i| c[i][0] * c[(i + 1) % 4][1] - c[(i + 1) % 4][0] * c[i][1])
            .sum();
        assert!(
            (0.5 * twice_area - b.area()).abs() < 1e-12,
            "signed area {} vs {}",
            0.5 * twice_area,
            b.area()
        );
    }

    #[test]
    fn front_left_corner_lies_ahead_and_to_the_left() {
        let b = BevBox::new(0.0, 0.0, std::f64::consts::FRAC_PI_2, 2.0, 4.0);
        let [x, y] = b.corners()[0];
        // Heading +y: ahead is +y, left is -x.
        assert!(
            (x + 1.0).abs() < 1e-15 && (y - 2.0).abs() < 1e-15,
            "front-left at ({x}, {y})"
        );
    }

    #[test]
    fn circumradius_reaches_every_corner() {
        let b = BevBox::new(1.0, 2.0, -0.3, 1.8, 4.2);
        for [x, y] in b.corners() {
            assert!(((x - b.x).hypot(y - b.y) - b.circumradius()).abs() < 1e-12);
        }
    }

    #[test]
    fn validity_rejects_non_finite_and_negative_sizes() {
        assert!(BevBox::new(0.0, 0.0, 0.0, 0.0, 0.0).is_valid());
        assert!(!BevBox::new(f64::NAN, 0.0, 0.0, 1.0, 1.0).is_valid());
        assert!(!BevBox::new(0.0, 0.0, f64::INFINITY, 1.0, 1.0).is_valid());
        assert!(!BevBox::new(0.0, 0.0, 0.0, -1.0, 1.0).is_valid());
    }
}

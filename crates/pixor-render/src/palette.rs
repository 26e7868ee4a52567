//! The colours of the picture and the ramp that shades points.

use image::Rgb;

/// Ground inside the camera's field of view (or everywhere, without a camera).
pub const BACKGROUND: Rgb<u8> = Rgb([14, 14, 18]);
/// Ground the camera does not see: KITTI labels nothing there.
pub const OUT_OF_VIEW: Rgb<u8> = Rgb([70, 70, 70]);
/// Circles of equal range, between the ground and the points.
pub const RANGE_RING: Rgb<u8> = Rgb([48, 48, 60]);
/// Detections.
pub const DETECTION: Rgb<u8> = Rgb([255, 40, 40]);
/// Ground-truth cars, the class the detector is judged on.
pub const GROUND_TRUTH_CAR: Rgb<u8> = Rgb([40, 130, 255]);
/// Ground truth of every other class but `DontCare` (vans, pedestrians, cyclists, ...).
pub const GROUND_TRUTH_OTHER: Rgb<u8> = Rgb([150, 190, 240]);

/// Grey level of the lowest shade; kept well above [`OUT_OF_VIEW`] so that points stay
/// visible on the grey.
pub const POINT_DARKEST: u8 = 110;
/// Grey level of the highest shade.
pub const POINT_BRIGHTEST: u8 = 255;

/// The grey of a shade value, 0 (low, dark) to 1 (high, bright), clamped; grey keeps the
/// points apart from the red and blue boxes.
pub fn point_colour(value: f64) -> Rgb<u8> {
    let t = if value.is_nan() {
        0.0
    } else {
        value.clamp(0.0, 1.0)
    };
    let span = f64::from(POINT_BRIGHTEST - POINT_DARKEST);
    let level = (f64::from(POINT_DARKEST) + t * span).round() as u8;
    Rgb([level, level, level])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_runs_from_darkest_to_brightest() {
        assert_eq!(point_colour(0.0), Rgb([110, 110, 110]));
        assert_eq!(point_colour(1.0), Rgb([255, 255, 255]));
        // 110 + 0.5 * 145 = 182.5, rounded away from zero.
        assert_eq!(point_colour(0.5), Rgb([183, 183, 183]));
        assert_eq!(point_colour(-3.0), point_colour(0.0));
        assert_eq!(point_colour(7.0), point_colour(1.0));
        assert_eq!(point_colour(f64::NAN), point_colour(0.0));
    }
}

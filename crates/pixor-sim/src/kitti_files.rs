//! The KITTI files of a simulated frame: velodyne bytes, label text, a calib written
//! out from a typical KITTI calibration, and the image sizes CSV.

use std::path::Path;

use pixor_kitti::{Calib, Label, Point};

/// Image 2 size of the recordings whose calibration [`calib_text`] holds.
pub const IMAGE_SIZE: (u32, u32) = (1242, 375);

/// A typical KITTI calibration: the published values of the 2011-09-26 recording day
/// (rectified projections, rectifying rotation, Velodyne→camera and IMU→Velodyne), in
/// the object benchmark's key order.
const CALIBRATION: [(&str, &[f64]); 7] = [
    (
        "P0",
        &[
            721.5377, 0.0, 609.5593, 0.0, 0.0, 721.5377, 172.854, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    ),
    (
        "P1",
        &[
            721.5377, 0.0, 609.5593, -387.5744, 0.0, 721.5377, 172.854, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    ),
    (
        "P2",
        &[
            721.5377,
            0.0,
            609.5593,
            44.85728,
            0.0,
            721.5377,
            172.854,
            0.2163791,
            0.0,
            0.0,
            1.0,
            0.002745884,
        ],
    ),
    (
        "P3",
        &[
            721.5377,
            0.0,
            609.5593,
            -339.5242,
            0.0,
            721.5377,
            172.854,
            2.199936,
            0.0,
            0.0,
            1.0,
            0.002729905,
        ],
    ),
    (
        "R0_rect",
        &[
            0.9999239,
            0.00983776,
            -0.007445048,
            -0.009869795,
            0.9999421,
            -0.004278459,
            0.007402527,
            0.004351614,
            0.9999631,
        ],
    ),
    (
        "Tr_velo_to_cam",
        &[
            0.007533745,
            -0.9999714,
            -0.000616602,
            -0.004069766,
            0.01480249,
            0.0007280733,
            -0.9998902,
            -0.07631618,
            0.9998621,
            0.00752379,
            0.01480755,
            -0.2717806,
        ],
    ),
    (
        "Tr_imu_to_velo",
        &[
            0.9999976,
            0.0007553071,
            -0.002035826,
            -0.8086759,
            -0.0007854027,
            0.9998898,
            -0.01482298,
            0.3195559,
            0.002024406,
            0.01482454,
            0.9998881,
            -0.7997231,
        ],
    ),
];

/// `1.234500000000e+02`: KITTI's number format (C's `%.12e`).
fn kitti_number(value: f64) -> String {
    let text = format!("{value:.12e}");
    let (mantissa, exponent) = text.split_once('e').expect("`e` format has an exponent");
    let exponent: i32 = exponent.parse().expect("integer exponent");
    let sign = if exponent < 0 { '-' } else { '+' };
    format!("{mantissa}e{sign}{:02}", exponent.abs())
}

/// The calib file every simulated frame gets: the seven object-benchmark keys in
/// KITTI's number format, then a blank line.
pub fn calib_text() -> String {
    let mut text = String::new();
    for (key, values) in CALIBRATION {
        let numbers: Vec<String> = values.iter().map(|v| kitti_number(*v)).collect();
        text += &format!("{key}: {}\n", numbers.join(" "));
    }
    text.push('\n');
    text
}

/// The calibration as pixor-kitti reads it back from [`calib_text`]; parsed anew on each
/// call.
pub fn calib() -> Calib {
    Calib::parse(&calib_text(), Path::new("<simulated calib>"))
        .expect("the built-in calibration parses")
}

/// Little-endian float32 records, as `velodyne/*.bin` stores them.
pub fn velodyne_bytes(points: &[Point]) -> Vec<u8> {
    points
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

/// The `label_2` text of `labels`: one [`Label::to_line`] line each, newline-terminated.
pub fn label_text(labels: &[Label]) -> String {
    labels.iter().map(|l| l.to_line() + "\n").collect()
}

/// `frame,width,height` for the named frames, each [`IMAGE_SIZE`], read by
/// [`pixor_kitti::read_image_sizes`].
pub fn image_sizes_csv<S: AsRef<str>>(frames: &[S]) -> String {
    let mut text = String::from("frame,width,height\n");
    for frame in frames {
        text += &format!("{},{},{}\n", frame.as_ref(), IMAGE_SIZE.0, IMAGE_SIZE.1);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_written_as_kitti_does() {
        assert_eq!(kitti_number(721.5377), "7.215377000000e+02");
        assert_eq!(kitti_number(-0.004069766), "-4.069766000000e-03");
        assert_eq!(kitti_number(0.0), "0.000000000000e+00");
    }

    #[test]
    fn calib_parses_and_puts_the_ground_below_the_camera() {
        let calib = calib();
        assert!(calib_text().starts_with("P0: 7.215377000000e+02 "));
        // A point 10 m ahead on the road (LiDAR z -1.73), by hand: Tr_velo_to_cam gives
        // camera 0 (0.0723, 1.8015, 9.7012); R0_rect's rows turn that into rect
        // y = -0.00987·0.0723 + 0.99994·1.8015 - 0.00428·9.7012 = 1.7592 and
        // depth = 0.0074·0.0723 + 0.00435·1.8015 + 0.99996·9.7012 = 9.7092.
        let rect = calib.velo_to_rect([10.0, 0.0, -1.73]);
        assert!(
            (rect[1] - 1.7592).abs() < 2e-4 && (rect[2] - 9.7092).abs() < 2e-4,
            "{rect:?}"
        );
        let sizes = pixor_kitti::parse_image_sizes(
            &image_sizes_csv(&["000000", "000001"]),
            Path::new("s.csv"),
        )
        .unwrap();
        assert_eq!(sizes["000001"], IMAGE_SIZE);
    }
}

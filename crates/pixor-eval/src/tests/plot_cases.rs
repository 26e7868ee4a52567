//! The PR plot decodes as a PNG of the asked size and shows the curves, with or without
//! a font.

use super::*;
use crate::{evaluate_paper, find_font, plot_pr_curves, Roi};

#[test]
fn plot_decodes_with_and_without_text() {
    let gts = vec![car(10.0, 0.0), car(20.0, 0.0), car(40.0, 0.0)];
    let predictions = vec![
        on(&gts[0], 0.9),
        detection(&lidar_box(15.0, 6.0, 0.0), 0.8),
        on(&gts[2], 0.7),
    ];
    let ranges = evaluate_paper(&[frame(gts, predictions)], &Roi::PAPER).unwrap();
    for font in [None, find_font()] {
        let png = plot_pr_curves(&ranges, (640, 480), font).unwrap();
        let image = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
            .unwrap()
            .to_rgb8();
        assert_eq!(image.dimensions(), (640, 480));
        // Here every IoU gives the same curve; the IoU 0.9 one, drawn last, is on top.
        assert!(
            image.pixels().any(|p| p.0 == [255, 127, 14]),
            "no curve drawn (font: {})",
            font.is_some()
        );
    }
    let err = plot_pr_curves(&ranges, (10, 10), None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("too small"), "{err}");
}

//! Precision–recall plots like the paper's figure: one panel per range bin, one curve per
//! IoU 0.5, 0.6, 0.7, 0.8, 0.9, drawn with plotters into a PNG.
//!
//! Text needs a TrueType font, found at run time (`PIXOR_PLOT_FONT`, else DejaVu Sans or
//! Liberation Sans in the usual Debian places). Without one the plot is still drawn, with
//! curves, frame and grid but no text, so a machine without fonts never fails on it.

use std::sync::OnceLock;

use plotters::prelude::*;

use crate::paper::{RangeResult, IOU_THRESHOLDS};
use crate::EvalError;

/// The IoU thresholds drawn, as in the paper's figure.
pub const PLOTTED_IOUS: [f64; 5] = [0.5, 0.6, 0.7, 0.8, 0.9];

/// Candidate font files, tried in order after `PIXOR_PLOT_FONT`.
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

const CURVE_COLOURS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// The plot's font: the first readable file of `PIXOR_PLOT_FONT` and the usual places,
/// read once per process and kept for its life; `None` when there is none. The file is not
/// checked to be a font: [`plot_pr_curves`] draws without text when it is not.
pub fn find_font() -> Option<&'static [u8]> {
    static FONT: OnceLock<Option<&'static [u8]>> = OnceLock::new();
    *FONT.get_or_init(|| {
        let from_env = std::env::var_os("PIXOR_PLOT_FONT").map(std::path::PathBuf::from);
        let candidates = from_env
            .into_iter()
            .chain(FONT_PATHS.iter().map(std::path::PathBuf::from));
        // Leaked once: plotters keeps registered fonts for the life of the process.
        candidates
            .filter_map(|p| std::fs::read(p).ok())
            .next()
            .map(|bytes| &*Box::leak(bytes.into_boxed_slice()))
    })
}

fn plot_error(e: impl std::fmt::Display) -> EvalError {
    EvalError::Plot(e.to_string())
}

/// Draws the curves of `ranges` as a PNG of `size` (width, height) pixels, with text
/// when `font` (TrueType bytes) is given and valid: one panel per range, two columns, the
/// envelope of each [`PLOTTED_IOUS`] curve as a staircase.
///
/// Refuses a size under 200x150 with [`EvalError::Plot`], as it does a failure to draw or
/// encode. A valid font is registered process-wide as `sans-serif`. Holds the RGB bitmap
/// (3 bytes a pixel) and the PNG in memory.
pub fn plot_pr_curves(
    ranges: &[RangeResult],
    size: (u32, u32),
    font: Option<&'static [u8]>,
) -> Result<Vec<u8>, EvalError> {
    let (width, height) = size;
    if width < 200 || height < 150 {
        return Err(EvalError::Plot(format!(
            "plot size {width}x{height} is too small (at least 200x150)"
        )));
    }
    let with_text = font.is_some_and(|bytes| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    });
    let mut buffer = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let columns = ranges.len().clamp(1, 2);
        let rows = ranges.len().div_ceil(columns).max(1);
        for (panel, range) in root.split_evenly((rows, columns)).iter().zip(ranges) {
            draw_panel(panel, range, with_text)?;
        }
        root.present().map_err(plot_error)?;
    }
    let image = image::RgbImage::from_raw(width, height, buffer)
        .ok_or_else(|| plot_error("plot buffer size"))?;
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| plot_error(format!("PNG encoding: {e}")))?;
    Ok(png)
}

fn draw_panel(
    panel: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    range: &RangeResult,
    with_text: bool,
) -> Result<(), EvalError> {
    let mut builder = ChartBuilder::on(panel);
    builder.margin(12);
    if with_text {
        builder
            .caption(
                format!("{} m ({} car(s))", range.bin.name, range.ground_truth),
                ("sans-serif", 20),
            )
            .x_label_area_size(36)
            .y_label_area_size(48);
    }
    let mut chart = builder
        .build_cartesian_2d(0f64..1f64, 0f64..1.02f64)
        .map_err(plot_error)?;
    let mut mesh = chart.configure_mesh();
    if with_text {
        mesh.x_desc("Recall")
            .y_desc("Precision")
            .x_labels(6)
            .y_labels(6);
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(plot_error)?;
    if !with_text {
        // The mesh draws its grid with its labels; without text, draw the grid alone.
        for k in 1..10 {
            let t = f64::from(k) / 10.0;
            let grid = RGBColor(225, 225, 225);
            chart
                .draw_series(LineSeries::new([(t, 0.0), (t, 1.02)], grid))
                .map_err(plot_error)?;
            chart
                .draw_series(LineSeries::new([(0.0, t), (1.0, t)], grid))
                .map_err(plot_error)?;
        }
    }
    for (&iou, &colour) in PLOTTED_IOUS.iter().zip(&CURVE_COLOURS) {
        let Some(index) = IOU_THRESHOLDS.iter().position(|t| (t - iou).abs() < 1e-9) else {
            continue;
        };
        let Some(curve) = &range.curves[index] else {
            continue;
        };
        let series = chart
            .draw_series(LineSeries::new(
                envelope_steps(&curve.recall, &curve.precision),
                colour.stroke_width(2),
            ))
            .map_err(plot_error)?;
        if with_text {
            let ap = 100.0 * curve.average_precision();
            series
                .label(format!("IoU {iou:.1} (AP {ap:.1})"))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
    }
    if with_text && range.curves.iter().any(Option::is_some) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(plot_error)?;
    }
    Ok(())
}

/// The precision envelope as a staircase from recall 0: its area is the all-point AP.
/// Two points per curve point; extra entries of the longer slice are ignored.
pub fn envelope_steps(recall: &[f64], precision: &[f64]) -> Vec<(f64, f64)> {
    let envelope = crate::curve::monotone_precision(precision);
    let mut points = Vec::with_capacity(2 * recall.len() + 1);
    let mut previous_recall = 0.0;
    for (&r, &p) in recall.iter().zip(&envelope) {
        points.push((previous_recall, p));
        points.push((r, p));
        previous_recall = r;
    }
    points
}

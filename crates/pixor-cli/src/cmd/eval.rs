//! `pixor eval`: predictions against KITTI labels, as the paper's table, JSON and a PR plot.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use pixor_eval::{DatasetPaths, EvalSettings, KittiOptions, Roi};

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Folder of predictions, `<frame>.json` (pixor detect) or `<frame>.txt` (KITTI results).
    #[arg(long)]
    pred: PathBuf,
    /// KITTI `label_2` folder; its `<frame>.txt` files are the frames evaluated.
    #[arg(long)]
    gt: PathBuf,
    /// KITTI `calib` folder, `<frame>.txt`.
    #[arg(long)]
    calib: PathBuf,
    /// CSV of image 2 sizes (`frame,width,height,...`); 1242×375 where a frame is not listed.
    #[arg(long)]
    image_sizes: Option<PathBuf>,
    /// Write the results as JSON here (APs as fractions, null where undefined).
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write precision–recall curves (IoU 0.5 to 0.9, one panel per range) as a PNG here.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Plot size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1200x900", value_parser = parse_size)]
    plot_size: (u32, u32),
    /// The paper metric's region of the LiDAR ground plane, X_MIN,X_MAX,Y_MIN,Y_MAX in metres.
    #[arg(long, default_value = "0,70,-40,40", value_parser = parse_roi, allow_hyphen_values = true)]
    roi: Roi,
    /// KITTI metric: ignore detections inside DontCare image regions (the devkit's 2D rule;
    /// its BEV metric never applies DontCare, so this departs from the official numbers).
    #[arg(long)]
    kitti_dontcare_2d: bool,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let parsed = text
        .split_once('x')
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    parsed.ok_or_else(|| format!("`{text}` is not WIDTHxHEIGHT, e.g. 1200x900"))
}

fn parse_roi(text: &str) -> Result<Roi, String> {
    let values: Result<Vec<f64>, _> = text.split(',').map(|v| v.trim().parse::<f64>()).collect();
    match values.as_deref() {
        Ok([x0, x1, y0, y1])
            if [x0, x1, y0, y1].iter().all(|v| v.is_finite()) && x0 < x1 && y0 < y1 =>
        {
            Ok(Roi {
                x: [*x0, *x1],
                y: [*y0, *y1],
            })
        }
        _ => Err(format!(
            "`{text}` is not X_MIN,X_MAX,Y_MIN,Y_MAX with finite min < max"
        )),
    }
}

pub fn run(args: EvalArgs) -> anyhow::Result<ExitCode> {
    for (flag, dir) in [
        ("--pred", &args.pred),
        ("--gt", &args.gt),
        ("--calib", &args.calib),
    ] {
        if !dir.is_dir() {
            bail!("{}: {flag} is not a folder", dir.display());
        }
    }
    let image_sizes = match &args.image_sizes {
        Some(path) => pixor_kitti::read_image_sizes(path)?,
        None => Default::default(),
    };
    let paths = DatasetPaths {
        predictions: args.pred.clone(),
        ground_truth: args.gt.clone(),
        calib: args.calib.clone(),
    };
    let dataset = pixor_eval::load_dataset(&paths, &image_sizes)?;
    let settings = EvalSettings {
        roi: args.roi,
        kitti: KittiOptions {
            dontcare_image_overlap: args.kitti_dontcare_2d,
        },
    };
    let evaluation = pixor_eval::evaluate(&dataset, &settings)?;
    print!("{}", evaluation.report.table());
    if let Some(path) = &args.json {
        pixor_builder::write_atomically(path, evaluation.report.to_json().as_bytes())
            .with_context(|| "writing the evaluation JSON")?;
    }
    if let Some(path) = &args.plot {
        let font = pixor_eval::find_font();
        if font.is_none() {
            eprintln!(
                "pixor: note: no TrueType font found (set PIXOR_PLOT_FONT); the plot has no text"
            );
        }
        let png = pixor_eval::plot_pr_curves(&evaluation.ranges, args.plot_size, font)
            .with_context(|| format!("{}: drawing the plot", path.display()))?;
        pixor_builder::write_atomically(path, &png).with_context(|| "writing the plot")?;
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roi_and_size_arguments_parse_or_say_why_not() {
        assert_eq!(parse_roi("0,70,-40,40").unwrap(), Roi::PAPER);
        assert_eq!(
            parse_roi(" 5, 50.5 ,-10,10").unwrap(),
            Roi {
                x: [5.0, 50.5],
                y: [-10.0, 10.0]
            }
        );
        for bad in ["0,70,-40", "70,0,-40,40", "0,70,-40,nan", "a,b,c,d"] {
            assert!(parse_roi(bad).unwrap_err().contains(bad), "{bad}");
        }
        assert_eq!(parse_size("800x600").unwrap(), (800, 600));
        assert!(parse_size("800").unwrap_err().contains("WIDTHxHEIGHT"));
    }
}

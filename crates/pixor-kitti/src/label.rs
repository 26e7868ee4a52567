//! `label_2` lines: one object per line, camera-frame 3D box plus its image 2D box.

use std::path::Path;

use crate::error::parse_finite;
use crate::KittiError;

/// Field names in file order, as used in error messages.
const FIELD_NAMES: [&str; 16] = [
    "type",
    "truncated",
    "occluded",
    "alpha",
    "bbox.left",
    "bbox.top",
    "bbox.right",
    "bbox.bottom",
    "dimensions.h",
    "dimensions.w",
    "dimensions.l",
    "location.x",
    "location.y",
    "location.z",
    "rotation_y",
    "score",
];

/// Fields of a ground-truth line; a detection result adds the score.
pub const LABEL_FIELDS: usize = 15;

/// One KITTI object (ground truth, or a detection when `score` is set).
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// `Car`, `Pedestrian`, `DontCare`, ...; a single token without whitespace.
    pub kind: String,
    /// Fraction of the object outside the image, 0..1 (-1 for `DontCare`).
    pub truncated: f64,
    /// 0 visible, 1 partly occluded, 2 largely occluded, 3 unknown (-1 for `DontCare`).
    pub occluded: i32,
    /// Observation angle in [-pi, pi].
    pub alpha: f64,
    /// Image 2 box in pixels: left, top, right, bottom.
    pub bbox: [f64; 4],
    /// Height of the 3D box, metres (`dimensions.h`).
    pub h: f64,
    /// Width of the 3D box, metres (`dimensions.w`).
    pub w: f64,
    /// Length of the 3D box, metres (`dimensions.l`), along its heading.
    pub l: f64,
    /// Bottom centre of the 3D box in rect camera coordinates, metres.
    pub location: [f64; 3],
    /// Rotation about the rect camera y axis (pointing down), in [-pi, pi].
    pub rotation_y: f64,
    /// Detection confidence, higher is surer; `None` for ground truth.
    pub score: Option<f64>,
}

impl Label {
    /// Parses one label line; `path` and `line_no` (1-based) only name it in errors.
    ///
    /// Refuses a line of neither [`LABEL_FIELDS`] fields nor one more, the score
    /// ([`KittiError::LabelFieldCount`]), and a number that is not finite or an `occluded`
    /// that is not an integer ([`KittiError::LabelField`], naming the field). Ranges are
    /// not checked.
    pub fn parse_line(line: &str, path: &Path, line_no: usize) -> Result<Label, KittiError> {
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.len() != LABEL_FIELDS && tokens.len() != LABEL_FIELDS + 1 {
            return Err(KittiError::LabelFieldCount {
                path: path.to_path_buf(),
                line: line_no,
                found: tokens.len(),
            });
        }
        let field_error = |index: usize, reason: String| KittiError::LabelField {
            path: path.to_path_buf(),
            line: line_no,
            field: FIELD_NAMES.get(index).copied().unwrap_or("extra"),
            reason,
        };
        let number = |index: usize| -> Result<f64, KittiError> {
            let token = tokens.get(index).copied().unwrap_or_default();
            parse_finite(token).map_err(|reason| field_error(index, reason))
        };
        let occluded_token = tokens.get(2).copied().unwrap_or_default();
        let occluded = occluded_token
            .parse::<i32>()
            .map_err(|e| field_error(2, format!("`{occluded_token}` is not an integer ({e})")))?;
        let score = if tokens.len() > LABEL_FIELDS {
            Some(number(LABEL_FIELDS)?)
        } else {
            None
        };
        Ok(Label {
            kind: tokens.first().copied().unwrap_or_default().to_string(),
            truncated: number(1)?,
            occluded,
            alpha: number(3)?,
            bbox: [number(4)?, number(5)?, number(6)?, number(7)?],
            h: number(8)?,
            w: number(9)?,
            l: number(10)?,
            location: [number(11)?, number(12)?, number(13)?],
            rotation_y: number(14)?,
            score,
        })
    }

    /// The label as a KITTI line (no newline).
    ///
    /// Two decimals for every real field, as the KITTI devkit writes results; the score
    /// gets six so that detections keep their ranking for the precision-recall curve.
    /// [`Label::parse_line`] reads the line back when `kind` is one token and all values
    /// are finite.
    pub fn to_line(&self) -> String {
        let [left, top, right, bottom] = self.bbox;
        let [x, y, z] = self.location;
        let mut line = format!(
            "{} {:.2} {} {:.2} {left:.2} {top:.2} {right:.2} {bottom:.2} {:.2} {:.2} {:.2} {x:.2} {y:.2} {z:.2} {:.2}",
            self.kind, self.truncated, self.occluded, self.alpha, self.h, self.w, self.l, self.rotation_y
        );
        if let Some(score) = self.score {
            line.push_str(&format!(" {score:.6}"));
        }
        line
    }
}

/// Reads every label of a `label_2` (or results) file, skipping blank lines.
///
/// Refuses an unreadable file ([`KittiError::Io`]) and stops at the first line
/// [`Label::parse_line`] refuses.
pub fn read_labels(path: &Path) -> Result<Vec<Label>, KittiError> {
    let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(index, line)| Label::parse_line(line, path, index + 1))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_field_in_order() {
        let line =
            "Car 0.12 1 -1.50 10.00 20.00 30.00 40.00 1.60 1.70 3.80 -2.00 1.50 20.00 0.75 0.9876";
        let label = Label::parse_line(line, Path::new("l.txt"), 1).unwrap();
        assert_eq!(label.kind, "Car");
        assert_eq!(
            (label.truncated, label.occluded, label.alpha),
            (0.12, 1, -1.5)
        );
        assert_eq!(label.bbox, [10.0, 20.0, 30.0, 40.0]);
        assert_eq!((label.h, label.w, label.l), (1.6, 1.7, 3.8));
        assert_eq!(label.location, [-2.0, 1.5, 20.0]);
        assert_eq!((label.rotation_y, label.score), (0.75, Some(0.9876)));
        assert_eq!(label.to_line(), line.replace("0.9876", "0.987600"));
    }

    #[test]
    fn dont_care_lines_parse() {
        let line = "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10";
        let label = Label::parse_line(line, Path::new("l.txt"), 4).unwrap();
        assert_eq!(
            (label.occluded, label.location[2], label.score),
            (-1, -1000.0, None)
        );
    }

    #[test]
    fn non_integer_occlusion_names_the_field() {
        let line = "Car 0.00 0.5 -1.50 10 20 30 40 1.6 1.7 3.8 -2 1.5 20 0.75";
        let err = Label::parse_line(line, Path::new("l.txt"), 3)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("l.txt:3") && err.contains("occluded") && err.contains("`0.5`"),
            "{err}"
        );
    }

    #[test]
    fn infinite_values_are_refused() {
        let line = "Car 0.00 0 -1.50 10 20 30 40 1.6 1.7 3.8 -2 1.5 inf 0.75";
        let err = Label::parse_line(line, Path::new("l.txt"), 2)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("location.z") && err.contains("not finite"),
            "{err}"
        );
    }
}

//! `image_2_sizes.csv`: each frame's image 2 size, for clipping boxes to the image.

use std::collections::HashMap;
use std::path::Path;

use crate::KittiError;

/// The most common KITTI image 2 size (width, height), for frames without a listed size.
pub const DEFAULT_IMAGE_SIZE: (u32, u32) = (1242, 375);

/// Reads a CSV whose header names at least the columns `frame`, `width` and `height`
/// (in any position; other columns are ignored) into frame name → (width, height).
///
/// Fields are split on commas without quoting rules, so the three columns must not
/// contain commas. Sizes must be positive integers and a frame may appear only once.
///
/// Refuses an unreadable file ([`KittiError::Io`]) and whatever [`parse_image_sizes`]
/// refuses.
pub fn read_image_sizes(path: &Path) -> Result<HashMap<String, (u32, u32)>, KittiError> {
    let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
    parse_image_sizes(&text, path)
}

/// Parses the text of an image sizes CSV; `path` only names the file in errors.
///
/// Refuses ([`KittiError::ImageSizes`], naming the line) a text without a header, a
/// header lacking one of the three columns, a row too short to hold them, a size that
/// is not a positive integer and a repeated frame. Blank lines are skipped.
pub fn parse_image_sizes(
    text: &str,
    path: &Path,
) -> Result<HashMap<String, (u32, u32)>, KittiError> {
    let error = |line: usize, reason: String| KittiError::ImageSizes {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty());
    let Some((header_index, header)) = lines.next() else {
        return Err(error(
            1,
            "empty file, expected a header `frame,width,height,...`".to_string(),
        ));
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    let column = |name: &str| {
        columns.iter().position(|c| *c == name).ok_or_else(|| {
            error(
                header_index + 1,
                format!("header `{}` has no column `{name}`", header.trim()),
            )
        })
    };
    let (frame_column, width_column, height_column) =
        (column("frame")?, column("width")?, column("height")?);

    let mut sizes = HashMap::new();
    for (index, line) in lines {
        let line_no = index + 1;
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let field = |column: usize, name: &str| {
            fields.get(column).copied().ok_or_else(|| {
                error(
                    line_no,
                    format!(
                        "{} fields, no `{name}` (column {})",
                        fields.len(),
                        column + 1
                    ),
                )
            })
        };
        let size = |column: usize, name: &str| -> Result<u32, KittiError> {
            let token = field(column, name)?;
            match token.parse::<u32>() {
                Ok(value) if value > 0 => Ok(value),
                Ok(_) => Err(error(line_no, format!("{name} is 0"))),
                Err(e) => Err(error(
                    line_no,
                    format!("{name} `{token}` is not a positive integer ({e})"),
                )),
            }
        };
        let frame = field(frame_column, "frame")?;
        let dimensions = (size(width_column, "width")?, size(height_column, "height")?);
        if sizes.insert(frame.to_string(), dimensions).is_some() {
            return Err(error(line_no, format!("frame `{frame}` appears twice")));
        }
    }
    Ok(sizes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_found_by_name() {
        let sizes = parse_image_sizes(
            "height,frame,width\n375,000001,1242\n\n370,000134,1224\n",
            Path::new("s.csv"),
        )
        .unwrap();
        assert_eq!(sizes.len(), 2);
        assert_eq!(sizes["000001"], (1242, 375));
        assert_eq!(sizes["000134"], (1224, 370));
    }

    #[test]
    fn errors_name_file_line_and_reason() {
        let err = parse_image_sizes("frame,width\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("s.csv:1") && err.contains("no column `height`"),
            "{err}"
        );
        let err = parse_image_sizes("frame,width,height\n000001,12x,375\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("s.csv:2") && err.contains("width `12x`"),
            "{err}"
        );
        let err = parse_image_sizes("frame,width,height\n000001,1242\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("s.csv:2") && err.contains("no `height`"),
            "{err}"
        );
        let err = parse_image_sizes("frame,width,height\na,1,1\na,2,2\n", Path::new("s.csv"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("s.csv:3") && err.contains("twice"), "{err}");
    }
}

//! KITTI object-benchmark calibration files and the LiDAR ↔ camera transforms they define.

use std::collections::HashMap;
use std::path::Path;

use crate::error::parse_finite;
use crate::KittiError;

/// Depth (metres, third row of P2) at or below which a point does not project.
///
/// KITTI's P2 third row is (0, 0, 1, t), so this is camera-2 depth; 1 mm keeps the
/// division well away from zero without rejecting any real object.
pub const MIN_DEPTH: f64 = 1e-3;

/// Calib keys of the object benchmark with the number of values each carries.
const KNOWN_KEYS: [(&str, usize); 7] = [
    ("P0", 12),
    ("P1", 12),
    ("P2", 12),
    ("P3", 12),
    ("R0_rect", 9),
    ("Tr_velo_to_cam", 12),
    ("Tr_imu_to_velo", 12),
];

/// The calibration entries this crate uses.
///
/// Frames: *LiDAR* (Velodyne: x forward, y left, z up), *rect* (rectified camera 0:
/// x right, y down, z forward, where labels live) and image 2 (the left colour camera,
/// where label 2D boxes live).
#[derive(Debug, Clone, PartialEq)]
pub struct Calib {
    /// Projection of rect coordinates into image 2 (3x4, row-major).
    pub p2: [[f64; 4]; 3],
    /// Rectifying rotation of camera 0.
    pub r0_rect: [[f64; 3]; 3],
    /// Rigid transform from LiDAR to (unrectified) camera 0 coordinates (3x4).
    pub tr_velo_to_cam: [[f64; 4]; 3],
}

impl Calib {
    /// Reads a calib file; see [`Calib::parse`]. An unreadable file is
    /// [`KittiError::Io`].
    pub fn read(path: &Path) -> Result<Calib, KittiError> {
        let text = std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))?;
        Calib::parse(&text, path)
    }

    /// Parses the text of a calib file; `path` only names the file in errors.
    ///
    /// `P2`, `R0_rect` and `Tr_velo_to_cam` are required. The other object-benchmark keys
    /// (`P0`, `P1`, `P3`, `Tr_imu_to_velo`) are optional but checked when present, a known
    /// key may appear only once, and unknown keys are ignored. The composite LiDAR→rect
    /// transform must be invertible.
    ///
    /// Refuses a non-blank line without `:` ([`KittiError::CalibSyntax`]); a required key
    /// missing, a known key repeated or with the wrong number of values or a value that
    /// is not a finite number, and a singular transform ([`KittiError::Calib`], naming
    /// the key).
    pub fn parse(text: &str, path: &Path) -> Result<Calib, KittiError> {
        let entries = parse_entries(text, path)?;
        let get = |key: &str| -> Result<&[f64], KittiError> {
            entries
                .get(key)
                .map(|(_, values)| values.as_slice())
                .ok_or_else(|| KittiError::Calib {
                    path: path.to_path_buf(),
                    key: key.to_string(),
                    reason: "missing".to_string(),
                })
        };
        let calib = Calib {
            p2: rows_3x4(get("P2")?),
            r0_rect: rows_3x3(get("R0_rect")?),
            tr_velo_to_cam: rows_3x4(get("Tr_velo_to_cam")?),
        };
        let (rotation, _) = calib.velo_to_rect_affine();
        let det = det3(&rotation);
        let hadamard_bound: f64 = rotation.iter().map(norm3).product();
        let invertible = det.is_finite() && det.abs() > 1e-12 * hadamard_bound;
        if !invertible {
            return Err(KittiError::Calib {
                path: path.to_path_buf(),
                key: "Tr_velo_to_cam".to_string(),
                reason: format!("R0_rect · Tr_velo_to_cam is not invertible (determinant {det:e})"),
            });
        }
        Ok(calib)
    }

    /// LiDAR point → rect camera coordinates: `R0_rect · Tr_velo_to_cam · (p, 1)`.
    pub fn velo_to_rect(&self, p: [f64; 3]) -> [f64; 3] {
        let (rotation, translation) = self.velo_to_rect_affine();
        add3(mat3_vec(&rotation, p), translation)
    }

    /// Rect camera point → LiDAR coordinates, the exact inverse of [`Calib::velo_to_rect`].
    ///
    /// The 3x3 part is inverted in general (cofactors over the determinant), not
    /// transposed: `R0_rect · Tr_velo_to_cam` is only approximately orthonormal. For a
    /// hand-built, singular `Calib` (which [`Calib::parse`] refuses) the result is not finite.
    pub fn rect_to_velo(&self, q: [f64; 3]) -> [f64; 3] {
        let (rotation, translation) = self.velo_to_rect_affine();
        let inverse = inverse3(&rotation);
        mat3_vec(&inverse, sub3(q, translation))
    }

    /// Projects a rect point into image 2 pixels (u right, v down) with `P2 · (p, 1)`;
    /// `None` when its depth is at most [`MIN_DEPTH`].
    pub fn project_rect(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let [u, v, depth] = self.project_homogeneous(p);
        (depth > MIN_DEPTH).then(|| [u / depth, v / depth])
    }

    /// `P2 · (p, 1)` before the division by depth.
    pub(crate) fn project_homogeneous(&self, p: [f64; 3]) -> [f64; 3] {
        self.p2
            .map(|row| row[0] * p[0] + row[1] * p[1] + row[2] * p[2] + row[3])
    }

    /// The LiDAR→rect transform as (3x3, translation): `R0_rect · Tr_velo_to_cam`.
    fn velo_to_rect_affine(&self) -> ([[f64; 3]; 3], [f64; 3]) {
        let tr = &self.tr_velo_to_cam;
        let tr_rotation = tr.map(|row| [row[0], row[1], row[2]]);
        let tr_translation = tr.map(|row| row[3]);
        let rotation = mat3_mul(&self.r0_rect, &tr_rotation);
        let translation = mat3_vec(&self.r0_rect, tr_translation);
        (rotation, translation)
    }
}

/// Known keys with their line number and values; checks counts, numbers and repeats.
fn parse_entries(
    text: &str,
    path: &Path,
) -> Result<HashMap<&'static str, (usize, Vec<f64>)>, KittiError> {
    let mut entries: HashMap<&'static str, (usize, Vec<f64>)> = HashMap::new();
    for (index, line) in text.lines().enumerate() {
        let line_no = index + 1;
        if line.trim().is_empty() {
            continue;
        }
        let Some((raw_key, raw_values)) = line.split_once(':') else {
            let reason = format!("no `:` in `{}`", line.trim());
            return Err(KittiError::CalibSyntax {
                path: path.to_path_buf(),
                line: line_no,
                reason,
            });
        };
        let Some(&(key, expected)) = KNOWN_KEYS
            .iter()
            .find(|(known, _)| *known == raw_key.trim())
        else {
            continue;
        };
        let calib_error = |reason: String| KittiError::Calib {
            path: path.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        if let Some((first_line, _)) = entries.get(key) {
            return Err(calib_error(format!(
                "appears twice (lines {first_line} and {line_no})"
            )));
        }
        let tokens: Vec<&str> = raw_values.split_whitespace().collect();
        if tokens.len() != expected {
            return Err(calib_error(format!(
                "expected {expected} values, found {} (line {line_no})",
                tokens.len()
            )));
        }
        let values = tokens
            .iter()
            .enumerate()
            .map(|(i, token)| {
                parse_finite(token).map_err(|reason| {
                    calib_error(format!("value {} of {expected}: {reason}", i + 1))
                })
            })
            .collect::<Result<Vec<f64>, KittiError>>()?;
        entries.insert(key, (line_no, values));
    }
    Ok(entries)
}

/// Row-major 3x4 from exactly 12 values (counts are checked by `parse_entries`).
fn rows_3x4(values: &[f64]) -> [[f64; 4]; 3] {
    let mut rows = [[0.0; 4]; 3];
    for (slot, value) in rows.iter_mut().flatten().zip(values) {
        *slot = *value;
    }
    rows
}

fn rows_3x3(values: &[f64]) -> [[f64; 3]; 3] {
    let mut rows = [[0.0; 3]; 3];
    for (slot, value) in rows.iter_mut().flatten().zip(values) {
        *slot = *value;
    }
    rows
}

fn mat3_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn mat3_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    m.map(|row| row[0] * v[0] + row[1] * v[1] + row[2] * v[2])
}

fn add3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm3(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn det3(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
}

/// General 3x3 inverse: the adjugate (transposed cofactors) over the determinant.
fn inverse3(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = det3(m);
    let cofactor = |r: usize, c: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
    };
    let mut inverse = [[0.0; 3]; 3];
    for (i, row) in inverse.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = cofactor(j, i) / det;
        }
    }
    inverse
}

#[cfg(test)]
mod tests {
    use super::*;

    const IDENTITY_3X4: [[f64; 4]; 3] = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    const ROUND_TRIP_TOLERANCE: f64 = 1e-12;

    #[test]
    fn inverse_of_a_non_orthonormal_matrix_is_exact() {
        // A shear plus scaling: its transpose is not its inverse, so this fails if
        // rect_to_velo ever transposes.
        let m = [[2.0, 1.0, 0.0], [0.0, 3.0, 0.5], [0.25, 0.0, 4.0]];
        let product = mat3_mul(&m, &inverse3(&m));
        for (i, row) in product.iter().enumerate() {
            for (j, value) in row.iter().enumerate() {
                let expected = if i == j { 1.0 } else { 0.0 };
                assert!(
                    (value - expected).abs() < ROUND_TRIP_TOLERANCE,
                    "M·inv(M)[{i}][{j}] = {value}"
                );
            }
        }
    }

    #[test]
    fn rect_to_velo_inverts_a_skewed_transform() {
        let calib = Calib {
            p2: IDENTITY_3X4,
            r0_rect: [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.9]],
            tr_velo_to_cam: [
                [0.0, -1.0, 0.0, 0.3],
                [0.0, 0.0, -1.0, -0.2],
                [1.0, 0.0, 0.0, -0.5],
            ],
        };
        let p = [12.5, -3.0, 0.75];
        // R0·Tr·(p,1) by hand: Tr·(p,1) = (3.3, -0.95, 12.0); R0 of that.
        let expected_rect = [3.3 + 0.1 * -0.95, -0.95, 0.9 * 12.0];
        let rect = calib.velo_to_rect(p);
        let back = calib.rect_to_velo(rect);
        for axis in 0..3 {
            assert!(
                (rect[axis] - expected_rect[axis]).abs() < ROUND_TRIP_TOLERANCE,
                "{rect:?}"
            );
            assert!(
                (back[axis] - p[axis]).abs() < ROUND_TRIP_TOLERANCE,
                "{back:?}"
            );
        }
    }

    #[test]
    fn projection_requires_positive_depth() {
        let calib = Calib {
            p2: IDENTITY_3X4,
            r0_rect: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            tr_velo_to_cam: IDENTITY_3X4,
        };
        assert_eq!(calib.project_rect([2.0, 4.0, 2.0]), Some([1.0, 2.0]));
        assert_eq!(calib.project_rect([2.0, 4.0, 0.0]), None);
        assert_eq!(calib.project_rect([2.0, 4.0, -1.0]), None);
    }

    #[test]
    fn singular_transform_is_refused() {
        let text = "P2: 1 0 0 0 0 1 0 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 0\nTr_velo_to_cam: 1 0 0 0 0 1 0 0 0 0 1 0\n";
        let err = Calib::parse(text, Path::new("flat.txt"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("flat.txt") && err.contains("not invertible"),
            "{err}"
        );
    }

    #[test]
    fn repeated_key_and_syntax_errors_name_the_line() {
        let repeated = "P2: 1 0 0 0 0 1 0 0 0 0 1 0\nP2: 1 0 0 0 0 1 0 0 0 0 1 0\n";
        let err = Calib::parse(repeated, Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("c.txt") && err.contains("`P2`") && err.contains("lines 1 and 2"),
            "{err}"
        );
        let err = Calib::parse("P2 1 2 3\n", Path::new("c.txt"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("c.txt:1") && err.contains("no `:`"), "{err}");
    }
}

//! Velodyne sweeps: `.bin` files of little-endian float32 (x, y, z, reflectance) records.

use std::path::Path;

use crate::KittiError;

/// One LiDAR return: x, y, z in metres (LiDAR frame: x forward, y left, z up) and reflectance.
pub type Point = [f32; 4];

/// Bytes per point record: four little-endian float32 values.
pub const POINT_RECORD_BYTES: usize = 16;

/// Reads a velodyne `.bin` file; see [`parse_velodyne`].
///
/// Refuses a file that cannot be read ([`KittiError::Io`]) or is not whole records
/// ([`KittiError::VelodyneSize`]). Costs twice the file's size in memory: its bytes
/// and the decoded points are held at once.
pub fn read_velodyne(path: &Path) -> Result<Vec<Point>, KittiError> {
    let bytes = std::fs::read(path).map_err(|e| KittiError::io(path, e))?;
    parse_velodyne(&bytes, path)
}

/// Decodes the records of a velodyne file; `path` only names the file in errors.
///
/// Values are returned exactly as stored: NaN or infinite coordinates are left for the
/// voxelizer to reject, since only it knows its region of interest. Refuses a length
/// that is not a multiple of [`POINT_RECORD_BYTES`] ([`KittiError::VelodyneSize`]).
pub fn parse_velodyne(bytes: &[u8], path: &Path) -> Result<Vec<Point>, KittiError> {
    if !bytes.len().is_multiple_of(POINT_RECORD_BYTES) {
        return Err(KittiError::VelodyneSize {
            path: path.to_path_buf(),
            size: bytes.len(),
        });
    }
    let points = bytes
        .chunks_exact(POINT_RECORD_BYTES)
        .map(|record| {
            let mut point = [0f32; 4];
            for (value, raw) in point.iter_mut().zip(record.chunks_exact(4)) {
                *value = f32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]);
            }
            point
        })
        .collect();
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_little_endian_records() {
        let expected: [Point; 2] = [
            [1.5, -2.25, 0.125, 0.5],
            [f32::NAN, f32::INFINITY, -0.0, 1.0],
        ];
        let mut bytes = Vec::new();
        for value in expected.iter().flatten() {
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        let points = parse_velodyne(&bytes, Path::new("mem.bin")).unwrap();
        assert_eq!(points.len(), 2);
        for (got, want) in points.iter().flatten().zip(expected.iter().flatten()) {
            assert_eq!(got.to_bits(), want.to_bits());
        }
    }

    #[test]
    fn empty_file_is_an_empty_sweep() {
        assert!(parse_velodyne(&[], Path::new("empty.bin"))
            .unwrap()
            .is_empty());
    }

    #[test]
    fn partial_record_is_an_error_naming_file_and_size() {
        let err = parse_velodyne(&[0u8; 33], Path::new("dir/cut.bin")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("dir/cut.bin") && text.contains("33 bytes"),
            "{text}"
        );
    }
}

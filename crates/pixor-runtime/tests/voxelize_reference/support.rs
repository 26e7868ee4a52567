//! Support for the voxelizer reference tests: the two KITTI configurations, `.bin` and
//! `.npy` I/O, running `tools/voxelize_reference.py`, and a bitwise tensor comparison.

use std::collections::HashMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use ndarray_npy::npy::header::Header;
use ndarray_npy::ReadableElement;
use pixor_config::{CellAnchor, DetectorConfig, OutOfRange, Resolution, Roi};
use pixor_runtime::VoxelStats;

/// The contract is bit-exact: no element may differ at all.
const MAX_DIFFERING_ELEMENTS: usize = 0;
/// Differing cells listed in a failure message.
const DIFFERENCES_SHOWN: usize = 12;

pub fn config(
    roi: Roi,
    resolution: Resolution,
    slices: usize,
    out_of_range: OutOfRange,
    anchor: CellAnchor,
) -> DetectorConfig {
    crate::common::test_config(roi, resolution, slices, out_of_range, anchor)
}

pub const KITTI_ROI: Roi = Roi {
    x: [0.0, 70.0],
    y: [-40.0, 40.0],
    z: [-2.5, 1.0],
};
const KITTI_RESOLUTION: Resolution = Resolution { xy: 0.1, z: 0.1 };

/// The paper's 38-channel input, 800 x 700.
pub fn paper() -> DetectorConfig {
    let c = config(
        KITTI_ROI,
        KITTI_RESOLUTION,
        35,
        OutOfRange::Channels,
        CellAnchor::Center,
    );
    assert_eq!(c.input_shape, [1, 38, 800, 700]);
    c
}

/// philip-huang/PIXOR's 36-channel input.
pub fn philip_huang() -> DetectorConfig {
    let c = config(
        KITTI_ROI,
        KITTI_RESOLUTION,
        35,
        OutOfRange::Drop,
        CellAnchor::Corner,
    );
    assert_eq!(c.input_shape, [1, 36, 800, 700]);
    c
}

pub fn read_bin(path: &Path) -> Vec<[f32; 4]> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        bytes.len() % 16,
        0,
        "{}: {} bytes is not whole points",
        path.display(),
        bytes.len()
    );
    bytes
        .chunks_exact(16)
        .map(|record| {
            std::array::from_fn(|k| {
                f32::from_le_bytes(record[4 * k..4 * k + 4].try_into().unwrap())
            })
        })
        .collect()
}

pub fn write_bin(path: &Path, points: &[[f32; 4]]) {
    let bytes: Vec<u8> = points
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

fn read_npy_f32(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = std::io::BufReader::new(file);
    let header =
        Header::from_reader(&mut reader).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        !header.layout.is_fortran(),
        "{}: Fortran order",
        path.display()
    );
    let len = header.shape.iter().product();
    let data = f32::read_to_end_exact_vec(&mut reader, &header.type_descriptor, len)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (header.shape, data)
}

/// The numpy reference's outputs for some `.bin` files, by stem.
pub struct Reference {
    out_dir: PathBuf,
    stats: HashMap<String, VoxelStats>,
}

impl Reference {
    /// Runs the script once on `bins`, which must have distinct stems.
    pub fn run(
        python: &Path,
        config: &DetectorConfig,
        work_dir: &Path,
        bins: &[PathBuf],
    ) -> Reference {
        let config_path = work_dir.join("config.json");
        std::fs::write(&config_path, config.to_json()).unwrap();
        let out_dir = work_dir.join("reference");
        let mut args: Vec<&OsStr> = vec![
            "--config".as_ref(),
            config_path.as_ref(),
            "--out".as_ref(),
            out_dir.as_ref(),
        ];
        args.extend(bins.iter().map(|b| b.as_os_str()));
        let stdout = pixor_testkit::run_tool(python, "voxelize_reference.py", &args);
        let stats = stdout
            .lines()
            .filter_map(|line| line.strip_prefix("STATS "))
            .map(parse_stats)
            .collect();
        Reference { out_dir, stats }
    }

    pub fn tensor(&self, stem: &str) -> (Vec<usize>, Vec<f32>) {
        read_npy_f32(&self.out_dir.join(format!("{stem}.bev.npy")))
    }

    pub fn stats(&self, stem: &str) -> VoxelStats {
        *self
            .stats
            .get(stem)
            .unwrap_or_else(|| panic!("no STATS line for {stem}"))
    }
}

fn parse_stats(line: &str) -> (String, VoxelStats) {
    let mut words = line.split_whitespace();
    let stem = words.next().expect("STATS line names its stem").to_string();
    let fields: HashMap<&str, usize> = words
        .map(|w| {
            let (key, value) = w
                .split_once('=')
                .unwrap_or_else(|| panic!("bad STATS field {w:?}"));
            (
                key,
                value
                    .parse()
                    .unwrap_or_else(|e| panic!("bad STATS value {w:?}: {e}")),
            )
        })
        .collect();
    let field = |k: &str| {
        *fields
            .get(k)
            .unwrap_or_else(|| panic!("STATS line lacks {k}: {line}"))
    };
    let stats = VoxelStats {
        points: field("points"),
        non_finite: field("non_finite"),
        outside_grid: field("outside_grid"),
        outside_height: field("outside_height"),
        occupied_columns: field("occupied_columns"),
    };
    (stem, stats)
}

/// Fails listing the first differing (channel, row, column) cells with both values.
pub fn assert_same_bits(label: &str, shape: [usize; 4], ours: &[f32], reference: &[f32]) {
    assert_eq!(
        ours.len(),
        reference.len(),
        "{label}: tensor lengths differ"
    );
    let [_, _, height, width] = shape;
    let differing: Vec<usize> = (0..ours.len())
        .filter(|&i| ours[i].to_bits() != reference[i].to_bits())
        .collect();
    if differing.len() > MAX_DIFFERING_ELEMENTS {
        let listed: Vec<String> = differing
            .iter()
            .take(DIFFERENCES_SHOWN)
            .map(|&i| {
                let (c, row, col) = (i / (height * width), i / width % height, i % width);
                format!(
                    "(c {c}, row {row}, col {col}): ours {:e} ({:#010x}), reference {:e} ({:#010x})",
                    ours[i],
                    ours[i].to_bits(),
                    reference[i],
                    reference[i].to_bits()
                )
            })
            .collect();
        panic!(
            "{label}: {} elements differ; first:\n  {}",
            differing.len(),
            listed.join("\n  ")
        );
    }
}

pub fn stem(path: &Path) -> String {
    path.file_stem().unwrap().to_string_lossy().into_owned()
}

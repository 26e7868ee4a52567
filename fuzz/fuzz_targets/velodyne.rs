//! Velodyne `.bin` sweeps: any bytes either decode to one point per 16 bytes or are refused.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_fuzz::{assert_one_line_naming, trace};
use pixor_kitti::{parse_velodyne, POINT_RECORD_BYTES};

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz/velodyne.bin");
    let result = parse_velodyne(data, path);
    trace("parse_velodyne", &result.as_ref().map(|p| p.len()));
    match result {
        Ok(points) => assert_eq!(points.len() * POINT_RECORD_BYTES, data.len()),
        Err(e) => assert_one_line_naming(&e, path),
    }
});

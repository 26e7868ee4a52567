//! `image_2_sizes.csv`: any text either maps frames to positive sizes or is refused.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_fuzz::{assert_one_line_naming, trace};
use pixor_kitti::parse_image_sizes;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/image_2_sizes.csv");
    let result = parse_image_sizes(text, path);
    trace("parse_image_sizes", &result);
    match result {
        Ok(sizes) => assert!(sizes.values().all(|&(w, h)| w > 0 && h > 0)),
        Err(e) => assert_one_line_naming(&e, path),
    }
});

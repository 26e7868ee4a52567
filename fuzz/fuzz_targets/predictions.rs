//! Prediction files of `pixor eval`: the first byte picks the extension (even: `.json`,
//! `pixor detect`'s output; odd: `.txt`, KITTI result lines read with a synthetic calib),
//! the rest is the file. Accepted predictions must be valid boxes with finite scores.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use pixor_eval::read_predictions;
use pixor_fuzz::{assert_one_line_naming, scratch_file, trace, SYNTHETIC_CALIB};
use pixor_kitti::Calib;

fn calib() -> &'static Calib {
    static CALIB: OnceLock<Calib> = OnceLock::new();
    CALIB.get_or_init(|| {
        Calib::parse(SYNTHETIC_CALIB, Path::new("synthetic_calib.txt"))
            .expect("the synthetic calib parses")
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&selector, content)) = data.split_first() else {
        return;
    };
    let name = if selector % 2 == 0 {
        "predictions.json"
    } else {
        "predictions.txt"
    };
    let file = scratch_file(name, content);
    let result = read_predictions(&file, Some(calib()));
    trace("read_predictions", &result);
    match result {
        Ok(predictions) => {
            for p in predictions {
                assert!(p.bev.is_valid() && p.score.is_finite(), "accepted {p:?}");
            }
        }
        Err(e) => assert_one_line_naming(&e, &file),
    }
});

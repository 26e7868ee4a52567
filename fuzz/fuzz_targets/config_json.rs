//! The `pixor.config` JSON of a model's metadata: `DetectorConfig::from_json`; an accepted
//! configuration answers its grid questions and survives `to_json` unchanged.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pixor_config::DetectorConfig;
use pixor_fuzz::trace;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let result = DetectorConfig::from_json(text);
    trace("DetectorConfig::from_json", &result);
    let Ok(config) = result else { return };
    let (nx, ny) = config.grid_xy();
    let (h, w) = config.output_hw();
    assert_eq!(
        (h * config.output_stride, w * config.output_stride),
        (ny, nx)
    );
    let layout = config.layout().expect("a validated config has a layout");
    assert_eq!(layout.channel_count(), config.channels.len());
    assert_eq!(layout.height_slices, config.height_slices());
    let again = DetectorConfig::from_json(&config.to_json()).expect("to_json output parses");
    assert_eq!(again, config);
});

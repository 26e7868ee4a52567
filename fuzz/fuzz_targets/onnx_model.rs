//! Exported models: `pixor_runtime::read_model_config` (ONNX protobuf, `pixor.config`,
//! declared input and outputs: what every backend checks before running a model) and
//! `pixor_builder::onnx_read` with the summary `pixor inspect` prints, on the same bytes.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_builder::{inspect, onnx_read};
use pixor_fuzz::{assert_names, trace};

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz/model.onnx");
    let checked = pixor_runtime::read_model_config(data, &path.display().to_string());
    trace("read_model_config", &checked.as_ref().map(|config| &config.profile));
    if let Err(e) = &checked {
        assert_names(&e.to_string(), path);
    }
    let Ok(model) = onnx_read::decode(data, path) else {
        assert!(
            checked.is_err(),
            "the runtime accepted bytes the builder cannot decode"
        );
        return;
    };
    let read = onnx_read::from_model_proto(&model, path);
    trace(
        "onnx_read",
        &read.as_ref().map(|(graph, _)| graph.nodes.len()),
    );
    if let Ok((graph, config)) = read {
        let summary = inspect::summarize(&graph, &config);
        let _ = summary.to_text(true);
        if let Ok(runtime_config) = &checked {
            assert_eq!(runtime_config, &config);
        }
    }
});

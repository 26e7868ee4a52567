//! Weights import (`pixor export --weights`): safetensors bytes loaded into the golden
//! tiny profile's network with `Network::import_weights`. A refused file changes nothing;
//! an accepted one keeps every parameter's shape and a valid configuration.
#![no_main]

use std::path::Path;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use pixor_builder::{Network, Profile};
use pixor_fuzz::{assert_names, scratch_file, trace};

fn tiny_network() -> &'static Network {
    static NETWORK: OnceLock<Network> = OnceLock::new();
    NETWORK.get_or_init(|| {
        let text = include_str!("../../tests/golden/pixor-tiny.toml");
        let profile = Profile::parse(text, Path::new("tests/golden/pixor-tiny.toml"))
            .expect("the tiny profile parses");
        Network::from_profile(&profile, 0).expect("the tiny profile builds")
    })
}

fuzz_target!(|data: &[u8]| {
    let pristine = tiny_network();
    let file = scratch_file("weights.safetensors", data);
    let mut network = pristine.clone();
    let result = network.import_weights(&file);
    trace("import_weights", &result);
    match result {
        Ok(()) => {
            network
                .config
                .validate()
                .expect("imported statistics leave a valid config");
            for (name, tensor) in network.graph.params.iter() {
                let before = pristine
                    .graph
                    .params
                    .get(name)
                    .expect("no parameter appears");
                assert_eq!(tensor.shape, before.shape, "{name}");
                assert_eq!(tensor.data.len(), before.data.len(), "{name}");
            }
        }
        Err(e) => {
            assert_names(&e.to_string(), &file);
            assert_eq!(
                network.graph.params, pristine.graph.params,
                "a refused file changed the weights"
            );
            assert_eq!(network.config, pristine.config);
        }
    }
});

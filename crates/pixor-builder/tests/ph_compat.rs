//! philip-huang/PIXOR compatibility: the state dict's names, shapes and count, and
//! the import of such a state dict, judged against the reference table in ../shared.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pixor_builder::params::is_running_stat;
use pixor_builder::{weights, Network, Profile};
use safetensors::tensor::{Dtype, TensorView};

/// The parameter count that repository's model reports (trainable parameters).
const PH_PARAMETERS: usize = 2_134_667;
const PH_KEYS: usize = 398;

fn models() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models")
}

fn ph_network() -> Network {
    let profile = Profile::load(&models().join("pixor-ph-kitti.toml")).unwrap();
    Network::from_profile(&profile, 1).unwrap()
}

/// (name, shape) of every key of the reference state dict, in its order.
fn reference_state_dict() -> Vec<(String, Vec<usize>)> {
    let path = pixor_testkit::shared_reference_dir().join("philip-huang-pixor-state-dict.tsv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let (name, shape) = l.split_once('\t').unwrap();
            let dims = shape.trim_matches(|c| c == '[' || c == ']');
            let shape = dims
                .split(',')
                .filter(|d| !d.trim().is_empty())
                .map(|d| d.trim().parse().unwrap())
                .collect();
            (name.to_string(), shape)
        })
        .collect()
}

#[test]
fn graph_has_exactly_the_reference_names_and_shapes() {
    let reference = reference_state_dict();
    assert_eq!(reference.len(), PH_KEYS);
    let expected: BTreeMap<String, Vec<usize>> = reference
        .into_iter()
        .filter(|(n, _)| !n.ends_with(".num_batches_tracked"))
        .collect();
    let net = ph_network();
    let ours: BTreeMap<String, Vec<usize>> = net
        .graph
        .params
        .iter()
        .map(|(n, t)| (n.to_string(), t.shape.clone()))
        .collect();
    let missing: Vec<_> = expected.keys().filter(|k| !ours.contains_key(*k)).collect();
    let extra: Vec<_> = ours.keys().filter(|k| !expected.contains_key(*k)).collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "missing {missing:?}, extra {extra:?}"
    );
    for (name, shape) in &expected {
        assert_eq!(&ours[name], shape, "{name}");
    }
}

#[test]
fn parameter_count_is_the_reference_count() {
    let net = ph_network();
    assert_eq!(net.graph.trainable_parameter_count(), PH_PARAMETERS);
    assert_eq!(net.summary().parameters, PH_PARAMETERS);
}

/// A safetensors state dict with every reference key, values from a simple LCG;
/// `edit` may rename, drop or reshape entries first.
fn state_dict_file(
    dir: &Path,
    edit: impl Fn(&mut Vec<(String, Vec<usize>)>),
) -> (PathBuf, BTreeMap<String, Vec<f32>>) {
    let mut entries = reference_state_dict();
    edit(&mut entries);
    let mut state = 12345u64;
    let mut blobs = Vec::new();
    let mut values = BTreeMap::new();
    for (name, shape) in &entries {
        if name.ends_with(".num_batches_tracked") {
            blobs.push((
                name.clone(),
                shape.clone(),
                Dtype::I64,
                123i64.to_le_bytes().to_vec(),
            ));
            continue;
        }
        let n: usize = shape.iter().product();
        let data: Vec<f32> = (0..n)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 40) as f32 / (1u64 << 24) as f32)
                    + if is_running_stat(name) { 0.5 } else { -0.5 }
            })
            .collect();
        blobs.push((
            name.clone(),
            shape.clone(),
            Dtype::F32,
            data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        ));
        values.insert(name.clone(), data);
    }
    let views: Vec<(String, TensorView)> = blobs
        .iter()
        .map(|(n, s, d, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    let path = dir.join("state_dict.safetensors");
    std::fs::write(&path, safetensors::serialize(views, None).unwrap()).unwrap();
    (path, values)
}

#[test]
fn a_full_state_dict_imports_with_no_renaming() {
    let dir = tempfile::tempdir().unwrap();
    let (path, values) = state_dict_file(dir.path(), |_| {});
    let mut net = ph_network();
    net.import_weights(&path).unwrap();
    assert_eq!(values.len(), net.graph.params.len());
    for (name, data) in &values {
        assert_eq!(&net.graph.params.get(name).unwrap().data, data, "{name}");
    }
}

#[test]
fn mismatched_state_dicts_are_refused_naming_each_tensor() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = state_dict_file(dir.path(), |e| {
        let renamed = e
            .iter()
            .position(|(n, _)| n == "header.clshead.weight")
            .unwrap();
        e[renamed].0 = "header.cls_head.weight".into();
        e.retain(|(n, _)| n != "backbone.block3.2.bn2.running_var");
        let reshaped = e
            .iter()
            .position(|(n, _)| n == "backbone.latlayer1.weight")
            .unwrap();
        e[reshaped].1 = vec![192, 384, 1, 1];
    });
    let mut net = ph_network();
    let before = net.graph.params.clone();
    let err = net.import_weights(&path).unwrap_err().to_string();
    for needle in [
        "state_dict.safetensors",
        "4 tensor(s)",
        "unexpected header.cls_head.weight [1, 96, 3, 3]",
        "missing header.clshead.weight (the graph needs [1, 96, 3, 3])",
        "missing backbone.block3.2.bn2.running_var (the graph needs [48])",
        "backbone.latlayer1.weight: file has [192, 384, 1, 1], the graph needs [196, 384, 1, 1]",
    ] {
        assert!(err.contains(needle), "{needle:?} not in: {err}");
    }
    assert!(!err.contains('\n'), "one line: {err}");
    assert_eq!(net.graph.params, before, "a refused import changes nothing");
}

#[test]
fn exported_weights_import_back_and_carry_batch_counters() {
    let dir = tempfile::tempdir().unwrap();
    let net = ph_network();
    let path = dir.path().join("w.safetensors");
    weights::export(&net.graph, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
    names.sort();
    let mut reference: Vec<String> = reference_state_dict().into_iter().map(|(n, _)| n).collect();
    reference.sort();
    assert_eq!(
        names, reference,
        "the export is a complete PyTorch state dict"
    );
    let mut fresh = Network::from_profile(
        &Profile::load(&models().join("pixor-ph-kitti.toml")).unwrap(),
        99,
    )
    .unwrap();
    assert_ne!(fresh.graph.params, net.graph.params);
    fresh.import_weights(&path).unwrap();
    assert_eq!(fresh.graph.params, net.graph.params);
}

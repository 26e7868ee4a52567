//! IoU against shapely (tools/iou_reference.py) on random and special box pairs.

mod common;

use std::ffi::OsStr;

use common::{near_identical_pairs, random_pairs, special_cases, write_pairs_csv, Rng};
use pixor_geometry::{iou, BevBox};

/// Largest |Rust − shapely| allowed on any pair. Both are f64 clippers; they
/// differ only in rounding, which for the boxes here is far below this.
const SHAPELY_TOLERANCE: f64 = 1e-9;

#[test]
fn iou_matches_shapely_on_random_and_special_pairs() {
    let Some(python) = pixor_testkit::python() else {
        return;
    };
    let mut rng = Rng::new(0x10c_2018);
    let mut named: Vec<(String, BevBox, BevBox)> = special_cases()
        .into_iter()
        .map(|c| (c.name, c.a, c.b))
        .collect();
    named.extend(
        random_pairs(&mut rng, 3000)
            .into_iter()
            .map(|(a, b)| ("random".to_string(), a, b)),
    );
    named.extend(
        near_identical_pairs(&mut rng, 1000)
            .into_iter()
            .map(|(a, b)| ("near identical".to_string(), a, b)),
    );
    let pairs: Vec<(BevBox, BevBox)> = named.iter().map(|(_, a, b)| (*a, *b)).collect();

    let input = write_pairs_csv("iou-pairs.csv", &pairs);
    let output = input.with_extension("out");
    pixor_testkit::run_tool(
        &python,
        "iou_reference.py",
        &[
            input.as_os_str(),
            OsStr::new("--output"),
            output.as_os_str(),
        ],
    );
    let text =
        std::fs::read_to_string(&output).unwrap_or_else(|e| panic!("{}: {e}", output.display()));
    let reference: Vec<f64> = text
        .lines()
        .map(|l| {
            l.trim()
                .parse()
                .unwrap_or_else(|e| panic!("{}: {l:?}: {e}", output.display()))
        })
        .collect();
    assert_eq!(
        reference.len(),
        pairs.len(),
        "{}: one IoU per pair",
        output.display()
    );

    let mut worst = (0.0, 0);
    let mut overlapping = 0;
    for (i, ((name, a, b), want)) in named.iter().zip(&reference).enumerate() {
        let got = iou(a, b);
        let error = (got - want).abs();
        assert!(error <= SHAPELY_TOLERANCE, "pair {i} ({name}): rust {got} shapely {want} (|diff| {error:e})\n  a = {a:?}\n  b = {b:?}");
        if error > worst.0 {
            worst = (error, i);
        }
        overlapping += usize::from(*want > 0.0);
    }
    let (error, i) = worst;
    eprintln!(
        "{} pairs ({overlapping} overlapping), worst |rust - shapely| = {error:e} at pair {i} ({})",
        pairs.len(),
        named[i].0
    );
    // The comparison only means something if most random pairs really overlap.
    assert!(
        overlapping > pairs.len() / 2,
        "only {overlapping} of {} pairs overlap",
        pairs.len()
    );
    let _ = std::fs::remove_file(&input);
    let _ = std::fs::remove_file(&output);
}

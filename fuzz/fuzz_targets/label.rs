//! `label_2` text: each line through `Label::parse_line`, the whole file through
//! `read_labels`; a parsed label must survive `to_line` and parse again.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use pixor_fuzz::{assert_one_line_naming, scratch_file, trace};
use pixor_kitti::{read_labels, Label};

fuzz_target!(|data: &[u8]| {
    let file = scratch_file("label.txt", data);
    let from_file = read_labels(&file);
    trace("read_labels", &from_file);
    if let Err(e) = &from_file {
        assert_one_line_naming(e, &file);
    }
    let Ok(text) = std::str::from_utf8(data) else {
        assert!(
            from_file.is_err(),
            "read_labels accepted a file that is not UTF-8"
        );
        return;
    };
    let path = Path::new("fuzz/label.txt");
    let mut parsed = Vec::new();
    for (index, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        match Label::parse_line(line, path, index + 1) {
            Ok(label) => {
                let again = Label::parse_line(&label.to_line(), path, 1)
                    .unwrap_or_else(|e| panic!("to_line of {label:?} does not parse back: {e}"));
                assert_eq!((&again.kind, again.occluded), (&label.kind, label.occluded));
                assert_eq!(again.score.is_some(), label.score.is_some());
                parsed.push(label);
            }
            Err(e) => assert_one_line_naming(&e, path),
        }
    }
    // read_labels stops at the first bad line; when it succeeds it must agree line by line.
    if let Ok(labels) = from_file {
        assert_eq!(labels, parsed);
    }
});

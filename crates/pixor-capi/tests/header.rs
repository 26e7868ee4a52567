//! The committed C header is what cbindgen makes of the crate now.

use std::path::Path;

#[test]
fn the_committed_header_is_current() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen reads the crate")
        .write(&mut generated);
    let committed_path = crate_dir.join("include/pixor.h");
    if std::env::var_os("PIXOR_BLESS").is_some() {
        std::fs::write(&committed_path, &generated).unwrap();
        return;
    }
    let committed = std::fs::read(&committed_path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is not what cbindgen generates from the crate; regenerate it with \
         `PIXOR_BLESS=1 cargo test --workspace --test header` and commit it",
        committed_path.display()
    );
}

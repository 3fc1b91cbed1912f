//! The committed C header, include/riskseg.h, is what cbindgen makes of
//! src/capi/ now (`RISKSEG_BLESS=1` rewrites it instead).

use std::path::{Path, PathBuf};

/// The repository root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("dev/ has a parent")
        .to_path_buf()
}

/// include/riskseg.h as cbindgen generates it now.
fn generate_header() -> String {
    let config = cbindgen::Config::from_file(root().join("cbindgen.toml"))
        .unwrap_or_else(|e| panic!("cbindgen.toml: {e}"));
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(root().join("src/capi/mod.rs"))
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen: {e}"));
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("cbindgen writes UTF-8")
}

#[test]
fn header_is_up_to_date() {
    let path = root().join("include/riskseg.h");
    let fresh = generate_header();
    if std::env::var("RISKSEG_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&path, &fresh).expect("write include/riskseg.h");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "include/riskseg.h is out of date with src/capi/; regenerate it with \
         `RISKSEG_BLESS=1 cargo test -p riskseg-dev --test header`"
    );
}

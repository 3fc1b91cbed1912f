//! Helpers for the end-to-end tests of the `riskseg` binary.
#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root (the command's crate is its cli/).
pub fn repo() -> PathBuf {
    let cli = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    cli.parent().unwrap().to_path_buf()
}

/// The command's crate, cli/ (its tests' fixtures are in tests/fixtures).
pub fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The bundled sample dataset.
pub fn sample() -> PathBuf {
    repo().join("data/sample/highway")
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli")
        .join(name);
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// The binary, with a quiet environment.
pub fn riskseg() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_riskseg"));
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    c
}

/// Runs the binary with `args`.
pub fn run(args: &[&str]) -> Output {
    riskseg().args(args).output().unwrap()
}

/// stdout and stderr as text.
pub fn texts(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Copies sample frames `first..=last` (their original names) into `dir`.
pub fn copy_sample_frames(dir: &Path, first: u32, last: u32) {
    fs::create_dir_all(dir).unwrap();
    for n in first..=last {
        let name = format!("in{n:06}.jpg");
        fs::copy(sample().join("input").join(&name), dir.join(&name)).unwrap();
    }
}

/// Writes a small RGB frame of a flat colour.
pub fn write_frame(path: &Path, w: u32, h: u32, v: u8) {
    image::RgbImage::from_pixel(w, h, image::Rgb([v, v / 2, 255 - v]))
        .save(path)
        .unwrap();
}

/// Sorted names in a folder.
pub fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Asserts that no temporary (hidden) file is left in `dir`.
pub fn assert_no_temp_files(dir: &Path) {
    let hidden: Vec<String> = names(dir)
        .into_iter()
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "temporary files left: {hidden:?}");
}

/// Decodes a PNG fully (fails on a truncated or corrupt file).
pub fn decode(path: &Path) -> image::DynamicImage {
    image::ImageReader::open(path)
        .unwrap()
        .with_guessed_format()
        .unwrap()
        .decode()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Asserts a failed run with a one-line error on stderr containing every
/// one of `needles`.
pub fn assert_one_line_error(o: &Output, needles: &[&str]) {
    let (_, err) = texts(o);
    assert!(!o.status.success(), "expected failure, stderr: {err}");
    let err = err.trim_end();
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.starts_with("riskseg: error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in {err:?}");
    }
}

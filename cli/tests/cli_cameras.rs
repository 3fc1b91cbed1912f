//! End-to-end tests of `riskseg run` with several cameras (`--camera`) and
//! with model files (`--load-model`, `--save-model`, `--save-every`), on
//! committed excerpts: the bundled sample (highway, 320x240) and
//! tests/fixtures/cameras/hall (352x240).

mod cli_support;

use std::fs;
use std::path::{Path, PathBuf};

use cli_support::*;

fn hall() -> PathBuf {
    crate_dir().join("tests/fixtures/cameras/hall")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
}

/// The 16-bit probability map of frame `n` in `dir`.
fn prob16(dir: &Path, n: u32) -> (u32, u32, Vec<u16>) {
    let img = decode(&dir.join(format!("prob{n:06}.png"))).into_luma16();
    (img.width(), img.height(), img.into_raw())
}

/// Asserts that frames `numbers` have identical maps in `a` and `b`.
fn assert_same_maps(a: &Path, b: &Path, numbers: impl Iterator<Item = u32>) {
    let mut count = 0;
    for n in numbers {
        let (pa, pb) = (prob16(a, n), prob16(b, n));
        assert!(
            pa == pb,
            "frame {n}: {} and {} differ",
            a.display(),
            b.display()
        );
        let bin = |d: &Path| fs::read(d.join(format!("bin{n:06}.png"))).unwrap();
        assert_eq!(
            decode_bytes(&bin(a)),
            decode_bytes(&bin(b)),
            "bin frame {n}"
        );
        count += 1;
    }
    assert!(count > 0);
}

fn decode_bytes(png: &[u8]) -> Vec<u8> {
    image::load_from_memory(png)
        .unwrap()
        .into_luma8()
        .into_raw()
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{args:?}: {stderr}");
    stdout
}

fn frame_names(first: u32, last: u32) -> Vec<String> {
    let mut v: Vec<String> = ["prob", "bin"]
        .iter()
        .flat_map(|k| (first..=last).map(move |n| format!("{k}{n:06}.png")))
        .collect();
    v.push("summary.json".into());
    v.sort();
    v
}

#[test]
fn two_cameras_of_different_sizes_equal_each_alone() {
    let dir = scratch("cameras_two");
    let highway = dir.join("highway");
    copy_sample_frames(&highway, 401, 412);
    let out = dir.join("out");
    let stdout = ok(&[
        "run",
        "--camera",
        s(&highway),
        "--camera",
        &format!("lobby={}", s(&hall())),
        "--out",
        s(&out),
        "--prob-format",
        "u16",
    ]);
    assert!(
        stdout.contains("camera highway: 12 frames of 320x240"),
        "{stdout}"
    );
    assert!(
        stdout.contains("camera lobby: 8 frames of 352x240"),
        "{stdout}"
    );
    assert!(
        stdout.contains("2 cameras, 20 frames in 12 batches"),
        "{stdout}"
    );

    let mut top = names(&out);
    top.sort();
    assert_eq!(top, ["highway", "lobby", "summary.json"]);
    assert_eq!(names(&out.join("highway")), frame_names(401, 412));
    assert_eq!(names(&out.join("lobby")), frame_names(100, 107));
    assert_no_temp_files(&out.join("highway"));
    assert_no_temp_files(&out.join("lobby"));
    assert_eq!(prob16(&out.join("highway"), 401).0, 320);
    assert_eq!(prob16(&out.join("lobby"), 100).0, 352);

    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["frames"], 20);
    assert_eq!(summary["batches"], 12);
    assert_eq!(summary["cameras"][1]["name"], "lobby");
    assert_eq!(summary["cameras"][1]["frame_size"]["width"], 352);
    let lobby = json(&out.join("lobby/summary.json"));
    assert_eq!(lobby["camera"], "lobby");
    assert_eq!(lobby["frames"], 8);
    assert_eq!(lobby["first_frame"], 100);
    assert_eq!(lobby["frame_size"]["height"], 240);

    // Each camera alone (one stream, no batch) gives the same maps.
    let alone_h = dir.join("alone_highway");
    ok(&[
        "run",
        s(&highway),
        "--out",
        s(&alone_h),
        "--prob-format",
        "u16",
    ]);
    assert_same_maps(&out.join("highway"), &alone_h, 401..=412);
    let alone_l = dir.join("alone_lobby");
    ok(&[
        "run",
        s(&hall()),
        "--out",
        s(&alone_l),
        "--prob-format",
        "u16",
    ]);
    assert_same_maps(&out.join("lobby"), &alone_l, 100..=107);
}

#[test]
fn camera_names_and_inputs_are_checked() {
    let dir = scratch("cameras_names");
    let (a, b) = (dir.join("a/cam"), dir.join("b/cam"));
    copy_sample_frames(&a, 401, 401);
    copy_sample_frames(&b, 402, 402);
    let out = dir.join("out");
    let o = run(&[
        "run",
        "--camera",
        s(&a),
        "--camera",
        s(&b),
        "--out",
        s(&out),
    ]);
    assert_one_line_error(&o, &["two cameras are named `cam`", "NAME=DIR"]);
    assert!(!out.exists());

    let o = run(&["run", s(&a), "--camera", s(&b), "--out", s(&out)]);
    assert_one_line_error(&o, &["either as INPUT or as --camera"]);

    let o = run(&[
        "run",
        "--camera",
        s(&a),
        "--camera",
        &format!("x={}", s(&dir.join("missing"))),
        "--out",
        s(&out),
    ]);
    assert_one_line_error(&o, &["missing", "no such folder"]);

    // Model files with several cameras need NAME=FILE.
    let o = run(&[
        "run",
        "--camera",
        &format!("one={}", s(&a)),
        "--camera",
        &format!("two={}", s(&b)),
        "--out",
        s(&out),
        "--save-model",
        s(&dir.join("m.rsm")),
    ]);
    assert_one_line_error(&o, &["--save-model", "NAME=FILE", "one, two"]);

    let o = run(&["run", s(&a), "--out", s(&out), "--save-every", "3"]);
    assert_one_line_error(&o, &["--save-every needs --save-model"]);
}

#[test]
fn save_then_load_continues_exactly() {
    let dir = scratch("cameras_resume");
    let all = dir.join("all");
    copy_sample_frames(&all, 401, 412);
    let (first, second) = (dir.join("first"), dir.join("second"));
    copy_sample_frames(&first, 401, 406);
    copy_sample_frames(&second, 407, 412);
    let full = dir.join("out_full");
    ok(&["run", s(&all), "--out", s(&full), "--prob-format", "u16"]);

    // Saved after the last frame, then loaded by a new process.
    let model = dir.join("model.rsm");
    let out1 = dir.join("out1");
    let stdout = ok(&[
        "run",
        s(&first),
        "--out",
        s(&out1),
        "--prob-format",
        "u16",
        "--save-model",
        s(&model),
    ]);
    assert!(stdout.contains("frame counter 6"), "{stdout}");
    assert_eq!(json(&out1.join("summary.json"))["model"]["saves"], 1);
    let out2 = dir.join("out2");
    ok(&[
        "run",
        s(&second),
        "--out",
        s(&out2),
        "--prob-format",
        "u16",
        "--load-model",
        s(&model),
    ]);
    assert_same_maps(&full, &out2, 407..=412);
    let s2 = json(&out2.join("summary.json"));
    assert_eq!(s2["model"]["loaded_frame_index"], 6);
    assert_eq!(s2["model"]["frame_index"], 12);

    // --save-every: a run that fails at its 8th frame keeps the save after
    // its 6th, and resuming from it continues exactly.
    let broken = dir.join("broken");
    copy_sample_frames(&broken, 401, 407);
    fs::write(broken.join("in000408.jpg"), b"not a jpeg").unwrap();
    let periodic = dir.join("periodic.rsm");
    let o = run(&[
        "run",
        s(&broken),
        "--out",
        s(&dir.join("out_broken")),
        "--save-model",
        s(&periodic),
        "--save-every",
        "3",
    ]);
    assert_one_line_error(&o, &["in000408.jpg"]);
    let out3 = dir.join("out3");
    ok(&[
        "run",
        s(&second),
        "--out",
        s(&out3),
        "--prob-format",
        "u16",
        "--load-model",
        s(&periodic),
    ]);
    assert_same_maps(&full, &out3, 407..=412);
    // No temporary model file is left beside it.
    assert_no_temp_files(&dir);
}

#[test]
fn cameras_save_and_load_their_own_models() {
    let dir = scratch("cameras_models");
    let (h_all, h1, h2) = (dir.join("h_all"), dir.join("h1"), dir.join("h2"));
    copy_sample_frames(&h_all, 401, 408);
    copy_sample_frames(&h1, 401, 404);
    copy_sample_frames(&h2, 405, 408);
    let (l1, l2) = (dir.join("l1"), dir.join("l2"));
    fs::create_dir_all(&l1).unwrap();
    fs::create_dir_all(&l2).unwrap();
    for n in 100..108 {
        let name = format!("in{n:06}.jpg");
        let to = if n < 103 { &l1 } else { &l2 };
        fs::copy(hall().join(&name), to.join(&name)).unwrap();
    }
    let cam = |name: &str, d: &Path| format!("{name}={}", s(d));
    let full = dir.join("full");
    ok(&[
        "run",
        "--camera",
        &cam("h", &h_all),
        "--camera",
        &cam("l", &hall()),
        "--out",
        s(&full),
        "--prob-format",
        "u16",
    ]);
    let (mh, ml) = (dir.join("h.rsm"), dir.join("l.rsm"));
    ok(&[
        "run",
        "--camera",
        &cam("h", &h1),
        "--camera",
        &cam("l", &l1),
        "--out",
        s(&dir.join("part1")),
        "--save-model",
        &cam("h", &mh),
        "--save-model",
        &cam("l", &ml),
    ]);
    let part2 = dir.join("part2");
    ok(&[
        "run",
        "--camera",
        &cam("h", &h2),
        "--camera",
        &cam("l", &l2),
        "--out",
        s(&part2),
        "--prob-format",
        "u16",
        "--load-model",
        &cam("h", &mh),
        "--load-model",
        &cam("l", &ml),
    ]);
    assert_same_maps(&full.join("h"), &part2.join("h"), 405..=408);
    assert_same_maps(&full.join("l"), &part2.join("l"), 103..=107);

    // A model of the other camera's size, or saved under other parameters,
    // or not a model file at all: a one-line error, nothing processed.
    let out = dir.join("bad");
    let o = run(&["run", s(&h2), "--out", s(&out), "--load-model", s(&ml)]);
    assert_one_line_error(&o, &["--load-model", "352x240", "320x240"]);
    let o = run(&[
        "run",
        s(&h2),
        "--out",
        s(&out),
        "--load-model",
        s(&mh),
        "--set",
        "k_max=10",
    ]);
    assert_one_line_error(&o, &["--load-model", "k_max"]);
    let junk = dir.join("junk.rsm");
    fs::write(&junk, b"definitely not a model").unwrap();
    let o = run(&["run", s(&h2), "--out", s(&out), "--load-model", s(&junk)]);
    assert_one_line_error(&o, &["junk.rsm"]);
    assert!(!out.exists() || names(&out).iter().all(|n| !n.starts_with("prob")));
}

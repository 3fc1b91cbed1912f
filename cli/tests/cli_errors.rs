//! Bad inputs to `riskseg run`: each gives a one-line error naming the
//! file, folder or parameter and the reason, a non-zero exit status, and leaves every output written
//! before it whole.

mod cli_support;

use std::fs;
use std::path::Path;

use cli_support::*;

/// Every prob/bin output of `numbers` is a complete PNG, and nothing else
/// (no later frame, no summary, no temporary file) is in `out`.
fn assert_outputs_exactly(out: &Path, numbers: &[u32], size: (u32, u32)) {
    let mut want: Vec<String> = numbers
        .iter()
        .flat_map(|n| [format!("prob{n:06}.png"), format!("bin{n:06}.png")])
        .collect();
    want.sort();
    assert_eq!(names(out), want);
    for name in &want {
        let img = decode(&out.join(name));
        assert_eq!((img.width(), img.height()), size, "{name}");
    }
    assert_no_temp_files(out);
}

#[test]
fn corrupt_frame_in_the_middle() {
    let dir = scratch("err_corrupt");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 406);
    fs::write(
        frames.join("in000404.jpg"),
        b"this is not a JPEG file at all",
    )
    .unwrap();
    let out = dir.join("out");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["in000404.jpg", "corrupt"]);
    assert_outputs_exactly(&out, &[401, 402, 403], (320, 240));
}

#[test]
fn truncated_png_frame() {
    let dir = scratch("err_truncated");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    for n in 1..=4 {
        write_frame(&frames.join(format!("f{n}.png")), 24, 16, (n * 40) as u8);
    }
    let bytes = fs::read(frames.join("f3.png")).unwrap();
    fs::write(frames.join("f3.png"), &bytes[..bytes.len() / 2]).unwrap();
    let out = dir.join("out");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["f3.png", "corrupt"]);
    assert_outputs_exactly(&out, &[1, 2], (24, 16));
}

#[test]
fn unreadable_frame() {
    let dir = scratch("err_unreadable");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 403);
    // A dangling link: listed as a frame, cannot be opened (even by root).
    std::os::unix::fs::symlink(dir.join("nowhere.jpg"), frames.join("in000404.jpg")).unwrap();
    let out = dir.join("out");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["in000404.jpg", "cannot read frame"]);
    assert_outputs_exactly(&out, &[401, 402, 403], (320, 240));
}

#[test]
fn frame_size_differs_from_the_first() {
    let dir = scratch("err_size");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    write_frame(&frames.join("f1.png"), 24, 16, 10);
    write_frame(&frames.join("f2.png"), 24, 16, 20);
    write_frame(&frames.join("f3.png"), 16, 16, 30);
    write_frame(&frames.join("f4.png"), 24, 16, 40);
    let out = dir.join("out");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_one_line_error(
        &o,
        &["f3.png", "16x16 differs from the first frame's 24x16"],
    );
    assert_outputs_exactly(&out, &[1, 2], (24, 16));
}

#[test]
fn empty_folder() {
    let dir = scratch("err_empty");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    fs::write(frames.join("readme.txt"), "no frames here").unwrap();
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &[frames.to_str().unwrap(), "no frames"]);
}

#[test]
fn missing_folder() {
    let dir = scratch("err_missing");
    let frames = dir.join("does-not-exist");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["does-not-exist", "no such folder"]);
    assert!(!dir.join("out").exists());
}

#[test]
fn unwritable_output_folder() {
    let dir = scratch("err_unwritable");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 402);
    let file = dir.join("a-file");
    fs::write(&file, "occupied").unwrap();
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        file.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["a-file", "output"]);
    let below = file.join("sub");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        below.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["a-file/sub", "cannot create output folder"]);
    assert_eq!(fs::read_to_string(&file).unwrap(), "occupied");
}

#[test]
fn two_frames_with_the_same_number() {
    let dir = scratch("err_duplicate");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    write_frame(&frames.join("a1.png"), 8, 8, 1);
    write_frame(&frames.join("b01.png"), 8, 8, 2);
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["a1.png", "b01.png", "same frame number 1"]);
}

#[test]
fn unknown_set_name_lists_the_valid_names() {
    let dir = scratch("err_set");
    let out = dir.join("out");
    let o = run(&["run", "--out", out.to_str().unwrap(), "--set", "nope=3"]);
    let mut needles = vec!["unknown parameter `nope`", "valid names"];
    needles.extend(riskseg::PARAM_NAMES);
    assert_one_line_error(&o, &needles);
    assert!(!out.exists(), "nothing is written for a bad parameter");
}

#[test]
fn bad_parameter_values_name_the_field() {
    let dir = scratch("err_values");
    let out = dir.join("out");
    let o = run(&["run", "--out", out.to_str().unwrap(), "--set", "sigma=abc"]);
    assert_one_line_error(&o, &["--set sigma=abc", "sigma", "not a number"]);
    let o = run(&["run", "--out", out.to_str().unwrap(), "--set", "sigma=300"]);
    assert_one_line_error(&o, &["sigma", "outside"]);
    let o = run(&["run", "--out", out.to_str().unwrap(), "--set", "sigma"]);
    assert_one_line_error(&o, &["NAME=VALUE", "valid names"]);
    let o = run(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "learning=sometimes",
    ]);
    assert_one_line_error(&o, &["learning", "conditional, traditional"]);
}

#[test]
fn bad_config_files() {
    let dir = scratch("err_config");
    let out = dir.join("out");
    let cfg = dir.join("p.toml");
    fs::write(&cfg, "sigma = 10\nnope = 1\n").unwrap();
    let o = run(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["p.toml", "unknown parameter `nope`", "theta_edge"]);
    fs::write(&cfg, "sigma = \n").unwrap();
    let o = run(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["p.toml", "not valid TOML (line 1)"]);
    fs::write(&cfg, "[params]\nsigma = 10\n").unwrap();
    let o = run(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["p.toml", "`params`", "flat table"]);
    let o = run(&[
        "run",
        "--out",
        out.to_str().unwrap(),
        "--config",
        dir.join("none.toml").to_str().unwrap(),
    ]);
    assert_one_line_error(&o, &["none.toml", "cannot read config"]);
    assert!(!out.exists());
}

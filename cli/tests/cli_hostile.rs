//! The command under hostile input (issue 30, "Hardening from outside
//! testing"): truncated frames, closed and full stdout, huge sizes, an
//! output folder inside the input, unwritable model paths, named pipes,
//! bad `eval` arguments, messages in the user's terms, leftovers of other
//! runs and small inconsistencies. docs/robustness.md, "The command under
//! hostile input", lists each case with its test.

mod cli_support;

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use cli_support::*;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The prob/bin outputs of `numbers` and nothing else are in `out`.
fn assert_outputs_exactly(out: &Path, numbers: &[u32]) {
    let mut want: Vec<String> = numbers
        .iter()
        .flat_map(|n| [format!("prob{n:06}.png"), format!("bin{n:06}.png")])
        .collect();
    want.sort();
    assert_eq!(names(out), want);
    for name in &want {
        decode(&out.join(name));
    }
}

/// Runs `cmd` to its end, killing it (and failing) after `limit`.
fn output_within(mut cmd: Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn ok(args: &[&str]) -> String {
    let o = run(args);
    let (out, err) = texts(&o);
    assert!(o.status.success(), "{args:?}: {err}");
    out
}

// ---- 1. Truncated and corrupt frames --------------------------------------

#[test]
fn truncated_jpeg_frames_are_errors_that_name_the_file() {
    let dir = scratch("h30_01");
    let original = fs::read(sample().join("input/in000404.jpg")).unwrap();
    let len = original.len();
    let mut cuts: Vec<usize> = [5, 10, 25, 50, 75, 90, 95, 99]
        .iter()
        .map(|pct| len * pct / 100)
        .collect();
    // Without its end-of-image marker, or half of it.
    cuts.extend([len - 2, len - 1]);
    for cut in cuts {
        let frames = dir.join(format!("frames{cut}"));
        copy_sample_frames(&frames, 401, 406);
        fs::write(frames.join("in000404.jpg"), &original[..cut]).unwrap();
        let out = dir.join(format!("out{cut}"));
        let o = run(&["run", s(&frames), "--out", s(&out)]);
        assert_one_line_error(&o, &["in000404.jpg", "truncated"]);
        // Nothing of it reached the model: frames 401-403 only.
        assert_outputs_exactly(&out, &[401, 402, 403]);
    }
}

#[test]
fn corrupt_jpeg_data_is_an_error() {
    let dir = scratch("h30_02");
    let original = fs::read(sample().join("input/in000404.jpg")).unwrap();
    // The scan's bytes, past the headers.
    let sos = original.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
    let body = sos + 20..original.len() - 2;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        // An end-of-image marker in the middle of the image data.
        ("early_eoi", {
            let mut b = original.clone();
            let at = body.start + (body.end - body.start) / 2;
            b[at] = 0xFF;
            b[at + 1] = 0xD9;
            b
        }),
        // A marker that may not appear inside image data.
        ("stray_marker", {
            let mut b = original.clone();
            let at = body.start + (body.end - body.start) / 3;
            b[at] = 0xFF;
            b[at + 1] = 0xC4;
            b
        }),
        // No start-of-image marker.
        ("no_soi", original[2..].to_vec()),
    ];
    for (name, bytes) in cases {
        let frames = dir.join(name).join("frames");
        copy_sample_frames(&frames, 401, 406);
        fs::write(frames.join("in000404.jpg"), bytes).unwrap();
        let out = dir.join(name).join("out");
        let o = run(&["run", s(&frames), "--out", s(&out)]);
        assert_one_line_error(&o, &["in000404.jpg", "corrupt"]);
        assert_outputs_exactly(&out, &[401, 402, 403]);
    }
}

#[test]
fn truncated_bmp_and_png_frames_are_errors() {
    let dir = scratch("h30_03");
    for ext in ["bmp", "png"] {
        let frames = dir.join(ext);
        fs::create_dir_all(&frames).unwrap();
        for n in 1..=4 {
            write_frame(&frames.join(format!("f{n}.{ext}")), 24, 16, (n * 40) as u8);
        }
        let f3 = frames.join(format!("f3.{ext}"));
        let bytes = fs::read(&f3).unwrap();
        fs::write(&f3, &bytes[..bytes.len() * 9 / 10]).unwrap();
        let out = dir.join(format!("out_{ext}"));
        let o = run(&["run", s(&frames), "--out", s(&out)]);
        assert_one_line_error(&o, &[&format!("f3.{ext}"), "truncated"]);
        assert_outputs_exactly(&out, &[1, 2]);
    }
}

#[test]
fn every_bundled_frame_still_decodes() {
    // The strict JPEG checks accept the sample as it is (200 frames: 197
    // measured and 3 warm-up frames, each decoded once).
    let o = run(&[
        "bench",
        s(&sample()),
        "--size",
        "16x12",
        "--frames",
        "197",
        "--warmup",
        "3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", texts(&o).1);
}

// ---- 2. Closed and full stdout ---------------------------------------------

/// A small frame folder and an eval dataset with results, for the stdout
/// cases.
fn stdout_inputs(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    for n in 1..=2 {
        write_frame(&frames.join(format!("f{n}.png")), 16, 12, (n * 50) as u8);
    }
    let fx = crate_dir().join("tests/fixtures/eval");
    (frames, fx.join("highway"), fx.join("highway_results"))
}

fn stdout_commands(dir: &Path) -> Vec<Vec<String>> {
    let (frames, ds, res) = stdout_inputs(dir);
    let out = dir.join("out");
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        v(&["devices"]),
        v(&["devices", "--json"]),
        v(&["run", s(&frames), "--out", s(&out)]),
        v(&["eval", s(&ds), s(&res)]),
        v(&["eval", s(&ds), s(&res), "--json"]),
        v(&["bench", "--size", "16x12", "--frames", "2", "--warmup", "0"]),
        v(&["params"]),
    ]
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    let dir = scratch("h30_05");
    for args in stdout_commands(&dir) {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = riskseg()
            .args(&args)
            .stdout(writer)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err, "", "{args:?}: quiet");
        // 128 + SIGPIPE, as a shell reports a program that SIGPIPE ended.
        assert_eq!(o.status.code(), Some(141), "{args:?}");
    }
}

#[test]
fn a_full_stdout_is_a_one_line_error() {
    let dir = scratch("h30_06");
    for args in stdout_commands(&dir) {
        let full = fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = riskseg()
            .args(&args)
            .stdout(full)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert_one_line_error(&o, &["riskseg: error: stdout: ", "No space left"]);
    }
}

// ---- 3. Huge bench sizes ---------------------------------------------------

#[test]
fn huge_bench_sizes_are_refused_before_allocating() {
    let o = run(&["bench", "--size", "100000x100000", "--frames", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", texts(&o).1);
    assert_one_line_error(&o, &["100000x100000", "too large"]);
    // Under a 1 GB data limit: a 20000x20000 frame set would need 1.2 GB.
    let o = Command::new("sh")
        .arg("-c")
        .arg("ulimit -d 1000000 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_riskseg"))
        .args(["bench", "--size", "20000x20000", "--frames", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", texts(&o).1);
    assert_one_line_error(&o, &["20000x20000", "too large for this device"]);
    // A good size after a bad one: nothing is measured.
    let o = run(&[
        "bench",
        "--size",
        "16x12",
        "--size",
        "100000x100000",
        "--frames",
        "1",
    ]);
    assert_one_line_error(&o, &["100000x100000"]);
    assert_eq!(texts(&o).0, "");
}

// ---- 4. Output folder inside the input -------------------------------------

#[test]
fn an_output_folder_in_the_input_is_refused() {
    let dir = scratch("h30_07");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    for n in 1..=3 {
        write_frame(
            &frames.join(format!("prob{n:06}.png")),
            16,
            12,
            (n * 60) as u8,
        );
    }
    let before: Vec<Vec<u8>> = (1..=3)
        .map(|n| fs::read(frames.join(format!("prob{n:06}.png"))).unwrap())
        .collect();
    let dotted = frames.join(".");
    let parent_way = frames.join("..").join("frames");
    let inside = frames.join("sub");
    for out in [&frames, &dotted, &parent_way, &inside] {
        let o = run(&["run", s(&frames), "--out", s(out)]);
        assert_one_line_error(&o, &[s(out), "input folder"]);
    }
    // Through a link to the folder.
    let link = dir.join("link");
    std::os::unix::fs::symlink(&frames, &link).unwrap();
    let o = run(&["run", s(&frames), "--out", s(&link)]);
    assert_one_line_error(&o, &[s(&link), "input folder"]);
    assert!(!inside.exists());
    // A CDnet dataset: not into INPUT/input.
    let ds = dir.join("ds");
    copy_sample_frames(&ds.join("input"), 401, 402);
    let o = run(&["run", s(&ds), "--out", s(&ds.join("input"))]);
    assert_one_line_error(&o, &["input folder"]);
    // Cameras: one camera's output folder is another's input.
    let a = dir.join("cams/a");
    let b = dir.join("cams/b");
    copy_sample_frames(&a, 401, 402);
    copy_sample_frames(&b, 401, 402);
    let o = run(&[
        "run",
        "--camera",
        s(&a),
        "--camera",
        s(&b),
        "--out",
        s(&dir.join("cams")),
    ]);
    assert_one_line_error(&o, &["cams/a", "input folder"]);
    for (n, want) in (1..=3).zip(&before) {
        assert_eq!(
            &fs::read(frames.join(format!("prob{n:06}.png"))).unwrap(),
            want
        );
    }
    assert_eq!(names(&a), ["in000401.jpg", "in000402.jpg"]);
}

// ---- 5. Output paths checked before the first frame ------------------------

#[test]
fn model_and_output_paths_are_checked_before_the_first_frame() {
    let dir = scratch("h30_08");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 403);
    let out = dir.join("out");
    let model = dir.join("no-such-folder/m.rsm");
    let t = Instant::now();
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--save-model",
        s(&model),
    ]);
    assert_one_line_error(&o, &["--save-model", "no-such-folder", "does not exist"]);
    assert!(!out.exists(), "nothing written");
    assert!(t.elapsed() < Duration::from_secs(60));
    // A folder where the file should go.
    fs::create_dir_all(dir.join("adir")).unwrap();
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--save-model",
        s(&dir.join("adir")),
    ]);
    assert_one_line_error(&o, &["--save-model", "adir", "folder"]);
    // Its folder is a file.
    fs::write(dir.join("afile"), "x").unwrap();
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--save-model",
        s(&dir.join("afile/m.rsm")),
    ]);
    assert_one_line_error(&o, &["--save-model", "afile"]);
    assert!(!out.exists(), "nothing written");
    // With cameras.
    let o = run(&[
        "run",
        "--camera",
        &format!("c={}", s(&frames)),
        "--out",
        s(&out),
        "--save-model",
        &format!("c={}", s(&model)),
    ]);
    assert_one_line_error(&o, &["camera c", "--save-model", "does not exist"]);
    assert!(!out.exists(), "nothing written");
}

// ---- 6. Named pipes --------------------------------------------------------

#[test]
fn a_named_pipe_among_the_frames_is_refused() {
    let dir = scratch("h30_09");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 403);
    let fifo = frames.join("in000404.jpg");
    let st = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(st.success());
    let out = dir.join("out");
    let mut cmd = riskseg();
    cmd.args(["run", s(&frames), "--out", s(&out)]);
    let o = output_within(cmd, Duration::from_secs(120));
    assert_one_line_error(&o, &["in000404.jpg", "not a regular file"]);
    assert!(!out.exists(), "refused before anything is written");
    // bench reads frames too.
    let mut cmd = riskseg();
    cmd.args(["bench", s(&frames), "--size", "16x12", "--frames", "5"]);
    let o = output_within(cmd, Duration::from_secs(120));
    assert_one_line_error(&o, &["in000404.jpg", "not a regular file"]);
}

// ---- 7. eval's arguments ---------------------------------------------------

fn eval_fixture(dir: &Path) -> (PathBuf, PathBuf) {
    let fx = crate_dir().join("tests/fixtures/eval");
    let ds = dir.join("highway");
    fs::create_dir_all(ds.join("input")).unwrap();
    fs::create_dir_all(ds.join("groundtruth")).unwrap();
    for entry in fs::read_dir(fx.join("highway/groundtruth")).unwrap() {
        let p = entry.unwrap().path();
        fs::copy(&p, ds.join("groundtruth").join(p.file_name().unwrap())).unwrap();
    }
    fs::copy(
        fx.join("highway/input/in001657.jpg"),
        ds.join("input/in001657.jpg"),
    )
    .unwrap();
    fs::copy(fx.join("highway/ROI.bmp"), ds.join("ROI.bmp")).unwrap();
    fs::write(ds.join("temporalROI.txt"), "1657 1668\n").unwrap();
    let res = dir.join("results");
    fs::create_dir_all(&res).unwrap();
    for entry in fs::read_dir(fx.join("highway_results")).unwrap() {
        let p = entry.unwrap().path();
        fs::copy(&p, res.join(p.file_name().unwrap())).unwrap();
    }
    (ds, res)
}

#[test]
fn eval_refuses_bad_thresholds_and_prefixes() {
    let dir = scratch("h30_10");
    let (ds, res) = eval_fixture(&dir);
    for (t, shown) in [
        ("-1", "-1"),
        ("0", "0"),
        ("1.5", "1.5"),
        ("nan", "NaN"),
        ("inf", "inf"),
    ] {
        let o = run(&["eval", s(&ds), s(&res), &format!("--threshold={t}")]);
        assert_one_line_error(&o, &[&format!("--threshold {shown}:"), "(0, 1]"]);
    }
    ok(&["eval", s(&ds), s(&res), "--threshold", "1"]);
    ok(&["eval", s(&ds), s(&res), "--threshold", "0.01"]);
    for p in ["zzz", "", "pro"] {
        let o = run(&["eval", s(&ds), s(&res), &format!("--prefix={p}")]);
        assert_one_line_error(&o, &["--prefix", "prob or bin"]);
    }
    // prob asked for, only bin maps there.
    for entry in fs::read_dir(&res).unwrap() {
        let p = entry.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().starts_with("prob") {
            fs::remove_file(p).unwrap();
        }
    }
    let o = run(&["eval", s(&ds), s(&res), "--prefix", "prob"]);
    assert_one_line_error(&o, &[s(&res), "no prob", "--prefix bin"]);
    // The default takes the bin maps.
    ok(&["eval", s(&ds), s(&res)]);
}

#[test]
fn eval_without_temporal_roi_warns_and_reversed_is_refused() {
    let dir = scratch("h30_11");
    let (ds, res) = eval_fixture(&dir);
    fs::write(ds.join("temporalROI.txt"), "1668 1657\n").unwrap();
    let o = run(&["eval", s(&ds), s(&res)]);
    assert_one_line_error(&o, &["temporalROI.txt", "1668", "1657", "first"]);
    fs::remove_file(ds.join("temporalROI.txt")).unwrap();
    let o = run(&["eval", s(&ds), s(&res), "--json"]);
    let (_, err) = texts(&o);
    // Scored over frames 1..=1 (one input frame): no result for it.
    assert!(
        err.contains("temporalROI.txt") && err.contains("frames 1-1"),
        "{err}"
    );
    assert!(err.starts_with("riskseg: warning: "), "{err}");
}

// ---- 8. Messages in the user's terms ---------------------------------------

#[test]
fn messages_name_the_source_in_the_users_terms() {
    let dir = scratch("h30_12");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    for n in 1..=2 {
        write_frame(&frames.join(format!("f{n}.png")), 16, 12, (n * 50) as u8);
    }
    let out = dir.join("out");
    // A range error from --set names --set.
    let o = run(&["run", s(&frames), "--out", s(&out), "--set", "k=99"]);
    assert_one_line_error(&o, &["riskseg: error: --set k=99: ", "1..=16"]);
    let (_, err) = texts(&o);
    assert!(!err.contains("valid names"), "{err}");
    // ... and from a config file names the file.
    let cfg = dir.join("p.toml");
    fs::write(&cfg, "sigma = 300\n").unwrap();
    let o = run(&["run", s(&frames), "--out", s(&out), "--config", s(&cfg)]);
    assert_one_line_error(&o, &["p.toml", "sigma"]);
    // A --device index out of range.
    let o = run(&["run", s(&frames), "--out", s(&out), "--device", "7"]);
    assert_one_line_error(&o, &["--device 7", "no device 7", "riskseg devices"]);
    let (_, err) = texts(&o);
    assert!(!err.contains("Index("), "{err}");
    let o = run(&["run", s(&frames), "--out", s(&out), "--device", "nosuchgpu"]);
    assert_one_line_error(&o, &["--device nosuchgpu", "riskseg devices"]);
    // A PNG with a damaged checksum.
    let png = fs::read(frames.join("f2.png")).unwrap();
    let idat = png.windows(4).position(|w| w == b"IDAT").unwrap();
    let n = u32::from_be_bytes(png[idat - 4..idat].try_into().unwrap()) as usize;
    let mut bad = png.clone();
    bad[idat + 4 + n] ^= 0xFF;
    fs::write(frames.join("f2.png"), &bad).unwrap();
    let o = run(&["run", s(&frames), "--out", s(&out)]);
    assert_one_line_error(&o, &["f2.png", "corrupt or truncated"]);
    let (_, err) = texts(&o);
    assert!(!err.contains("ChunkType"), "{err}");
    fs::write(frames.join("f2.png"), &png).unwrap();
    // A model file with one damaged byte.
    let model = dir.join("m.rsm");
    ok(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--save-model",
        s(&model),
    ]);
    let mut m = fs::read(&model).unwrap();
    let at = m.len() - 20;
    m[at] ^= 1;
    fs::write(&model, &m).unwrap();
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--load-model",
        s(&model),
    ]);
    assert_one_line_error(&o, &["--load-model", "m.rsm", "checksum"]);
    let (_, err) = texts(&o);
    assert!(!err.contains("file file"), "{err}");
}

#[test]
fn frames_too_large_for_the_device_say_so() {
    let dir = scratch("h30_13");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    // A valid 16000x12000 gray PNG (192 MB of pixels).
    let f = frames.join("big.png");
    {
        let file = fs::File::create(&f).unwrap();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            std::io::BufWriter::new(file),
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::NoFilter,
        );
        let px = vec![90u8; 16000 * 12000];
        image::ImageEncoder::write_image(enc, &px, 16000, 12000, image::ExtendedColorType::L8)
            .unwrap();
    }
    let out = dir.join("out");
    let o = run(&["run", s(&frames), "--out", s(&out)]);
    assert_one_line_error(&o, &["big.png", "16000x12000", "too large for this device"]);
    let (_, err) = texts(&o);
    assert!(!err.contains("Memory limit"), "{err}");
    assert!(!err.contains("maxStorageBufferRange"), "{err}");
}

// ---- 10. Leftovers and other runs' outputs ---------------------------------

#[test]
fn a_killed_runs_temporary_files_are_removed() {
    let dir = scratch("h30_14");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 402);
    let out = dir.join("out");
    fs::create_dir_all(&out).unwrap();
    // As a run with process id 999999999 (none) left them.
    for name in [
        ".prob000401.png.999999999.tmp",
        ".summary.json.999999999.tmp",
        ".overlay000007.png.999999999.tmp",
    ] {
        fs::write(out.join(name), b"partial").unwrap();
    }
    // Not ours: kept.
    fs::write(out.join(".notes.tmp"), b"mine").unwrap();
    ok(&["run", s(&frames), "--out", s(&out)]);
    let hidden: Vec<String> = names(&out)
        .into_iter()
        .filter(|n| n.starts_with('.'))
        .collect();
    assert_eq!(hidden, [".notes.tmp"]);
}

#[test]
fn a_rerun_over_another_runs_outputs_warns_and_clean_empties() {
    let dir = scratch("h30_15");
    let a = dir.join("a");
    copy_sample_frames(&a, 401, 404);
    let b = dir.join("b");
    copy_sample_frames(&b, 410, 411);
    let out = dir.join("out");
    ok(&["run", s(&a), "--out", s(&out), "--overlay"]);
    let o = run(&["run", s(&b), "--out", s(&out), "--prob-format", "u16"]);
    let (_, err) = texts(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.starts_with("riskseg: warning: "), "{err}");
    assert!(
        err.contains("another run") && err.contains("--clean"),
        "{err}"
    );
    assert!(out.join("prob000401.png").exists(), "warned, not removed");
    // --clean removes the run's own kinds of files, and only those.
    fs::write(out.join("notes.txt"), "keep").unwrap();
    let o = run(&["run", s(&b), "--out", s(&out), "--clean"]);
    let (_, err) = texts(&o);
    assert!(o.status.success(), "{err}");
    assert_eq!(err, "");
    let mut want = vec![
        "bin000410.png",
        "bin000411.png",
        "notes.txt",
        "prob000410.png",
        "prob000411.png",
        "summary.json",
    ];
    want.sort();
    assert_eq!(names(&out), want);
}

#[test]
fn eval_never_mixes_two_runs_silently() {
    let dir = scratch("h30_16");
    let (ds, res) = eval_fixture(&dir);
    // One 16-bit prob map among 8-bit ones, outside the temporal ROI's
    // scored frames would be missed: put it inside.
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(
        320,
        240,
        image::Luma([1000u16]),
    );
    img.save(res.join("prob001660.png")).unwrap();
    let o = run(&["eval", s(&ds), s(&res)]);
    assert_one_line_error(&o, &[s(&res), "8-bit", "16-bit", "prob001660.png"]);
    // Restore it; add maps of frames the dataset does not have.
    fs::copy(
        crate_dir().join("tests/fixtures/eval/highway_results/prob001660.png"),
        res.join("prob001660.png"),
    )
    .unwrap();
    for n in [5u32, 6] {
        fs::copy(
            res.join("prob001657.png"),
            res.join(format!("prob{n:06}.png")),
        )
        .unwrap();
    }
    let o = run(&["eval", s(&ds), s(&res)]);
    let (_, err) = texts(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.starts_with("riskseg: warning: ")
            && err.contains("2 maps")
            && err.contains("prob000005.png")
            && err.contains("no ground truth"),
        "{err}"
    );
}

#[test]
fn a_model_frame_counter_out_of_range_is_refused() {
    let dir = scratch("h30_17");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    for n in 1..=3 {
        write_frame(&frames.join(format!("f{n}.png")), 16, 12, (n * 50) as u8);
    }
    let model = dir.join("m.rsm");
    ok(&[
        "run",
        s(&frames),
        "--out",
        s(&dir.join("out1")),
        "--save-model",
        s(&model),
    ]);
    let mut file = riskseg::model_file::read_model_file(&model).unwrap();
    file.frame_index = u64::MAX;
    riskseg::model_file::write_model_file(&model, &file).unwrap();
    let out = dir.join("out2");
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out),
        "--load-model",
        s(&model),
    ]);
    assert_one_line_error(
        &o,
        &[
            "--load-model",
            "m.rsm",
            "frame counter",
            "18446744073709551615",
        ],
    );
    assert!(!out.exists());
}

// ---- 11. Small things ------------------------------------------------------

#[test]
fn integer_parameters_take_integral_numbers_alike_in_toml_and_set() {
    let dir = scratch("h30_18");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    write_frame(&frames.join("f1.png"), 16, 12, 50);
    let cfg = dir.join("p.toml");
    fs::write(&cfg, "k = 5.0\n").unwrap();
    let out1 = dir.join("o1");
    ok(&["run", s(&frames), "--out", s(&out1), "--config", s(&cfg)]);
    let out2 = dir.join("o2");
    ok(&["run", s(&frames), "--out", s(&out2), "--set", "k=5.0"]);
    let k = |out: &Path| {
        let v: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        v["params"]["k"].clone()
    };
    assert_eq!(k(&out1), 5);
    assert_eq!(k(&out2), 5);
    // Not integral: refused in both.
    fs::write(&cfg, "k = 5.5\n").unwrap();
    let o = run(&["run", s(&frames), "--out", s(&out1), "--config", s(&cfg)]);
    assert_one_line_error(&o, &["p.toml", "k", "integer"]);
    let o = run(&["run", s(&frames), "--out", s(&out1), "--set", "k=5.5"]);
    assert_one_line_error(&o, &["--set k=5.5", "integer"]);
    // Too large for its type: says so, with the largest value.
    let o = run(&[
        "run",
        s(&frames),
        "--out",
        s(&out1),
        "--set",
        "bootstrap_frames=4294967296",
    ]);
    assert_one_line_error(
        &o,
        &[
            "--set bootstrap_frames=4294967296",
            "too large",
            "4294967295",
        ],
    );
    let o = run(&["run", s(&frames), "--out", s(&out1), "--set", "k_max=-1"]);
    assert_one_line_error(&o, &["--set k_max=-1", "negative"]);
}

#[test]
fn an_empty_device_is_refused() {
    let dir = scratch("h30_19");
    let o = run(&["run", "--out", s(&dir.join("o")), "--device", ""]);
    assert_one_line_error(&o, &["--device", "empty"]);
    let o = run(&["bench", "--size", "8x8", "--device", " "]);
    assert_one_line_error(&o, &["--device", "empty"]);
}

#[test]
fn plots_must_be_named_png() {
    let dir = scratch("h30_20");
    let (ds, res) = eval_fixture(&dir);
    let o = run(&["eval", s(&ds), s(&res), "--plot", s(&dir.join("rel.jpg"))]);
    assert_one_line_error(&o, &["rel.jpg", ".png"]);
    assert!(!dir.join("rel.jpg").exists());
    let o = run(&[
        "bench",
        "--size",
        "8x8",
        "--frames",
        "1",
        "--plot",
        s(&dir.join("bars.bmp")),
    ]);
    assert_one_line_error(&o, &["bars.bmp", ".png"]);
    ok(&["eval", s(&ds), s(&res), "--plot", s(&dir.join("rel.PNG"))]);
    assert!(decode(&dir.join("rel.PNG")).width() > 0);
}

#[test]
fn counts_of_one_are_singular() {
    let dir = scratch("h30_21");
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    write_frame(&frames.join("f1.png"), 16, 12, 50);
    let model = dir.join("m.rsm");
    let out = ok(&[
        "run",
        s(&frames),
        "--out",
        s(&dir.join("o")),
        "--save-model",
        s(&model),
    ]);
    assert!(out.contains("1 frame of 16x12"), "{out}");
    assert!(out.contains("(1 save,"), "{out}");
    assert!(
        !out.contains("1 frames") && !out.contains("1 saves"),
        "{out}"
    );
}

#[test]
fn parameters_are_listed_with_defaults_and_ranges() {
    let out = ok(&["params"]);
    let defaults = riskseg::Params::default();
    for (name, value) in defaults.entries() {
        let line = out
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("no line for {name}: {out}"));
        assert!(line.contains(&value), "{name}: default {value} in {line}");
    }
    assert!(out.contains("1..=16"), "{out}");
    let help = ok(&["run", "--help"]);
    assert!(help.contains("riskseg params"), "{help}");
    let o = run(&["params", "--toml"]);
    assert!(o.status.success());
    // The TOML form is a config file of the defaults.
    let dir = scratch("h30_22");
    let cfg = dir.join("defaults.toml");
    fs::File::create(&cfg)
        .unwrap()
        .write_all(&o.stdout)
        .unwrap();
    let frames = dir.join("frames");
    fs::create_dir_all(&frames).unwrap();
    write_frame(&frames.join("f1.png"), 16, 12, 50);
    ok(&[
        "run",
        s(&frames),
        "--out",
        s(&dir.join("o")),
        "--config",
        s(&cfg),
    ]);
}

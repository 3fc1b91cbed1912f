//! End-to-end tests of `riskseg bench` at tiny sizes and few frames.

mod cli_support;

use cli_support::*;

const STAGES: [&str; 7] = [
    "upload", "edges", "classify", "anneal", "learn", "readback", "total",
];

fn bench_json(args: &[&str]) -> Vec<serde_json::Value> {
    let mut all = vec!["bench", "--json", "--warmup", "1"];
    all.extend_from_slice(args);
    let o = run(&all);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    v.as_array().expect("one JSON array").clone()
}

fn check_object(r: &serde_json::Value, size: &str, frames: u64, streams: u64) {
    assert_eq!(r["size"], size);
    assert_eq!(r["frames"], frames);
    assert_eq!(r["streams"], streams);
    let fps = r["fps"].as_f64().unwrap();
    assert!(fps > 0.0 && fps.is_finite(), "{fps}");
    // k = 10 prototypes (RGBA8) and weights (f32): 80 B, plus the frame,
    // p(b|v), two states, aux, the bit maps, the replacement list and the
    // slot counts.
    let bpp = r["bytes_per_pixel"].as_f64().unwrap();
    assert!((90.0..110.0).contains(&bpp), "{bpp}");
    let gpu = &r["gpu_ms"];
    if !gpu.is_null() {
        for s in STAGES {
            let v = gpu[s].as_f64().unwrap_or(-1.0);
            assert!(v >= 0.0 && v.is_finite(), "{s}: {v}");
        }
        let parts: f64 = STAGES[..6].iter().map(|s| gpu[*s].as_f64().unwrap()).sum();
        // Medians of the parts need not add up to the median total exactly.
        assert!(parts <= 2.0 * gpu["total"].as_f64().unwrap() + 0.5, "{gpu}");
    }
}

#[test]
fn synthetic_sizes_json_and_plot() {
    let dir = scratch("bench_synthetic");
    let plot = dir.join("fig5.png");
    let rs = bench_json(&[
        "--size",
        "48x32",
        "--size",
        "40X24",
        "--frames",
        "3",
        "--frames",
        "2",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert_eq!(rs.len(), 2);
    check_object(&rs[0], "48x32", 3, 1);
    check_object(&rs[1], "40x24", 2, 1);
    assert_eq!(rs[0]["input"], "synthetic");
    assert_eq!(rs[0]["k"], 10);
    // Whether the annealing used subgroup operations, and nothing of the
    // removed CPU-device knobs.
    assert!(rs[0]["uses_subgroups"].is_boolean(), "{}", rs[0]);
    for gone in [
        "anneal_kernel",
        "pinned_workers",
        "spinners",
        "guest_halt_poll_ns",
    ] {
        assert!(rs[0].get(gone).is_none(), "{gone} in {}", rs[0]);
    }
    // No copy timed without --device-bandwidth.
    assert!(rs[0]["device_copy_gbps"].is_null());
    let img = decode(&plot).into_rgb8();
    assert_eq!(img.dimensions(), (1000, 560));
    // The annealing colour of the chart is there.
    assert!(img.pixels().any(|p| p.0 == [245, 121, 0]));
    assert_no_temp_files(&dir);
}

#[test]
fn frames_of_a_folder_resized_and_several_streams() {
    let dir = scratch("bench_folder");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 403);
    let rs = bench_json(&[
        frames.to_str().unwrap(),
        "--size",
        "64x48",
        "--frames",
        "4",
        "--streams",
        "1,2",
        "--device-bandwidth",
    ]);
    assert_eq!(rs.len(), 2);
    check_object(&rs[0], "64x48", 4, 1);
    check_object(&rs[1], "64x48", 4, 2);
    assert!(rs[0]["input"].as_str().unwrap().ends_with("frames"));
    // One copy measurement, in every object.
    let gbps = rs[0]["device_copy_gbps"].as_f64().unwrap();
    assert!(gbps > 0.0 && gbps.is_finite(), "{gbps}");
    assert_eq!(rs[1]["device_copy_gbps"], rs[0]["device_copy_gbps"]);
}

#[test]
fn text_table() {
    let o = run(&[
        "bench",
        "--size",
        "24x16",
        "--frames",
        "2",
        "--warmup",
        "0",
        "--device-bandwidth",
    ]);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("fps"), "{stdout}");
    assert!(stdout.contains("subgroups), k=10"), "{stdout}");
    assert!(stdout.contains("device copy bandwidth: "), "{stdout}");
    assert!(stdout.contains("anneal"), "{stdout}");
    assert!(stdout.lines().any(|l| l.starts_with("24x16 ")), "{stdout}");
}

#[test]
fn bad_arguments_are_errors() {
    let o = run(&["bench", "--size", "0x5"]);
    assert!(!o.status.success());
    assert!(texts(&o).1.contains("at least 1"), "{}", texts(&o).1);
    let o = run(&["bench", "--size", "640"]);
    assert!(!o.status.success());
    let o = run(&["bench", "--size", "8x8", "--frames", "0"]);
    assert_one_line_error(&o, &["--frames"]);
    let o = run(&["bench", "--size", "8x8", "--frames", "1", "--frames", "2"]);
    assert_one_line_error(&o, &["--frames", "once per --size"]);
    let o = run(&["bench", "--size", "8x8", "--streams", "0"]);
    assert_one_line_error(&o, &["--streams"]);
    let o = run(&["bench", "/nonexistent/frames", "--size", "8x8"]);
    assert_one_line_error(&o, &["/nonexistent/frames"]);
    let o = run(&["bench", "--size", "8x8", "--set", "k=0"]);
    assert_one_line_error(&o, &["k"]);
}

#[test]
fn removed_engine_flags_are_rejected() {
    for flag in [
        &["--no-int64"][..],
        &["--anneal", "tiles"],
        &["--copy-frames"],
        &["--no-pin-workers"],
        &["--spin"],
    ] {
        for cmd in [&["bench", "--size", "8x8"][..], &["run", "--out", "unused"]] {
            let o = run(&[cmd, flag].concat());
            let (_, err) = texts(&o);
            assert_eq!(o.status.code(), Some(2), "{cmd:?} {flag:?}: {err}");
            assert!(err.contains("unexpected argument"), "{flag:?}: {err}");
        }
    }
}

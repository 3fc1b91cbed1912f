//! End-to-end tests of `riskseg run` and `riskseg devices` on committed
//! frames (excerpts of the bundled sample).

mod cli_support;

use std::fs;
use std::path::Path;

use cli_support::*;
use image::DynamicImage;

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn expected_names(numbers: impl Iterator<Item = u32> + Clone, kinds: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = kinds
        .iter()
        .flat_map(|k| numbers.clone().map(move |n| format!("{k}{n:06}.png")))
        .collect();
    v.push("summary.json".into());
    v.sort();
    v
}

#[test]
fn run_on_a_folder_of_frames_writes_every_output() {
    let dir = scratch("run_folder");
    let frames = dir.join("frames");
    copy_sample_frames(&frames, 401, 424);
    let out = dir.join("out");
    let o = run(&[
        "run",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    // Not a terminal: no progress bar, nothing on stderr.
    assert_eq!(stderr, "");
    assert!(stdout.contains("24 frames of 320x240"), "{stdout}");

    assert_eq!(names(&out), expected_names(401..=424, &["prob", "bin"]));
    for n in 401..=424 {
        let prob = decode(&out.join(format!("prob{n:06}.png")));
        let bin = decode(&out.join(format!("bin{n:06}.png")));
        let (DynamicImage::ImageLuma8(prob), DynamicImage::ImageLuma8(bin)) = (prob, bin) else {
            panic!("frame {n}: prob and bin must be 8-bit gray");
        };
        assert_eq!(prob.dimensions(), (320, 240));
        assert_eq!(bin.dimensions(), (320, 240));
        for (p, b) in prob.as_raw().iter().zip(bin.as_raw()) {
            assert!(*b == 0 || *b == 255, "bin value {b}");
            // 255 in bin exactly where p >= 0.5, i.e. where round(255 p) >= 128.
            assert_eq!(*b == 255, *p >= 128, "prob {p} bin {b}");
        }
    }

    let s = summary(&out);
    assert_eq!(s["frames"], 24);
    assert_eq!(s["first_frame"], 401);
    assert_eq!(s["last_frame"], 424);
    assert_eq!(s["frame_size"]["width"], 320);
    assert_eq!(s["frame_size"]["height"], 240);
    assert!(s["device"]["name"].as_str().is_some_and(|n| !n.is_empty()));
    let params = s["params"].as_object().unwrap();
    for (name, text) in riskseg::Params::default().entries() {
        let v = &params[name];
        let got = v
            .as_str()
            .map(str::to_string)
            .unwrap_or_else(|| v.to_string());
        assert_eq!(got.parse::<f64>().ok(), text.parse::<f64>().ok(), "{name}");
        if text.parse::<f64>().is_err() {
            assert_eq!(got, text, "{name}");
        }
    }
    assert_eq!(params.len(), riskseg::PARAM_NAMES.len());
    if !s["gpu_ms"].is_null() {
        for stage in [
            "upload", "edges", "classify", "anneal", "learn", "readback", "total",
        ] {
            for stat in ["mean", "p50", "p90", "p99"] {
                let v = s["gpu_ms"][stage][stat].as_f64().unwrap();
                assert!(v.is_finite() && v >= 0.0, "{stage}.{stat} = {v}");
            }
            let st = &s["gpu_ms"][stage];
            assert!(
                st["p50"].as_f64() <= st["p90"].as_f64()
                    && st["p90"].as_f64() <= st["p99"].as_f64()
            );
        }
    }
    assert!(s["end_to_end"]["fps"].as_f64().unwrap() > 0.0);
    let dev = s["model_memory"]["device_bytes"].as_f64().unwrap();
    let bpp = s["model_memory"]["bytes_per_pixel"].as_f64().unwrap();
    assert!(dev > 0.0);
    assert!((dev / (320.0 * 240.0) - bpp).abs() < 1e-9);
    assert_eq!(s["outputs"]["prob_format"], "u8");
    assert_no_temp_files(&out);
}

#[test]
fn run_on_a_cdnet_dataset_with_u16_overlay_config_and_set() {
    let dir = scratch("run_cdnet");
    let ds = dir.join("ds");
    copy_sample_frames(&ds.join("input"), 401, 406);
    let config = dir.join("params.toml");
    fs::write(
        &config,
        "# riskseg parameters\nsigma = 10\nbeta = 0.05\nlearning = \"conditional\"\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = run(&[
        "run",
        ds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--prob-format",
        "u16",
        "--overlay",
        "--config",
        config.to_str().unwrap(),
        "--set",
        "sigma=11",
        "--set",
        "k=4",
        "--quiet",
    ]);
    let (_, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    assert_eq!(
        names(&out),
        expected_names(401..=406, &["prob", "bin", "overlay"])
    );
    for n in 401..=406 {
        let DynamicImage::ImageLuma16(prob) = decode(&out.join(format!("prob{n:06}.png"))) else {
            panic!("prob must be 16-bit gray");
        };
        let DynamicImage::ImageLuma8(bin) = decode(&out.join(format!("bin{n:06}.png"))) else {
            panic!("bin must be 8-bit gray");
        };
        let DynamicImage::ImageRgb8(overlay) = decode(&out.join(format!("overlay{n:06}.png")))
        else {
            panic!("overlay must be RGB8");
        };
        assert_eq!(prob.dimensions(), (320, 240));
        assert_eq!(overlay.dimensions(), (320, 240));
        for (p, b) in prob.as_raw().iter().zip(bin.as_raw()) {
            assert_eq!(*b == 255, *p >= 32768, "prob {p} bin {b}");
        }
    }
    let s = summary(&out);
    assert_eq!(s["frames"], 6);
    assert_eq!(s["params"]["k"], 4);
    assert_eq!(s["params"]["sigma"], 11.0); // --set after --config
    assert_eq!(s["params"]["beta"], 0.05); // from the config
    assert_eq!(s["outputs"]["prob_format"], "u16");
    assert_eq!(s["outputs"]["overlay"], true);
    assert!(s["dataset"].as_str().is_some_and(|d| d.ends_with("ds")));
    assert_no_temp_files(&out);
}

#[test]
fn frames_are_numbered_by_their_digits_else_by_position() {
    let dir = scratch("run_numbering");
    let digits = dir.join("digits");
    fs::create_dir_all(&digits).unwrap();
    for (name, v) in [("f10.png", 10), ("f9.bmp", 9), ("f100.jpg", 100)] {
        write_frame(&digits.join(name), 16, 12, v);
    }
    fs::write(digits.join("notes.txt"), "not a frame").unwrap();
    let out = dir.join("out_digits");
    let o = run(&[
        "run",
        digits.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", texts(&o).1);
    assert_eq!(
        names(&out),
        expected_names([9, 10, 100].into_iter(), &["prob", "bin"])
    );

    let plain = dir.join("plain");
    fs::create_dir_all(&plain).unwrap();
    for (name, v) in [("b.png", 1), ("a.png", 2), ("c.png", 3)] {
        write_frame(&plain.join(name), 16, 12, v);
    }
    let out = dir.join("out_plain");
    let o = run(&[
        "run",
        plain.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", texts(&o).1);
    assert_eq!(names(&out), expected_names(1..=3, &["prob", "bin"]));
    let DynamicImage::ImageLuma8(p) = decode(&out.join("prob000001.png")) else {
        panic!()
    };
    assert_eq!(p.dimensions(), (16, 12));
}

#[test]
fn sample_run_without_input_prints_its_f_measure() {
    let dir = scratch("run_sample");
    let out = dir.join("sample");
    let o = run(&["run", "--out", out.to_str().unwrap(), "-q"]);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("200 frames of 320x240"), "{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.contains("F-measure"))
        .expect("F-measure line");
    let s = summary(&out);
    let f = s["sample_score"]["metrics"]["f_measure"].as_f64().unwrap();
    assert!(line.contains(&format!("F-measure {f:.4}")), "{line}");
    // Quality regression floor on the committed excerpt: the defaults
    // score about 0.81 here (docs/quality.md has the full sequences).
    assert!(f > 0.78 && f <= 1.0, "sample F-measure {f}");
    // The same number as `riskseg eval` on the outputs.
    let e = run(&[
        "eval",
        sample().to_str().unwrap(),
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(e.status.success(), "{}", texts(&e).1);
    let v: serde_json::Value = serde_json::from_slice(&e.stdout).unwrap();
    assert_eq!(v["f_measure"].as_f64().unwrap(), f);
    assert_eq!(names(&out).len(), 401);
}

#[test]
fn devices_lists_the_picked_device() {
    let o = run(&["devices"]);
    let (stdout, stderr) = texts(&o);
    assert!(o.status.success(), "{stderr}");
    assert!(stdout.contains("[0] "), "{stdout}");
    assert!(stdout.contains("subgroups: size"), "{stdout}");
    assert!(stdout.contains("heap 0:"), "{stdout}");
    assert!(
        stdout.contains("<- `riskseg run` uses this one"),
        "{stdout}"
    );
    let o = run(&["devices", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["devices"].as_array().is_some_and(|d| !d.is_empty()));
    assert!(v["picked"].is_u64());
}

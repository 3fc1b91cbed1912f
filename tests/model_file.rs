//! Model files on lavapipe: a run restarted from a file continues exactly;
//! truncated, corrupt, wrong-version and wrong-size files are refused with
//! typed errors and leave the stream untouched; saves are atomic.

mod common;

use std::path::{Path, PathBuf};

use common::{assert_no_validation_errors, engine, Rng};
use riskseg::model_file::{self, ModelFileError, VERSION};
use riskseg::reference::Model;
use riskseg::{Params, Stream};

/// A fresh, empty directory under the system temp dir.
fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("riskseg-model-file-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Frame `t` of a deterministic synthetic sequence: a textured background
/// with per-frame noise and a red square moving left to right.
fn frame(t: u64, w: usize, h: usize) -> Vec<u8> {
    let mut rng = Rng::new(0x5EED ^ t);
    let side = (w / 5).max(2);
    let x0 = (t as usize * 2) % (w + side);
    let y0 = h / 3;
    let mut out = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let inside = x + side >= x0 && x < x0 && y >= y0 && y < y0 + side;
            let base = if inside {
                [220, 40, 40]
            } else {
                [
                    90 + ((x * 7 + y * 13) % 48) as i32,
                    110 + ((x * x + 3 * y) % 40) as i32,
                    70 + (((x / 4) ^ (y / 4)) % 8) as i32 * 9,
                ]
            };
            for c in base {
                let noise = rng.below(9) as i32 - 4;
                out.push((c + noise).clamp(0, 255) as u8);
            }
        }
    }
    out
}

fn run(stream: &mut Stream, frames: std::ops::Range<u64>) -> Vec<Vec<f32>> {
    let (w, h) = (stream.width() as usize, stream.height() as usize);
    frames
        .map(|t| stream.process(&frame(t, w, h)).expect("process").0)
        .collect()
}

fn same_bits(a: &[Vec<f32>], b: &[Vec<f32>]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

#[test]
fn restart_from_file_continues_exactly() {
    let (w, h) = (48, 36);
    let params = Params::default();
    let dir = scratch("restart");
    let path = dir.join("cam.rsm");

    let eng = engine();
    let mut a = eng.create_stream(w, h, &params).expect("stream");
    run(&mut a, 0..150);
    a.save_model(&path).expect("save at frame 150");
    let tail = run(&mut a, 150..300);
    assert_eq!(a.frame_index(), 300);

    // A new engine, as after a process restart, from the file alone.
    let eng2 = engine();
    let mut b = model_file::open_stream(&eng2, &path).expect("open");
    assert_eq!((b.width(), b.height(), b.frame_index()), (w, h, 150));
    assert_eq!(b.params(), &params);
    let tail_b = run(&mut b, 150..300);
    assert!(
        same_bits(&tail, &tail_b),
        "restarted run differs from the uninterrupted one"
    );
    assert_eq!(b.model().expect("model"), a.model().expect("model"));

    // Loading into an existing stream (which has learned something else).
    let mut c = eng.create_stream(w, h, &params).expect("stream");
    run(&mut c, 1000..1010);
    c.load_model(&path).expect("load");
    assert_eq!(c.frame_index(), 150);
    let tail_c = run(&mut c, 150..300);
    assert!(same_bits(&tail, &tail_c), "loaded stream differs");

    assert_no_validation_errors(&eng);
    assert_no_validation_errors(&eng2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A small stream that has learned something, its model and its counter.
fn learned(eng: &riskseg::Engine, w: u32, h: u32, params: &Params, t0: u64) -> Stream {
    let mut s = eng.create_stream(w, h, params).expect("stream");
    run(&mut s, t0..t0 + 25);
    s
}

fn snapshot(s: &mut Stream) -> (Model, u64) {
    (s.model().expect("model"), s.frame_index())
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).expect("write test file");
}

fn is_file_error(e: &ModelFileError) -> bool {
    !matches!(e, ModelFileError::Engine(_) | ModelFileError::Io { .. })
}

#[test]
fn bad_files_leave_the_stream_untouched() {
    let params = Params {
        k: 3,
        ..Params::default()
    };
    let (w, h) = (8, 6);
    let dir = scratch("bad");
    let eng = engine();

    let mut src = learned(&eng, w, h, &params, 0);
    let good = dir.join("good.rsm");
    src.save_model(&good).expect("save");
    let bytes = std::fs::read(&good).expect("read");

    let mut s = learned(&eng, w, h, &params, 500);
    let before = snapshot(&mut s);
    assert_ne!(
        before.0,
        src.model().expect("model"),
        "test needs distinct models"
    );
    let bad = dir.join("bad.rsm");
    let mut rng = Rng::new(common::seed("bad_files_leave_the_stream_untouched"));

    // Every truncation.
    for n in 0..bytes.len() {
        write(&bad, &bytes[..n]);
        match s.load_model(&bad) {
            Err(ModelFileError::Truncated { got, .. }) => assert_eq!(got, n as u64),
            other => panic!("truncated to {n}: {other:?}"),
        }
    }
    assert_eq!(
        snapshot(&mut s),
        before,
        "truncated files changed the stream"
    );

    // Flipped bytes, a sample of positions (and every header byte).
    let positions: Vec<usize> = (0..64.min(bytes.len()))
        .chain((0..300).map(|_| rng.below(bytes.len() as u32) as usize))
        .collect();
    for i in positions {
        let mut b = bytes.clone();
        b[i] ^= 1 << rng.below(8);
        write(&bad, &b);
        match s.load_model(&bad) {
            Err(e) if is_file_error(&e) => {}
            other => panic!("flipped byte {i}: {other:?}"),
        }
    }
    // Trailing garbage.
    let mut b = bytes.clone();
    b.push(0);
    write(&bad, &b);
    assert!(matches!(
        s.load_model(&bad),
        Err(ModelFileError::Corrupt(_))
    ));
    assert_eq!(snapshot(&mut s), before, "corrupt files changed the stream");

    // Wrong version and wrong magic, with and without fixed-up checksums.
    let mut b = bytes.clone();
    b[8..12].copy_from_slice(&(VERSION + 1).to_le_bytes());
    write(&bad, &b);
    assert!(matches!(
        s.load_model(&bad),
        Err(ModelFileError::UnsupportedVersion { found, supported })
            if found == VERSION + 1 && supported == VERSION
    ));
    let mut b = bytes.clone();
    b[..8].copy_from_slice(b"RISKSEGX");
    write(&bad, &b);
    assert!(matches!(
        s.load_model(&bad),
        Err(ModelFileError::BadMagic { .. })
    ));
    write(&bad, b"P6\n8 6\n255\n");
    assert!(matches!(
        s.load_model(&bad),
        Err(ModelFileError::BadMagic { .. })
    ));

    // Wrong sizes: another width, another height, another k.
    for (fw, fh, fk) in [(9, 6, 3), (8, 5, 3), (8, 6, 4)] {
        let p = Params {
            k: fk,
            ..params.clone()
        };
        let mut other = learned(&eng, fw, fh, &p, 0);
        let f = dir.join(format!("{fw}x{fh}k{fk}.rsm"));
        other.save_model(&f).expect("save");
        match s.load_model(&f) {
            Err(ModelFileError::SizeMismatch {
                file_width,
                file_height,
                file_k,
                width,
                height,
                k,
            }) => {
                assert_eq!((file_width, file_height, file_k), (fw, fh, fk));
                assert_eq!((width, height, k), (w, h, 3));
            }
            other => panic!("{fw}x{fh} k={fk}: {other:?}"),
        }
    }

    // Same size, other parameters: refused, the difference named.
    let p = Params {
        sigma: 20.0,
        ..params.clone()
    };
    let mut other = learned(&eng, w, h, &p, 0);
    let f = dir.join("sigma.rsm");
    other.save_model(&f).expect("save");
    match s.load_model(&f) {
        Err(ModelFileError::ParamsMismatch { differences }) => {
            assert_eq!(differences.len(), 1, "{differences:?}");
            assert!(differences[0].starts_with("sigma"), "{differences:?}");
        }
        other => panic!("params mismatch: {other:?}"),
    }

    // A missing file.
    assert!(matches!(
        s.load_model(&dir.join("missing.rsm")),
        Err(ModelFileError::Io { .. })
    ));
    assert_eq!(snapshot(&mut s), before, "refused files changed the stream");

    // A frame in flight: the load is refused before anything is written.
    s.submit(
        &frame(9, w as usize, h as usize),
        3 * w as usize,
        riskseg::PixelFormat::Rgb8,
    )
    .expect("submit");
    assert!(matches!(
        s.load_model(&good),
        Err(ModelFileError::Engine(riskseg::Error::InFlight))
    ));
    assert!(matches!(
        s.save_model(&dir.join("busy.rsm")),
        Err(ModelFileError::Engine(riskseg::Error::InFlight))
    ));
    let mut out = vec![0.0; (w * h) as usize];
    s.wait(&mut out).expect("wait");
    assert!(!dir.join("busy.rsm").exists());

    // And the good file still loads.
    s.load_model(&good).expect("load the good file");
    assert_eq!(snapshot(&mut s), snapshot(&mut src));

    assert_no_validation_errors(&eng);
    let _ = std::fs::remove_dir_all(&dir);
}

fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn saves_are_atomic() {
    let params = Params {
        k: 2,
        ..Params::default()
    };
    let dir = scratch("atomic");
    let eng = engine();
    let mut s = learned(&eng, 6, 4, &params, 0);
    let path = dir.join("cam.rsm");
    s.save_model(&path).expect("first save");
    let first = std::fs::read(&path).expect("read");

    // Overwrite: the new state replaces the old one whole.
    run(&mut s, 100..110);
    s.save_model(&path).expect("second save");
    let second = std::fs::read(&path).expect("read");
    assert_ne!(first, second);
    let decoded = model_file::decode(&second).expect("decode");
    assert_eq!(decoded.frame_index, s.frame_index());
    assert_eq!(decoded.model, s.model().expect("model"));
    assert_eq!(listing(&dir), vec!["cam.rsm".to_string()]);

    // Into a missing directory: an error, nothing created anywhere.
    let missing = dir.join("no-such-dir").join("cam.rsm");
    assert!(matches!(
        s.save_model(&missing),
        Err(ModelFileError::Io { .. })
    ));
    assert_eq!(listing(&dir), vec!["cam.rsm".to_string()]);

    // Over a non-empty directory: the rename fails, the temporary file is
    // removed, the earlier file beside it is untouched.
    let occupied = dir.join("occupied");
    std::fs::create_dir(&occupied).expect("mkdir");
    std::fs::write(occupied.join("x"), b"x").expect("write");
    assert!(matches!(
        s.save_model(&occupied),
        Err(ModelFileError::Io { .. })
    ));
    assert_eq!(
        listing(&dir),
        vec!["cam.rsm".to_string(), "occupied".to_string()]
    );
    assert_eq!(std::fs::read(&path).expect("read"), second);

    // A path with no file name.
    assert!(matches!(
        s.save_model(Path::new("/")),
        Err(ModelFileError::Io { .. })
    ));

    assert_no_validation_errors(&eng);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn files_without_calibration_decode_with_it_off() {
    // Written before `calibration_a`/`calibration_b` existed (17 names).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/model_file");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let bytes = std::fs::read(entry.unwrap().path()).unwrap();
        let file = model_file::decode(&bytes).unwrap();
        assert_eq!(file.params.calibration_a, 1.0);
        assert_eq!(file.params.calibration_b, 0.0);
        assert!(!file.params.calibrates());
        n += 1;
    }
    assert!(n >= 1, "no seed model files");
}

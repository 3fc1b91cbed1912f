//! Frame input in every pixel format and row stride, and the non-blocking
//! submit / poll / wait pair.

mod common;

use common::{seed, Rng};
use riskseg::{Error, Params, PixelFormat};

fn convert(rgb: &[u8], w: usize, h: usize, format: PixelFormat, pad: usize) -> (Vec<u8>, usize) {
    let bpp = format.bytes_per_pixel();
    let stride = w * bpp + pad;
    let mut out = vec![0xAB; stride * h];
    for y in 0..h {
        for x in 0..w {
            let c = &rgb[3 * (y * w + x)..3 * (y * w + x) + 3];
            let d = &mut out[y * stride + x * bpp..y * stride + x * bpp + bpp];
            match format {
                PixelFormat::Rgb8 => d.copy_from_slice(c),
                PixelFormat::Bgr8 => d.copy_from_slice(&[c[2], c[1], c[0]]),
                PixelFormat::Rgba8 => d.copy_from_slice(&[c[0], c[1], c[2], 7]),
                PixelFormat::Bgra8 => d.copy_from_slice(&[c[2], c[1], c[0], 9]),
            }
        }
    }
    (out, stride)
}

#[test]
fn every_format_and_stride_gives_the_same_result() {
    let mut rng = Rng::new(seed("every_format_and_stride_gives_the_same_result"));
    let (w, h) = (23usize, 11usize);
    let engine = common::engine();
    let p = Params::default();
    let formats = [
        PixelFormat::Rgb8,
        PixelFormat::Bgr8,
        PixelFormat::Rgba8,
        PixelFormat::Bgra8,
    ];
    let mut streams: Vec<_> = formats
        .iter()
        .map(|_| engine.create_stream(w as u32, h as u32, &p).unwrap())
        .collect();
    let mut reference = engine.create_stream(w as u32, h as u32, &p).unwrap();
    let base = rng.bytes(w * h * 3);
    for t in 0..12 {
        let rgb: Vec<u8> = base
            .iter()
            .map(|v| v.saturating_add(rng.below(4) as u8 + t))
            .collect();
        let (want, _) = reference.process(&rgb).unwrap();
        for (i, (s, f)) in streams.iter_mut().zip(formats).enumerate() {
            let (data, stride) = convert(&rgb, w, h, f, 5 * i);
            s.submit(&data, stride, f).unwrap();
            let mut out = vec![f32::NAN; w * h];
            s.wait(&mut out).unwrap();
            assert_eq!(out, want, "{f:?} stride {stride} frame {t}");
        }
    }
    common::assert_no_validation_errors(&engine);
}

#[test]
fn submit_poll_wait() {
    let engine = common::engine();
    let (w, h) = (64u32, 48u32);
    let mut s = engine.create_stream(w, h, &Params::default()).unwrap();
    let frame = vec![90u8; (w * h * 3) as usize];
    let mut out = vec![0.0; (w * h) as usize];
    assert!(s.poll().unwrap(), "nothing in flight counts as done");
    assert!(matches!(s.wait(&mut out), Err(Error::NothingInFlight)));
    s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8).unwrap();
    assert!(matches!(
        s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8),
        Err(Error::InFlight)
    ));
    assert!(
        matches!(s.model(), Err(Error::InFlight)),
        "no readback while a frame is in flight"
    );
    while !s.poll().unwrap() {
        std::thread::yield_now();
    }
    let t = s.wait(&mut out).unwrap();
    assert!(t.is_some());
    assert!(
        out.iter().all(|p| *p == 1.0),
        "the first frame of an empty model is all obstacle"
    );
    assert_eq!(s.frame_index(), 1);
    // A frame submitted and dropped without waiting is cleaned up.
    s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8).unwrap();
    drop(s);
    common::assert_no_validation_errors(&engine);
}

#[test]
fn short_strides_and_buffers_are_refused() {
    let engine = common::engine();
    let mut s = engine.create_stream(10, 4, &Params::default()).unwrap();
    let data = [0u8; 40 * 4];
    for (stride, f, len) in [
        (29, PixelFormat::Rgb8, 160),
        (39, PixelFormat::Rgba8, 160),
        (40, PixelFormat::Bgra8, 159),
    ] {
        match s.submit(&data[..len], stride, f) {
            Err(Error::BufferLength { .. }) => {}
            other => panic!("stride {stride} {f:?} len {len}: {other:?}"),
        }
    }
    // The last row needs only its pixels, not a full stride.
    s.submit(&data[..40 * 3 + 30], 40, PixelFormat::Rgb8)
        .unwrap();
    let mut out = vec![0.0; 40];
    s.wait(&mut out).unwrap();
    common::assert_no_validation_errors(&engine);
}

#[test]
fn timings_can_be_turned_off_without_changing_the_output() {
    let mut rng = Rng::new(seed(
        "timings_can_be_turned_off_without_changing_the_output",
    ));
    let engine = common::engine();
    let p = Params::default();
    let (w, h) = (24u32, 10u32);
    let mut timed = engine.create_stream(w, h, &p).unwrap();
    let mut plain = engine.create_stream(w, h, &p).unwrap();
    assert!(timed.timings_enabled(), "on by default");
    plain.set_timings(false);
    for _ in 0..5 {
        let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.below(256) as u8).collect();
        let (a, ta) = timed.process(&rgb).unwrap();
        let (b, tb) = plain.process(&rgb).unwrap();
        assert!(ta.is_some(), "lavapipe has timestamps");
        assert!(tb.is_none(), "no timings when turned off");
        assert_eq!(a, b);
    }
    plain.set_timings(true);
    let rgb = vec![128u8; (w * h * 3) as usize];
    assert!(plain.process(&rgb).unwrap().1.is_some());
    common::assert_no_validation_errors(&engine);
}

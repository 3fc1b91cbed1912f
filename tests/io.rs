//! Frame input in every pixel format and row stride, the non-blocking
//! submit / poll / wait pair, and frames in flight.

mod common;

use common::{seed, Rng};
use riskseg::testing::{self, GpuPaths};
use riskseg::{EngineConfig, Error, FrameInput, Params, PixelFormat, FRAMES_IN_FLIGHT};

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
    assert_eq!(FRAMES_IN_FLIGHT, 2);
    s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8).unwrap();
    assert!(
        matches!(s.model(), Err(Error::InFlight)),
        "no readback while a frame is in flight"
    );
    assert!(
        matches!(s.process_into(&frame, &mut out), Err(Error::InFlight)),
        "process would wait for another frame than its own"
    );
    s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8).unwrap();
    assert_eq!(s.frames_in_flight(), 2);
    assert!(matches!(
        s.submit(&frame, 3 * w as usize, PixelFormat::Rgb8),
        Err(Error::InFlight)
    ));
    assert!(matches!(s.run_stages(&[]), Err(Error::InFlight)));
    while !s.poll().unwrap() {
        std::thread::yield_now();
    }
    let first = s.wait_output(&mut out).unwrap();
    assert_eq!(first.sequence, 0, "waits return frames in submission order");
    assert!(first.timings.is_some());
    assert!(
        out.iter().all(|p| *p == 1.0),
        "the first frame of an empty model is all obstacle"
    );
    assert_eq!(s.wait_output(&mut out).unwrap().sequence, 1);
    assert!(matches!(s.wait(&mut out), Err(Error::NothingInFlight)));
    assert_eq!(s.frame_index(), 2);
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

/// `n` random RGB8 frames of `w` × `h`, each around its own gray level,
/// and a known-pixel mask on every third frame, different each time.
fn frames_and_masks(
    rng: &mut Rng,
    w: usize,
    h: usize,
    n: usize,
) -> (Vec<Vec<u8>>, Vec<Option<Vec<u8>>>) {
    let frames: Vec<Vec<u8>> = (0..n)
        .map(|_| {
            let base = (rng.next_u64() % 200) as u8;
            (0..w * h * 3)
                .map(|_| base + (rng.next_u64() % 40) as u8)
                .collect()
        })
        .collect();
    let masks = (0..n)
        .map(|t| {
            (t % 3 == 1).then(|| {
                (0..w * h)
                    .map(|_| (rng.next_u64() % 5 == 0) as u8)
                    .collect()
            })
        })
        .collect();
    (frames, masks)
}

/// Tightly packed RGB8 `frame`, `w` pixels a row, with its mask.
fn rgb_input<'a>(
    frame: &'a [u8],
    known: Option<&'a [u8]>,
    w: usize,
    timestamp_ns: u64,
) -> FrameInput<'a> {
    FrameInput {
        data: frame,
        stride: 3 * w,
        format: PixelFormat::Rgb8,
        known,
        timestamp_ns,
    }
}

/// Frames submitted two at a time give, bit for bit, what frames processed
/// one at a time give: each frame in flight has its own input, mask and
/// output buffers (on lavapipe, host-written frame and mask buffers of its
/// own), and the device runs them in order.
#[test]
fn frames_in_flight_match_one_at_a_time() {
    let mut rng = Rng::new(seed("frames_in_flight_match_one_at_a_time"));
    let engine = common::engine();
    let (w, h) = (48usize, 20usize);
    let params = Params::default();
    let mut one = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let mut two = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let (frames, masks) = frames_and_masks(&mut rng, w, h, 9);
    let input = |t: usize| rgb_input(&frames[t], masks[t].as_deref(), w, 1000 + t as u64);
    let mut want = Vec::new();
    for t in 0..frames.len() {
        let mut out = vec![f32::NAN; w * h];
        one.submit_input(&input(t)).unwrap();
        one.wait(&mut out).unwrap();
        want.push(out);
    }
    two.submit_input(&input(0)).unwrap();
    for (t, want) in want.iter().enumerate() {
        if t + 1 < frames.len() {
            two.submit_input(&input(t + 1)).unwrap();
        }
        let mut out = vec![f32::NAN; w * h];
        let got = two.wait_output(&mut out).unwrap();
        assert_eq!(got.sequence, t as u64);
        assert_eq!(got.timestamp_ns, 1000 + t as u64);
        assert_eq!(&out, want, "frame {t}");
    }
    assert_eq!(two.model().unwrap(), one.model().unwrap());
    common::assert_no_validation_errors(&engine);
}

/// The GPU's frame path, staging copies in and out (forced on a CPU
/// device through `riskseg::testing`), gives bit for bit what direct
/// frames give: with masks, two frames in flight, timings on and off, a
/// width that is a multiple of 4 and one that is not. Synchronization
/// validation checks the copies' barriers.
#[test]
fn copied_frames_match_direct_frames() {
    let mut rng = Rng::new(seed("copied_frames_match_direct_frames"));
    let direct = common::engine();
    let staging = GpuPaths {
        staging_copies: true,
        ..GpuPaths::default()
    };
    let copied = common::engine_paths(EngineConfig::validated(), staging);
    if direct.device_info().device_type == "CPU" {
        assert!(
            !testing::paths(&direct).0.staging_copies,
            "a CPU device writes frames directly"
        );
    }
    let params = Params::default();
    for (w, h) in [(48usize, 20usize), (23, 7)] {
        let mut a = direct.create_stream(w as u32, h as u32, &params).unwrap();
        let mut b = copied.create_stream(w as u32, h as u32, &params).unwrap();
        let (frames, masks) = frames_and_masks(&mut rng, w, h, 8);
        let input = |t: usize| rgb_input(&frames[t], masks[t].as_deref(), w, t as u64);
        let mut want = Vec::new();
        for t in 0..frames.len() {
            a.set_timings(t % 2 == 0);
            let mut out = vec![f32::NAN; w * h];
            a.submit_input(&input(t)).unwrap();
            a.wait(&mut out).unwrap();
            want.push(out);
        }
        b.submit_input(&input(0)).unwrap();
        for (t, want) in want.iter().enumerate() {
            b.set_timings(t % 3 != 0);
            if t + 1 < frames.len() {
                b.submit_input(&input(t + 1)).unwrap();
            }
            let mut out = vec![f32::NAN; w * h];
            assert_eq!(b.wait_output(&mut out).unwrap().sequence, t as u64);
            assert_eq!(&out, want, "{w}x{h} frame {t}");
        }
        assert_eq!(b.model().unwrap(), a.model().unwrap(), "{w}x{h} model");
    }
    common::assert_no_validation_errors(&direct);
    common::assert_no_validation_errors(&copied);
}

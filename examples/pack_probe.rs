//! Host-side frame packing, RGB8 to the frame buffer's RGBA8, per 1920×1080
//! frame: `riskseg::stream::pack_rgba_row` (one loop per pixel format)
//! against the single loop over the pixel size and channel order as
//! variables that it replaced in session 7 (docs/performance.md).
//! Best of 5 rounds of 20 frames, in ms:
//! `cargo run --release --example pack_probe`.
use std::hint::black_box;
use std::time::Instant;

use riskseg::stream::pack_rgba_row;
use riskseg::PixelFormat;

/// The replaced loop: pixel size and the R/B positions known only at run
/// time (as from a `FrameInput`; `black_box` keeps the compiler from
/// specializing the call).
fn generic_row(dst: &mut [u8], src: &[u8], bpp: usize, swapped: bool) {
    let (r, b) = if swapped { (2, 0) } else { (0, 2) };
    for (d, c) in dst.chunks_exact_mut(4).zip(src.chunks_exact(bpp)) {
        d.copy_from_slice(&[c[r], c[1], c[b], 0xFF]);
    }
}

fn main() {
    let (w, h) = (1920usize, 1080usize);
    let src: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    let mut a = vec![0u8; w * h * 4];
    let mut b = vec![0u8; w * h * 4];
    let time = |f: &mut dyn FnMut()| {
        (0..5)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..20 {
                    f();
                }
                t.elapsed().as_secs_f64() * 1e3 / 20.0
            })
            .fold(f64::INFINITY, f64::min)
    };
    let generic = time(&mut || {
        for (d, s) in a.chunks_exact_mut(4 * w).zip(src.chunks_exact(3 * w)) {
            generic_row(d, s, black_box(3), black_box(false));
        }
    });
    let per_format = time(&mut || {
        for (d, s) in b.chunks_exact_mut(4 * w).zip(src.chunks_exact(3 * w)) {
            pack_rgba_row(PixelFormat::Rgb8, d, s);
        }
    });
    assert!(a == b, "the two loops disagree");
    println!(
        "1920x1080 RGB8 -> RGBA8: generic loop {generic:.3} ms, per-format loop {per_format:.3} ms"
    );
}

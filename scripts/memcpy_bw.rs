//! Host memory bandwidth, for the lavapipe floor in docs/performance.md:
//! copies a 256 MiB buffer into another, on 1 and on every core, and
//! prints GB/s (10^9 bytes) as bytes copied and as bytes moved (read plus
//! written, the way docs/performance.md counts a stage's traffic).
//!
//! Built and run by scripts/perf.sh:
//! `rustc -O --edition 2021 scripts/memcpy_bw.rs -o target/perf/memcpy_bw`.

use std::time::Instant;

const BYTES: usize = 256 << 20;
const REPEATS: usize = 8;

/// Best copy time of `REPEATS` over `threads` threads, each copying its
/// share of the buffer.
fn best_copy_seconds(src: &[u8], dst: &mut [u8], threads: usize) -> f64 {
    let chunk = src.len().div_ceil(threads);
    let mut best = f64::INFINITY;
    for _ in 0..REPEATS {
        let t0 = Instant::now();
        std::thread::scope(|s| {
            for (d, c) in dst.chunks_mut(chunk).zip(src.chunks(chunk)) {
                s.spawn(move || d.copy_from_slice(c));
            }
        });
        best = best.min(t0.elapsed().as_secs_f64());
    }
    best
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let src: Vec<u8> = (0..BYTES).map(|i| (i * 31 % 251) as u8).collect();
    let mut dst = vec![0u8; BYTES];
    // Touch the destination once so page faults are not timed.
    dst.copy_from_slice(&src);
    for threads in [1, cores] {
        let s = best_copy_seconds(&src, &mut dst, threads);
        let copied = BYTES as f64 / s / 1e9;
        println!(
            "memcpy threads={threads} copied_gbps={copied:.2} moved_gbps={:.2}",
            2.0 * copied
        );
        if cores == 1 {
            break;
        }
    }
    // Keep the copy observable.
    if dst[BYTES / 2] != src[BYTES / 2] {
        std::process::exit(1);
    }
}

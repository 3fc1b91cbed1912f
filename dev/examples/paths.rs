//! The device paths side by side: one stream end to end (no timestamps,
//! two frames in flight) and its median stage times (timestamps on, the
//! second half of the warm-up) on synthetic moving frames, with the
//! device's own paths or the GPU's paths forced (`riskseg::testing`).
//! docs/performance.md's specialization table comes from it:
//!
//!     cargo run --release -p riskseg-dev --example paths -- MODE W H WARMUP FRAMES
//!
//! MODE: `default`, `gpu` (staging copies, learn then replace), `replace`
//! (learn then replace), `rows` (the annealing rows path).

use std::time::Instant;

use riskseg::testing::{engine_with_gpu_paths, GpuPaths};

fn frames(w: u32, h: u32, n: usize) -> Vec<Vec<u8>> {
    (0..n)
        .map(|f| {
            let mut v = vec![0u8; (w * h * 3) as usize];
            for y in 0..h {
                for x in 0..w {
                    let i = ((y * w + x) * 3) as usize;
                    let t = ((x / 8 + y / 8) % 2) as u8 * 60 + 40;
                    let bx = (f as u32 * 3) % w;
                    let inbox = x >= bx && x < bx + w / 6 && y > h / 3 && y < h / 2;
                    let noise = ((x * 7 + y * 13 + f as u32 * 31) % 9) as u8;
                    v[i] = if inbox { 220 } else { t + noise };
                    v[i + 1] = if inbox { 30 } else { t + noise / 2 };
                    v[i + 2] = if inbox { 40 } else { t };
                }
            }
            v
        })
        .collect()
}

fn measure(engine: &riskseg::Engine, w: u32, h: u32, warm: usize, n: usize) -> (f64, [f64; 4]) {
    let fr = frames(w, h, 16);
    let mut s = engine
        .create_stream(w, h, &riskseg::Params::default())
        .expect("stream");
    let mut out = vec![0f32; (w * h) as usize];
    s.set_timings(true);
    let mut st: Vec<[f64; 4]> = Vec::new();
    for i in 0..warm {
        let t = s.process_into(&fr[i % fr.len()], &mut out).expect("frame");
        if let Some(t) = t {
            st.push([t.classify_ms, t.anneal_ms, t.learn_ms, t.total_ms]);
        }
    }
    s.set_timings(false);
    let start = Instant::now();
    s.submit(&fr[0], 3 * w as usize, riskseg::PixelFormat::Rgb8)
        .expect("frame");
    for i in 1..n {
        s.submit(
            &fr[i % fr.len()],
            3 * w as usize,
            riskseg::PixelFormat::Rgb8,
        )
        .expect("frame");
        s.wait(&mut out).expect("frame");
    }
    s.wait(&mut out).expect("frame");
    let fps = n as f64 / start.elapsed().as_secs_f64();
    let med = |k: usize| {
        let mut v: Vec<f64> = st.iter().skip(st.len() / 2).map(|a| a[k]).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    (fps, [med(0), med(1), med(2), med(3)])
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: usize| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    let mode = args.first().map_or("default", String::as_str);
    let (w, h) = (num(1, 320) as u32, num(2, 240) as u32);
    let (warm, n) = (num(3, 300), num(4, 600));
    let paths = match mode {
        "default" => GpuPaths::default(),
        "gpu" => GpuPaths {
            staging_copies: true,
            replace_pass: true,
            ..Default::default()
        },
        "replace" => GpuPaths {
            replace_pass: true,
            ..Default::default()
        },
        "rows" => GpuPaths {
            rows_anneal: true,
            ..Default::default()
        },
        other => {
            eprintln!("paths: unknown mode {other} (default, gpu, replace, rows)");
            std::process::exit(2);
        }
    };
    let e = engine_with_gpu_paths(&riskseg::EngineConfig::default(), paths).expect("engine");
    let (fps, st) = measure(&e, w, h, warm, n);
    println!(
        "{mode} {w}x{h} fps {fps:.1} classify {:.3} anneal {:.3} learn {:.3} total {:.3}",
        st[0], st[1], st[2], st[3]
    );
}

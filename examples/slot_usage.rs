//! How many prototype slots the quad shaders' loops run, against how many
//! the pixels use (docs/performance.md, "Measured over floor"): runs the
//! first N frames of a CDnet-layout dataset through a stream, reads the
//! model back and prints the mean slots in use per pixel (1 + the highest
//! occupied slot), the mean of their maximum over a quad, and over blocks
//! of 32 pixels in a row (one lavapipe SIMD group of `classify4`, whose
//! slot loop runs as long as its longest lane) and of other shapes.
//!
//!     cargo run --release --example slot_usage -- DATASET [N=500]
use std::error::Error;
use std::path::{Path, PathBuf};

use riskseg::{Engine, EngineConfig, Params};

fn main() -> Result<(), Box<dyn Error>> {
    let args: Vec<String> = std::env::args().collect();
    let dir = Path::new(args.get(1).ok_or("usage: slot_usage DATASET [N]")?);
    let n: usize = args.get(2).map_or(Ok(500), |a| a.parse())?;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("input"))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()?;
    files.sort();
    let first = files.first().ok_or("no input frames")?;
    let (w, h) = image::open(first)?.to_rgb8().dimensions();
    let engine = Engine::new(&EngineConfig::default())?;
    let mut stream = engine.create_stream(w, h, &Params::default())?;
    for f in files.iter().take(n) {
        stream.process(image::open(f)?.to_rgb8().as_raw())?;
    }
    let m = stream.model()?;
    let np = m.npix;
    let used: Vec<usize> = (0..np)
        .map(|p| {
            (0..m.k)
                .filter(|&i| m.protos[i * np + p] >> 24 != 0)
                .map(|i| i + 1)
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mean = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64;
    let quad_max: Vec<usize> = used
        .chunks(4)
        .map(|c| c.iter().copied().max().unwrap_or(0))
        .collect();
    println!(
        "{w}x{h}, {} frames: slots in use {:.2} per pixel, quad max {:.2}",
        n.min(files.len()),
        mean(&used),
        mean(&quad_max)
    );
    let (w, h) = (w as usize, h as usize);
    for (bw, bh) in [(32, 1), (16, 2), (8, 4), (4, 8)] {
        let mut maxima = Vec::new();
        for by in (0..h).step_by(bh) {
            for bx in (0..w).step_by(bw) {
                let rows = by..(by + bh).min(h);
                let max = rows
                    .flat_map(|y| used[y * w + bx..y * w + (bx + bw).min(w)].iter().copied())
                    .max()
                    .unwrap_or(0);
                maxima.push(max);
            }
        }
        println!("{bw}x{bh} blocks: max {:.2}", mean(&maxima));
    }
    Ok(())
}

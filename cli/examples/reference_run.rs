//! The CPU reference pipeline over a CDnet-layout dataset, for ablations the
//! shaders do not offer (scripts/quality.py, the neighborhood rows):
//!
//!     cargo run --release --example reference_run -- DATASET OUT [neighborhood=4|8] [NAME=VALUE ...]
//!
//! Writes OUT/probNNNNNN.png (16-bit p(obstacle)) and OUT/binNNNNNN.png
//! (p ≥ 0.5) for every input frame. With `neighborhood=4` (the default) the
//! annealing is `riskseg::reference::anneal`, the shaders' twin, so the
//! maps are the GPU's (scripts/quality.py checks the scores agree). With
//! `neighborhood=8` the four diagonal neighbors join eq. 7 under the same
//! coupling rule (eq. 8: coupled unless both are edge pixels), with the same
//! local-minimizer step as src/reference/anneal.rs.
use std::error::Error;
use std::path::{Path, PathBuf};

use riskseg::reference::{anneal, bnn, edges, learn, pack_rgb, Model};
use riskseg::Params;

type Res<T> = std::result::Result<T, Box<dyn Error>>;

/// One annealing step over the 8-neighborhood.
fn step8(
    stat: &[f32],
    src: &[f32],
    bits: &[u32],
    w: usize,
    h: usize,
    params: &Params,
    temp: f32,
) -> Vec<f32> {
    (0..w * h)
        .map(|p| {
            let (x, y) = ((p % w) as isize, (p / w) as isize);
            let mut sum = 0.0f32;
            let mut cnt = 0u32;
            for (dx, dy) in [
                (-1, 0),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
                (1, 1),
            ] {
                let (mx, my) = (x + dx, y + dy);
                if mx < 0 || my < 0 || mx >= w as isize || my >= h as isize {
                    continue;
                }
                let m = my as usize * w + mx as usize;
                if edges::coupled(bits, p, m) {
                    sum += src[m];
                    cnt += 1;
                }
            }
            let den = params.w_stat + params.w_spat * cnt as f32;
            let star = (params.w_stat * stat[p] + params.w_spat * sum) / den;
            let s = src[p];
            (s + temp * (star - s)).clamp(0.0, 1.0)
        })
        .collect()
}

fn frame_number(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    stem.trim_start_matches(|c: char| !c.is_ascii_digit())
        .parse()
        .ok()
}

fn main() -> Res<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dataset, out, rest @ ..] = args.as_slice() else {
        return Err("usage: reference_run DATASET OUT [neighborhood=4|8] [NAME=VALUE ...]".into());
    };
    let mut params = Params::default();
    let mut eight = false;
    for kv in rest {
        let (name, value) = kv
            .split_once('=')
            .ok_or(format!("`{kv}` is not NAME=VALUE"))?;
        match (name, value) {
            ("neighborhood", "4") => eight = false,
            ("neighborhood", "8") => eight = true,
            ("neighborhood", v) => return Err(format!("neighborhood `{v}` is not 4 or 8").into()),
            _ => params.set(name, value)?,
        }
    }
    params.validate()?;
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out)?;
    let mut inputs: Vec<(u64, PathBuf)> = std::fs::read_dir(Path::new(dataset).join("input"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| Some((frame_number(&p)?, p)))
        .collect();
    inputs.sort();
    // Size, model and the (empty) known mask, made at the first frame.
    let mut state: Option<(usize, usize, Model, Vec<u32>)> = None;
    for (index, (n, input)) in inputs.iter().enumerate() {
        let img = image::open(input)?.to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let (mw, mh, m, known) = state.get_or_insert_with(|| {
            let model = Model::empty(w * h, params.k as usize);
            (w, h, model, anneal::no_mask(w * h))
        });
        if (*mw, *mh) != (w, h) {
            return Err(format!(
                "{}: {w}x{h}, the first frame was {mw}x{mh}",
                input.display()
            )
            .into());
        }
        let frame = pack_rgb(img.as_raw());
        let bits = edges::edge_bits(&frame, w, h, params.edge_threshold());
        let (stat, aux) = bnn::classify(&frame, m, &params);
        let pb = if eight {
            let mut s = stat.clone();
            for t in 0..params.k_max {
                s = step8(&stat, &s, &bits, w, h, &params, params.temperature(t));
            }
            s
        } else {
            anneal::anneal(&stat, &bits, known, w, h, &params)
        };
        let mode = learn::FrameLearning::for_frame(&params, index as u64);
        let p = learn::learn(&frame, &pb, &aux, known, m, &params, mode);
        let prob: Vec<u16> = p
            .iter()
            .map(|&q| (q.clamp(0.0, 1.0) * 65535.0).round() as u16)
            .collect();
        let bin: Vec<u8> = p.iter().map(|&q| if q >= 0.5 { 255 } else { 0 }).collect();
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w as u32, h as u32, prob)
            .ok_or("prob buffer")?
            .save(out.join(format!("prob{n:06}.png")))?;
        image::GrayImage::from_raw(w as u32, h as u32, bin)
            .ok_or("bin buffer")?
            .save(out.join(format!("bin{n:06}.png")))?;
    }
    Ok(())
}

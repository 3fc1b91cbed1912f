//! Stage 1: edges and neighbor coupling (shader `glsl/edges.comp`).
//!
//! The "modified Sobel" is Sobel with Scharr's weights (3, 10, 3): the
//! same 3×3 derivative, but far closer to rotation invariant, so that
//! θ_edge means the same contrast for diagonal and axis-aligned edges.
//! Per channel c, on integer levels 0..=255 with clamp-to-edge borders:
//!   gx_c = Σ_dy s(dy)·(I(x+1, y+dy) − I(x−1, y+dy)),  s = (3, 10, 3)
//!   gy_c = Σ_dx s(dx)·(I(x+dx, y+1) − I(x+dx, y−1))
//! S = Σ_c gx_c² + gy_c² is an exact integer; G = min(1, sqrt(S / G_NORM2)),
//! G_NORM2 = 3·(16·255)², so a full-contrast step in all three channels
//! gives G = 1 and a gray step of Δ levels gives G = Δ / 255.

/// Normalization of S: the S of a full-contrast step in all channels.
pub use crate::params::G_NORM2;

const S: [i32; 3] = [3, 10, 3];

fn at(frame: &[u32], w: usize, h: usize, x: isize, y: isize) -> [i32; 3] {
    let xc = x.clamp(0, w as isize - 1) as usize;
    let yc = y.clamp(0, h as isize - 1) as usize;
    super::unpack(frame[yc * w + xc])
}

/// The integer squared gradient sum S at (x, y).
pub fn gradient_s2(frame: &[u32], w: usize, h: usize, x: usize, y: usize) -> u32 {
    let (x, y) = (x as isize, y as isize);
    let mut gx = [0i32; 3];
    let mut gy = [0i32; 3];
    for d in -1..=1isize {
        let s = S[(d + 1) as usize];
        let (r, l) = (at(frame, w, h, x + 1, y + d), at(frame, w, h, x - 1, y + d));
        let (dn, up) = (at(frame, w, h, x + d, y + 1), at(frame, w, h, x + d, y - 1));
        for c in 0..3 {
            gx[c] += s * (r[c] - l[c]);
            gy[c] += s * (dn[c] - up[c]);
        }
    }
    (0..3).map(|c| (gx[c] * gx[c] + gy[c] * gy[c]) as u32).sum()
}

/// Normalized gradient magnitude G in [0, 1] per pixel.
pub fn gradient(frame: &[u32], w: usize, h: usize) -> Vec<f32> {
    (0..w * h)
        .map(|p| {
            let s = gradient_s2(frame, w, h, p % w, p / w);
            (f64::from(s) / G_NORM2).sqrt().min(1.0) as f32
        })
        .collect()
}

/// Edge flags E(n) = G(n) ≥ θ_edge as bits; `threshold` is
/// [`crate::Params::edge_threshold`], the same comparison in integers.
pub fn edge_bits(frame: &[u32], w: usize, h: usize, threshold: u32) -> Vec<u32> {
    let mut bits = vec![0u32; (w * h).div_ceil(32)];
    for p in 0..w * h {
        if gradient_s2(frame, w, h, p % w, p / w) >= threshold {
            bits[p / 32] |= 1 << (p % 32);
        }
    }
    bits
}

/// E(p): is pixel `p` an edge pixel?
pub fn is_edge(bits: &[u32], p: usize) -> bool {
    bits[p / 32] >> (p % 32) & 1 == 1
}

/// Eq. 8: neighbors n and m are coupled iff min(G(n), G(m)) < θ_edge,
/// i.e. unless both are edge pixels.
pub fn coupled(bits: &[u32], n: usize, m: usize) -> bool {
    !(is_edge(bits, n) && is_edge(bits, m))
}

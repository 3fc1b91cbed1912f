//! Many cameras on one engine, the robot mask, and output metadata.

// Pixel loops index several parallel arrays; ranges read clearer.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{seed, Rng};
use riskseg::reference::{self, Reference};
use riskseg::{BatchItem, FrameInput, Params, KNOWN};

fn frames(rng: &mut Rng, w: usize, h: usize, n: usize) -> Vec<Vec<u8>> {
    let base = rng.bytes(w * h * 3);
    (0..n)
        .map(|t| {
            let mut f: Vec<u8> = base
                .iter()
                .map(|v| v.saturating_add(rng.below(5) as u8))
                .collect();
            // A bright bar sweeping across.
            let x0 = (t * 3) % w;
            for y in 0..h {
                for x in x0..(x0 + 4).min(w) {
                    f[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[255, 255, 0]);
                }
            }
            f
        })
        .collect()
}

#[test]
fn batch_equals_streams_alone_bit_for_bit() {
    let mut rng = Rng::new(seed("batch_equals_streams_alone_bit_for_bit"));
    let engine = common::engine();
    let sizes = [(40usize, 30usize), (17, 5), (64, 48)];
    let params = [
        Params::default(),
        Params {
            k: 3,
            k_max: 5,
            ..Params::default()
        },
        Params {
            bootstrap_frames: 3,
            ..Params::default()
        },
    ];
    let seqs: Vec<_> = sizes
        .iter()
        .map(|&(w, h)| frames(&mut rng, w, h, 25))
        .collect();
    let mut alone: Vec<_> = sizes
        .iter()
        .zip(&params)
        .map(|(&(w, h), p)| engine.create_stream(w as u32, h as u32, p).unwrap())
        .collect();
    let mut batched: Vec<_> = sizes
        .iter()
        .zip(&params)
        .map(|(&(w, h), p)| engine.create_stream(w as u32, h as u32, p).unwrap())
        .collect();
    for t in 0..25 {
        let want: Vec<Vec<f32>> = alone
            .iter_mut()
            .zip(&seqs)
            .map(|(s, seq)| s.process(&seq[t]).unwrap().0)
            .collect();
        let mut outs: Vec<Vec<f32>> = sizes.iter().map(|&(w, h)| vec![f32::NAN; w * h]).collect();
        // Every other frame only a subset of the streams takes part.
        let subset: Vec<usize> = if t % 2 == 0 {
            vec![0, 1, 2]
        } else {
            vec![2, 0]
        };
        {
            let mut refs: Vec<Option<&mut riskseg::Stream>> =
                batched.iter_mut().map(Some).collect();
            let mut out_refs: Vec<Option<&mut Vec<f32>>> = outs.iter_mut().map(Some).collect();
            let mut items: Vec<BatchItem> = subset
                .iter()
                .map(|&i| BatchItem {
                    stream: refs[i].take().unwrap(),
                    input: FrameInput {
                        timestamp_ns: 1000 + t as u64,
                        ..FrameInput::rgb(&seqs[i][t], sizes[i].0 as u32)
                    },
                    out: out_refs[i].take().unwrap(),
                })
                .collect();
            let meta = engine.process_batch(&mut items).unwrap();
            for m in &meta {
                assert_eq!(m.timestamp_ns, 1000 + t as u64);
            }
        }
        // Streams left out of a batch catch up alone, so every stream sees
        // every frame in order.
        for i in 0..3 {
            if !subset.contains(&i) {
                outs[i] = batched[i].process(&seqs[i][t]).unwrap().0;
            }
            let same = outs[i]
                .iter()
                .zip(&want[i])
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "frame {t} stream {i}: batch differs from alone");
        }
    }
    for (a, b) in alone.iter_mut().zip(batched.iter_mut()) {
        assert_eq!(a.model().unwrap(), b.model().unwrap());
    }
    common::assert_no_validation_errors(&engine);
}

#[test]
fn masked_pixels_keep_their_model_and_report_known() {
    let mut rng = Rng::new(seed("masked_pixels_keep_their_model_and_report_known"));
    let (w, h) = (32usize, 24usize);
    let params = Params {
        bootstrap_frames: 10,
        ..Params::default()
    };
    let engine = common::engine();
    let mut with = engine.create_stream(w as u32, h as u32, &params).unwrap();
    let mut without = engine.create_stream(w as u32, h as u32, &params).unwrap();
    // The robot's region: x 8..20, y 6..18.
    let known: Vec<u8> = (0..w * h)
        .map(|p| u8::from((8..20).contains(&(p % w)) && (6..18).contains(&(p / w))))
        .collect();
    let background = rng.bytes(w * h * 3);
    let mut out = vec![0.0; w * h];
    let mut out2 = vec![0.0; w * h];
    let mut model_at_start = None;
    for t in 0..60usize {
        let noise: Vec<u8> = (0..w * h * 3).map(|_| rng.below(5) as u8).collect();
        let clean: Vec<u8> = background
            .iter()
            .zip(&noise)
            .map(|(b, n)| b.saturating_add(*n))
            .collect();
        let mut robot = clean.clone();
        if t >= 20 {
            // An object moving only under the mask.
            let x0 = 8 + (t % 8);
            for y in 8..16 {
                for x in x0..x0 + 4 {
                    robot[3 * (y * w + x)..3 * (y * w + x) + 3].copy_from_slice(&[250, 0, 250]);
                }
            }
        }
        if t == 20 {
            model_at_start = Some(with.model().unwrap());
        }
        let mask = (t >= 20).then_some(&known[..]);
        with.submit_input(&FrameInput {
            known: mask,
            timestamp_ns: t as u64 * 33,
            ..FrameInput::rgb(&robot, w as u32)
        })
        .unwrap();
        let meta = with.wait_output(&mut out).unwrap();
        assert_eq!(
            (meta.sequence, meta.timestamp_ns),
            (t as u64, t as u64 * 33)
        );
        without.process_into(&clean, &mut out2).unwrap();
        if t >= 20 {
            for p in 0..w * h {
                if known[p] != 0 {
                    assert_eq!(out[p], KNOWN, "frame {t} pixel {p}: known pixel not marked");
                }
            }
        }
    }
    let start = model_at_start.unwrap();
    let end = with.model().unwrap();
    let clean_end = without.model().unwrap();
    // A frame without a mask after masked ones: no pixel is known any more
    // (on a CPU device the host clears the mask in the stream's buffer).
    with.process_into(&background, &mut out).unwrap();
    assert!(out.iter().all(|&v| v != KNOWN), "a stale mask");
    let n = w * h;
    for p in 0..n {
        let (x, y) = (p % w, p / w);
        for i in 0..params.k as usize {
            let j = i * n + p;
            if known[p] != 0 {
                assert_eq!(
                    (end.protos[j], end.weights[j].to_bits()),
                    (start.protos[j], start.weights[j].to_bits()),
                    "masked pixel {p} learned"
                );
            } else if !(6..22).contains(&x) || !(4..20).contains(&y) {
                // Away from the mask border the object is invisible.
                assert_eq!(
                    (end.protos[j], end.weights[j].to_bits()),
                    (clean_end.protos[j], clean_end.weights[j].to_bits()),
                    "pixel {p} saw the masked object"
                );
            }
        }
    }
    // The reference agrees on the mask semantics.
    let mut r = Reference::new(w, h, params.clone());
    let bits: Vec<u32> = known
        .chunks(32)
        .map(|c| {
            c.iter()
                .enumerate()
                .fold(0, |a, (i, &v)| a | u32::from(v != 0) << i)
        })
        .collect();
    let res = r.process_full(&reference::pack_rgb(&background), Some(&bits));
    assert!(res
        .out
        .iter()
        .zip(&known)
        .all(|(o, k)| (*k != 0) == (*o == KNOWN)));
    common::assert_no_validation_errors(&engine);
}

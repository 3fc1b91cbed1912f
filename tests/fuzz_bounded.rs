//! Bounded-time fuzzing on stable Rust, in `cargo test`: the inputs of the
//! cargo-fuzz target `model_file` in fuzz/ (the model-file decoder), a few
//! thousand from a seeded xorshift generator, random and mutated from valid
//! inputs. Replay a failure with the printed `RISKSEG_SEED`. No GPU needed.
//! The config-file path (TOML, the command's) is cli/tests/fuzz_config.rs.

mod common;

use std::time::{Duration, Instant};

use common::Rng;
use riskseg::model_file::{crc64, decode, encode, ModelFile, ModelFileError};
use riskseg::reference::Model;
use riskseg::{Params, MAX_K};

const BUDGET: Duration = Duration::from_secs(8);

fn valid_file(rng: &mut Rng) -> ModelFile {
    let (w, h, k) = (1 + rng.below(7), 1 + rng.below(7), 1 + rng.below(MAX_K));
    let npix = (w * h) as usize;
    let n = npix * k as usize;
    ModelFile {
        width: w,
        height: h,
        frame_index: rng.next_u64() >> 1, // at most MAX_FRAME_INDEX
        params: Params {
            k,
            beta: rng.unit(),
            sigma: 1.0 + 200.0 * rng.unit(),
            ..Params::default()
        },
        model: Model {
            npix,
            k: k as usize,
            protos: (0..n)
                .map(|_| match rng.below(3) {
                    0 => 0,
                    _ => 0xFF00_0000 | (rng.next_u64() as u32 & 0x00FF_FFFF),
                })
                .collect(),
            weights: (0..n).map(|_| rng.unit()).collect(),
        },
    }
}

fn fix_checksums(b: &mut [u8]) {
    if b.len() >= 48 {
        let c = crc64(&b[..40]);
        b[40..48].copy_from_slice(&c.to_le_bytes());
    }
    if b.len() >= 56 {
        let end = b.len() - 8;
        let c = crc64(&b[..end]);
        b[end..].copy_from_slice(&c.to_le_bytes());
    }
}

/// A few random edits: bit flips, byte sets, interesting 32-bit values
/// over header fields, truncation, insertion, removal.
fn mutate(rng: &mut Rng, b: &mut Vec<u8>) {
    for _ in 0..1 + rng.below(4) {
        let n = b.len().max(1) as u32;
        match rng.below(7) {
            0 if !b.is_empty() => {
                let i = rng.below(n) as usize;
                b[i] ^= 1 << rng.below(8);
            }
            1 if !b.is_empty() => {
                let i = rng.below(n) as usize;
                b[i] = rng.below(256) as u8;
            }
            2 if b.len() >= 40 => {
                // A header field (offsets 8..40 step 4) set to an edge value.
                let at = 8 + 4 * rng.below(8) as usize;
                let v =
                    [0, 1, 2, 16, 17, 0xFFFF, u32::MAX / 2 + 1, u32::MAX][rng.below(8) as usize];
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
            3 => b.truncate(rng.below(n) as usize),
            4 => {
                let i = rng.below(b.len() as u32 + 1) as usize;
                b.insert(i, rng.below(256) as u8);
            }
            5 if !b.is_empty() => {
                b.remove(rng.below(n) as usize);
            }
            _ => {
                // Inside the parameter text: an ASCII character.
                if b.len() > 60 {
                    let i = 48 + rng.below(200.min(b.len() as u32 - 56)) as usize;
                    b[i] = b"=\n.0123456789eE+-naNINFxk_ "[rng.below(27) as usize];
                }
            }
        }
    }
}

fn check_decoded(f: &ModelFile) {
    assert!(
        f.check().is_ok(),
        "decoded file fails check: {:?}",
        f.check()
    );
    let again = decode(&encode(f));
    assert!(
        matches!(again, Ok(ref g) if g == f),
        "round trip: {again:?}"
    );
}

#[test]
fn model_file_decoder() {
    let mut rng = Rng::new(common::seed("model_file_decoder"));
    let start = Instant::now();
    let (mut cases, mut decoded) = (0u32, 0u32);
    let mut kinds = std::collections::BTreeMap::<&str, u32>::new();
    while cases < 20_000 && start.elapsed() < BUDGET {
        cases += 1;
        let bytes = match rng.below(4) {
            0 => {
                let n = rng.below(400) as usize;
                let mut b = rng.bytes(n);
                if rng.below(2) == 0 && b.len() >= 8 {
                    b[..8].copy_from_slice(b"RISKSEGM");
                    if b.len() >= 12 {
                        b[8..12].copy_from_slice(&1u32.to_le_bytes());
                    }
                }
                b
            }
            _ => {
                let f = valid_file(&mut rng);
                let orig = encode(&f);
                assert!(matches!(decode(&orig), Ok(ref g) if *g == f));
                let mut b = orig.clone();
                mutate(&mut rng, &mut b);
                let fixed = rng.below(2) == 0;
                if fixed {
                    fix_checksums(&mut b);
                }
                if !fixed && b != orig {
                    assert!(
                        decode(&b).is_err(),
                        "altered file without fixed checksums accepted"
                    );
                }
                b
            }
        };
        match decode(&bytes) {
            Ok(f) => {
                decoded += 1;
                check_decoded(&f);
            }
            Err(e) => {
                let kind = match e {
                    ModelFileError::Truncated { .. } => "truncated",
                    ModelFileError::BadMagic { .. } => "bad magic",
                    ModelFileError::UnsupportedVersion { .. } => "version",
                    ModelFileError::Checksum { .. } => "checksum",
                    ModelFileError::Corrupt(_) => "corrupt",
                    other => panic!("decode cannot give {other:?}"),
                };
                *kinds.entry(kind).or_default() += 1;
            }
        }
    }
    eprintln!(
        "model_file_decoder: {cases} inputs in {:?}, {decoded} decoded, errors {kinds:?}",
        start.elapsed()
    );
    assert!(cases >= 1000, "only {cases} inputs within the time budget");
    // The mutations reach every layer of the decoder.
    for kind in ["truncated", "bad magic", "version", "checksum", "corrupt"] {
        assert!(kinds.contains_key(kind), "no `{kind}` error in {kinds:?}");
    }
}

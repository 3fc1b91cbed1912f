//! Bounded-time fuzzing on stable Rust, in `cargo test`: the inputs of the
//! cargo-fuzz target `config` in fuzz/ (the config-file path of `riskseg
//! run --config`), a few thousand from a seeded xorshift generator. Replay
//! a failure with the printed `RISKSEG_SEED`. No GPU needed. The model-file
//! decoder's part is tests/fuzz_bounded.rs at the repository root.

use std::time::{Duration, Instant};

use riskseg::{Error, Params, PARAM_NAMES};

const BUDGET: Duration = Duration::from_secs(8);

/// xorshift64*: fresh, reproducible random inputs (seed from the test), as
/// in the library's tests/common.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u32) -> u32 {
        (self.next_u64() >> 33) as u32 % n
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.below(256) as u8).collect()
    }
}

/// A seed that differs per run unless RISKSEG_SEED pins it; printed so a
/// failure can be replayed.
fn seed(name: &str) -> u64 {
    let s = std::env::var("RISKSEG_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(1)
        });
    eprintln!("{name}: RISKSEG_SEED={s}");
    s
}

/// The config-file path: text parsed as a flat TOML table of
/// `name = value`, each entry applied with `Params::set`, then validated.
#[derive(Debug)]
enum Fail {
    Toml,
    Param,
}

fn apply_config(text: &str) -> Result<Params, Fail> {
    let table = toml::from_str::<toml::Table>(text).map_err(|_| Fail::Toml)?;
    let mut p = Params::default();
    for (name, value) in &table {
        let v = match value {
            toml::Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        match p.set(name, &v) {
            Ok(()) => {}
            Err(Error::UnknownParam { name: n, .. }) => {
                assert_eq!(&n, name);
                return Err(Fail::Param);
            }
            Err(Error::InvalidParam { field, .. }) => {
                assert_eq!(field, name.as_str());
                return Err(Fail::Param);
            }
            Err(e) => panic!("set gave {e:?}"),
        }
    }
    match p.validate() {
        Ok(()) => Ok(p),
        Err(Error::InvalidParam { field, .. }) => {
            assert!(PARAM_NAMES.contains(&field));
            Err(Fail::Param)
        }
        Err(e) => panic!("validate gave {e:?}"),
    }
}

const VALUES: [&str; 24] = [
    "0",
    "1",
    "10",
    "-1",
    "0.5",
    "1e40",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "4294967296",
    "18446744073709551616",
    "\"0.1\"",
    "\"NaN\"",
    "\" 7 \"",
    "\"conditional\"",
    "\"paper_eq3\"",
    "\"\"",
    "true",
    "[1, 2]",
    "{ a = 1 }",
    "1979-05-27",
    "'traditional'",
    "0x10",
];

fn random_config(rng: &mut Rng) -> String {
    let mut s = String::new();
    for _ in 0..rng.below(8) {
        let name = match rng.below(5) {
            0 => "bogus".to_string(),
            1 => format!("\"{}\"", PARAM_NAMES[rng.below(16) as usize]),
            _ => PARAM_NAMES[rng.below(16) as usize].to_string(),
        };
        let value = VALUES[rng.below(VALUES.len() as u32) as usize];
        s.push_str(&format!("{name} = {value}\n"));
    }
    if rng.below(6) == 0 {
        s.push_str("[section]\nk = 3\n");
    }
    // Syntax damage now and then.
    let mut bytes = s.into_bytes();
    if rng.below(3) == 0 {
        for _ in 0..1 + rng.below(3) {
            let i = rng.below(bytes.len() as u32 + 1) as usize;
            match rng.below(3) {
                0 if i < bytes.len() => {
                    bytes.remove(i);
                }
                1 => bytes.insert(i, b"=\"'[]{}#\n .,"[rng.below(12) as usize]),
                _ => bytes.insert(i, rng.below(128) as u8),
            }
        }
    }
    if rng.below(10) == 0 {
        let n = rng.below(80) as usize;
        bytes = rng.bytes(n);
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

#[test]
fn config_parser() {
    let mut rng = Rng::new(seed("config_parser"));
    let start = Instant::now();
    let (mut cases, mut ok, mut toml_err, mut param_err) = (0u32, 0u32, 0u32, 0u32);
    while cases < 20_000 && start.elapsed() < BUDGET {
        cases += 1;
        let text = random_config(&mut rng);
        match apply_config(&text) {
            Ok(p) => {
                ok += 1;
                assert!(p.validate().is_ok());
            }
            Err(Fail::Param) => param_err += 1,
            Err(Fail::Toml) => toml_err += 1,
        }
    }
    eprintln!(
        "config_parser: {cases} inputs in {:?}: {ok} valid, {param_err} parameter errors, \
         {toml_err} TOML errors",
        start.elapsed()
    );
    assert!(cases >= 1000, "only {cases} inputs within the time budget");
    assert!(ok > 0 && param_err > 0 && toml_err > 0);
}

//! Test harness: engines with validation and synchronization validation,
//! the check that a test caused no validation error (the canary that
//! proves errors are recorded is `tests/stages.rs`
//! `validation_canary_records_errors`), and a small deterministic RNG.
#![allow(dead_code)]

use riskseg::testing::{self, GpuPaths};
use riskseg::{Engine, EngineConfig};

/// The subgroup size a child test run must see (set by the parent).
pub const LANES_VAR: &str = "RISKSEG_TEST_SUBGROUP_SIZE";

/// An engine on the default device with validation on. A missing device is
/// a failure, never a skip.
pub fn engine() -> Engine {
    engine_with(false)
}

/// As [`engine`], optionally forcing the portable (no-subgroup) path.
pub fn engine_with(disable_subgroups: bool) -> Engine {
    let mut config = EngineConfig::validated();
    config.disable_subgroups = disable_subgroups;
    engine_config(config)
}

/// As [`engine`], with `config` (validation is added).
pub fn engine_config(config: EngineConfig) -> Engine {
    engine_paths(config, GpuPaths::default())
}

/// As [`engine_config`], forcing the GPU paths `paths` on any device
/// (`riskseg::testing`): on lavapipe, what a GPU runs.
pub fn engine_paths(mut config: EngineConfig, paths: GpuPaths) -> Engine {
    config.validation = true;
    config.sync_validation = true;
    match testing::engine_with_gpu_paths(&config, paths) {
        Ok(e) => {
            assert!(e.validation(), "validation layer not active");
            // A parent test that reran this binary at another llvmpipe
            // width (`rerun_at_llvmpipe_widths`) names the subgroup size
            // it expects.
            if let Ok(lanes) = std::env::var(LANES_VAR) {
                let got = e.device_info().subgroup_size.to_string();
                assert_eq!(got, lanes, "subgroup size in the child run");
            }
            let (got, _) = testing::paths(&e);
            let forced = |want: bool, have: bool| !want || have;
            assert!(
                forced(paths.rows_anneal, got.rows_anneal)
                    && forced(paths.replace_pass, got.replace_pass)
                    && forced(paths.staging_copies, got.staging_copies),
                "forced paths {paths:?}, engine runs {got:?}"
            );
            e
        }
        Err(e) => panic!("no Vulkan device for tests (install mesa-vulkan-drivers): {e}"),
    }
}

/// An engine that learns as on a GPU even on a CPU device: learn one
/// invocation per quad, then replace's grid over one replacement list.
pub fn gpu_learning_engine() -> Engine {
    engine_paths(
        EngineConfig::validated(),
        GpuPaths {
            replace_pass: true,
            ..GpuPaths::default()
        },
    )
}

/// An engine that runs every GPU path on any device: the annealing
/// kernel's rows path (with subgroup shuffles unless `disable_subgroups`),
/// learn then replace, staging copies.
pub fn gpu_engine(disable_subgroups: bool) -> Engine {
    let mut config = EngineConfig::validated();
    config.disable_subgroups = disable_subgroups;
    engine_paths(
        config,
        GpuPaths {
            rows_anneal: true,
            replace_pass: true,
            staging_copies: true,
        },
    )
}

/// Reruns `tests` (exact names) of the calling test binary in child
/// processes where llvmpipe is 4 and 16 lanes wide (`LP_NATIVE_VECTOR_WIDTH`
/// 128 and 512 bits; 8 lanes by default on a 256-bit CPU; 512 is
/// llvmpipe's `LP_MAX_VECTOR_WIDTH`, and wider is out of its range): each
/// child engine asserts that width ([`LANES_VAR`]), and every test must
/// pass. The children run without Mesa's on-disk shader cache: Mesa 25.0's
/// lavapipe does not key it on the width, so code compiled at one width
/// would later run at another, with wrong results. The
/// variable sets only llvmpipe's width, so on another default device this
/// says so and returns: there the tests run at that device's own
/// subgroup size.
pub fn rerun_at_llvmpipe_widths(tests: &[&str]) {
    let name = engine().device_info().name.clone();
    if !name.starts_with("llvmpipe") {
        eprintln!("default device {name} is not llvmpipe: its width cannot be set");
        return;
    }
    let exe = std::env::current_exe().unwrap();
    for (bits, lanes) in [(128, 4), (512, 16)] {
        let out = std::process::Command::new(&exe)
            .args(tests)
            .args(["--exact", "--test-threads", "2"])
            .env("LP_NATIVE_VECTOR_WIDTH", bits.to_string())
            .env("MESA_SHADER_CACHE_DISABLE", "true")
            .env(LANES_VAR, lanes.to_string())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{lanes} lanes:\n{stdout}\n{stderr}");
        let ran = format!("test result: ok. {} passed", tests.len());
        assert!(
            stdout.contains(&ran),
            "{lanes} lanes: not all ran:\n{stdout}"
        );
    }
}

/// Fails the test if the validation layer reported any error.
pub fn assert_no_validation_errors(engine: &Engine) {
    let errors = engine.take_validation_errors();
    assert!(
        errors.is_empty(),
        "{} validation error(s):\n{}",
        errors.len(),
        errors.join("\n")
    );
}

/// xorshift64*: fresh, reproducible random inputs (seed from the test).
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: u32) -> u32 {
        (self.next_u64() >> 33) as u32 % n
    }
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.below(256) as u8).collect()
    }
}

/// A seed that differs per run unless RISKSEG_SEED pins it; printed so a
/// failure can be replayed.
pub fn seed(name: &str) -> u64 {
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

pub fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

pub fn to_bytes_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn to_bytes_u32(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

//! A CPU device's spinners (src/vk/spin.rs): one per CPU at SCHED_IDLE,
//! spinning only while frames are in flight, and without effect on the
//! results. Alone in this test binary, so that no other test's engine
//! spins beside it.

mod common;

use riskseg::{EngineConfig, Params, PixelFormat};

/// The spinner threads of this process: (thread id, scheduling policy,
/// CPU time in clock ticks).
fn spinners() -> Vec<(String, u32, u64)> {
    let mut out = Vec::new();
    for t in std::fs::read_dir("/proc/self/task")
        .expect("/proc/self/task")
        .flatten()
    {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !comm.starts_with("riskseg-spin") {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        // Fields after the name's closing parenthesis: state is field 3, so
        // utime (14), stime (15) and policy (41) are at 11, 12 and 38.
        let rest: Vec<&str> = stat
            .rsplit_once(')')
            .map_or("", |(_, r)| r)
            .split_whitespace()
            .collect();
        let field = |i: usize| rest.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        out.push((
            t.file_name().to_string_lossy().into_owned(),
            field(38) as u32,
            field(11) + field(12),
        ));
    }
    out
}

fn ticks() -> u64 {
    spinners().iter().map(|s| s.2).sum()
}

/// Clock ticks a second (USER_HZ; 100 on Linux).
const HZ: u64 = 100;

#[test]
fn spinners_run_at_idle_priority_only_while_frames_are_in_flight() {
    let engine = common::engine_config(EngineConfig {
        spin: true,
        ..EngineConfig::validated()
    });
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let default = std::env::var("LP_NUM_THREADS").as_deref() != Ok("0");
    let cpu = engine.device_info().device_type == "CPU"
        && engine.device_info().name.starts_with("llvmpipe");
    if !(cpu && cpus >= 2 && default) {
        assert_eq!(
            engine.spinners(),
            0,
            "spinners only for llvmpipe on 2+ CPUs"
        );
        return;
    }
    assert_eq!(engine.spinners(), cpus, "one spinner per CPU");
    let threads = spinners();
    assert_eq!(threads.len(), cpus, "{threads:?}");
    const SCHED_IDLE: u32 = 5;
    for (tid, policy, _) in &threads {
        assert_eq!(*policy, SCHED_IDLE, "spinner {tid} not at SCHED_IDLE");
    }

    // Nothing in flight: they sleep (a spinning one would take a tick of
    // CPU time every 10 ms).
    let idle = |what: &str| {
        let t0 = ticks();
        std::thread::sleep(std::time::Duration::from_millis(500));
        let spent = ticks() - t0;
        assert!(
            spent * 1000 / HZ < 100,
            "spinners took {spent} ticks {what}"
        );
    };
    idle("before any frame");

    let (w, h) = (64u32, 48u32);
    let mut rng = common::Rng::new(common::seed("spinners"));
    let frames: Vec<Vec<u8>> = (0..4)
        .map(|_| (0..w * h * 3).map(|_| rng.next_u64() as u8).collect())
        .collect();
    let mut s = engine
        .create_stream(w, h, &Params::default())
        .expect("stream");
    let mut out = vec![0f32; (w * h) as usize];
    let mut spun = Vec::new();
    for f in &frames {
        s.process_into(f, &mut out).expect("frame");
        spun = out.clone();
    }
    idle("after frames were waited for");

    // Frames left in flight by a dropped stream are waited for and no
    // longer counted.
    for f in &frames[..2] {
        s.submit(f, 3 * w as usize, PixelFormat::Rgb8)
            .expect("submit");
    }
    drop(s);
    idle("after a stream was dropped with frames in flight");
    common::assert_no_validation_errors(&engine);

    // The same results without spinners (the default, unless
    // RISKSEG_SPIN=1 is set).
    let plain = common::engine();
    if std::env::var("RISKSEG_SPIN").as_deref() != Ok("1") {
        assert_eq!(plain.spinners(), 0, "spinners are opt-in");
    }
    let mut s = plain
        .create_stream(w, h, &Params::default())
        .expect("stream");
    for f in &frames {
        s.process_into(f, &mut out).expect("frame");
    }
    assert_eq!(spun, out, "spinning changed a result");
    common::assert_no_validation_errors(&plain);
    drop(s);
    drop(plain);
    drop(engine);
    assert!(spinners().is_empty(), "spinners outlived their engine");
}

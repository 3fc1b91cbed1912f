//! A CPU device's CPUs kept awake while it has work in flight.
//!
//! lavapipe's compute workers and queue thread sleep between dispatches,
//! and a frame is a chain of short dispatches (8 at 320x240, 100–300 µs
//! each). On a VM whose idle vCPUs halt at once (guest halt polling off, as
//! on the machines this was measured on), each wake-up of a halted vCPU
//! waits for the hypervisor to run it again. With spinners on, while frames
//! are in flight one thread per CPU runs on that CPU at the lowest priority
//! Linux has (`SCHED_IDLE`): it only takes time no other thread wants,
//! keeps the vCPU from halting, and yields at once to a woken worker. With
//! nothing in flight the spinners sleep.
//!
//! Off by default: measured on a 2-vCPU VM they made riskseg about 15 %
//! faster end to end at 320x240 while the VM was slow and 11–13 % slower
//! while it was fast (docs/performance.md, "CPUs kept awake"). On with
//! `EngineConfig::spin` or `RISKSEG_SPIN=1`, for the devices whose workers
//! the engine looks for ([`super::workers::worker_cpus`]).
//! Where the machine may be set, the guest's own halt polling is better:
//! at 320x240 it beat the spinners in 10 of 10 pairs, and the spinners
//! cost 10 % on top of it ([`super::workers::guest_halt_poll_ns`]).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};

/// Environment variable that turns the spinners on: `RISKSEG_SPIN=1`.
pub const SPIN_ENV: &str = "RISKSEG_SPIN";

/// Whether spinners are wanted: when `enabled` or `RISKSEG_SPIN=1`.
pub fn wanted(enabled: bool) -> bool {
    enabled || std::env::var(SPIN_ENV).as_deref() == Ok("1")
}

#[derive(Default)]
struct Shared {
    /// Submissions in flight.
    busy: AtomicUsize,
    stop: AtomicBool,
    /// Held to sleep on `wake` and to wake the sleepers, so that no wake-up
    /// is lost between a spinner's check and its sleep.
    lock: Mutex<()>,
    wake: Condvar,
}

/// One spinner thread per CPU, joined on drop.
pub struct Spinners {
    shared: Arc<Shared>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Spinners {
    /// Starts a spinner on each of `cpus` (those that fail to start are
    /// left out).
    pub fn start(cpus: &[usize]) -> Spinners {
        let shared = Arc::new(Shared::default());
        let threads = cpus
            .iter()
            .filter_map(|&cpu| {
                let shared = shared.clone();
                std::thread::Builder::new()
                    .name(format!("riskseg-spin{cpu}"))
                    .spawn(move || spin(&shared, cpu))
                    .ok()
            })
            .collect();
        Spinners { shared, threads }
    }

    /// How many spinners run.
    pub fn count(&self) -> usize {
        self.threads.len()
    }

    /// A submission is in flight.
    pub fn begin(&self) {
        if self.shared.busy.fetch_add(1, Ordering::AcqRel) == 0 {
            let _held = self.shared.lock.lock().unwrap_or_else(|p| p.into_inner());
            self.shared.wake.notify_all();
        }
    }

    /// A submission [`Spinners::begin`] counted has finished (or will never
    /// be waited for).
    pub fn end(&self) {
        // Never below zero, whatever a caller's error path does.
        let _ = self
            .shared
            .busy
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| n.checked_sub(1));
    }
}

impl Drop for Spinners {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        {
            let _held = self.shared.lock.lock().unwrap_or_else(|p| p.into_inner());
            self.shared.wake.notify_all();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl std::fmt::Debug for Spinners {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Spinners")
            .field("count", &self.threads.len())
            .field("busy", &self.shared.busy.load(Ordering::Relaxed))
            .finish()
    }
}

/// The spinner's body: pinned to `cpu` at `SCHED_IDLE`, it spins while
/// anything is in flight and sleeps otherwise.
fn spin(shared: &Shared, cpu: usize) {
    lower_to_idle(cpu);
    loop {
        if shared.stop.load(Ordering::Acquire) {
            return;
        }
        if shared.busy.load(Ordering::Acquire) > 0 {
            // A plain load loop, no PAUSE: a hypervisor's pause-loop
            // exiting could take the vCPU away, the opposite of the point.
            for _ in 0..64 {
                std::hint::black_box(shared.busy.load(Ordering::Relaxed));
            }
            continue;
        }
        let mut held = shared.lock.lock().unwrap_or_else(|p| p.into_inner());
        while shared.busy.load(Ordering::Acquire) == 0 && !shared.stop.load(Ordering::Acquire) {
            held = shared.wake.wait(held).unwrap_or_else(|p| p.into_inner());
        }
    }
}

/// Pins the calling thread to `cpu` and lowers it to `SCHED_IDLE`; where
/// either call fails the thread still spins, which costs only the time no
/// other thread wanted.
fn lower_to_idle(cpu: usize) {
    super::workers::pin_thread(0, cpu);
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: valid parameters for the calling thread (id 0).
        unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spinners_start_count_and_stop() {
        let s = Spinners::start(&[0, 0]);
        assert_eq!(s.count(), 2);
        s.begin();
        s.begin();
        s.end();
        s.end();
        // An extra end stays at zero.
        s.end();
        assert_eq!(s.shared.busy.load(Ordering::Relaxed), 0);
        s.begin();
        drop(s); // joins while busy
    }
}

//! A CPU device's worker threads, one to a CPU.
//!
//! lavapipe (Mesa 22.3) runs each dispatch on a pool of worker threads,
//! one per CPU, that sleep between dispatches; its queue thread wakes them
//! for the next one. Linux often places a woken worker on the waker's CPU,
//! so on a small machine both workers can run one after the other on one
//! CPU while the other idles: a scheduler trace at 320x240 on a 2-vCPU VM
//! showed spells of 2–4 ms with every thread on CPU 0 and CPU 1 halted
//! (docs/performance.md, "Workers one to a CPU"). Pinning worker i to the
//! i-th CPU the process may use rules that out.
//!
//! The workers are found as Mesa 22.3 (and 25.0) creates them, all inside
//! vkCreateDevice: the queue thread, the rasterizer threads (named
//! `llvmpipe-N`), then as many unnamed compute workers, which inherit the
//! creating thread's name. So the workers are the threads that appeared
//! during the device's creation, carry the creator's name and came after
//! the last `llvmpipe-N` (thread ids rise in creation order). Where that
//! shape is not found (another driver or version), nothing is pinned. On
//! one CPU (llvmpipe then starts no workers) or with `LP_NUM_THREADS=0`
//! the engine does not look ([`worker_cpus`]).
//! Engines created at the same time would see each other's threads, so
//! [`pin_created`] serializes the creations it wraps.

use std::sync::Mutex;

/// Environment variable that turns the pinning off: `RISKSEG_PIN_WORKERS=0`.
pub const PIN_WORKERS_ENV: &str = "RISKSEG_PIN_WORKERS";

/// Held across a CPU device's creation and the search for its workers.
static CREATION: Mutex<()> = Mutex::new(());

/// Whether to pin: not when `disabled` or `RISKSEG_PIN_WORKERS=0`. The
/// CPUs to pin to are [`worker_cpus`].
pub fn pin_wanted(disabled: bool) -> bool {
    !disabled && std::env::var(PIN_WORKERS_ENV).as_deref() != Ok("0")
}

/// The CPUs llvmpipe's workers run on: those this process may use, where
/// the device is llvmpipe's (a CPU device named `llvmpipe…`),
/// `LP_NUM_THREADS` is not 0 and there are two or more (llvmpipe starts no
/// workers on one CPU, and there is nothing to spread them over); none
/// otherwise. Pinning and the spinners both use this list.
pub fn worker_cpus(cpu_device: bool, name: &str) -> Vec<usize> {
    let wanted = cpu_device
        && name.starts_with("llvmpipe")
        && std::env::var("LP_NUM_THREADS").as_deref() != Ok("0");
    let cpus = if wanted { allowed_cpus() } else { Vec::new() };
    if cpus.len() >= 2 {
        cpus
    } else {
        Vec::new()
    }
}

/// Runs `create`, the device's creation, inside which the driver starts its
/// threads, and pins the compute workers it started to `cpus` (nothing is
/// looked for if `cpus` is empty); returns what `create` made and how many
/// workers were pinned.
pub fn pin_created<T, E>(
    cpus: &[usize],
    create: impl FnOnce() -> Result<T, E>,
) -> Result<(T, usize), E> {
    if cpus.is_empty() {
        return Ok((create()?, 0));
    }
    let _serial = CREATION.lock().unwrap_or_else(|p| p.into_inner());
    let (before, creator) = (Threads::now(), own_name());
    let made = create()?;
    let found = find_compute_workers(&before, &creator);
    Ok((made, pin(&found, cpus)))
}

/// The process's threads: (thread id, name), by id.
#[derive(Clone, Debug, Default)]
struct Threads(Vec<(i32, String)>);

impl Threads {
    /// The threads now (none where /proc cannot be read).
    fn now() -> Threads {
        let mut out = Vec::new();
        if let Ok(dir) = std::fs::read_dir("/proc/self/task") {
            for entry in dir.flatten() {
                let Some(tid) = entry.file_name().to_str().and_then(|s| s.parse().ok()) else {
                    continue;
                };
                let name = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
                out.push((tid, name.trim_end().to_string()));
            }
        }
        out.sort();
        Threads(out)
    }
}

/// The name threads created by the calling thread inherit.
fn own_name() -> String {
    std::fs::read_to_string("/proc/thread-self/comm")
        .map(|s| s.trim_end().to_string())
        .unwrap_or_default()
}

/// lavapipe's compute workers among the threads in `after` and not in
/// `before`, by the shape described above: the threads with the creator's
/// name after the last `llvmpipe-N`, exactly as many as there are of
/// those; `None` if the threads do not have that shape (yet: a new thread
/// names itself when it starts, so a rasterizer can still carry the
/// creator's name for a moment).
fn compute_workers(before: &Threads, after: &Threads, creator: &str) -> Option<Vec<i32>> {
    let new: Vec<&(i32, String)> = after
        .0
        .iter()
        .filter(|(tid, _)| !before.0.iter().any(|(t, _)| t == tid))
        .collect();
    let rast = new.iter().filter(|(_, n)| is_rasterizer(n)).count();
    let last = new.iter().rposition(|(_, n)| is_rasterizer(n))?;
    let workers: Vec<i32> = new[last + 1..]
        .iter()
        .filter(|(_, n)| n == creator)
        .map(|&&(tid, _)| tid)
        .collect();
    (workers.len() == rast).then_some(workers)
}

/// [`compute_workers`] once the new threads have named themselves: polled
/// for up to 200 ms after the device's creation; empty if the shape never
/// shows.
fn find_compute_workers(before: &Threads, creator: &str) -> Vec<i32> {
    let start = std::time::Instant::now();
    loop {
        if let Some(w) = compute_workers(before, &Threads::now(), creator) {
            return w;
        }
        if start.elapsed() > std::time::Duration::from_millis(200) {
            return Vec::new();
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

fn is_rasterizer(name: &str) -> bool {
    name.strip_prefix("llvmpipe-")
        .is_some_and(|i| !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()))
}

/// The CPUs this process may run on.
#[cfg(target_os = "linux")]
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; sched_getaffinity writes at most
    // its size.
    let mut allowed: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let size = std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: a valid set of `size` bytes.
    if unsafe { libc::sched_getaffinity(0, size, &mut allowed) } != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: cpu < CPU_SETSIZE.
        .filter(|&cpu| unsafe { libc::CPU_ISSET(cpu, &allowed) })
        .collect()
}

#[cfg(not(target_os = "linux"))]
fn allowed_cpus() -> Vec<usize> {
    Vec::new()
}

/// Pins worker i of `workers` to `cpus[i % cpus.len()]`; returns how many
/// were pinned (none where the affinity call fails).
fn pin(workers: &[i32], cpus: &[usize]) -> usize {
    if cpus.is_empty() {
        return 0;
    }
    // A thread that has exited since fails (ESRCH) and is only not counted.
    workers
        .iter()
        .enumerate()
        .filter(|&(i, &tid)| pin_thread(tid, cpus[i % cpus.len()]))
        .count()
}

/// Pins thread `tid` of this process (0: the calling thread) to `cpu`, one
/// of [`worker_cpus`]; false where the call fails.
#[cfg(target_os = "linux")]
pub fn pin_thread(tid: i32, cpu: usize) -> bool {
    // SAFETY: cpu_set_t is plain data.
    let mut one: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: the CPU index came from allowed_cpus, below CPU_SETSIZE.
    unsafe { libc::CPU_SET(cpu, &mut one) };
    // SAFETY: a valid set and a thread id of this process.
    unsafe { libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &one) == 0 }
}

#[cfg(not(target_os = "linux"))]
pub fn pin_thread(_tid: i32, _cpu: usize) -> bool {
    false
}

/// The guest's idle polling where Linux runs as a KVM guest with the
/// `haltpoll` cpuidle driver: how many nanoseconds an idle vCPU polls
/// before it halts (`guest_halt_poll_ns`); `None` with another idle driver,
/// off Linux, or where the files cannot be read. At 0 an idle vCPU halts at
/// once, so every wake-up of a worker between two dispatches waits for the
/// hypervisor: on this project's 2-vCPU VM, at 320x240, the kernel's
/// default of 200,000 ran riskseg 9 to 27 % faster and beat the spinners
/// of src/vk/spin.rs in 10 of 10 pairs (docs/performance.md, "Idle polling
/// of the guest"). A machine setting, which riskseg reports and never
/// changes.
pub fn guest_halt_poll_ns() -> Option<u64> {
    let driver = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver").ok()?;
    let ns = std::fs::read_to_string("/sys/module/haltpoll/parameters/guest_halt_poll_ns").ok()?;
    parse_halt_poll(&driver, &ns)
}

fn parse_halt_poll(driver: &str, ns: &str) -> Option<u64> {
    if driver.trim() != "haltpoll" {
        return None;
    }
    ns.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn threads(list: &[(i32, &str)]) -> Threads {
        Threads(list.iter().map(|&(t, n)| (t, n.to_string())).collect())
    }

    #[test]
    fn workers_are_the_unnamed_threads_after_the_rasterizers() {
        let before = threads(&[(100, "riskseg")]);
        let after = threads(&[
            (100, "riskseg"),
            (102, "riskseg"), // the queue thread, before the rasterizers
            (103, "llvmpipe-0"),
            (104, "llvmpipe-1"),
            (105, "riskseg"),
            (106, "riskseg"),
            (107, "riskseg:disk$0"),
        ]);
        assert_eq!(
            compute_workers(&before, &after, "riskseg"),
            Some(vec![105, 106])
        );
        // Threads that were there before are not the device's.
        assert_eq!(compute_workers(&after, &after, "riskseg"), None);
        // A rasterizer not yet named: not the shape (yet).
        let early = threads(&[
            (100, "riskseg"),
            (102, "riskseg"),
            (103, "llvmpipe-0"),
            (104, "riskseg"),
            (105, "riskseg"),
            (106, "riskseg"),
        ]);
        assert_eq!(compute_workers(&before, &early, "riskseg"), None);
        // No rasterizer threads (another driver): none.
        let gpu = threads(&[(100, "riskseg"), (101, "riskseg"), (102, "riskseg")]);
        assert_eq!(compute_workers(&before, &gpu, "riskseg"), None);
        assert!(!is_rasterizer("llvmpipe-"));
        assert!(!is_rasterizer("llvmpipe-x"));
    }

    #[test]
    fn halt_polling_is_read_only_from_the_haltpoll_driver() {
        assert_eq!(parse_halt_poll("haltpoll\n", "0\n"), Some(0));
        assert_eq!(parse_halt_poll("haltpoll\n", "200000\n"), Some(200_000));
        assert_eq!(parse_halt_poll("intel_idle\n", "0\n"), None);
        assert_eq!(parse_halt_poll("haltpoll\n", "x\n"), None);
    }

    #[test]
    fn threads_now_lists_the_calling_thread() {
        let now = Threads::now();
        let name = own_name();
        assert!(
            now.0.iter().any(|(_, n)| *n == name),
            "{now:?} has no {name:?}"
        );
    }
}

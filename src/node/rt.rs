//! Real-time placement of the node: memory locked against page faults, the
//! physics thread alone on a CPU with every other thread of the process
//! kept off it, SCHED_FIFO priorities. Each is applied when the OS permits
//! and reported (`/diagnostics`, the run report); a refusal never stops the run.

use std::str::FromStr;

/// Which CPU the physics thread gets (`--physics-cpu`, `GEARBOX_PHYSICS_CPU`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PhysicsCpu {
    /// The last CPU the process may use, when it may use two or more.
    #[default]
    Auto,
    /// No pinning: the scheduler places every thread.
    Off,
    /// This CPU; the other threads get the remaining ones.
    Cpu(usize),
}

impl FromStr for PhysicsCpu {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "auto" => Ok(PhysicsCpu::Auto),
            "off" => Ok(PhysicsCpu::Off),
            n => n
                .parse()
                .map(PhysicsCpu::Cpu)
                .map_err(|_| format!("{s:?}: expected auto, off or a CPU number")),
        }
    }
}

/// Whether to lock the process's memory (`--memory-lock`, `GEARBOX_MEMORY_LOCK`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MemoryLock {
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` when permitted.
    #[default]
    Auto,
    Off,
}

impl FromStr for MemoryLock {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "auto" => Ok(MemoryLock::Auto),
            "off" => Ok(MemoryLock::Off),
            _ => Err(format!("{s:?}: expected auto or off")),
        }
    }
}

/// Real-time settings of a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealtimeOptions {
    pub physics_cpu: PhysicsCpu,
    pub memory_lock: MemoryLock,
}

/// What was applied.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct RealtimeSetup {
    /// The CPU the physics thread runs on alone, if pinned.
    pub physics_cpu: Option<usize>,
    /// The CPUs every other thread of the process is restricted to (empty: not restricted).
    pub other_cpus: Vec<usize>,
    /// The placement in words, with the reason when not pinned.
    pub placement: String,
    pub memory_locked: bool,
    /// The memory lock in words, with the reason when not locked.
    pub memory: String,
}

/// Where the threads go, decided from the CPUs this process may use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Placement {
    pub physics: Option<usize>,
    pub others: Vec<usize>,
    pub note: String,
}

/// Decides the placement. `claim(cpu)` tries to take a CPU for this run's
/// physics thread and says whether it was free of other runs' (see
/// [`CpuClaim`]). An explicit CPU the process may not use is an error.
pub fn plan(choice: PhysicsCpu, allowed: &[usize], mut claim: impl FnMut(usize) -> bool) -> Result<Placement, String> {
    let not_pinned = |note: String| Placement {
        physics: None,
        others: Vec::new(),
        note,
    };
    let others_than = |c: usize| -> Vec<usize> { allowed.iter().copied().filter(|&o| o != c).collect() };
    match choice {
        PhysicsCpu::Off => Ok(not_pinned("not pinned (physics CPU off)".into())),
        PhysicsCpu::Auto if allowed.len() < 2 => Ok(not_pinned(format!(
            "not pinned: the process may use only CPU {}",
            cpu_list(allowed)
        ))),
        PhysicsCpu::Auto => {
            // From the last: CPU 0 tends to take more interrupts and housekeeping.
            match allowed.iter().rev().copied().find(|&c| claim(c)) {
                None => Ok(not_pinned(format!(
                    "not pinned: CPUs {} all run another gearbox-sim's physics thread",
                    cpu_list(allowed)
                ))),
                Some(physics) => {
                    let others = others_than(physics);
                    Ok(Placement {
                        physics: Some(physics),
                        note: format!("physics alone on CPU {physics}, other threads on {}", cpu_list(&others)),
                        others,
                    })
                }
            }
        }
        PhysicsCpu::Cpu(c) if !allowed.contains(&c) => Err(format!(
            "physics CPU {c} is not one this process may use ({})",
            cpu_list(allowed)
        )),
        PhysicsCpu::Cpu(c) => {
            let shared = if claim(c) {
                ""
            } else {
                " (shared with another gearbox-sim's physics thread)"
            };
            let others = others_than(c);
            Ok(Placement {
                physics: Some(c),
                note: if others.is_empty() {
                    format!("physics on CPU {c}, shared: the process may use no other{shared}")
                } else {
                    format!(
                        "physics alone on CPU {c}, other threads on {}{shared}",
                        cpu_list(&others)
                    )
                },
                others,
            })
        }
    }
}

/// A run's claim on the CPU of its physics thread: an advisory lock on a
/// file in the temporary directory, released by the OS when the process
/// ends. Several runs on one machine then spread over the CPUs instead of
/// all pinning to the last one.
#[derive(Debug)]
pub struct CpuClaim {
    _file: std::fs::File,
}

impl CpuClaim {
    /// `Ok(None)`: taken by another run. Where no lock can be had at all
    /// (e.g. a read-only temporary directory) the CPU counts as free.
    fn try_take(cpu: usize) -> Result<Option<CpuClaim>, ()> {
        let path = std::env::temp_dir().join(format!("gearbox-sim-physics-cpu-{cpu}.lock"));
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .or_else(|_| std::fs::File::open(&path))
            .map_err(|_| ())?;
        #[cfg(unix)]
        {
            use std::os::fd::AsRawFd;
            // SAFETY: flock on a descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                return if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    Ok(None)
                } else {
                    Err(())
                };
            }
        }
        Ok(Some(CpuClaim { _file: file }))
    }
}

/// "0-3,6" style.
fn cpu_list(cpus: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        out.push(if j > i {
            format!("{}-{}", cpus[i], cpus[j])
        } else {
            cpus[i].to_string()
        });
        i = j + 1;
    }
    out.join(",")
}

/// Prepares the process before its threads start: locks memory, restricts
/// every existing thread (this one included, so every thread started later
/// inherits it) to the non-physics CPUs. The physics thread then calls
/// [`pin_current_thread`].
pub fn prepare(opts: RealtimeOptions) -> Result<(RealtimeSetup, Option<CpuClaim>), String> {
    let mut held = None;
    let placement = plan(opts.physics_cpu, &allowed_cpus(), |cpu| match CpuClaim::try_take(cpu) {
        Ok(Some(c)) => {
            held = Some(c);
            true
        }
        Ok(None) => false,
        Err(()) => true,
    })?;
    let mut setup = RealtimeSetup {
        physics_cpu: placement.physics,
        placement: placement.note.clone(),
        ..Default::default()
    };
    if !placement.others.is_empty() {
        match restrict_process_threads(&placement.others) {
            Ok(()) => setup.other_cpus = placement.others,
            Err(e) => {
                // Keeping the others off is half the point; without it, pinning
                // physics alone would only take its freedom to move away.
                setup.physics_cpu = None;
                setup.placement = format!("not pinned: cannot move the other threads: {e}");
            }
        }
    }
    match opts.memory_lock {
        MemoryLock::Off => setup.memory = "not locked (memory lock off)".into(),
        MemoryLock::Auto => match lock_memory() {
            Ok(()) => {
                setup.memory_locked = true;
                setup.memory = "locked (current and future pages)".into();
            }
            Err(e) => setup.memory = format!("not locked: {e}"),
        },
    }
    Ok((setup, held))
}

/// The CPUs this process may run on, ascending.
pub fn allowed_cpus() -> Vec<usize> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; the call fills it.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) == 0 {
                return (0..libc::CPU_SETSIZE as usize)
                    .filter(|&c| libc::CPU_ISSET(c, &set))
                    .collect();
            }
        }
    }
    let n = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    (0..n).collect()
}

#[cfg(target_os = "linux")]
fn set_affinity(tid: libc::pid_t, cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus.iter().filter(|&&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// Restricts every thread of the process to `cpus`.
fn restrict_process_threads(cpus: &[usize]) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        // The calling thread first: threads it starts later inherit the mask.
        set_affinity(0, cpus).map_err(|e| format!("sched_setaffinity: {e}"))?;
        // Then those already running (the signal handler's, a viewer sink's).
        let tasks = std::fs::read_dir("/proc/self/task").map_err(|e| format!("/proc/self/task: {e}"))?;
        for tid in tasks
            .flatten()
            .filter_map(|t| t.file_name().to_str()?.parse::<libc::pid_t>().ok())
        {
            match set_affinity(tid, cpus) {
                // A thread that ended meanwhile is no concern.
                Ok(()) => {}
                Err(e) if e.raw_os_error() == Some(libc::ESRCH) => {}
                Err(e) => return Err(format!("sched_setaffinity of thread {tid}: {e}")),
            }
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpus;
        Err("thread placement is implemented for Linux only".into())
    }
}

/// Pins the calling thread to `cpu`.
pub fn pin_current_thread(cpu: usize) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        set_affinity(0, &[cpu]).map_err(|e| format!("sched_setaffinity to CPU {cpu}: {e}"))
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpu;
        Err("thread placement is implemented for Linux only".into())
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`, only where it cannot backfire:
/// with a finite RLIMIT_MEMLOCK and no CAP_IPC_LOCK, locking future pages
/// would make allocations beyond the limit fail, so it is not attempted.
fn lock_memory() -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        let mut lim = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: plain syscall filling a valid rlimit.
        let unlimited =
            unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0 && lim.rlim_cur == libc::RLIM_INFINITY;
        if !unlimited && !has_capability(CAP_IPC_LOCK) {
            return Err(format!(
                "no CAP_IPC_LOCK and RLIMIT_MEMLOCK is {} KiB (run as root, or raise `ulimit -l` to unlimited)",
                lim.rlim_cur / 1024
            ));
        }
        // SAFETY: plain syscall.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            Ok(())
        } else {
            Err(format!("mlockall: {}", std::io::Error::last_os_error()))
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("memory locking is implemented for Linux only".into())
    }
}

/// linux/capability.h (not in the libc crate).
#[cfg(target_os = "linux")]
const CAP_IPC_LOCK: u32 = 14;

/// Whether the process has capability `cap` in its effective set.
#[cfg(target_os = "linux")]
fn has_capability(cap: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let hex = s.lines().find_map(|l| l.strip_prefix("CapEff:"))?.trim().to_string();
            u64::from_str_radix(&hex, 16).ok()
        })
        .is_some_and(|mask| mask & (1u64 << cap) != 0)
}

/// Asks for real-time (SCHED_FIFO) scheduling of this thread, so that a busy
/// machine, or a flood of commands on the DDS side, does not delay ticks.
/// Needs root or CAP_SYS_NICE; without it the thread runs at normal priority
/// (reported in /diagnostics as `realtime_priority`).
pub fn raise_priority(priority: i32) -> bool {
    #[cfg(target_os = "linux")]
    {
        // Middle priorities: above normal threads, below kernel helpers.
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscall on the calling thread with a valid param.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = priority;
        false
    }
}

/// Gives up the calling thread's SCHED_FIFO while it leaves its CPU too
/// little idle time, and takes it back once it sleeps again. Linux lets
/// real-time threads run `sched_rt_runtime_us` of every `sched_rt_period_us`
/// (95% by default) and past that throttles them, the DDS threads of this
/// and other nodes included, for up to most of a second: a physics thread
/// that cannot keep up (a real-time factor above what the machine manages)
/// never sleeps and would cause exactly that.
#[derive(Debug)]
pub struct FifoWhileIdle {
    priority: i32,
    /// Whether SCHED_FIFO was granted at the start (only then is it retaken).
    granted: bool,
    fifo: bool,
    /// Most busy share of a window that keeps SCHED_FIFO.
    max_busy: f64,
    window_start: std::time::Instant,
    idle: std::time::Duration,
    yields: u64,
}

/// Windows over which the busy share is judged: short against the
/// kernel's 1 s period, long against a tick.
const FIFO_WINDOW: std::time::Duration = std::time::Duration::from_millis(100);

impl FifoWhileIdle {
    /// Asks for SCHED_FIFO at `priority` for the calling thread.
    pub fn start(priority: i32, now: std::time::Instant) -> Self {
        let granted = raise_priority(priority);
        FifoWhileIdle {
            priority,
            granted,
            fifo: granted,
            max_busy: rt_runtime_share() - 0.05,
            window_start: now,
            idle: std::time::Duration::ZERO,
            yields: 0,
        }
    }

    /// Time the thread spent asleep (a spin-wait is not idle: the kernel
    /// counts it against the budget).
    pub fn slept(&mut self, d: std::time::Duration) {
        self.idle += d;
    }

    /// At the end of each tick; at most one syscall per window. Returns
    /// whether a window ended (the state may then have changed).
    pub fn check(&mut self, now: std::time::Instant) -> bool {
        let span = now.saturating_duration_since(self.window_start);
        if span < FIFO_WINDOW {
            return false;
        }
        let busy = 1.0 - self.idle.as_secs_f64() / span.as_secs_f64();
        match fifo_decision(self.granted, self.fifo, busy, self.max_busy) {
            Some(false) if lower_priority() => {
                self.fifo = false;
                self.yields += 1;
            }
            Some(true) => self.fifo = raise_priority(self.priority),
            _ => {}
        }
        self.window_start = now;
        self.idle = std::time::Duration::ZERO;
        true
    }

    /// Whether the thread holds SCHED_FIFO now.
    pub fn is_fifo(&self) -> bool {
        self.fifo
    }

    /// How often it gave SCHED_FIFO up.
    pub fn yields(&self) -> u64 {
        self.yields
    }
}

/// `Some(new state)` when a window with this busy share should change it.
fn fifo_decision(granted: bool, fifo: bool, busy: f64, max_busy: f64) -> Option<bool> {
    match (fifo, busy > max_busy) {
        (true, true) => Some(false),
        (false, false) if granted => Some(true),
        _ => None,
    }
}

/// `sched_rt_runtime_us / sched_rt_period_us`, at most the kernel's
/// default, 0.95, which also stands where it is unreadable or unlimited
/// (-1, or the runtime the whole period): a thread that never sleeps would
/// then hold its CPU outright and starve every other thread there (a
/// second node published no `/tf` for 60 s on such a machine).
fn rt_runtime_share() -> f64 {
    const DEFAULT: f64 = 0.95;
    let read = |f: &str| -> Option<f64> { std::fs::read_to_string(f).ok()?.trim().parse().ok() };
    match (
        read("/proc/sys/kernel/sched_rt_runtime_us"),
        read("/proc/sys/kernel/sched_rt_period_us"),
    ) {
        (Some(r), Some(p)) if r >= 0.0 && p > 0.0 => (r / p).min(DEFAULT),
        _ => DEFAULT,
    }
}

/// Back to normal (SCHED_OTHER) scheduling of the calling thread.
fn lower_priority() -> bool {
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: plain syscall on the calling thread with a valid param.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) == 0 }
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}

/// Page faults and context switches of the calling thread so far.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct ThreadCounts {
    pub minor_faults: u64,
    pub major_faults: u64,
    /// Preemptions: another thread took the CPU while this one could run.
    pub involuntary_switches: u64,
}

pub fn thread_counts() -> ThreadCounts {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: a zeroed rusage is valid; the call fills it.
        unsafe {
            let mut u: libc::rusage = std::mem::zeroed();
            if libc::getrusage(libc::RUSAGE_THREAD, &mut u) == 0 {
                return ThreadCounts {
                    minor_faults: u.ru_minflt as u64,
                    major_faults: u.ru_majflt as u64,
                    involuntary_switches: u.ru_nivcsw as u64,
                };
            }
        }
    }
    ThreadCounts::default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn free(_: usize) -> bool {
        true
    }

    #[test]
    fn fifo_is_given_up_while_the_thread_hardly_sleeps_and_retaken_after() {
        let max = 0.9;
        assert_eq!(fifo_decision(true, true, 0.95, max), Some(false));
        assert_eq!(fifo_decision(true, true, 0.5, max), None);
        assert_eq!(fifo_decision(true, false, 0.95, max), None);
        assert_eq!(fifo_decision(true, false, 0.5, max), Some(true));
        // Never granted: never asked for again.
        assert_eq!(fifo_decision(false, false, 0.5, max), None);
        // Where the kernel does not throttle, the default budget holds.
        assert!(rt_runtime_share() <= 0.95);
    }

    #[test]
    fn auto_takes_the_last_cpu_and_gives_the_rest_to_the_others() {
        let p = plan(PhysicsCpu::Auto, &[0, 1], free).unwrap();
        assert_eq!((p.physics, p.others.clone()), (Some(1), vec![0]));
        assert_eq!(p.note, "physics alone on CPU 1, other threads on 0");
        let p = plan(PhysicsCpu::Auto, &[0, 1, 2, 3, 6], free).unwrap();
        assert_eq!((p.physics, p.others), (Some(6), vec![0, 1, 2, 3]));
    }

    #[test]
    fn auto_skips_cpus_claimed_by_other_runs() {
        let p = plan(PhysicsCpu::Auto, &[0, 1, 2], |c| c != 2).unwrap();
        assert_eq!((p.physics, p.others), (Some(1), vec![0, 2]));
        let p = plan(PhysicsCpu::Auto, &[0, 1], |_| false).unwrap();
        assert_eq!(p.physics, None);
        assert!(p.note.contains("another gearbox-sim"), "{}", p.note);
    }

    #[test]
    fn one_cpu_or_off_is_not_pinned_and_says_why() {
        let p = plan(PhysicsCpu::Auto, &[3], free).unwrap();
        assert_eq!(p.physics, None);
        assert!(p.note.contains("only CPU 3"), "{}", p.note);
        let p = plan(PhysicsCpu::Off, &[0, 1], free).unwrap();
        assert_eq!((p.physics, p.others.is_empty()), (None, true));
    }

    #[test]
    fn an_explicit_cpu_is_checked_against_the_allowed_ones() {
        let p = plan(PhysicsCpu::Cpu(0), &[0, 1, 2], free).unwrap();
        assert_eq!((p.physics, p.others), (Some(0), vec![1, 2]));
        let e = plan(PhysicsCpu::Cpu(5), &[0, 1], free).unwrap_err();
        assert!(e.contains("CPU 5") && e.contains("0-1"), "{e}");
        let p = plan(PhysicsCpu::Cpu(1), &[1], free).unwrap();
        assert_eq!((p.physics, p.others.is_empty()), (Some(1), true));
        let p = plan(PhysicsCpu::Cpu(1), &[0, 1], |_| false).unwrap();
        assert_eq!(p.physics, Some(1));
        assert!(p.note.contains("shared with another"), "{}", p.note);
    }

    #[test]
    fn a_claimed_cpu_is_taken_once_until_released() {
        // A CPU number no real machine here has, so no real run interferes.
        let first = CpuClaim::try_take(100_000).unwrap();
        assert!(first.is_some());
        assert!(matches!(CpuClaim::try_take(100_000), Ok(None)), "taken twice");
        drop(first);
        assert!(matches!(CpuClaim::try_take(100_000), Ok(Some(_))), "not released");
    }

    #[test]
    fn parses_the_settings() {
        assert_eq!("auto".parse(), Ok(PhysicsCpu::Auto));
        assert_eq!("off".parse(), Ok(PhysicsCpu::Off));
        assert_eq!(" 1".parse(), Ok(PhysicsCpu::Cpu(1)));
        assert!("one".parse::<PhysicsCpu>().is_err());
        assert_eq!("off".parse(), Ok(MemoryLock::Off));
        assert!("on".parse::<MemoryLock>().is_err());
    }
}

//! Real-time plumbing of the loop thread: SCHED_FIFO, mlockall, CPU pinning and
//! absolute-deadline sleeping. Without privileges it warns once and goes on.

use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// What the real-time set-up achieved (for the manifest).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RtSetup {
    pub sched_fifo: bool,
    pub mlocked: bool,
    pub pinned_cpu: Option<i32>,
    /// /dev/cpu_dma_latency held at 0 µs (no deep C-states), as cyclictest does.
    pub cpu_dma_latency_0: bool,
    pub warnings: Vec<String>,
}

/// Applies priority, memory locking and pinning to the calling thread.
pub fn setup(priority: u8, cpu: i32, mlock: bool) -> RtSetup {
    let mut r = RtSetup::default();
    let prio = ThreadPriorityValue::try_from(priority.min(99)).map(ThreadPriority::Crossplatform);
    match prio.map_err(|e| format!("{e:?}")).and_then(|p| {
        set_thread_priority_and_policy(
            thread_native_id(),
            p,
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        )
        .map_err(|e| format!("{e:?}"))
    }) {
        Ok(()) => r.sched_fifo = true,
        Err(e) => r.warnings.push(format!(
            "SCHED_FIFO priority {priority} not granted ({e}); running at normal priority"
        )),
    }
    if mlock {
        // SAFETY: mlockall has no memory-safety preconditions.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            r.mlocked = true;
        } else {
            r.warnings.push(format!(
                "mlockall failed ({}); pages may fault in the loop",
                std::io::Error::last_os_error()
            ));
        }
    }
    r.cpu_dma_latency_0 = hold_cpu_dma_latency_zero();
    if cpu >= 0 {
        // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes inside it.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                r.pinned_cpu = Some(cpu);
            } else {
                r.warnings.push(format!(
                    "pinning to CPU {cpu} failed ({})",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    r
}

/// Writes 0 to /dev/cpu_dma_latency and keeps it open for the life of the process: the
/// kernel's PM QoS then keeps the CPUs out of deep idle states whose exit latency would show
/// up as wake-up lateness.
fn hold_cpu_dma_latency_zero() -> bool {
    use std::io::Write;
    static HELD: std::sync::OnceLock<Option<std::fs::File>> = std::sync::OnceLock::new();
    HELD.get_or_init(|| {
        let mut f = bench_config::fsio::open_existing_for_write(std::path::Path::new(
            "/dev/cpu_dma_latency",
        ))
        .ok()?;
        f.write_all(&0i32.to_ne_bytes()).ok()?;
        Some(f)
    })
    .is_some()
}

/// CLOCK_MONOTONIC now, in nanoseconds.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid out-pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `deadline_ns` (TIMER_ABSTIME).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: ts is valid; EINTR just repeats.
    while unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    } == libc::EINTR
    {}
}

/// The loop's schedule: absolute deadlines one period apart on one clock. After a stall
/// the whole periods that were missed are skipped (counted, never made up in a burst of
/// back-to-back cycles) and the schedule is re-anchored on its own grid.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    next_ns: u64,
    period_ns: u64,
}

/// One wake-up of the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// This cycle's start: the deadline it was scheduled for (after skipping).
    pub deadline_ns: u64,
    pub lateness_ns: u64,
    /// Whole periods skipped before this cycle.
    pub missed: u64,
}

impl Schedule {
    /// A schedule whose first cycle starts at `t0_ns`.
    pub fn new(t0_ns: u64, period_ns: u64) -> Self {
        Self {
            next_ns: t0_ns,
            period_ns: period_ns.max(1),
        }
    }

    /// The next deadline (to sleep until).
    pub fn next_ns(&self) -> u64 {
        self.next_ns
    }

    /// The loop woke at `now_ns`: this cycle's deadline, lateness and skipped periods.
    pub fn arrive(&mut self, now_ns: u64) -> Tick {
        let behind = now_ns.saturating_sub(self.next_ns);
        let missed = behind / self.period_ns;
        self.next_ns += missed * self.period_ns;
        let t = Tick {
            deadline_ns: self.next_ns,
            lateness_ns: now_ns.saturating_sub(self.next_ns),
            missed,
        };
        self.next_ns += self.period_ns;
        t
    }

    /// Whether a cycle that ends at `end_ns` overran its period.
    pub fn overran(&self, end_ns: u64) -> bool {
        end_ns > self.next_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_skips_the_missed_periods_instead_of_bursting() {
        let mut s = Schedule::new(1_000_000, 1_000_000);
        assert_eq!(
            s.arrive(1_000_020),
            Tick {
                deadline_ns: 1_000_000,
                lateness_ns: 20,
                missed: 0
            }
        );
        // stopped for 2 s (SIGSTOP): one cycle skips the 2000 periods it missed and starts on
        // the grid point just before it woke; the next is on the grid again
        let t = s.arrive(2_002_000_500);
        assert_eq!(
            t,
            Tick {
                deadline_ns: 2_002_000_000,
                lateness_ns: 500,
                missed: 2000
            }
        );
        assert_eq!(s.next_ns(), 2_003_000_000);
        let t = s.arrive(2_003_000_010);
        assert_eq!((t.missed, t.lateness_ns), (0, 10), "no catch-up burst");
        assert!(!s.overran(2_003_500_000) && s.overran(2_004_000_001));
    }
}

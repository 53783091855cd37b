//! Real-time plumbing of the nodes' loops: `run.realtime_priority` (SCHED_FIFO) and
//! `run.lock_memory` (mlockall), absolute-deadline periodic waits on CLOCK_MONOTONIC
//! (`clock_nanosleep(TIMER_ABSTIME)` with an optional spin before the deadline), a wake-up
//! latency histogram that never allocates after it is made, and the timing report a node
//! prints when it stops (one `balancebot-timing {json}` line on stdout; tests and the
//! `rt_latency` benchmark, tests/benches/rt_latency.rs, read it).
//!
//! Linux only (the crate's nodes are). Everything here is allocation-free once constructed,
//! so a loop that uses it stays allocation-free.

use params::ParamError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The prefix of the timing report line a node prints on stdout when it stops.
pub const TIMING_LINE_PREFIX: &str = "balancebot-timing";

/// The real-time options every loop node takes in its `run.*` group.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
pub struct RealtimeOptions {
    /// SCHED_FIFO priority of the node (1..=99); 0 leaves the default scheduler.
    pub priority: i32,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page of the node is ever swapped out.
    pub lock_memory: bool,
    /// Spin this long before each periodic deadline instead of sleeping through it, µs.
    pub spin_us: u32,
}

/// The largest accepted `run.spin_us`: a spin is for the last tens of µs, not a busy loop.
pub const MAX_SPIN_US: u32 = 500;

impl RealtimeOptions {
    /// `realtime_priority`, `lock_memory` and `spin_us` as a node's `run.*` group names them.
    pub fn new(priority: i32, lock_memory: bool, spin_us: u32) -> RealtimeOptions {
        RealtimeOptions {
            priority,
            lock_memory,
            spin_us,
        }
    }

    /// Range checks, as [`params::Validate`] reports them (key without the `run.` prefix).
    pub fn validate(&self) -> Result<(), ParamError> {
        let max = fifo_priority_max();
        if self.priority != 0 && !(1..=max).contains(&self.priority) {
            return Err(ParamError::new(
                "realtime_priority",
                format!(
                    "{} is out of range: SCHED_FIFO priorities are 1..={max} (0 = the default scheduler)",
                    self.priority
                ),
            ));
        }
        if self.spin_us > MAX_SPIN_US {
            return Err(ParamError::new(
                "spin_us",
                format!("must be ≤ {MAX_SPIN_US} µs (got {})", self.spin_us),
            ));
        }
        Ok(())
    }

    /// Applies the priority to the calling thread (threads it creates later inherit it: call
    /// it before the DDS participant exists so that RustDDS's threads, which carry the loop's
    /// messages, run at the same priority) and locks memory. The error is one line naming the
    /// parameter and what the system said.
    pub fn apply(&self) -> Result<(), String> {
        if self.priority != 0 {
            set_fifo_priority(self.priority)?;
        }
        if self.lock_memory {
            lock_memory()?;
        }
        Ok(())
    }

    /// The spin before each deadline, ns.
    pub fn spin_ns(&self) -> u64 {
        u64::from(self.spin_us) * 1_000
    }

    /// How the options read in a log line.
    pub fn describe(&self) -> String {
        let priority = if self.priority == 0 {
            "default scheduler".to_string()
        } else {
            format!("SCHED_FIFO {}", self.priority)
        };
        format!(
            "{priority}, memory {}, spin {} µs",
            if self.lock_memory {
                "locked"
            } else {
                "not locked"
            },
            self.spin_us
        )
    }
}

thread_local! {
    static LOOP_THREAD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Marks the calling thread as a node's loop thread once its loop has started (and unmarks
/// it when it ends), so that a test's counting allocator can count the allocations made on
/// it ([`on_loop_thread`]). Costs nothing else.
pub fn mark_loop_thread(on: bool) {
    LOOP_THREAD.with(|flag| flag.set(on));
}

/// Whether the calling thread is a loop thread in its loop ([`mark_loop_thread`]); safe to call
/// from a global allocator (a constant-initialised thread local: no allocation).
pub fn on_loop_thread() -> bool {
    LOOP_THREAD.try_with(|flag| flag.get()).unwrap_or(false)
}

/// The highest SCHED_FIFO priority (99 on Linux).
pub fn fifo_priority_max() -> i32 {
    // SAFETY: a plain query without pointers.
    let max = unsafe { libc::sched_get_priority_max(libc::SCHED_FIFO) };
    if max > 0 { max } else { 99 }
}

fn set_fifo_priority(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let result = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if result == 0 {
        return Ok(());
    }
    let error = std::io::Error::last_os_error();
    Err(match error.raw_os_error() {
        Some(libc::EPERM) => format!(
            "run.realtime_priority: {priority}: SCHED_FIFO not permitted (EPERM): run as root, give the binary CAP_SYS_NICE, or raise RLIMIT_RTPRIO to ≥ {priority} (e.g. `ulimit -r {priority}`)"
        ),
        Some(libc::EINVAL) => format!(
            "run.realtime_priority: {priority}: refused by the kernel (EINVAL): SCHED_FIFO priorities are 1..={}",
            fifo_priority_max()
        ),
        _ => format!("run.realtime_priority: {priority}: sched_setscheduler failed: {error}"),
    })
}

fn lock_memory() -> Result<(), String> {
    // SAFETY: a plain system call without pointers.
    let result = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if result == 0 {
        return Ok(());
    }
    let error = std::io::Error::last_os_error();
    Err(match error.raw_os_error() {
        Some(libc::EPERM) | Some(libc::ENOMEM) => format!(
            "run.lock_memory: mlockall refused ({error}): run as root, give the binary CAP_IPC_LOCK, or raise RLIMIT_MEMLOCK (e.g. `ulimit -l unlimited`)"
        ),
        _ => format!("run.lock_memory: mlockall failed: {error}"),
    })
}

/// Now on CLOCK_MONOTONIC (the clock `std::time::Instant` reads on Linux), ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC with an absolute-deadline
/// `clock_nanosleep(TIMER_ABSTIME)` (a late start does not shift the deadline), waking
/// `spin_ns` early and spinning the rest. Returns early only when a signal interrupts the
/// sleep (so a stop flag is seen at once); callers look at the clock and the flag again.
pub fn sleep_until_ns(deadline_ns: u64, spin_ns: u64) {
    let wake_ns = deadline_ns.saturating_sub(spin_ns);
    if monotonic_ns() < wake_ns {
        let ts = libc::timespec {
            tv_sec: (wake_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (wake_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `ts` is a valid timespec; no remainder is asked for (absolute sleep).
        let result = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if result == libc::EINTR {
            return;
        }
    }
    while monotonic_ns() < deadline_ns {
        std::hint::spin_loop();
    }
}

/// Wake-up latencies (or any durations) in fixed buckets: 1 µs wide up to 10 ms, 100 µs wide
/// up to 1 s, then one overflow bucket; the maximum is exact. Recording never allocates.
#[derive(Clone)]
pub struct LatencyHistogram {
    buckets: Box<[u32]>,
    count: u64,
    max_ns: u64,
}

const FINE_BUCKETS: u64 = 10_000;
const COARSE_BUCKETS: u64 = 9_900;

impl Default for LatencyHistogram {
    fn default() -> Self {
        LatencyHistogram::new()
    }
}

impl fmt::Debug for LatencyHistogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "LatencyHistogram {{ count: {}, p50: {} ns, p99: {} ns, max: {} ns }}",
            self.count,
            self.percentile_ns(50.0),
            self.percentile_ns(99.0),
            self.max_ns
        )
    }
}

impl LatencyHistogram {
    pub fn new() -> LatencyHistogram {
        LatencyHistogram {
            buckets: vec![0; (FINE_BUCKETS + COARSE_BUCKETS + 1) as usize].into_boxed_slice(),
            count: 0,
            max_ns: 0,
        }
    }

    fn bucket(ns: u64) -> usize {
        let us = ns / 1_000;
        let index = if us < FINE_BUCKETS {
            us
        } else {
            FINE_BUCKETS + ((us - FINE_BUCKETS) / 100).min(COARSE_BUCKETS)
        };
        index as usize
    }

    /// The lower edge of bucket `index`, ns.
    fn bucket_floor_ns(index: usize) -> u64 {
        let index = index as u64;
        if index < FINE_BUCKETS {
            index * 1_000
        } else {
            (FINE_BUCKETS + (index - FINE_BUCKETS) * 100) * 1_000
        }
    }

    /// Empties the histogram, keeping its buckets (allocation-free).
    pub fn clear(&mut self) {
        self.buckets.fill(0);
        self.count = 0;
        self.max_ns = 0;
    }

    pub fn record(&mut self, ns: u64) {
        let bucket = &mut self.buckets[Self::bucket(ns)];
        *bucket = bucket.saturating_add(1);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// The `p`-th percentile (0..=100), as the lower edge of its bucket (the exact maximum for
    /// 100); 0 when nothing was recorded.
    pub fn percentile_ns(&self, p: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        if p >= 100.0 {
            return self.max_ns;
        }
        let rank = ((p / 100.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (index, &n) in self.buckets.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return Self::bucket_floor_ns(index).min(self.max_ns);
            }
        }
        self.max_ns
    }

    /// How many recorded values were at least `ns` (to bucket resolution).
    pub fn at_least(&self, ns: u64) -> u64 {
        let from = Self::bucket(ns);
        self.buckets[from..].iter().map(|&n| u64::from(n)).sum()
    }

    /// Non-empty buckets as (lower edge µs, count), for a histogram print.
    pub fn nonzero_buckets_us(&self) -> Vec<(u64, u32)> {
        self.buckets
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(i, &n)| (Self::bucket_floor_ns(i) / 1_000, n))
            .collect()
    }

    /// p50 / p99 / max in the timing report's form.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.count,
            p50_us: self.percentile_ns(50.0) as f64 / 1e3,
            p99_us: self.percentile_ns(99.0) as f64 / 1e3,
            max_us: self.max_ns as f64 / 1e3,
            over_100us: self.at_least(100_000),
            over_1ms: self.at_least(1_000_000),
        }
    }
}

/// Percentiles of a [`LatencyHistogram`], µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub over_100us: u64,
    pub over_1ms: u64,
}

impl fmt::Display for LatencySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
            self.p50_us, self.p99_us, self.max_us
        )
    }
}

/// The longest a wake-up or a publish call may take before it is logged as a stall event, ns.
pub const STALL_NS: u64 = 1_000_000;

/// How many stall events a [`StallLog`] keeps (the first ones; the rest are only counted).
pub const STALL_LOG_CAPACITY: usize = 256;

/// One wake-up or call that took longer than [`STALL_NS`]: when it started on CLOCK_MONOTONIC
/// and how long it took, so that a test can see whether other processes were stopped at the
/// same moment (the machine) or only this one (the code).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct StallEvent {
    pub start_ns: u64,
    pub length_ns: u64,
    /// 0: a late wake-up; 1 + i: a call of publisher `i` that did not wait; 1001 + i: one that
    /// waited inside DDS (a voluntary context switch).
    pub kind: u32,
}

impl StallEvent {
    pub const WAKE: u32 = 0;
    pub const PUBLISH: u32 = 1;
    pub const PUBLISH_WAITED: u32 = 1001;

    /// Whether the event was a publish call that waited inside DDS.
    pub fn waited_in_publish(&self) -> bool {
        self.kind >= Self::PUBLISH_WAITED
    }

    /// Whether `[start, start+length]` of the two overlap, with `slack_ns` either side.
    pub fn overlaps(&self, other: &StallEvent, slack_ns: u64) -> bool {
        let (a0, a1) = (self.start_ns, self.start_ns + self.length_ns);
        let (b0, b1) = (other.start_ns, other.start_ns + other.length_ns);
        a0 <= b1 + slack_ns && b0 <= a1 + slack_ns
    }
}

/// The first [`STALL_LOG_CAPACITY`] stall events of a loop, in a buffer made up front.
#[derive(Clone, Debug)]
pub struct StallLog {
    events: Box<[StallEvent]>,
    len: usize,
    total: u64,
}

impl Default for StallLog {
    fn default() -> Self {
        StallLog {
            events: vec![StallEvent::default(); STALL_LOG_CAPACITY].into_boxed_slice(),
            len: 0,
            total: 0,
        }
    }
}

impl StallLog {
    /// Logs `[start, start+length]` of `kind` if it is longer than [`STALL_NS`].
    pub fn note(&mut self, start_ns: u64, length_ns: u64, kind: u32) {
        if length_ns <= STALL_NS {
            return;
        }
        self.total += 1;
        if self.len < self.events.len() {
            self.events[self.len] = StallEvent {
                start_ns,
                length_ns,
                kind,
            };
            self.len += 1;
        }
    }

    pub fn events(&self) -> &[StallEvent] {
        &self.events[..self.len]
    }

    /// Forgets every event, keeping the buffer (allocation-free).
    pub fn clear(&mut self) {
        self.len = 0;
        self.total = 0;
    }

    /// Events seen, including those past the capacity.
    pub fn total(&self) -> u64 {
        self.total
    }
}

/// A fixed-rate loop on CLOCK_MONOTONIC: cycle `k`'s deadline is `start + k·period`. Waits
/// are absolute ([`sleep_until_ns`]), the latency of every wake-up (time awake after the
/// deadline) goes into a histogram, and cycles whose deadline passed before the loop got to
/// them are counted as missed.
#[derive(Clone, Debug)]
pub struct Periodic {
    start_ns: u64,
    period_ns: u64,
    spin_ns: u64,
    cycle: u64,
    missed: u64,
    wake_latency: LatencyHistogram,
    stalls: StallLog,
}

impl Periodic {
    /// Cycle 0 is due at `start_ns`.
    pub fn new(start_ns: u64, period_ns: u64, spin_ns: u64) -> Periodic {
        Periodic {
            start_ns,
            period_ns: period_ns.max(1),
            spin_ns,
            cycle: 0,
            missed: 0,
            wake_latency: LatencyHistogram::new(),
            stalls: StallLog::default(),
        }
    }

    /// Starts over with cycle 0 due at `start_ns`: cycles, missed deadlines, the latency
    /// histogram and the stall log are emptied, their buffers kept, so that a loop thread can
    /// make its `Periodic` before it starts and restart it when its loop does, allocating
    /// nothing then.
    pub fn restart(&mut self, start_ns: u64) {
        self.start_ns = start_ns;
        self.cycle = 0;
        self.missed = 0;
        self.wake_latency.clear();
        self.stalls.clear();
    }

    pub fn deadline_ns(&self) -> u64 {
        self.start_ns + self.period_ns.saturating_mul(self.cycle)
    }

    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    pub fn missed(&self) -> u64 {
        self.missed
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Sleeps until the current cycle's deadline and records how late the wake-up was;
    /// returns the time awake, ns. A deadline already past returns at once (and counts its
    /// lateness too). A signal may end the sleep early: then nothing is recorded and `None`
    /// is returned, so the caller can look at its stop flag and wait again.
    pub fn wait(&mut self) -> Option<u64> {
        let deadline = self.deadline_ns();
        sleep_until_ns(deadline, self.spin_ns);
        let now = monotonic_ns();
        if now < deadline {
            return None;
        }
        self.wake_latency.record(now - deadline);
        self.stalls.note(deadline, now - deadline, StallEvent::WAKE);
        Some(now)
    }

    /// Moves on to the first deadline after `now_ns`; returns how many periods that is (1 on
    /// time, more after missed deadlines, which are counted).
    pub fn advance(&mut self, now_ns: u64) -> u64 {
        let elapsed = now_ns.saturating_sub(self.start_ns);
        let due = elapsed / self.period_ns + 1;
        let next = due.max(self.cycle + 1);
        let skipped = next - self.cycle;
        self.missed += skipped - 1;
        self.cycle = next;
        skipped
    }

    pub fn wake_latency(&self) -> &LatencyHistogram {
        &self.wake_latency
    }

    /// Late wake-ups (over [`STALL_NS`]) with their times.
    pub fn stalls(&self) -> &StallLog {
        &self.stalls
    }
}

/// The calling thread's context switches so far (`getrusage(RUSAGE_THREAD)`, one system call):
/// a call during which `voluntary` grows gave the processor away, i.e. waited (a lock, a
/// condition variable, a full pipe); one during which only `involuntary` grows was preempted;
/// a thread whose whole machine was stopped counts neither.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ContextSwitches {
    /// It gave the processor away: waited (a lock, a condition variable, a full pipe).
    pub voluntary: u64,
    /// The scheduler took the processor from it (preempted by another thread).
    pub involuntary: u64,
}

pub fn context_switches() -> ContextSwitches {
    // SAFETY: an all-zero rusage is a valid value to be overwritten.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `usage` is valid for writing.
    unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
    ContextSwitches {
        voluntary: usage.ru_nvcsw as u64,
        involuntary: usage.ru_nivcsw as u64,
    }
}

/// How a loop's publishes of one topic went: each call timed, a call that gave the processor
/// away (a voluntary context switch: it waited inside DDS) counted as blocked, drops (the
/// reliable send window was full, so the sample went to nobody) and failures counted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PublishStats {
    pub topic: String,
    pub calls: u64,
    /// WouldBlock: not sent to anyone (the send window was full).
    pub dropped: u64,
    /// Any other error.
    pub failed: u64,
    /// Longest call, µs (wall clock: includes the machine stopping the thread).
    pub longest_us: f64,
    /// Calls that waited (gave the processor away) inside the publish.
    pub blocked_calls: u64,
    /// Longest of those, µs: the code's own stall, whatever the machine did.
    pub longest_blocked_us: f64,
    /// Calls during which the thread was preempted (an involuntary context switch): their wall
    /// time includes another thread's.
    #[serde(default)]
    pub preempted_calls: u64,
    /// Longest call that was not preempted, µs: the call's own time, waits included — except
    /// when the hypervisor stopped the whole virtual machine, which no thread inside sees.
    #[serde(default)]
    pub longest_unpreempted_us: f64,
    /// Calls that took longer than 1 ms.
    pub over_1ms: u64,
    /// Times the writer was replaced because its send window was full (a reliable reader had
    /// fallen a whole window behind; `LoopPublisher::publish_renewing`).
    #[serde(default)]
    pub renewed: u64,
    /// Longest replacement, µs: making the new writer and dropping the full one (the loop
    /// waits for it; not in `longest_us`).
    #[serde(default)]
    pub longest_renewal_us: f64,
    /// The first calls that took longer than [`STALL_NS`], with their times (`kind` 1: did not
    /// wait, 1001: waited in DDS).
    #[serde(default)]
    pub slow_calls: Vec<StallEvent>,
}

impl PublishStats {
    pub fn new(topic: &str) -> PublishStats {
        PublishStats {
            topic: topic.to_string(),
            ..PublishStats::default()
        }
    }

    /// Records one call that started at `start_ns`, took `elapsed_ns`, did (`blocked`) or did
    /// not give the processor away, and was or was not `preempted`. Allocation-free unless the
    /// call was slow (then at most [`STALL_LOG_CAPACITY`] times in all, into a buffer reserved
    /// up front).
    pub fn record_at(&mut self, start_ns: u64, elapsed_ns: u64, blocked: bool, preempted: bool) {
        self.record(elapsed_ns, blocked);
        if preempted {
            self.preempted_calls += 1;
        } else {
            self.longest_unpreempted_us = self.longest_unpreempted_us.max(elapsed_ns as f64 / 1e3);
        }
        if elapsed_ns > STALL_NS && self.slow_calls.len() < STALL_LOG_CAPACITY {
            if self.slow_calls.capacity() == 0 {
                self.slow_calls.reserve_exact(STALL_LOG_CAPACITY);
            }
            let kind = if blocked {
                StallEvent::PUBLISH_WAITED
            } else {
                StallEvent::PUBLISH
            };
            self.slow_calls.push(StallEvent {
                start_ns,
                length_ns: elapsed_ns,
                kind,
            });
        }
    }

    /// Records one call of `elapsed_ns` that did (`blocked`) or did not give the processor away.
    pub fn record(&mut self, elapsed_ns: u64, blocked: bool) {
        let us = elapsed_ns as f64 / 1e3;
        self.calls += 1;
        self.longest_us = self.longest_us.max(us);
        if blocked {
            self.blocked_calls += 1;
            self.longest_blocked_us = self.longest_blocked_us.max(us);
        }
        if elapsed_ns > 1_000_000 {
            self.over_1ms += 1;
        }
    }
}

/// What a node prints as its `balancebot-timing` line: its loop's cycles, missed deadlines,
/// wake-up latency and every loop publisher's stats.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    pub node: String,
    pub options: String,
    pub cycles: u64,
    pub missed: u64,
    pub wake_latency: LatencySummary,
    /// Extra latency histograms a node keeps (the controller's state-to-command time, …).
    #[serde(default)]
    pub other: Vec<(String, LatencySummary)>,
    pub publishers: Vec<PublishStats>,
    /// The wake-up latency histogram, (lower edge µs, count) of each non-empty bucket.
    #[serde(default)]
    pub wake_histogram_us: Vec<(u64, u32)>,
    /// Late wake-ups over [`STALL_NS`] with their times (the first [`STALL_LOG_CAPACITY`]).
    #[serde(default)]
    pub late_wakeups: Vec<StallEvent>,
}

impl TimingReport {
    /// The one stdout line (`balancebot-timing {json}`).
    pub fn line(&self) -> String {
        format!(
            "{TIMING_LINE_PREFIX} {}",
            serde_json::to_string(self).unwrap_or_else(|_| "{}".to_string())
        )
    }

    /// The report on a `balancebot-timing` line of `text` (the last one), if any.
    pub fn parse(text: &str) -> Option<TimingReport> {
        text.lines()
            .rev()
            .find_map(|l| l.strip_prefix(TIMING_LINE_PREFIX))
            .and_then(|json| serde_json::from_str(json.trim()).ok())
    }

    /// The stats of publisher `topic`.
    pub fn publisher(&self, topic: &str) -> Option<&PublishStats> {
        self.publishers.iter().find(|p| p.topic == topic)
    }

    /// The longest publish call that waited inside DDS, over all publishers, µs.
    pub fn longest_blocked_publish_us(&self) -> f64 {
        self.publishers
            .iter()
            .map(|p| p.longest_blocked_us)
            .fold(0.0, f64::max)
    }

    /// The longest publish call that was not preempted, over all publishers, µs.
    pub fn longest_unpreempted_publish_us(&self) -> f64 {
        self.publishers
            .iter()
            .map(|p| p.longest_unpreempted_us)
            .fold(0.0, f64::max)
    }

    /// The longest publish call over all publishers (wall clock), µs.
    pub fn longest_publish_us(&self) -> f64 {
        self.publishers
            .iter()
            .map(|p| p.longest_us)
            .fold(0.0, f64::max)
    }

    /// Every stall event: late wake-ups and slow publish calls.
    pub fn stall_events(&self) -> Vec<StallEvent> {
        let mut events = self.late_wakeups.clone();
        for p in &self.publishers {
            events.extend_from_slice(&p.slow_calls);
        }
        events.sort_by_key(|e| e.start_ns);
        events
    }

    /// Samples dropped over all publishers.
    pub fn dropped(&self) -> u64 {
        self.publishers.iter().map(|p| p.dropped).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priorities_out_of_range_are_refused_by_name() {
        assert!(RealtimeOptions::default().validate().is_ok());
        assert!(RealtimeOptions::new(80, true, 50).validate().is_ok());
        for bad in [-1, 100, 1000] {
            let error = RealtimeOptions::new(bad, false, 0).validate().unwrap_err();
            assert_eq!(error.key, "realtime_priority");
            assert!(error.to_string().contains("1..=99"), "{error}");
        }
        let error = RealtimeOptions::new(0, false, 501).validate().unwrap_err();
        assert_eq!(error.key, "spin_us");
    }

    #[test]
    fn histogram_percentiles_and_maximum() {
        let mut h = LatencyHistogram::new();
        assert_eq!(h.percentile_ns(50.0), 0);
        for us in 1..=100u64 {
            h.record(us * 1_000 + 300);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.percentile_ns(50.0), 50_000);
        assert_eq!(h.percentile_ns(99.0), 99_000);
        assert_eq!(h.max_ns(), 100_300);
        h.record(25_000_000);
        h.record(5_000_000_000);
        assert_eq!(h.max_ns(), 5_000_000_000);
        assert_eq!(h.percentile_ns(100.0), 5_000_000_000);
        assert_eq!(h.at_least(1_000_000), 2);
        let summary = h.summary();
        assert_eq!((summary.count, summary.over_1ms), (102, 2));
        assert_eq!(h.nonzero_buckets_us().last().unwrap().0, 1_000_000);
    }

    #[test]
    fn periodic_counts_missed_deadlines_and_never_goes_back() {
        let period = 1_000_000;
        let mut p = Periodic::new(10 * period, period, 0);
        assert_eq!(p.deadline_ns(), 10 * period);
        assert_eq!(p.advance(10 * period + 500_000), 1);
        assert_eq!(p.deadline_ns(), 11 * period);
        // woke at 3.2 periods after the start: cycles 1..3 are gone, two of them missed
        assert_eq!(p.advance(10 * period + 3_200_000), 3);
        assert_eq!((p.cycle(), p.missed()), (4, 2));
        assert_eq!(p.advance(0), 1);
        assert_eq!(p.cycle(), 5);
        p.restart(100 * period);
        assert_eq!((p.cycle(), p.missed()), (0, 0));
        assert_eq!(p.deadline_ns(), 100 * period);
        assert_eq!(p.advance(100 * period + 2_500_000), 3);
        assert_eq!((p.cycle(), p.missed()), (3, 2));
    }

    #[test]
    fn absolute_waits_wake_at_the_deadline() {
        let start = monotonic_ns() + 2_000_000;
        let mut p = Periodic::new(start, 1_000_000, 20_000);
        for _ in 0..20 {
            let woke = loop {
                if let Some(now) = p.wait() {
                    break now;
                }
            };
            assert!(woke >= p.deadline_ns());
            p.advance(woke);
        }
        assert_eq!(p.wake_latency().count(), 20);
    }

    #[test]
    fn the_timing_line_round_trips() {
        let mut stats = PublishStats::new("state");
        stats.record_at(5, 2_000_000, true, false);
        stats.record_at(9, 3_000_000, false, true);
        stats.record(10_000, false);
        let report = TimingReport {
            node: "plant_sim".into(),
            cycles: 2,
            publishers: vec![stats],
            ..TimingReport::default()
        };
        let text = format!("other line\n{}\n", report.line());
        let back = TimingReport::parse(&text).unwrap();
        assert_eq!(back, report);
        assert_eq!(back.longest_blocked_publish_us(), 2000.0);
        assert_eq!(back.longest_unpreempted_publish_us(), 2000.0);
        assert_eq!(back.longest_publish_us(), 3000.0);
        let state = back.publisher("state").unwrap();
        assert_eq!((state.over_1ms, state.preempted_calls), (2, 1));
        assert_eq!(state.slow_calls.len(), 2);
    }
}

//! The realtime loop thread allocates nothing once its loop has started (issue 14, section 2).
//!
//! A counting global allocator counts every allocation made while
//! `rosnode::rt::on_loop_thread()` is true, i.e. on plant_sim's loop thread between its
//! `mark_loop_thread(true)` and `mark_loop_thread(false)` (the hold of the initial state and the
//! fixed-rate loop). The node runs in this process (`plant_sim_node::run`, realtime, 1 kHz, 2 s)
//! against a command source on loopback DDS in a domain of its own; the test counts the states
//! it publishes, so a loop that never ran cannot pass, and first checks with a thread of its own
//! that the allocator does count what a marked thread allocates, so a counter that sees nothing
//! cannot pass either. The first allocations found are reported with their backtraces.

use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use balancebot_msgs::{StateEstimate, VoltageCommand};
use rosnode::rt::{mark_loop_thread, on_loop_thread};
use rosnode::topics::{STATE, VOLTAGE_COMMAND};
use rosnode::{DdsConfig, NodeSetup, RosArgs, RosNode, qos};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

struct Counting;

static LOOP_ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static LOOP_BYTES: AtomicU64 = AtomicU64::new(0);
/// Backtraces of the first few counted allocations.
static FIRST: Mutex<Vec<String>> = Mutex::new(Vec::new());
const BACKTRACES_KEPT: u64 = 4;

thread_local! {
    /// Set while this allocator itself records a backtrace (which allocates: not counted).
    static RECORDING: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: every allocation is passed to the system allocator unchanged; the bookkeeping uses
// atomics and const-initialised thread locals, and only allocates (a backtrace) with the
// reentrancy flag set.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if on_loop_thread() && !RECORDING.try_with(|r| r.get()).unwrap_or(true) {
            let n = LOOP_ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
            LOOP_BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
            if n < BACKTRACES_KEPT {
                RECORDING.with(|r| r.set(true));
                let trace = format!(
                    "allocation of {} bytes:\n{}",
                    layout.size(),
                    std::backtrace::Backtrace::force_capture()
                );
                if let Ok(mut first) = FIRST.lock() {
                    first.push(trace);
                }
                RECORDING.with(|r| r.set(false));
            }
        }
        // SAFETY: forwarded as given.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as given.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// This file's one test; its own ROS domain so that no other suite's nodes are heard.
const DOMAIN: u16 = 147;

fn counted() -> (u64, u64) {
    (
        LOOP_ALLOCATIONS.load(Ordering::Relaxed),
        LOOP_BYTES.load(Ordering::Relaxed),
    )
}

#[test]
fn the_realtime_loop_thread_does_not_allocate_after_it_started() {
    // 1. The counter counts: a marked thread that allocates is seen, an unmarked one is not.
    std::thread::spawn(|| {
        let unmarked = std::hint::black_box(vec![1u8; 64]);
        drop(unmarked);
        mark_loop_thread(true);
        let marked = std::hint::black_box(vec![2u8; 64]);
        mark_loop_thread(false);
        drop(marked);
    })
    .join()
    .unwrap();
    let (allocations, bytes) = counted();
    assert_eq!(
        (allocations, bytes),
        (1, 64),
        "the counting allocator must see exactly the one allocation of the marked thread"
    );
    LOOP_ALLOCATIONS.store(0, Ordering::Relaxed);
    LOOP_BYTES.store(0, Ordering::Relaxed);
    FIRST.lock().unwrap().clear();

    // 2. plant_sim realtime in this process, 2 s at 1 kHz after its first command.
    // SAFETY: set before any DDS participant of this process exists; nothing else in this
    // test binary reads the environment concurrently (one test).
    unsafe {
        std::env::set_var("ROS_DOMAIN_ID", DOMAIN.to_string());
        std::env::set_var("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    }
    let plant = std::thread::spawn(|| {
        plant_sim_node::run(
            [
                "plant_sim",
                "--ros-args",
                "-p",
                "run.time_mode:=realtime",
                "-p",
                "run.control_period_s:=0.001",
                "-p",
                "run.duration_s:=2.0",
                "-p",
                "run.command_timeout_s:=0.05",
            ]
            .map(String::from)
            .to_vec(),
        )
    });

    // 3. The command source: a voltage command every millisecond; the plant's states counted.
    let setup = NodeSetup {
        name: "alloc_test_commander".to_string(),
        namespace: "/".to_string(),
        dds: DdsConfig::localhost(DOMAIN),
        service_framing: rosnode::ServiceFraming::from_env(),
        parameters: params::ParameterSet::new(),
    };
    let mut node = RosNode::new(setup, &RosArgs::default()).expect("commander node");
    let commands = node
        .publisher::<VoltageCommand>(VOLTAGE_COMMAND, qos::reliable())
        .expect("voltage_command publisher");
    let states = node
        .subscription::<StateEstimate>(STATE, qos::reliable())
        .expect("state subscription");
    let started = Instant::now();
    let mut states_seen = 0u64;
    let mut newest_stamp = Time::default();
    // The hold publishes one unchanging state; each integrated cycle (under 0.1 V) a new one.
    let mut previous = [f64::NAN; 4];
    let mut integrated = 0u64;
    let mut next = Instant::now();
    while !plant.is_finished() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "plant_sim did not finish its 2 s run within 60 s"
        );
        while let Ok(Some(state)) = rosnode::try_take(&states) {
            states_seen += 1;
            newest_stamp = newest_stamp.max(state.header.stamp);
            let now = [state.position, state.velocity, state.tilt, state.tilt_rate];
            if now != previous && previous.iter().all(|v| !v.is_nan()) {
                integrated += 1;
            }
            previous = now;
        }
        let _ = commands.publish(VoltageCommand {
            header: Header {
                stamp: newest_stamp,
                frame_id: String::new(),
            },
            voltage: 0.1,
            saturated: false,
        });
        next += Duration::from_millis(1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let outcome = plant.join().expect("plant_sim's thread panicked");
    assert!(outcome.is_ok(), "plant_sim failed: {outcome:?}");

    // 4. The loop ran (2,000 cycles; at least 1,500 integrated states heard) and nothing on
    // its thread allocated.
    assert!(
        integrated >= 1_500,
        "only {integrated} integrated states heard ({states_seen} samples in all): the loop did not run long enough to tell"
    );
    let (allocations, bytes) = counted();
    let traces = FIRST.lock().unwrap().join("\n\n");
    assert_eq!(
        allocations, 0,
        "plant_sim's loop thread allocated {allocations} times ({bytes} bytes) after it started; the first ones:\n{traces}"
    );
}

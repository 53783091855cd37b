//! `rosnode::receive` and `rosnode::Waiter` over real loopback DDS (two participants in this
//! process): a wait times out without a sample, wakes for whichever armed subscription gets
//! one, and loses no wake-up over a fast stream.

use balancebot_msgs::StateEstimate;
use balancebot_msgs::builtin_interfaces::Time;
use balancebot_msgs::std_msgs::Header;
use ros2_client::qos::History;
use rosnode::{DdsConfig, NodeSetup, Publisher, RosArgs, RosNode, Subscription, Waiter, qos};
use std::time::{Duration, Instant};

/// Discovery on a loaded 2-core machine.
const DISCOVERY: Duration = Duration::from_secs(30);

/// Domains 175..=178: one per test (they run in parallel), inside this suite's range.
fn node(name: &str, domain: u16) -> RosNode {
    let mut setup = NodeSetup::from_env(name).unwrap();
    setup.dds = DdsConfig::localhost(domain);
    RosNode::new(setup, &RosArgs::default()).unwrap()
}

fn sample(n: u32) -> StateEstimate {
    StateEstimate {
        header: Header::new(Time::from_nanos(i64::from(n) + 1).unwrap(), "test"),
        position: f64::from(n),
        ..StateEstimate::default()
    }
}

/// Publishes `sample(u32::MAX)` until `subscription` has it: the endpoints are matched then.
fn discover(publisher: &Publisher<StateEstimate>, subscription: &Subscription<StateEstimate>) {
    let deadline = Instant::now() + DISCOVERY;
    loop {
        assert!(
            Instant::now() < deadline,
            "no discovery within {DISCOVERY:?}"
        );
        publisher.publish(sample(u32::MAX)).unwrap();
        if let Ok(Some(_)) = rosnode::receive(subscription, Duration::from_millis(20)) {
            break;
        }
    }
    while let Ok(Some(_)) = rosnode::receive(subscription, Duration::from_millis(50)) {}
}

#[test]
fn receive_waits_for_its_timeout_when_nothing_comes() {
    let mut node = node("wait_timeout", 175);
    let subscription = node
        .subscription::<StateEstimate>("quiet", qos::reliable())
        .unwrap();
    let started = Instant::now();
    let got = rosnode::receive(&subscription, Duration::from_millis(150)).unwrap();
    let waited = started.elapsed();
    assert!(got.is_none());
    assert!(
        waited >= Duration::from_millis(150),
        "returned after {waited:?}"
    );
    assert!(waited < Duration::from_secs(2), "returned after {waited:?}");
}

#[test]
fn a_waiter_wakes_for_whichever_armed_subscription_gets_a_sample() {
    let mut sender = node("wait_sender", 176);
    let mut receiver = node("wait_receiver", 176);
    let pub_a = sender
        .publisher::<StateEstimate>("a", qos::reliable())
        .unwrap();
    let pub_b = sender
        .publisher::<StateEstimate>("b", qos::reliable())
        .unwrap();
    let sub_a = receiver
        .subscription::<StateEstimate>("a", qos::reliable())
        .unwrap();
    let sub_b = receiver
        .subscription::<StateEstimate>("b", qos::reliable())
        .unwrap();
    discover(&pub_a, &sub_a);
    discover(&pub_b, &sub_b);

    let waiter = Waiter::new();
    assert!(waiter.take(&sub_a).unwrap().is_none());
    assert!(waiter.take(&sub_b).unwrap().is_none());
    let delay = Duration::from_millis(300);
    let publishing = std::thread::spawn(move || {
        std::thread::sleep(delay);
        let sent = Instant::now();
        pub_b.publish(sample(7)).unwrap();
        (sent, pub_b)
    });
    let started = Instant::now();
    let limit = started + Duration::from_secs(10);
    // Spurious returns are allowed: park again until B has its sample or the limit passes.
    let got = loop {
        waiter.park_until(limit);
        if let Some(message) = waiter.take(&sub_b).unwrap() {
            break Some(message);
        }
        assert!(
            waiter.take(&sub_a).unwrap().is_none(),
            "nothing was sent on a"
        );
        if Instant::now() >= limit {
            break None;
        }
    };
    let woke = Instant::now();
    let (sent, _pub_b) = publishing.join().unwrap();
    assert_eq!(got, Some(sample(7)));
    assert!(woke >= sent);
    // Woken by the sample, not by the 10 s limit (generous for a loaded machine).
    assert!(
        woke - sent < Duration::from_secs(2),
        "woke {:?} after the sample was sent",
        woke - sent
    );
}

#[test]
fn receive_loses_no_wake_up_over_a_fast_stream() {
    let mut sender = node("stream_sender", 177);
    let mut receiver = node("stream_receiver", 177);
    // Keep-all: a receiver descheduled for a while (loaded machine) must not lose samples to a
    // keep-last history, or a lost sample would look like a lost wake-up.
    let profile = qos::reliable().history(History::KeepAll);
    let publisher = sender
        .publisher::<StateEstimate>("stream", profile.clone())
        .unwrap();
    let subscription = receiver
        .subscription::<StateEstimate>("stream", profile)
        .unwrap();
    discover(&publisher, &subscription);

    const COUNT: u32 = 2000;
    let publishing = std::thread::spawn(move || {
        for n in 0..COUNT {
            publisher.publish(sample(n)).unwrap();
            // Bursts and gaps: some samples come while the receiver is busy, some while it
            // is parked.
            if n % 7 == 0 {
                std::thread::sleep(Duration::from_micros(300));
            }
        }
        publisher
    });
    // A lost wake-up leaves a sample waiting until the wait's timeout: a receive that takes
    // the whole 5 s. Anything under 2 s is scheduling on a loaded machine.
    let timeout = Duration::from_secs(5);
    let mut slowest = Duration::ZERO;
    let mut next = 0;
    while next < COUNT {
        let started = Instant::now();
        let got = rosnode::receive(&subscription, timeout).unwrap();
        slowest = slowest.max(started.elapsed());
        match got {
            Some(message) => {
                assert_eq!(message, sample(next), "out of order or lost");
                next += 1;
            }
            None => panic!("nothing for {timeout:?} at sample {next} of {COUNT}"),
        }
    }
    assert!(
        slowest < Duration::from_secs(2),
        "a receive took {slowest:?}: a wake-up was lost"
    );
    let _publisher = publishing.join().unwrap();
}

/// A pipe whose read end a test polls with [`Waiter::wait_fd`].
fn pipe() -> (std::fs::File, std::fs::File) {
    use std::os::fd::FromRawFd;
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors pipe(2) returns; each is owned once below.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
    unsafe {
        (
            std::fs::File::from_raw_fd(fds[0]),
            std::fs::File::from_raw_fd(fds[1]),
        )
    }
}

#[test]
fn wait_fd_wakes_for_the_descriptor_or_an_armed_subscription_and_otherwise_times_out() {
    use std::io::Write;
    use std::os::fd::AsRawFd;
    let mut sender = node("fd_sender", 178);
    let mut receiver = node("fd_receiver", 178);
    let publisher = sender
        .publisher::<StateEstimate>("fd", qos::reliable())
        .unwrap();
    let subscription = receiver
        .subscription::<StateEstimate>("fd", qos::reliable())
        .unwrap();
    discover(&publisher, &subscription);
    let (read_end, mut write_end) = pipe();
    let fd = Some(read_end.as_raw_fd());
    let waiter = Waiter::with_fd().unwrap();

    // Nothing comes: the whole timeout, and the descriptor is not ready.
    assert!(waiter.take(&subscription).unwrap().is_none());
    let started = Instant::now();
    assert!(!waiter.wait_fd(fd, Duration::from_millis(150)).unwrap());
    assert!(started.elapsed() >= Duration::from_millis(150));

    // A sample on the armed subscription ends the wait long before its 10 s.
    let publishing = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        publisher.publish(sample(3)).unwrap();
        publisher
    });
    let started = Instant::now();
    let limit = Duration::from_secs(10);
    let got = loop {
        let ready = waiter.wait_fd(fd, limit).unwrap();
        assert!(!ready, "nothing was written to the pipe");
        if let Some(message) = waiter.take(&subscription).unwrap() {
            break message;
        }
        assert!(started.elapsed() < limit, "no wake-up for the sample");
    };
    assert_eq!(got, sample(3));
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "woken after {:?}",
        started.elapsed()
    );
    let _publisher = publishing.join().unwrap();

    // A byte in the pipe: ready at once.
    write_end.write_all(b"x").unwrap();
    let started = Instant::now();
    assert!(waiter.wait_fd(fd, limit).unwrap());
    assert!(started.elapsed() < Duration::from_secs(3));
}

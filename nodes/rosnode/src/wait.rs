//! Blocking waits on subscriptions that cost nothing while idle: the thread parks until
//! RustDDS wakes it for a new sample, or until its deadline.
//!
//! Why this is race-free: RustDDS's reader stream (`SimpleDataReaderStream::poll_next`) tries
//! to take a sample, and only when there is none stores the task's waker and tries once more
//! before it reports `Pending`; the reader thread adds a sample to the cache first and then
//! takes and wakes the stored waker. So a sample that arrives after the last empty take always
//! finds a waker, and waking it unparks this thread; an unpark that comes before the park
//! leaves the token set and `park_timeout` returns at once. Spurious returns (a stale waker of
//! an earlier wait, an unrelated unpark) only cost one more empty take.

use crate::{LogLevel, RosNode, Subscription};
use futures::Stream;
use ros2_client::ReadError;
use serde::de::DeserializeOwned;
use std::marker::PhantomData;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::pin::pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll, Wake, Waker};
use std::thread::Thread;
use std::time::{Duration, Instant};

/// Wakes by unparking the thread that created it, noting when (CLOCK_MONOTONIC ns) the first
/// wake since the waiter last looked came: when RustDDS had a sample for it.
struct Unpark {
    thread: Thread,
    woken_ns: AtomicU64,
    /// [`Waiter::with_fd`]: an eventfd that each wake-up also makes readable.
    event_fd: Option<OwnedFd>,
}

impl Unpark {
    fn note_and_unpark(&self) {
        let now = crate::rt::monotonic_ns().max(1);
        let _ = self
            .woken_ns
            .compare_exchange(0, now, Ordering::AcqRel, Ordering::Relaxed);
        if let Some(fd) = &self.event_fd {
            let one: u64 = 1;
            // SAFETY: writes the 8 bytes of `one` to an eventfd this struct owns. A full
            // counter (EAGAIN, after 2^64 - 2 wake-ups nobody read) still leaves it readable.
            unsafe { libc::write(fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
        }
        self.thread.unpark();
    }
}

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.note_and_unpark();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        self.note_and_unpark();
    }
}

/// One thread's waits on any number of subscriptions at once: [`Waiter::take`] each of them
/// until it returns `None` (which arms it), then [`Waiter::park_until`].
///
/// Not `Send`: the waker unparks the thread that created the waiter, so only that thread may
/// park on it.
pub struct Waiter {
    waker: Waker,
    unpark: Arc<Unpark>,
    _this_thread_only: PhantomData<*const ()>,
}

impl Default for Waiter {
    fn default() -> Self {
        Waiter::new()
    }
}

impl Waiter {
    /// A waiter for the calling thread.
    pub fn new() -> Waiter {
        Waiter::from_unpark(Unpark {
            thread: std::thread::current(),
            woken_ns: AtomicU64::new(0),
            event_fd: None,
        })
    }

    /// A waiter for the calling thread whose wake-ups also make a file descriptor readable
    /// (an eventfd), so that a loop can wait for its subscriptions and for another descriptor
    /// (a serial port) in one system call: [`Waiter::wait_fd`].
    pub fn with_fd() -> std::io::Result<Waiter> {
        // SAFETY: a plain system call; the descriptor it returns is owned below.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a new descriptor nobody else owns.
        let event_fd = unsafe { OwnedFd::from_raw_fd(fd) };
        Ok(Waiter::from_unpark(Unpark {
            thread: std::thread::current(),
            woken_ns: AtomicU64::new(0),
            event_fd: Some(event_fd),
        }))
    }

    fn from_unpark(unpark: Unpark) -> Waiter {
        let unpark = Arc::new(unpark);
        Waiter {
            waker: Waker::from(Arc::clone(&unpark)),
            unpark,
            _this_thread_only: PhantomData,
        }
    }

    /// When (CLOCK_MONOTONIC ns, [`crate::rt::monotonic_ns`]) a subscription first woke this
    /// waiter since the last call, i.e. when a sample became available; `None` if none did.
    /// The time from there to the sample's handling is the loop's wake-up latency.
    pub fn take_woken_ns(&self) -> Option<u64> {
        match self.unpark.woken_ns.swap(0, Ordering::AcqRel) {
            0 => None,
            ns => Some(ns),
        }
    }

    /// The next sample of `subscription`, or `None` — and then the subscription will unpark
    /// this thread when one arrives. A sample that does not decode is returned as its error
    /// (the subscription is then not armed: take again).
    pub fn take<M: DeserializeOwned + 'static>(
        &self,
        subscription: &Subscription<M>,
    ) -> Result<Option<M>, ReadError> {
        poll_once(subscription, &self.waker)
    }

    /// Parks until a subscription armed by [`Waiter::take`] has a sample, or until `deadline`.
    /// May return early (spuriously): callers take again and decide.
    pub fn park_until(&self, deadline: Instant) {
        let now = Instant::now();
        if deadline > now {
            std::thread::park_timeout(deadline - now);
        }
    }

    /// Waits until `fd` is readable (or hung up, or in error: a read will say which), until a
    /// subscription armed by [`Waiter::take`] has a sample, or for `timeout`, in one `ppoll`;
    /// returns whether `fd` is ready. `None` waits for the subscriptions alone. A signal ends
    /// the wait early (`Ok(false)`), so that a stop flag is seen at once. Needs a waiter made
    /// by [`Waiter::with_fd`] (otherwise only `fd` and the timeout end the wait). Allocates
    /// nothing.
    pub fn wait_fd(&self, fd: Option<RawFd>, timeout: Duration) -> std::io::Result<bool> {
        let events = libc::POLLIN;
        let mut fds = [
            libc::pollfd {
                fd: fd.unwrap_or(-1),
                events,
                revents: 0,
            },
            libc::pollfd {
                fd: self.unpark.event_fd.as_ref().map_or(-1, |f| f.as_raw_fd()),
                events,
                revents: 0,
            },
        ];
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: `fds` is a valid array of 2 pollfd (a negative fd is ignored by the kernel),
        // `ts` a valid timespec, no signal mask.
        let result = unsafe { libc::ppoll(fds.as_mut_ptr(), 2, &ts, std::ptr::null()) };
        if result < 0 {
            let error = std::io::Error::last_os_error();
            return if error.kind() == std::io::ErrorKind::Interrupted {
                Ok(false)
            } else {
                Err(error)
            };
        }
        if fds[1].revents != 0 {
            let mut count: u64 = 0;
            // SAFETY: reads 8 bytes into `count` from the eventfd (non-blocking): resets it.
            unsafe {
                libc::read(fds[1].fd, (&mut count as *mut u64).cast(), 8);
            }
        }
        Ok(fds[0].revents != 0)
    }

    /// Waits up to `timeout` for the next sample of `subscription`.
    pub fn receive<M: DeserializeOwned + 'static>(
        &self,
        subscription: &Subscription<M>,
        timeout: Duration,
    ) -> Result<Option<M>, ReadError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(message) = self.take(subscription)? {
                return Ok(Some(message));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.park_until(deadline);
        }
    }
}

/// One poll of the subscription's sample stream: a sample, or `None` with `waker` stored to be
/// woken for the next one.
fn poll_once<M: DeserializeOwned + 'static>(
    subscription: &Subscription<M>,
    waker: &Waker,
) -> Result<Option<M>, ReadError> {
    let mut context = Context::from_waker(waker);
    let mut stream = pin!(subscription.async_stream());
    match stream.as_mut().poll_next(&mut context) {
        Poll::Ready(Some(Ok((message, _info)))) => Ok(Some(message)),
        Poll::Ready(Some(Err(error))) => Err(error),
        // RustDDS's reader stream never ends; if it did, there is nothing to wait for.
        Poll::Ready(None) | Poll::Pending => Ok(None),
    }
}

/// The next sample of `subscription` if one is there now, without waiting and without arming a
/// wake-up: for loops paced by a clock. Cheaper than ros2-client's `Subscription::take`, which
/// first drains RustDDS's readiness notifications (a read system call each time) that nothing
/// here waits on. It replaces a wake-up a [`Waiter`] armed on the same subscription, so use
/// one or the other on a subscription, not both.
pub fn try_take<M: DeserializeOwned + 'static>(
    subscription: &Subscription<M>,
) -> Result<Option<M>, ReadError> {
    poll_once(subscription, Waker::noop())
}

thread_local! {
    /// The waiter [`receive`] uses, one per thread, so a call allocates nothing.
    static THREAD_WAITER: Waiter = Waiter::new();
}

/// Waits up to `timeout` for the next sample of `subscription`, blocked (no CPU while idle)
/// and woken as the sample arrives. `Duration::ZERO` only takes what is there. A sample that
/// does not decode is returned as the error it is.
pub fn receive<M: DeserializeOwned + 'static>(
    subscription: &Subscription<M>,
    timeout: Duration,
) -> Result<Option<M>, ReadError> {
    THREAD_WAITER.with(|waiter| waiter.receive(subscription, timeout))
}

/// The most samples one [`drain`] takes, so that a flood (of undecodable samples, say) cannot
/// starve a loop; what is left stays queued. A drain that stops there has not armed its
/// subscription: take again before parking.
pub const MAX_SAMPLES_PER_DRAIN: usize = 256;

/// Every sample of `subscription` waiting now, oldest first, at most
/// [`MAX_SAMPLES_PER_DRAIN`]; one that does not decode is logged on `node` (naming `topic`)
/// and dropped. With a `waiter` the subscription is left armed to wake it (unless the drain
/// stopped at the limit); without one nothing is armed ([`try_take`]).
pub fn drain<M: DeserializeOwned + 'static>(
    subscription: &Subscription<M>,
    topic: &str,
    node: &RosNode,
    waiter: Option<&Waiter>,
) -> Vec<M> {
    let mut samples = Vec::new();
    for _ in 0..MAX_SAMPLES_PER_DRAIN {
        let taken = match waiter {
            Some(waiter) => waiter.take(subscription),
            None => try_take(subscription),
        };
        match taken {
            Ok(Some(message)) => samples.push(message),
            Ok(None) => break,
            Err(error) => node.log(
                LogLevel::Warn,
                &format!("{topic}: a sample that does not decode was dropped: {error:?}"),
            ),
        }
    }
    samples
}

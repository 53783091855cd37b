//! The serial link: opening the port raw, reads that return what arrived within a short timeout,
//! and writes of whole frames.
//!
//! The bridge's own port is non-blocking and read and written directly: its loop has already
//! waited for the port to be readable, and serialport's `Read`/`Write` put a `ppoll` of their
//! own before every call (at 1 kHz about two thousand extra system calls a second). A write
//! waits for room only when the port's buffer is full.

use serialport::{ClearBuffer, DataBits, FlowControl, Parity, SerialPort, StopBits, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::time::Duration;

/// Bytes that arrived within the timeout (`Ok(0)`: none), or the error that ends the link.
/// A timeout, `EAGAIN` or `EINTR` is "nothing yet"; anything else (`EIO`, `POLLHUP` once the
/// other end closed) means the link is gone.
pub fn read_available(port: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    match port.read(buf) {
        Ok(n) => Ok(n),
        Err(e)
            if matches!(
                e.kind(),
                ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
            ) =>
        {
            Ok(0)
        }
        Err(e) => Err(e),
    }
}

/// How a write went.
#[derive(Debug)]
pub enum WriteOutcome {
    Sent,
    /// The other end did not take the bytes within the timeout (its buffer is full): the frame
    /// is dropped, as a UART driver with a full FIFO would.
    Dropped,
    /// The link is gone.
    Failed(std::io::Error),
}

/// Writes `bytes` whole, or reports why not.
pub fn write_frame(port: &mut impl Write, bytes: &[u8]) -> WriteOutcome {
    let mut rest = bytes;
    while !rest.is_empty() {
        match port.write(rest) {
            Ok(0) => return WriteOutcome::Dropped,
            Ok(n) => rest = &rest[n..],
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                return WriteOutcome::Dropped;
            }
            Err(e) => return WriteOutcome::Failed(e),
        }
    }
    WriteOutcome::Sent
}

/// The bridge's open serial port (non-blocking).
pub struct SerialLink {
    port: TTYPort,
    timeout: Duration,
}

impl SerialLink {
    /// Opens `path` (a symlink is followed) 8N1, raw, no flow control, exclusive, with reads
    /// that wait at most `timeout`; bytes buffered before the open are discarded, since they
    /// may be hours old.
    pub fn open(path: &str, baud: u32, timeout: Duration) -> Result<SerialLink, String> {
        let port = serialport::new(path, baud)
            .data_bits(DataBits::Eight)
            .parity(Parity::None)
            .stop_bits(StopBits::One)
            .flow_control(FlowControl::None)
            .timeout(timeout)
            .open_native()
            .map_err(|e| format!("opening {path}: {e}"))?;
        port.clear(ClearBuffer::Input)
            .map_err(|e| format!("flushing {path}: {e}"))?;
        set_nonblocking(std::os::fd::AsRawFd::as_raw_fd(&port))
            .map_err(|e| format!("making {path} non-blocking: {e}"))?;
        Ok(SerialLink { port, timeout })
    }

    /// The port's descriptor, for the loop to wait on it together with its DDS readers.
    pub fn raw_fd(&self) -> std::os::fd::RawFd {
        std::os::fd::AsRawFd::as_raw_fd(&self.port)
    }

    /// What the port holds now (`Ok(0)`: nothing), without waiting. End of file (a hung-up
    /// line) is an error: with the port non-blocking, "nothing yet" is `EAGAIN`, never 0, and
    /// the loop's wait would report a hung-up port ready on every pass.
    pub fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let mut port = RawPort {
            fd: self.raw_fd(),
            wait_once: None,
        };
        match read_available(&mut port, buf) {
            Ok(0) if !buf.is_empty() => Err(std::io::Error::new(
                ErrorKind::UnexpectedEof,
                "the line hung up",
            )),
            other => other,
        }
    }

    /// Writes `bytes` whole; a full buffer is waited on for at most the open's timeout, then
    /// what is left of the frame is dropped.
    pub fn write(&mut self, bytes: &[u8]) -> WriteOutcome {
        // At most one wait per frame, so that a stuck line costs one timeout.
        let mut port = RawPort {
            fd: self.raw_fd(),
            wait_once: Some(self.timeout),
        };
        write_frame(&mut port, bytes)
    }
}

/// Plain `read`/`write` on a descriptor somebody else owns. A write that finds the buffer
/// full waits for room once, for `wait_once`, and tries again; after that (or with `None`) it
/// reports `WouldBlock`.
struct RawPort {
    fd: std::os::fd::RawFd,
    wait_once: Option<Duration>,
}

impl Read for RawPort {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        // SAFETY: reads at most `buf.len()` bytes into `buf` from an open descriptor.
        let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            Err(std::io::Error::last_os_error())
        } else {
            Ok(n as usize)
        }
    }
}

impl Write for RawPort {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        loop {
            // SAFETY: writes at most `bytes.len()` bytes of `bytes` to an open descriptor.
            let n = unsafe { libc::write(self.fd, bytes.as_ptr().cast(), bytes.len()) };
            if n >= 0 {
                return Ok(n as usize);
            }
            let e = std::io::Error::last_os_error();
            if e.kind() == ErrorKind::WouldBlock
                && let Some(timeout) = self.wait_once.take()
                && wait_writable(self.fd, timeout)
            {
                continue;
            }
            return Err(e);
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn set_nonblocking(fd: std::os::fd::RawFd) -> std::io::Result<()> {
    // SAFETY: plain fcntl calls on an open descriptor.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Whether `fd` has room to write within `timeout` (an error or a hang-up counts as room: the
/// write that follows reports it).
fn wait_writable(fd: std::os::fd::RawFd, timeout: Duration) -> bool {
    let mut pollfd = libc::pollfd {
        fd,
        events: libc::POLLOUT,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe { libc::ppoll(&mut pollfd, 1, &ts, std::ptr::null()) > 0 }
}

//! The serial link: opening the port raw, reads that return what arrived within a short timeout,
//! and writes of whole frames.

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

/// The bridge's open serial port.
pub struct SerialLink {
    port: TTYPort,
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
        Ok(SerialLink { port })
    }

    /// The port's descriptor, for the loop to wait on it together with its DDS readers.
    pub fn raw_fd(&self) -> std::os::fd::RawFd {
        std::os::fd::AsRawFd::as_raw_fd(&self.port)
    }

    pub fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        read_available(&mut self.port, buf)
    }

    pub fn write(&mut self, bytes: &[u8]) -> WriteOutcome {
        write_frame(&mut self.port, bytes)
    }
}

//! Lines to stdout and stderr that never panic.
//!
//! `println!` panics when its stream is gone ("failed printing to stdout: Broken pipe"), which
//! is what a node's stdout is once the launcher that reads it has died: Rust ignores SIGPIPE, so
//! the write fails with EPIPE instead of ending the process. A node must go on (its signal
//! handling, or its parent-death signal, stops it cleanly and finishes its files), so every
//! line a node binary prints goes through here and a failed write is dropped.

use std::fmt;
use std::io::Write as _;

/// One line to stdout, flushed (a launcher reads it as it comes: ready and summary lines).
pub fn out(line: fmt::Arguments<'_>) {
    let mut stdout = std::io::stdout().lock();
    let _ = stdout.write_fmt(format_args!("{line}\n"));
    let _ = stdout.flush();
}

/// One line to stderr.
pub fn err(line: fmt::Arguments<'_>) {
    let _ = std::io::stderr().lock().write_fmt(format_args!("{line}\n"));
}

/// `println!` that drops the line when stdout is closed.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => { $crate::console::out(format_args!($($arg)*)) };
}

/// `eprintln!` that drops the line when stderr is closed.
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => { $crate::console::err(format_args!($($arg)*)) };
}

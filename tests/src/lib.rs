//! End-to-end tests of balancebot run as real processes; see `tests/*.rs`.

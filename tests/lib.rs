//! End-to-end tests live in `tests/tests/*.rs`; the Python interop checks in `tests/python/`.

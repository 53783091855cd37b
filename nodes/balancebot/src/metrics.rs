//! Response metrics (placeholder).

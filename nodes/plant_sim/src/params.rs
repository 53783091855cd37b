//! params (placeholder)

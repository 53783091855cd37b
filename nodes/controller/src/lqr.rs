//! lqr (placeholder)

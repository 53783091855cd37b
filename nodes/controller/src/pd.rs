//! pd (placeholder)

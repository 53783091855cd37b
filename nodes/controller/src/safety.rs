//! safety (placeholder)

//! flc (placeholder)

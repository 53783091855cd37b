//! linearize (placeholder)

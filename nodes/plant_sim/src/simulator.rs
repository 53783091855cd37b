//! simulator (placeholder)

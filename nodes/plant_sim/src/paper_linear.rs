//! paper_linear (placeholder)

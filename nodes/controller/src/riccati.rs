//! riccati (placeholder)

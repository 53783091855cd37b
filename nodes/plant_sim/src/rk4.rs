//! rk4 (placeholder)

//! smc (placeholder)

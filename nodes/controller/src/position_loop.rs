//! position_loop (placeholder)

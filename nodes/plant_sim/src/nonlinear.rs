//! nonlinear (placeholder)

//! A controller of your own, in your own crate: [`pole_placement`] is the whole controller (its
//! parameters, the law, and its registry entry). The two binaries register it and are then
//! balancebot's command line (`balancebot-pp`) and controller node (`controller-pp`) with one
//! more controller. The walk-through is `docs/adding-a-controller.md`.

pub mod pole_placement;

pub use pole_placement::POLE_PLACEMENT;

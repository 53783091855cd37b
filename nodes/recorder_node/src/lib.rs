//! balancebot's topics as recordable and replayable channels: the catalogue, topic selection,
//! and type-erased DDS endpoints that move raw CDR samples.
//!
//! ros2-client hands out decoded messages only, so a sample is re-encoded with
//! [`balancebot_msgs::cdr::encode`] on the way into a bag and decoded with
//! [`balancebot_msgs::cdr::decode`] on the way out; both are plain little-endian XCDR1, the
//! bytes every RustDDS publisher of the project puts on the wire.

pub mod catalogue;
pub mod endpoints;
pub mod provenance;
pub mod timing;

pub use catalogue::{CatalogueEntry, Selection, catalogue, entry_for_type};
pub use endpoints::{RawPublisher, RawSample, RawSubscription, advertise, subscribe};

//! Measurement models of the paper.
//!
//! - [`circle`]: S1, the object as its bounding circle; penetration depth (Eq. 5–9).
//! - [`swept_area`]: S2 without contact; intersected area (Eq. 10–13).
//! - [`contact`]: S2 with contact; point and normal likelihood (Eq. 14–15).

pub mod batch;
pub mod circle;
pub mod contact;
pub mod swept_area;

pub use circle::{penetration_depth, AlphaTable, DepthModel};
pub use contact::{Contact, ContactModel, Friction, ReportedPoint, Spurious};
pub use swept_area::{intersected_area, max_sweepable_area, NoContactModel, SweptAreaModel};

//! Measurement models of the paper.
//!
//! - [`circle`]: S1, the object as its bounding circle; penetration depth (Eq. 5–9).
//! - [`swept_area`]: S2 without contact; intersected area (Eq. 10–13).
//! - [`contact`]: S2 with contact; point and normal likelihood (Eq. 14–15).
//! - [`contact3`], [`no_contact3`]: their 6-DOF twins for S3 on a [`Mesh`](crate::geometry::Mesh):
//!   Eq. 14–15 in 3-D with the stop position, and the capsule's depth (Eq. 5–7 generalised)
//!   with blocked starts.

pub mod batch;
pub mod circle;
pub mod contact;
pub mod contact3;
pub mod no_contact3;
pub mod swept_area;
pub mod table;

pub use circle::{penetration_depth, AlphaTable, DepthModel};
pub use contact::{Contact, ContactModel, Friction, ReportedPoint, Spurious};
pub use contact3::{Contact3, ContactModel3};
pub use no_contact3::NoContactModel3;
pub use swept_area::{intersected_area, max_sweepable_area, NoContactModel, SweptAreaModel};
pub use table::{EdgeTouch, PlacedTopProbe, ScalarMeasurement, TableMeasurement, TopProbe};

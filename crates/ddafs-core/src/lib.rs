//! # ddafs-core
//!
//! DOF-Decoupled Active Force Sensing (D-DAFS; Tosi, David, Bruyninckx): localising an
//! object on a table by touch, with a spherical tip and a wrist force-torque sensor.
//!
//! This crate is what a robot controller embeds. It holds no I/O and no simulator:
//!
//! - [`geometry`]: object shapes (convex polygons), the tip's [`Sweep`] (a capsule), and the
//!   exact capsule–polygon intersection area.
//! - [`models`]: the paper's measurement models: penetration depth for S1 (Eq. 5–9),
//!   intersected area for S2 without contact (Eq. 10–13), and the contact point/normal
//!   likelihood (Eq. 14–15).
//! - [`sensing`]: a wrist wrench and a spherical tip's pose turned into a [`Contact`].
//! - [`belief`]: S1's [`GridBelief`] over (x, y) and S2's [`ParticleBelief`] over (x, y, yaw).
//! - [`checkpoint`]: a [`Localizer`], a [`Localizer3`] or a belief as versioned bytes, and back.
//!
//! ```
//! use ddafs_core::prelude::*;
//!
//! let shape = ConvexPolygon::rectangle(0.25, 0.15)?;
//! let table = Bounds::new(0.0, 0.0, 1.0, 1.0)?;
//! let mut grid = GridBelief::new(table, 0.05, &shape, 0.0125)?;
//! // A sweep along y = 0.1 that found nothing rules out the nodes it swept through.
//! let sweep = Sweep::new(Point2::new(0.0, 0.1), Point2::new(1.0, 0.1), 0.0125)?;
//! grid.update(&sweep, None)?;
//! assert!(grid.mean().y > 0.5);
//! # Ok::<(), ddafs_core::DdafsError>(())
//! ```

pub mod belief;
pub mod checkpoint;
pub mod error;
pub mod geometry;
pub mod limits;
pub mod math;
pub mod models;
pub mod observation;
pub mod planning;
pub mod sensing;
pub mod stop_profile;
pub mod task;

pub use belief::{GridBelief, ParticleBelief, ResampleConfig};
pub use error::{DdafsError, Result};
pub use geometry::{Bounds, ConvexPolygon, Sweep};
pub use math::{Point2, Pose2, Real, Vector2};
pub use models::{Contact, ContactModel, DepthModel};
pub use observation::{GuardedSweep, Observation};
pub use task::{Estimate, Localizer, Localizer3, Observation3, SubtaskState, TaskSpec};

/// The types most programs need.
pub mod prelude {
    pub use crate::belief::{GridBelief, ParticleBelief, ResampleConfig, UpdateSummary};
    pub use crate::error::{DdafsError, Result};
    pub use crate::geometry::{Bounds, ConvexPolygon, Sweep};
    pub use crate::math::{Point2, Pose2, Real, Vector2};
    pub use crate::models::{Contact, ContactModel, DepthModel};
    pub use crate::observation::{GuardedSweep, Observation};
    pub use crate::task::{Estimate, Localizer, SubtaskState, TaskSpec};
}

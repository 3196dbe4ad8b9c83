//! The estimators: S1's grid over (x, y), S2's particles over (x, y, yaw), and S3's
//! particles over the 6-DOF pose of a mesh ([`particles3`]).
//!
//! Both hold log weights, evaluate their likelihoods in parallel with rayon, and are
//! transactional: an update that fails (bad input, or every weight vanishing) returns an
//! error and leaves the belief exactly as it was. For a given seed, results are
//! bit-identical whatever the number of threads: per-element work is independent, and
//! every floating-point reduction runs over fixed-size chunks in a fixed order.

pub mod gaussian;
pub mod grid;
pub mod moves;
pub mod particles;
pub mod particles3;
pub mod proposal;
pub mod resample;
pub mod weights;

pub use gaussian::GaussianBelief;
pub use grid::GridBelief;
pub use moves::MoveParticles;
pub use particles::{Evidence, ParticleBelief, UpdateSummary};
pub use particles3::{AnnealConfig, AnnealSummary, Evidence3, Models3, ParticleBelief3};
pub use proposal::GridPrior;
pub use resample::{KldConfig, ResampleConfig};

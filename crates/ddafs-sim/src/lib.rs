//! # ddafs-sim
//!
//! The simulated robot side of ddafs: a table with an object on it, and sensors that
//! execute the estimators' guarded sweeps. ddafs-core never depends on this crate; a real
//! controller takes its place.

pub mod ideal;
pub mod world;

pub use ideal::{IdealSensor, Observation};
pub use world::World;

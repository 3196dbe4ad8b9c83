//! # ddafs-sim
//!
//! The simulated robot side of ddafs: a table with an object on it, and sensors that
//! execute the estimators' guarded sweeps. ddafs-core never depends on this crate; a real
//! controller takes its place. [`record`] writes episodes as MCAP files for Foxglove, reads
//! logs back, replays them through the estimator and draws the belief as PNGs.

pub mod arm;
pub mod batch;
pub mod campaign;
pub mod decoupling;
pub mod episode;
pub mod episode3;
pub mod faults;
pub mod human_experiment;
pub mod ideal;
pub mod ideal3;
pub mod mesh_file;
pub mod record;
pub mod report;
pub mod request;
pub mod robot;
pub mod scenario;
pub mod state;
pub mod state3;
pub mod trials;
pub mod world;

pub use arm::{ArmConfig, ArmRobot};
pub use campaign::{run_campaign, CampaignConfig, CampaignSummary, CellSummary};
pub use ddafs_core::Observation;
pub use episode::{
    run_episode, run_episode_observed, run_episode_with, EpisodeRecord, SweepRecord, SweepStep,
    WrenchSample,
};
pub use episode3::{
    run_episode3, run_episode3_observed, run_plate6, Episode3Record, Plate6Summary, Scenario3,
    Step3,
};
pub use faults::{FaultCounts, Faults};
pub use human_experiment::human_experiment_scene;
pub use ideal::{IdealSensor, StopError};
pub use ideal3::{IdealSensor3, World3};
pub use mesh_file::{read_mesh, MeshFileError, MeshReadOptions};
pub use robot::{IdealRobot, Robot};
pub use scenario::{Scenario, SensorKind};
pub use world::World;

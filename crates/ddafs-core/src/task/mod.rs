//! Tasks, subtasks and the [`Localizer`] that runs them (paper, Section IV-B).

pub mod chain_checks;
pub mod checkpoint;
pub mod checkpoint3;
pub mod checks;
pub mod consistency;
pub mod localizer;
pub mod peak;
pub mod reprobe;
pub mod single_stage;
pub mod spatial;
pub mod spec;
pub mod table;

pub use checkpoint::CheckpointInfo;
pub use checks::ObservationChecks;
pub use consistency::{CollapsePolicy, Consistency, ConsistencySpec, ObservationFit};
pub use localizer::{EventKind, FinishReason};
pub use peak::PeakSearch;
pub use reprobe::{ReprobeSpec, Verdict};
pub use table::{TableAim, TableChain, TableEstimate, TableInfoChoice};

pub use localizer::{Estimate, Event, Localizer, SubtaskState};
pub use spatial::{GuardedSweep3, Localizer3, Observation3, PlateFit};
pub use spec::{
    AnnealSpec, DepthModelSpec, Dof, EstimatorSpec, GeometricModel, Handoff, HandoffPrior, KldSpec,
    Length, MotionSpec, NoContactSpec, PolicySpec, RelativeLength, ResamplingSpec, StopRule,
    SubtaskSpec, TaskSpec, Trigger, ARM_RECTANGLE_FRICTIONLESS_TOML, ARM_RECTANGLE_TOML,
    HUMAN_EXPERIMENT_INFO_TOML, HUMAN_EXPERIMENT_JOINT_TOML, HUMAN_EXPERIMENT_TOML,
    PAPER_RECTANGLE_FIXED_TOML, PAPER_RECTANGLE_INFO_TOML, PAPER_RECTANGLE_TOML,
    PLATE_6DOF_ARM_TOML, PLATE_6DOF_GRID_TOML, PLATE_6DOF_INFO_TOML, PLATE_6DOF_TOML,
    SINGLE_6DOF_TOML,
};
pub use spec::{
    Exploration, FeatureInfoSpec, FeatureSpec, FrictionSpec, PriorSpec, TableChoice, TableEdge,
    TablePriorSpec, TABLE_INFO_TOP_GRID, TABLE_INFO_TOUCHES_PER_SIDE,
};

//! Tasks, subtasks and the [`Localizer`] that runs them (paper, Section IV-B).

pub mod localizer;
pub mod spec;

pub use localizer::{Estimate, Event, Localizer, SubtaskState};
pub use spec::FrictionSpec;
pub use spec::{
    DepthModelSpec, Dof, EstimatorSpec, GeometricModel, Handoff, Length, MotionSpec, NoContactSpec,
    PolicySpec, RelativeLength, ResamplingSpec, StopRule, SubtaskSpec, TaskSpec, Trigger,
    PAPER_RECTANGLE_TOML,
};

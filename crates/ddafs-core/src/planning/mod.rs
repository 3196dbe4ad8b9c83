//! Where to sweep next: the paper's pre-programmed policies and the information-driven one.
//!
//! - [`raster`]: S1's spanning movement over the table (paper V-C.3).
//! - [`open_loop`]: S2's face sequence relative to the current estimate (paper V-D.3).
//! - [`impact`]: where a sweep would stop against one hypothesis (time of impact).
//! - [`info_gain`]: the expected information gain of a sweep (Eq. 2).
//! - [`candidates`]: the face-aimed candidate sweeps (Fig. 7).
//! - [`reward`]: the greedy reward of Eq. 1 and its motion and computation costs.
//! - [`info_policy`]: S2's information-driven policy (Eq. 1, horizon 1).
//! - [`probes3`]: S3's open-loop probes of a mesh's feature points.
//! - [`info3`]: S3's information-driven policy among probes aimed at the mesh's faces.

pub mod candidates;
pub mod impact;
pub mod info3;
pub mod info_gain;
pub mod info_policy;
pub mod open_loop;
pub mod probes3;
pub mod raster;
pub mod reward;

pub use candidates::{Candidate, CandidateSet};
pub use impact::{Impact, ImpactMethod, PreparedSweep};
pub use info3::{face_features, Choice3, FeatureInfoPolicy};
pub use info_gain::{
    expected_information_gain, expected_information_gain_grid, expected_information_gains,
    GainConfig, GainReport,
};
pub use info_policy::{Choice, InfoPolicy};
pub use open_loop::OpenLoopPolicy;
pub use probes3::{auto_features, probe_fits_table, Feature, FeaturePolicy};
pub use raster::RasterPolicy;
pub use reward::{raw_terms, score, MotionCost, RewardTerms, RewardWeights};

//! The task and subtask specifications of D-DAFS (paper, Section IV-B), loadable from TOML.
//!
//! A task names its uncertain DOFs, the contact-sensor noise it assumes, the tip, and a
//! sequence of subtasks. Each subtask gives its target DOFs, geometric model, estimator,
//! motion mode, stop rule, policy and trigger to move on. The object's shape and the table
//! are not part of the task: the caller supplies them, and lengths the paper ties to the
//! object (grid spacing, raster pitch, standoff) are given relative to it.

use serde::{Deserialize, Serialize};

use crate::error::{DdafsError, Result};
use crate::geometry::ConvexPolygon;
use crate::math::Real;
use crate::planning::RewardWeights;

/// A degree of freedom of the object's pose: the planar three, and the three a 6-DOF
/// (mesh) subtask adds (roll, pitch and yaw are fixed-axis X, Y, Z angles, REP 103).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dof {
    /// Position along the table's x axis.
    X,
    /// Position along the table's y axis.
    Y,
    /// Rotation about +z.
    Yaw,
    /// Height of the object's frame (of the surface under it) above the table.
    Z,
    /// Rotation about the table's x axis.
    Roll,
    /// Rotation about the table's y axis.
    Pitch,
    /// The table's offset along the robot's x axis from where the task was told it stands
    /// (`table_x`; the table frame is placed in the robot frame by `table_x`, `table_y`
    /// and `table_yaw`).
    #[serde(rename = "table_x")]
    TableX,
    /// The table's offset along the robot's y axis (`table_y`).
    #[serde(rename = "table_y")]
    TableY,
    /// The table's rotation about the robot's z axis (`table_yaw`).
    #[serde(rename = "table_yaw")]
    TableYaw,
}

impl Dof {
    /// Whether the planar subtasks (S1, S2) can estimate it: x, y and yaw.
    pub fn is_planar(&self) -> bool {
        matches!(self, Dof::X | Dof::Y | Dof::Yaw)
    }

    /// Whether it is one of the table's pose in the robot frame (`table_x`, `table_y`,
    /// `table_yaw`), which only a `table-edges` subtask observes.
    pub fn is_table(&self) -> bool {
        matches!(self, Dof::TableX | Dof::TableY | Dof::TableYaw)
    }

    /// Whether it is an angle (radians; the stop rule's `max_angular` bounds it), else a
    /// length (metres; `max_linear`).
    pub fn is_angular(&self) -> bool {
        matches!(self, Dof::Yaw | Dof::Roll | Dof::Pitch | Dof::TableYaw)
    }

    /// Its name as task files write it.
    pub fn name(&self) -> &'static str {
        match self {
            Dof::X => "x",
            Dof::Y => "y",
            Dof::Yaw => "yaw",
            Dof::Z => "z",
            Dof::Roll => "roll",
            Dof::Pitch => "pitch",
            Dof::TableX => "table_x",
            Dof::TableY => "table_y",
            Dof::TableYaw => "table_yaw",
        }
    }
}

/// A length, absolute or relative to the object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Length {
    /// Metres.
    Metres(Real),
    /// A multiple of an object dimension.
    Relative(RelativeLength),
}

/// A multiple of one of the object's dimensions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum RelativeLength {
    /// Times the object's short side (minimum width).
    ShortSide(Real),
    /// Times the object's bounding radius ρ.
    BoundingRadius(Real),
}

impl Length {
    /// The length in metres for `shape`.
    pub fn resolve(&self, shape: &ConvexPolygon) -> Real {
        match *self {
            Length::Metres(m) => m,
            Length::Relative(RelativeLength::ShortSide(k)) => k * shape.short_side(),
            Length::Relative(RelativeLength::BoundingRadius(k)) => k * shape.bounding_radius(),
        }
    }

    fn validate(&self, field: &str) -> Result<()> {
        let v = match *self {
            Length::Metres(m) => m,
            Length::Relative(RelativeLength::ShortSide(k))
            | Length::Relative(RelativeLength::BoundingRadius(k)) => k,
        };
        if !(v.is_finite() && v > 0.0) {
            return Err(spec_error(
                field,
                format!("must be a positive length, got {v}"),
            ));
        }
        Ok(())
    }
}

/// The object model a subtask's measurement model uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GeometricModel {
    /// The bounding circle of radius ρ (S1; Eq. 5–9).
    BoundingCircle,
    /// The convex polygon itself (S2; Eq. 10–15).
    Polygon,
    /// The triangle mesh on its support plate, in 6-DOF (S3;
    /// [`ParticleBelief3`](crate::belief::ParticleBelief3)).
    Mesh,
    /// The table's four vertical sides, touched by horizontal sweeps below its top
    /// ([`EdgeTouch`](crate::models::EdgeTouch)); observes `table_x`, `table_y` and
    /// `table_yaw`.
    TableEdges,
    /// The table top, the plane the object stands on, touched by vertical probes
    /// ([`TopProbe`](crate::models::TopProbe)); observes its height and tilt, which are the
    /// object's `z`, `roll` and `pitch`.
    SupportPlane,
    /// The table whole: its sides touched by horizontal sweeps and its top by vertical
    /// probes, in one subtask whose Gaussian belief holds the table's pose and its top
    /// together ([`EdgeTouch`](crate::models::EdgeTouch) and
    /// [`PlacedTopProbe`](crate::models::PlacedTopProbe)); observes `table_x`, `table_y`,
    /// `table_yaw`, `z`, `roll` and `pitch`, so that Eq. 1 chooses between the two kinds of
    /// touch (policy `table-touches`).
    Table,
}

impl GeometricModel {
    /// The DOFs the model can observe.
    pub fn observes(&self) -> &'static [Dof] {
        match self {
            GeometricModel::BoundingCircle => &[Dof::X, Dof::Y],
            GeometricModel::Polygon => &[Dof::X, Dof::Y, Dof::Yaw],
            GeometricModel::Mesh => &[Dof::X, Dof::Y, Dof::Z, Dof::Roll, Dof::Pitch, Dof::Yaw],
            GeometricModel::TableEdges => &[Dof::TableX, Dof::TableY, Dof::TableYaw],
            GeometricModel::SupportPlane => &[Dof::Z, Dof::Roll, Dof::Pitch],
            GeometricModel::Table => &[
                Dof::TableX,
                Dof::TableY,
                Dof::TableYaw,
                Dof::Z,
                Dof::Roll,
                Dof::Pitch,
            ],
        }
    }

    /// Whether it is one of the table's models (`table-edges`, `support-plane`, `table`),
    /// whose subtasks come before the object's.
    pub fn is_table(&self) -> bool {
        matches!(
            self,
            GeometricModel::TableEdges | GeometricModel::SupportPlane | GeometricModel::Table
        )
    }
}

/// The α(d) of S1's circle model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DepthModelSpec {
    /// Eq. 9, α = d / ρ (the paper's).
    #[default]
    Linear,
    /// Eq. 8 tabulated for the shape.
    Lut,
}

/// How S2's particles are drawn when the subtask starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Handoff {
    /// The paper's (V-D.1): from the grid posterior with uniform yaw; the triggering
    /// contact is then applied as an ordinary update.
    Grid,
    /// ddafs: importance sampling on the triggering contact
    /// ([`ParticleBelief::from_grid_and_contact`](crate::ParticleBelief::from_grid_and_contact)).
    #[default]
    Contact,
}

/// What the contact hand-off ([`Handoff::Contact`]) takes from S1's grid as its prior over
/// the particles' positions ([`GridPrior`](crate::belief::GridPrior)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum HandoffPrior {
    /// ddafs: the grid's region only; S1's sweeps near the contact then re-weigh the
    /// particles with the exact polygon model.
    #[default]
    Region,
    /// The nodes the grid has not ruled out (uniform over them): loses the true pose when
    /// its cell's node was ruled out, which the paper's coarse spacing allows.
    Support,
    /// The grid posterior's density (the bounding-circle evidence).
    Posterior,
}

/// The no-contact model of a particle subtask.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum NoContactSpec {
    /// Eq. 11–13, `1 − A_int / A_max` (the paper's).
    #[default]
    Linear,
    /// `exp(−A_int / A₀)` with `A₀` this multiple of `2 r σ_P` (the tip's width times the
    /// point noise): `no_contact = { exponential = 1.0 }`.
    Exponential(Real),
}

/// When and how a particle belief is resampled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResamplingSpec {
    /// Resample when the effective sample size falls below this fraction of the particle
    /// count; 0 never resamples (the paper's `paper` mode: pruning only).
    #[serde(default = "default_ess")]
    pub ess_threshold: Real,
    /// Metropolis–Hastings moves after each resampling (0: plain regularisation jitter).
    #[serde(default = "default_moves")]
    pub move_steps: usize,
    /// Scale of the regularisation kernel (1 = the Gaussian-optimal bandwidth).
    #[serde(default = "default_one")]
    pub jitter_scale: Real,
    /// Cap on the kernel, in multiples of the contact noise (σ_P, σ_n).
    #[serde(default = "default_one")]
    pub max_std_noise_scale: Real,
    /// KLD-adaptive particle count after each resampling (Fox 2003,
    /// [`KldConfig`](crate::belief::KldConfig)), at most `count`:
    /// `kld = { epsilon = 0.05 }` (the other fields have defaults). Absent (the default):
    /// the paper's fixed count. Not in the paper; it changes results (see docs/speed.md).
    /// With it, `ess_threshold` is a fraction of the particles held, not of `count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kld: Option<KldSpec>,
    /// Annealed (tempered) updates of the 6-DOF belief (`anneal = { ess = 0.5,
    /// max_stages = 8 }`; [`AnnealConfig`](crate::belief::AnnealConfig)): each sweep's
    /// likelihood enters in stages, with a resampling and moves between them. Absent (the
    /// default): one Bayes update per sweep. `particles-6dof` only; not in the paper, and
    /// it changes results (docs/chains.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anneal: Option<AnnealSpec>,
    /// Which resampled particles make the moves: `"all"` (the default) or `"copies"`, only
    /// the later copies of a particle the resampling selected more than once
    /// ([`MoveParticles`](crate::belief::MoveParticles)). Not in the paper; `"copies"`
    /// changes results (docs/speed.md).
    #[serde(default, skip_serializing_if = "crate::belief::MoveParticles::is_all")]
    pub move_particles: crate::belief::MoveParticles,
    /// Stop the moves once the accepted proposals reach this many per moving particle,
    /// summed over the steps (at most `move_steps`). Absent (the default): always
    /// `move_steps`. Not in the paper; it changes results (docs/speed.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_until_accepted: Option<Real>,
}

/// A 6-DOF particle subtask's annealed updates (`resampling.anneal = { ... }`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnnealSpec {
    /// Each stage takes the largest share of the sweep's log-likelihood that keeps the
    /// effective sample size at or above this fraction of the particles, in (0, 1).
    #[serde(default = "default_ess")]
    pub ess: Real,
    /// The most stages per sweep (the last takes what is left), at least 1.
    #[serde(default = "default_anneal_stages")]
    pub max_stages: usize,
}

fn default_anneal_stages() -> usize {
    8
}

impl AnnealSpec {
    /// Checks `ess` (within (0, 1)) and `max_stages` (1 to
    /// [`MAX_ANNEAL_STAGES`](crate::limits::MAX_ANNEAL_STAGES)); errors name the field
    /// under `prefix`.
    fn validate(&self, prefix: &str) -> Result<()> {
        match self.config().validate() {
            Err(DdafsError::InvalidArgument { name, reason }) => Err(spec_error(
                &format!("{prefix}.{}", name.trim_start_matches("anneal.")),
                reason,
            )),
            other => other,
        }
    }

    /// The belief's settings.
    pub fn config(&self) -> crate::belief::AnnealConfig {
        crate::belief::AnnealConfig {
            ess: self.ess,
            max_stages: self.max_stages,
        }
    }
}

/// The KLD-adaptive particle count of a particle subtask (`resampling.kld = { ... }`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KldSpec {
    /// ε, the bound on the divergence between the particles' histogram and the belief.
    #[serde(default = "default_kld_epsilon")]
    pub epsilon: Real,
    /// The standard normal quantile `z_{1−δ}` of the bound's confidence (2.33: δ = 0.01).
    #[serde(default = "default_kld_z")]
    pub z: Real,
    /// Side of the x and y bins, metres (5 mm: σ_P of the paper's sensor, and the success
    /// threshold).
    #[serde(default = "default_kld_bin_linear")]
    pub bin_linear: Real,
    /// Width of the yaw bins, degrees (5°: about σ_n, and the success threshold).
    #[serde(default = "default_kld_bin_deg")]
    pub bin_angular_deg: Real,
    /// The fewest particles after a resampling. At or above the subtask's `count`, the
    /// count stays `count` (the filter runs exactly as with the fixed count).
    #[serde(default = "default_kld_min")]
    pub min_count: usize,
}

fn default_kld_epsilon() -> Real {
    0.05
}
fn default_kld_z() -> Real {
    2.33
}
fn default_kld_bin_linear() -> Real {
    0.005
}
fn default_kld_bin_deg() -> Real {
    5.0
}
fn default_kld_min() -> usize {
    500
}

impl Default for KldSpec {
    fn default() -> Self {
        Self {
            epsilon: default_kld_epsilon(),
            z: default_kld_z(),
            bin_linear: default_kld_bin_linear(),
            bin_angular_deg: default_kld_bin_deg(),
            min_count: default_kld_min(),
        }
    }
}

impl KldSpec {
    /// The resampler's configuration.
    pub fn config(&self) -> crate::belief::KldConfig {
        crate::belief::KldConfig {
            epsilon: self.epsilon,
            z: self.z,
            bin_linear: self.bin_linear,
            bin_angular: self.bin_angular_deg.to_radians(),
            min_particles: self.min_count,
        }
    }

    /// Checks the fields (a floor above the subtask's particle count is allowed: the count
    /// then stays fixed); errors name the field under `prefix` (e.g.
    /// `subtasks[1].estimator.resampling.kld`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        for (name, v) in [
            ("epsilon", self.epsilon),
            ("z", self.z),
            ("bin_linear", self.bin_linear),
            ("bin_angular_deg", self.bin_angular_deg),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(spec_error(
                    &format!("{prefix}.{name}"),
                    format!("must be positive and finite, got {v}"),
                ));
            }
        }
        let max = crate::limits::MAX_PARTICLES;
        if self.min_count == 0 || self.min_count > max {
            return Err(spec_error(
                &format!("{prefix}.min_count"),
                format!(
                    "must be within [1, MAX_PARTICLES = {max}], got {}",
                    self.min_count
                ),
            ));
        }
        Ok(())
    }
}

fn default_ess() -> Real {
    0.5
}
fn default_moves() -> usize {
    5
}
fn default_one() -> Real {
    1.0
}

impl Default for ResamplingSpec {
    fn default() -> Self {
        Self {
            ess_threshold: default_ess(),
            move_steps: default_moves(),
            jitter_scale: 1.0,
            max_std_noise_scale: 1.0,
            kld: None,
            anneal: None,
            move_particles: crate::belief::MoveParticles::All,
            move_until_accepted: None,
        }
    }
}

impl ResamplingSpec {
    /// Checks the ESS threshold (within [0, 1]), the jitter scale (non-negative) and the
    /// kernel cap (positive); errors name the field under `prefix`. `kld` is checked by
    /// the caller, which knows whether its estimator adapts the count.
    fn validate(&self, prefix: &str) -> Result<()> {
        if !(0.0..=1.0).contains(&self.ess_threshold) {
            return Err(spec_error(
                &format!("{prefix}.ess_threshold"),
                format!("must be within [0, 1], got {}", self.ess_threshold),
            ));
        }
        if !(self.jitter_scale.is_finite() && self.jitter_scale >= 0.0) {
            return Err(spec_error(
                &format!("{prefix}.jitter_scale"),
                format!("must be non-negative, got {}", self.jitter_scale),
            ));
        }
        if !(self.max_std_noise_scale.is_finite() && self.max_std_noise_scale > 0.0) {
            return Err(spec_error(
                &format!("{prefix}.max_std_noise_scale"),
                format!("must be positive, got {}", self.max_std_noise_scale),
            ));
        }
        if let Some(a) = self.move_until_accepted {
            if !(a.is_finite() && a > 0.0) {
                return Err(spec_error(
                    &format!("{prefix}.move_until_accepted"),
                    format!("must be positive and finite, got {a}"),
                ));
            }
        }
        Ok(())
    }

    /// Whether the moves follow the default schedule (every particle, `move_steps` times).
    pub fn default_move_schedule(&self) -> bool {
        self.move_particles.is_all() && self.move_until_accepted.is_none()
    }

    /// The paper's particle filter: prune zero-probability particles, never resample.
    pub fn paper() -> Self {
        Self {
            ess_threshold: 0.0,
            move_steps: 0,
            jitter_scale: 0.0,
            max_std_noise_scale: 1.0,
            kld: None,
            anneal: None,
            move_particles: crate::belief::MoveParticles::All,
            move_until_accepted: None,
        }
    }
}

/// A subtask's estimator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum EstimatorSpec {
    /// S1's grid over (x, y).
    Grid {
        /// Node spacing; must come out smaller than the object's short side.
        spacing: Length,
        /// α(d).
        #[serde(default)]
        depth_model: DepthModelSpec,
    },
    /// S2's particles over (x, y, yaw).
    Particles {
        /// Number of particles.
        count: usize,
        /// How they are drawn at the hand-off.
        #[serde(default)]
        handoff: Handoff,
        /// What the contact hand-off takes from the grid (ignored by the grid hand-off).
        #[serde(default)]
        handoff_prior: HandoffPrior,
        /// How a sweep without contact weighs them.
        #[serde(default)]
        no_contact: NoContactSpec,
        /// Vertex-aware contact normals ([`ContactModel::with_vertex_normals`](crate::ContactModel::with_vertex_normals));
        /// the paper's Eq. 15 compares with face normals only.
        #[serde(default)]
        vertex_normals: bool,
        /// Stop-position evidence: the noise, metres, of where the tip stopped at a contact
        /// ([`ContactModel::with_stop_sigma`](crate::ContactModel::with_stop_sigma)); absent
        /// in the paper, whose Eq. 15 uses the measured contact point only.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stop_sigma: Option<Real>,
        /// Resampling.
        #[serde(default)]
        resampling: ResamplingSpec,
        /// Friction-aware contact normals and points
        /// ([`ContactModel::with_friction`](crate::ContactModel::with_friction)):
        /// `friction = { mu = 0.5 }` (a known μ) or `friction = { min = 0.2, max = 0.6 }` (μ
        /// uniform over the interval), with `point = "frictionless"` (the default: the
        /// sensor reports the sphere point opposite the force) or `"line"` (the line-of-action
        /// wrench model). Absent in the paper (frictionless Eq. 15).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        friction: Option<FrictionSpec>,
        /// Prior probability ε that a contact is spurious (the tip stopped in free space):
        /// the contact likelihood becomes the mixture `(1 − ε) L_contact + ε L_spurious`
        /// ([`ContactModel::with_spurious`](crate::ContactModel::with_spurious)) over the
        /// initial region. 0 (the default) is the paper's pure model; within [0, 1).
        #[serde(default, skip_serializing_if = "is_zero")]
        spurious_contact: Real,
    },
    /// S3's particles over (x, y, z, roll, pitch, yaw) for a mesh
    /// ([`ParticleBelief3`](crate::belief::ParticleBelief3)), drawn from the previous
    /// particle subtask's (x, y, yaw) with the other DOFs from the subtask's `prior`.
    #[serde(rename = "particles-6dof")]
    Particles6 {
        /// Number of particles (S2's are resampled to it at the hand-off).
        count: usize,
        /// λ of the capsule depth model (Eq. 5–7 generalised), metres.
        no_contact_scale: Real,
        /// ε, the floor of the no-contact likelihood, within [0, 1).
        #[serde(default)]
        no_contact_floor: Real,
        /// Stop-position evidence: the noise, metres, of where the tip stopped.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stop_sigma: Option<Real>,
        /// The support plate (the object frame's z = 0 plane) is part of the scene the
        /// models see: the tip can touch it, and a sweep that did not stop did not enter it.
        #[serde(default = "default_true")]
        plate: bool,
        /// Eq. 15's maximum over faces of the joint point–normal likelihood
        /// ([`ContactModel3::with_joint_faces`](crate::models::ContactModel3::with_joint_faces));
        /// `false` scores the closest feature alone.
        #[serde(default = "default_true")]
        joint_faces: bool,
        /// The mesh's signed distance from a grid of this node spacing (metres;
        /// [`DistanceGrid`](crate::geometry::DistanceGrid), trilinear) instead of exact
        /// queries: the no-contact, stop and blocked terms, and the contact's closest
        /// feature (its normal against the grid's gradient; the joint faces stay exact).
        /// Absent: the exact models.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        distance_grid: Option<Real>,
        /// Resampling (`kld` is not used by the 6-DOF belief and is refused).
        #[serde(default)]
        resampling: ResamplingSpec,
    },
    /// A Gaussian over the model's parameters
    /// ([`GaussianBelief`](crate::belief::GaussianBelief)): the maximum a posteriori
    /// estimate of all the subtask's evidence by Gauss–Newton, with its Laplace covariance;
    /// exact for a linear model, and for the table's models (nearly linear) after a few
    /// iterations. For `table-edges` and `support-plane` subtasks.
    LinearGaussian {
        /// The noise, metres, of the tip's stop position, which the models then use instead
        /// of the sensed contact point (whose noise is the task's `sigma_p`). Absent: the
        /// contact point.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stop_sigma: Option<Real>,
        /// Gauss–Newton iterations per update (default 5, from 1 to 50).
        #[serde(default = "default_gauss_newton")]
        iterations: usize,
    },
}

fn default_gauss_newton() -> usize {
    5
}

fn default_true() -> bool {
    true
}

/// The prior range, about zero, of the DOFs a 6-DOF subtask adds to the planar estimate
/// (`prior = { z = [-0.01, 0.01], roll_deg = [-3.0, 3.0], pitch_deg = [-3.0, 3.0] }`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorSpec {
    /// Height of the support surface under the object, metres (lo, hi).
    pub z: [Real; 2],
    /// Roll, degrees (lo, hi).
    pub roll_deg: [Real; 2],
    /// Pitch, degrees (lo, hi).
    pub pitch_deg: [Real; 2],
}

impl PriorSpec {
    /// The ranges as [`ParticleBelief3::from_planar`](crate::belief::ParticleBelief3::from_planar)
    /// takes them: z in metres, roll and pitch in radians.
    pub fn ranges(&self) -> [(Real, Real); 3] {
        [
            (self.z[0], self.z[1]),
            (self.roll_deg[0].to_radians(), self.roll_deg[1].to_radians()),
            (
                self.pitch_deg[0].to_radians(),
                self.pitch_deg[1].to_radians(),
            ),
        ]
    }

    pub(crate) fn validate(&self, field: &str) -> Result<()> {
        for (name, r, cap) in [
            ("z", self.z, 1.0),
            ("roll_deg", self.roll_deg, 90.0),
            ("pitch_deg", self.pitch_deg, 90.0),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(spec_error(
                    &format!("{field}.{name}"),
                    format!("must be a finite range [lo, hi] with lo <= hi, got {r:?}"),
                ));
            }
            if r[0] < -cap || r[1] > cap {
                return Err(spec_error(
                    &format!("{field}.{name}"),
                    format!("{r:?} reaches beyond ±{cap}"),
                ));
            }
        }
        Ok(())
    }
}

/// The prior range of the table's pose in the robot frame, about where the task was told
/// it stands (the `[table]` section: `x = [-0.03, 0.03]`, `y = [...]`, `yaw_deg = [...]`);
/// each DOF is uniform over its range, which the table's subtasks take as a Gaussian of the
/// same mean and variance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TablePriorSpec {
    /// `table_x`, metres (lo, hi).
    pub x: [Real; 2],
    /// `table_y`, metres (lo, hi).
    pub y: [Real; 2],
    /// `table_yaw`, degrees (lo, hi).
    pub yaw_deg: [Real; 2],
}

impl TablePriorSpec {
    /// The ranges of `table_x`, `table_y` (metres) and `table_yaw` (radians).
    pub fn ranges(&self) -> [(Real, Real); 3] {
        [
            (self.x[0], self.x[1]),
            (self.y[0], self.y[1]),
            (self.yaw_deg[0].to_radians(), self.yaw_deg[1].to_radians()),
        ]
    }

    pub(crate) fn validate(&self, field: &str) -> Result<()> {
        for (name, r, cap) in [
            ("x", self.x, 0.5),
            ("y", self.y, 0.5),
            ("yaw_deg", self.yaw_deg, 45.0),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return Err(spec_error(
                    &format!("{field}.{name}"),
                    format!("must be a finite range [lo, hi] with lo <= hi, got {r:?}"),
                ));
            }
            if r[0] < -cap || r[1] > cap {
                return Err(spec_error(
                    &format!("{field}.{name}"),
                    format!("{r:?} reaches beyond ±{cap}"),
                ));
            }
        }
        Ok(())
    }
}

/// One of the table's four sides, table frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TableEdge {
    /// The side at `x = x_min` (outward normal −x).
    XMin,
    /// The side at `x = x_max` (+x).
    XMax,
    /// The side at `y = y_min` (−y).
    YMin,
    /// The side at `y = y_max` (+y).
    YMax,
}

impl TableEdge {
    /// Whether the side runs along the table's x axis (`y-min`, `y-max`): its touches
    /// measure `table_y` and, two or more, `table_yaw`.
    pub fn along_x(&self) -> bool {
        matches!(self, TableEdge::YMin | TableEdge::YMax)
    }
}

/// A feature point of the 6-DOF open-loop policy, object frame: the probe approaches
/// `point` along `-normal`, from `standoff` outside to `depth` inside.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureSpec {
    /// The point on the surface (of the mesh, or of the plate at z = 0), metres.
    pub point: [Real; 3],
    /// The outward surface normal there (any length but zero).
    pub normal: [Real; 3],
}

fn is_zero(v: &Real) -> bool {
    *v == 0.0
}

/// The friction of a particle subtask's contact model (`friction = { ... }` in a task file).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// A known μ (exclusive with `min`/`max`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<Real>,
    /// The smallest μ of a uniform prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<Real>,
    /// The largest μ of a uniform prior.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<Real>,
    /// Which point the sensor reports (`"frictionless"` or `"line"`).
    #[serde(default)]
    pub point: crate::models::contact::ReportedPoint,
    /// The tip may stick inside the friction cone (compliant or force-controlled motion);
    /// false for a stiff position-controlled arm, which always slides.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stick: bool,
    /// One μ shared by every contact, marginalised over this many values across the prior
    /// ([`Friction::with_grid`](crate::models::contact::Friction::with_grid)); 0 (the
    /// default) weighs each contact with the whole interval on its own.
    #[serde(default, skip_serializing_if = "is_zero_usize")]
    pub grid: usize,
}

fn is_zero_usize(v: &usize) -> bool {
    *v == 0
}

impl FrictionSpec {
    /// The model's friction; errors name the field (`field` is its path in the task).
    pub fn build(&self, field: &str) -> Result<crate::models::contact::Friction> {
        use crate::models::contact::Friction;
        let r = match (self.mu, self.min, self.max) {
            (Some(mu), None, None) => Friction::known(mu, self.point),
            (None, Some(lo), Some(hi)) => Friction::new(lo, hi, self.point),
            _ => {
                return Err(spec_error(
                    field,
                    "give either mu, or both min and max".into(),
                ))
            }
        };
        r.and_then(|f| f.with_sticking(self.stick).with_grid(self.grid))
            .map_err(|e| spec_error(field, e.to_string()))
    }
}

/// The motion mode: a guarded point-to-point sweep (the only one the paper uses), or a
/// guarded vertical probe.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MotionSpec {
    /// Guarded point-to-point motion that stops at the first contact.
    Guarded {
        /// Commanded tip speed, metres per second.
        speed: Real,
    },
    /// A guarded vertical move down onto a surface (the support plane's probes), stopping
    /// at the first contact.
    Probe {
        /// Commanded tip speed, metres per second.
        speed: Real,
    },
}

impl MotionSpec {
    /// The commanded tip speed, metres per second.
    pub fn speed(&self) -> Real {
        match self {
            MotionSpec::Guarded { speed } | MotionSpec::Probe { speed } => *speed,
        }
    }
}

/// When a subtask has done its job.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopRule {
    /// Maximum linear uncertainty, metres: `sigmas` standard deviations of the position
    /// along its most uncertain direction must fall within it.
    pub max_linear: Option<Real>,
    /// Maximum angular uncertainty, radians, at `sigmas` standard deviations.
    pub max_angular: Option<Real>,
    /// The confidence, in standard deviations, at which the bounds must hold (1 if absent).
    #[serde(default = "default_one")]
    pub sigmas: Real,
    /// Contacts needed before the uncertainty bounds may end the subtask: a cloud that
    /// collapsed on one or two contacts is not evidence of convergence.
    #[serde(default)]
    pub min_contacts: usize,
    /// Maximum number of sweeps.
    pub max_sweeps: Option<usize>,
    /// Maximum number of sweeps that end in a contact.
    pub max_contacts: Option<usize>,
}

impl Default for StopRule {
    fn default() -> Self {
        Self {
            max_linear: None,
            max_angular: None,
            sigmas: 1.0,
            min_contacts: 0,
            max_sweeps: None,
            max_contacts: None,
        }
    }
}

/// How a subtask chooses its sweeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PolicySpec {
    /// S1's spanning raster (paper V-C.3): columns along y, stepped along x by the pitch.
    Raster {
        /// Column pitch; defaults to the grid's node spacing, as in the paper.
        pitch: Option<Length>,
    },
    /// S2's open-loop face sequence (paper V-D.3): the faces of the current estimate in
    /// order, each approached along its inward normal from a standoff outside it.
    OpenLoop {
        /// Distance of the start outside the estimated face.
        standoff: Length,
        /// How far past the estimated face the sweep runs.
        depth: Length,
    },
    /// S2's information-driven policy (Eq. 1–3): among face-aimed candidates, the sweep
    /// with the best expected information gain against motion and computation cost.
    Info(InfoPolicySpec),
    /// S3's open-loop probes: feature points in the object's frame, each approached along
    /// its inward normal relative to the current (most probable) estimate, in order and
    /// then again, as S2's open-loop policy does with the faces.
    Features {
        /// Distance of the start outside the feature, metres.
        standoff: Real,
        /// How far past the feature the sweep runs, metres.
        depth: Real,
        /// The features; empty (the default) takes the mesh's own
        /// ([`crate::planning::probes3::auto_features`]): points on the plate around the
        /// footprint, on the top surface over it, and on the footprint's sides.
        #[serde(default)]
        features: Vec<FeatureSpec>,
        /// The information-driven choice among the features (Eq. 1–3) instead of their
        /// order; absent (the default), the open-loop order.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        info: Option<FeatureInfoSpec>,
        /// How a single-stage mesh subtask (one with no planar subtask before it) sweeps
        /// until its first contact with the object, as written in task files (see
        /// [`Exploration`]): `"raster"`, S1's boustrophedon over the search region. Absent
        /// (the default), the features are probed from the first sweep. Refused on a mesh
        /// subtask that follows S2, whose particles already place the object.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        explore: Option<String>,
    },
    /// A `table-edges` subtask's touches: `touches` horizontal sweeps at each of `edges`,
    /// spread along it `margin` in from its ends, each aimed square at the side as
    /// currently estimated, from `standoff` beyond three standard deviations of its
    /// position outside it to as far inside, `below_top` under the table top's nominal
    /// height (the tip's centre).
    EdgeTouches {
        /// The sides touched, in order.
        edges: Vec<TableEdge>,
        /// Touches per side (at least 1; two on one side observe `table_yaw`).
        touches: usize,
        /// Metres beyond the side's 3σ band where a sweep starts.
        standoff: Real,
        /// Metres under the top's nominal height that the tip's centre sweeps at.
        below_top: Real,
        /// Metres from a side's ends within which no touch is planned.
        margin: Real,
        /// How the touches are chosen, as task files write it (see [`TableChoice`]):
        /// `"pattern"` (absent, the default) the `touches` spread evenly along each side in
        /// order; `"info"` each touch by Eq. 1 among [`TABLE_INFO_TOUCHES_PER_SIDE`]
        /// candidates along each side.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        choice: Option<String>,
        /// The weights of Eq. 1 for `choice = "info"` (default 1, 0.1, 0.05); refused with
        /// the pattern.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weights: Option<RewardWeights>,
    },
    /// A `support-plane` subtask's vertical probes: `probes` points on the table (its
    /// corners `margin` in, then the middles of its sides, then its centre), each probed
    /// from `standoff` above the top's 3σ band to as far below it.
    TopProbes {
        /// The number of probes (3 to 9).
        probes: usize,
        /// Metres from the table's sides within which no probe is planned.
        margin: Real,
        /// Metres beyond the top's 3σ band where a probe starts and ends.
        standoff: Real,
        /// How the probes are chosen, as task files write it (see [`TableChoice`]):
        /// `"pattern"` (absent, the default) the corners, the middles of the sides and the
        /// centre in order; `"info"` each probe by Eq. 1 among the nodes of a
        /// [`TABLE_INFO_TOP_GRID`]² grid over the top, `margin` in.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        choice: Option<String>,
        /// The weights of Eq. 1 for `choice = "info"` (default 1, 0.1, 0.05); refused with
        /// the pattern.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weights: Option<RewardWeights>,
    },
    /// A joint `table` subtask's touches, each chosen by Eq. 1 (Eq. 3, a horizon of one;
    /// always the information-driven choice) among candidates of both kinds side by side:
    /// [`TABLE_INFO_TOUCHES_PER_SIDE`] horizontal sweeps along each of `edges` (as
    /// `edge-touches` plans them, at the subtask's guarded `motion`) and the nodes of a
    /// [`TABLE_INFO_TOP_GRID`]² grid of vertical probes over the top (as `top-probes` plans
    /// them, at `probe_speed`). The gain is on the subtask's target DOFs, the motion cost the
    /// time at each kind's own speed.
    TableTouches {
        /// The sides that may be touched.
        edges: Vec<TableEdge>,
        /// Touches of the sides planned, in all (1 to 16): with `probes`, the number of
        /// contacts taken before the stop rule may end the subtask (`touches + probes`, of
        /// either kind as Eq. 1 chooses them).
        touches: usize,
        /// Probes of the top planned (3 to 9).
        probes: usize,
        /// Metres beyond a side's, or the top's, 3σ band where a sweep starts.
        standoff: Real,
        /// Metres under the top's estimated height that the tip's centre sweeps the sides at.
        below_top: Real,
        /// Metres from a side's ends within which no touch is planned.
        margin: Real,
        /// Metres from the table's sides within which no probe of the top is planned
        /// (absent: `margin`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        top_margin: Option<Real>,
        /// The vertical probes' speed, metres per second (the sides' is the subtask's
        /// guarded `motion`).
        probe_speed: Real,
        /// The weights of Eq. 1 (default 1, 0.1, 0.05).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        weights: Option<RewardWeights>,
    },
}

/// The candidate touches per side of an `edge-touches` policy with `choice = "info"`,
/// spread evenly from `margin` to `margin` in from the side's ends.
pub const TABLE_INFO_TOUCHES_PER_SIDE: usize = 9;

/// The nodes per axis of the grid of candidate probes of a `top-probes` policy with
/// `choice = "info"` (`margin` in from the table's sides).
pub const TABLE_INFO_TOP_GRID: usize = 5;

/// How a table subtask's policy (`edge-touches`, `top-probes`) chooses its touches: the
/// `choice` field.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TableChoice {
    /// `"pattern"` (the default): the fixed pattern, in order.
    #[default]
    Pattern,
    /// `"info"`: the greedy choice of Eq. 1–3 among the candidates, the expected
    /// information gain on the subtask's target DOFs against the motion cost
    /// ([`TableChain`](crate::task::TableChain)).
    Info,
}

impl TableChoice {
    /// Every choice, in the order errors list them.
    pub const ALL: [TableChoice; 2] = [TableChoice::Pattern, TableChoice::Info];

    /// The name task files give it.
    pub fn as_str(self) -> &'static str {
        match self {
            TableChoice::Pattern => "pattern",
            TableChoice::Info => "info",
        }
    }

    /// The choice named `name`; an unknown name is an error naming `field` and the known
    /// names.
    pub fn parse(field: &str, name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|c| c.as_str() == name)
            .ok_or_else(|| {
                spec_error(
                    field,
                    format!(
                        "unknown choice {name:?}; expected {}",
                        Self::ALL
                            .iter()
                            .map(|c| format!("{:?}", c.as_str()))
                            .collect::<Vec<_>>()
                            .join(" or ")
                    ),
                )
            })
    }
}

/// S3's information-driven choice among its probes
/// ([`crate::planning::FeatureInfoPolicy`]): candidates are the features and, with
/// `faces`, a point on each planar face of the mesh; the gain (Eq. 2) is estimated from a
/// systematic sub-sample of the particles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureInfoSpec {
    /// Particles the gain is estimated from (default 256).
    #[serde(default = "default_info_hypotheses")]
    pub hypotheses: usize,
    /// Also aim candidates at the mesh's planar faces (default true).
    #[serde(default = "default_true")]
    pub faces: bool,
    /// The weights of Eq. 1 (default 1, 0.1, 0.05).
    #[serde(default)]
    pub weights: RewardWeights,
    /// Candidates whose chance of a blocked start exceeds this are dropped (default 0.2).
    #[serde(default = "default_info_max_blocked")]
    pub max_blocked: Real,
}

/// How a single-stage mesh subtask explores before its first contact with the object (the
/// `features` policy's `explore` field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exploration {
    /// `"raster"`: S1's boustrophedon raster over the search region (the task's
    /// `initial_region`, or the table), its columns one footprint short side apart, swept at
    /// the planar sweep height (`planar_height`) over the plate as estimated.
    Raster,
}

impl Exploration {
    /// Every exploration, in the order errors list them.
    pub const ALL: [Exploration; 1] = [Exploration::Raster];

    /// The name task files give it.
    pub fn as_str(self) -> &'static str {
        match self {
            Exploration::Raster => "raster",
        }
    }

    /// The exploration named `name`; an unknown name is an error naming `field` and the
    /// known names.
    pub fn parse(field: &str, name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|e| e.as_str() == name)
            .ok_or_else(|| {
                spec_error(
                    field,
                    format!(
                        "unknown exploration {name:?}; expected {}",
                        Self::ALL
                            .iter()
                            .map(|e| format!("{:?}", e.as_str()))
                            .collect::<Vec<_>>()
                            .join(" or ")
                    ),
                )
            })
    }
}

impl PolicySpec {
    /// A table policy's choice (`edge-touches`, `top-probes`; [`TableChoice::Pattern`] when
    /// absent or for any other policy). Errors: an unknown `choice` name (`field` names
    /// the policy, e.g. `subtasks[0].policy`).
    pub fn table_choice(&self, field: &str) -> Result<TableChoice> {
        match self {
            PolicySpec::EdgeTouches {
                choice: Some(name), ..
            }
            | PolicySpec::TopProbes {
                choice: Some(name), ..
            } => TableChoice::parse(&format!("{field}.choice"), name),
            PolicySpec::TableTouches { .. } => Ok(TableChoice::Info),
            _ => Ok(TableChoice::Pattern),
        }
    }

    /// A table policy's weights of Eq. 1 (the default ones when absent or for any other
    /// policy).
    pub fn table_weights(&self) -> RewardWeights {
        match self {
            PolicySpec::EdgeTouches {
                weights: Some(w), ..
            }
            | PolicySpec::TopProbes {
                weights: Some(w), ..
            }
            | PolicySpec::TableTouches {
                weights: Some(w), ..
            } => *w,
            _ => RewardWeights::default(),
        }
    }

    /// A `features` policy's exploration before its first contact (`None`: none, or not a
    /// `features` policy). Errors: an unknown `explore` name (`field` names the policy,
    /// e.g. `subtasks[0].policy`).
    pub fn exploration(&self, field: &str) -> Result<Option<Exploration>> {
        match self {
            PolicySpec::Features {
                explore: Some(name),
                ..
            } => Exploration::parse(&format!("{field}.explore"), name).map(Some),
            _ => Ok(None),
        }
    }
}

fn default_info_hypotheses() -> usize {
    256
}

fn default_info_max_blocked() -> Real {
    0.2
}

impl PolicySpec {
    /// The policy's kind as written in task files: `raster`, `open-loop` or `info`.
    pub fn name(&self) -> &'static str {
        match self {
            PolicySpec::Raster { .. } => "raster",
            PolicySpec::OpenLoop { .. } => "open-loop",
            PolicySpec::Info(_) => "info",
            PolicySpec::Features { .. } => "features",
            PolicySpec::EdgeTouches { .. } => "edge-touches",
            PolicySpec::TopProbes { .. } => "top-probes",
            PolicySpec::TableTouches { .. } => "table-touches",
        }
    }
}

/// Settings of the information-driven policy ([`crate::planning::InfoPolicy`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InfoPolicySpec {
    /// Distance of a candidate's start outside the aimed face.
    pub standoff: Length,
    /// How far past the face a candidate runs.
    pub depth: Length,
    /// Aim points along each face, fractions of its length from the midpoint. The paper's
    /// set is `[0]`; the default `[-0.3, 0, 0.3]` also offers two contacts on one face,
    /// whose positions fix the yaw without relying on the measured normal.
    #[serde(default = "default_offsets")]
    pub offsets: Vec<Real>,
    /// Approach angles from the inward normal, degrees (paper: `[0]`, the default).
    #[serde(default = "default_angles")]
    pub angles_deg: Vec<Real>,
    /// The weights of Eq. 1.
    #[serde(default)]
    pub weights: crate::planning::RewardWeights,
    /// How motion is costed: `{ kind = "length" }` or `{ kind = "time", speed, acceleration }`.
    #[serde(default)]
    pub motion_cost: crate::planning::MotionCost,
    /// Width of the outcome bins along a sweep, metres; σ_P if absent.
    #[serde(default)]
    pub resolution: Option<Real>,
    /// Noise of the observed contact position along a sweep, metres; σ_P if absent.
    #[serde(default)]
    pub noise: Option<Real>,
    /// Candidates more likely than this to start inside the object are dropped.
    #[serde(default = "default_max_blocked")]
    pub max_blocked: Real,
    /// Update cost per particle in reach, nanoseconds (for `C_c`; measured by the
    /// `pf-update` bench).
    #[serde(default = "default_per_element_ns")]
    pub per_element_ns: Real,
    /// Estimate the gain from at most this many particles (systematic sub-sample).
    #[serde(default)]
    pub max_hypotheses: Option<usize>,
    /// How the time of impact is computed (`analytic` or `parry`).
    #[serde(default)]
    pub impact: crate::planning::ImpactMethod,
    /// The subtask ends when no candidate is expected to gain this many nats.
    #[serde(default = "default_min_gain")]
    pub min_gain: Real,
    /// Candidates are aimed at the faces of the mean and of up to this many distinct modes
    /// of the belief ([`InfoPolicy::anchors`](crate::planning::InfoPolicy::anchors)); 0 is
    /// the paper's set around the best estimate alone.
    #[serde(default = "default_modes")]
    pub modes: usize,
}

fn default_modes() -> usize {
    3
}

fn default_offsets() -> Vec<Real> {
    vec![-0.3, 0.0, 0.3]
}

fn default_angles() -> Vec<Real> {
    vec![0.0]
}

fn default_max_blocked() -> Real {
    0.05
}

fn default_per_element_ns() -> Real {
    90.0
}

fn default_min_gain() -> Real {
    1e-3
}

impl InfoPolicySpec {
    /// ddafs's default settings at `standoff` and `depth`: offsets `[-0.3, 0, 0.3]` along
    /// each face of the mean and of up to three modes, default weights. The paper's set is
    /// this with `offsets = [0]` and `modes = 0`.
    pub fn with_lengths(standoff: Length, depth: Length) -> Self {
        Self {
            standoff,
            depth,
            offsets: default_offsets(),
            angles_deg: default_angles(),
            weights: Default::default(),
            motion_cost: Default::default(),
            resolution: None,
            noise: None,
            max_blocked: default_max_blocked(),
            per_element_ns: default_per_element_ns(),
            max_hypotheses: None,
            impact: Default::default(),
            min_gain: default_min_gain(),
            modes: default_modes(),
        }
    }

    /// The policy for `shape` with contact noise `sigma_p`. Errors name the bad field.
    pub fn build(
        &self,
        shape: &ConvexPolygon,
        sigma_p: Real,
    ) -> Result<crate::planning::InfoPolicy> {
        let gain = crate::planning::GainConfig {
            resolution: self.resolution.unwrap_or(sigma_p),
            noise: self.noise.unwrap_or(sigma_p),
            method: self.impact,
            max_hypotheses: self.max_hypotheses,
        };
        crate::planning::InfoPolicy::new(
            crate::planning::CandidateSet {
                standoff: self.standoff.resolve(shape),
                depth: self.depth.resolve(shape),
                offsets: self.offsets.clone(),
                angles: self.angles_deg.iter().map(|a| a.to_radians()).collect(),
            },
            gain,
            self.weights,
            self.motion_cost,
            self.max_blocked,
            self.per_element_ns * 1e-9,
        )
        .map(|p| p.with_modes(self.modes))
    }
}

/// What moves the task on to the next subtask.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Trigger {
    /// The first sweep that ends in a contact.
    FirstContact,
    /// The stop rule's uncertainty bounds are met.
    Converged,
}

/// One subtask (paper, Section IV-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubtaskSpec {
    /// A name for logs.
    pub name: String,
    /// The DOFs whose uncertainty the subtask reduces.
    pub target_dofs: Vec<Dof>,
    /// The object model.
    pub model: GeometricModel,
    /// The estimator.
    pub estimator: EstimatorSpec,
    /// The motion mode.
    pub motion: MotionSpec,
    /// When the subtask is done.
    #[serde(default)]
    pub stop: StopRule,
    /// How sweeps are chosen.
    pub policy: PolicySpec,
    /// What moves on to the next subtask (ignored for the last).
    pub trigger: Trigger,
    /// A 6-DOF subtask's prior range of the DOFs no earlier subtask estimated (z, roll,
    /// pitch); required by `model = "mesh"`, refused elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<PriorSpec>,
}

/// A localisation task (paper, Section IV-B).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// A name for logs.
    pub name: String,
    /// The uncertain DOFs.
    pub dofs: Vec<Dof>,
    /// Initial uncertainty region (x_min, y_min, x_max, y_max); the table if absent.
    #[serde(default)]
    pub initial_region: Option<[Real; 4]>,
    /// Tip radius r, metres.
    pub tip_radius: Real,
    /// Assumed contact-point noise σ_P, metres.
    pub sigma_p: Real,
    /// Assumed contact-normal noise σ_n, degrees.
    pub sigma_n_deg: Real,
    /// The subtasks, in order.
    pub subtasks: Vec<SubtaskSpec>,
    /// The checks `observe` applies against the planned sweep (the `[checks]` section;
    /// every field defaults, see [`ObservationChecks`](crate::task::ObservationChecks)).
    #[serde(default)]
    pub checks: crate::task::checks::ObservationChecks,
    /// The consistency diagnostic and the collapse guard (the `[consistency]` section;
    /// every field defaults, see [`ConsistencySpec`](crate::task::ConsistencySpec)).
    #[serde(default)]
    pub consistency: crate::task::consistency::ConsistencySpec,
    /// Which contacts are confirmed by a second sweep before the belief takes them (the
    /// `[reprobe]` section; off unless given, see
    /// [`ReprobeSpec`](crate::task::ReprobeSpec)).
    #[serde(default)]
    pub reprobe: crate::task::reprobe::ReprobeSpec,
    /// The prior range of the table's pose in the robot frame (the `[table]` section);
    /// required when a subtask targets `table_x`, `table_y` or `table_yaw`, refused
    /// otherwise. Absent: the table stands exactly where the task was told.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<TablePriorSpec>,
    /// For a 6-DOF task: the height of the planar subtasks' sweeps (the tip centre) over
    /// the support plate as the task last estimated it, as a fraction of the mesh's height
    /// (0.5 if absent); a single-stage task's exploration raster sweeps at it too. Refused
    /// for a planar task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planar_height: Option<Real>,
}

/// A [`DdafsError::InvalidArgument`] naming a task field.
pub(crate) fn spec_error(field: &str, reason: String) -> DdafsError {
    DdafsError::InvalidArgument {
        name: "task",
        reason: format!("{field}: {reason}"),
    }
}

/// The paper's rectangle task as TOML (also `examples/tasks/rectangle.toml`): S2's particle
/// count adapts to the belief's spread (KLD sampling, at least 4000, at most `count`).
pub const PAPER_RECTANGLE_TOML: &str = include_str!("../../../../examples/tasks/rectangle.toml");

/// [`PAPER_RECTANGLE_TOML`] with the paper's fixed particle count (no `kld` in S2's
/// resampling; also `examples/tasks/rectangle-fixed.toml`).
pub const PAPER_RECTANGLE_FIXED_TOML: &str =
    include_str!("../../../../examples/tasks/rectangle-fixed.toml");

/// The rectangle task for an arm with a wrist FT sensor and the line-of-action wrench
/// model (also `examples/tasks/rectangle-arm.toml`): the paper's task with the stop noise
/// widened to the arm's kinematic error and the spurious-contact mixture on.
pub const ARM_RECTANGLE_TOML: &str = include_str!("../../../../examples/tasks/rectangle-arm.toml");

/// The paper's task with the information-driven S2 policy (also
/// `examples/tasks/rectangle-info.toml`).
pub const PAPER_RECTANGLE_INFO_TOML: &str =
    include_str!("../../../../examples/tasks/rectangle-info.toml");

/// The arm task with the friction-aware contact model and no re-probing (also
/// `examples/tasks/rectangle-arm-frictionless.toml`).
pub const ARM_RECTANGLE_FRICTIONLESS_TOML: &str =
    include_str!("../../../../examples/tasks/rectangle-arm-frictionless.toml");

/// The 6-DOF plate task (also `examples/tasks/plate-6dof.toml`): S1 and S2 as the paper's
/// task on the mesh's footprint, then S3 over (x, y, z, roll, pitch, yaw) on the mesh and
/// its support plate, with z ±10 mm and roll and pitch ±3° as its prior; for
/// [`Localizer3`](crate::task::Localizer3) and any closed mesh.
pub const PLATE_6DOF_TOML: &str = include_str!("../../../../examples/tasks/plate-6dof.toml");

/// [`PLATE_6DOF_TOML`] with the mesh's signed distance from a 2 mm grid
/// ([`DistanceGrid`](crate::geometry::DistanceGrid); also
/// `examples/tasks/plate-6dof-grid.toml`).
pub const PLATE_6DOF_GRID_TOML: &str =
    include_str!("../../../../examples/tasks/plate-6dof-grid.toml");

/// [`PLATE_6DOF_TOML`] for the arm: the contact normal noise at 12°, the arm's 3-D
/// normals' error with friction (also `examples/tasks/plate-6dof-arm.toml`).
pub const PLATE_6DOF_ARM_TOML: &str =
    include_str!("../../../../examples/tasks/plate-6dof-arm.toml");

/// [`PLATE_6DOF_TOML`] with S3's information-driven policy (Eq. 1–3) among the features'
/// and the mesh's faces' probes (also `examples/tasks/plate-6dof-info.toml`).
pub const PLATE_6DOF_INFO_TOML: &str =
    include_str!("../../../../examples/tasks/plate-6dof-info.toml");

/// The human subjects' chain for the arm (also `examples/tasks/human-experiment.toml`):
/// the table's long side, a short side and its top, then S1, S2 and S3 on the mesh in the
/// table frame they estimated.
pub const HUMAN_EXPERIMENT_TOML: &str =
    include_str!("../../../../examples/tasks/human-experiment.toml");

/// [`HUMAN_EXPERIMENT_TOML`] with its table subtasks choosing each touch by Eq. 1
/// (`choice = "info"`) instead of their fixed patterns (also
/// `examples/tasks/human-experiment-info.toml`).
pub const HUMAN_EXPERIMENT_INFO_TOML: &str =
    include_str!("../../../../examples/tasks/human-experiment-info.toml");

/// [`HUMAN_EXPERIMENT_TOML`] with its three table subtasks replaced by one joint `table`
/// subtask over the table's pose and top, whose touches of the sides and probes of the top
/// Eq. 1 chooses side by side (policy `table-touches`; also
/// `examples/tasks/human-experiment-joint.toml`).
pub const HUMAN_EXPERIMENT_JOINT_TOML: &str =
    include_str!("../../../../examples/tasks/human-experiment-joint.toml");

/// The decoupling study's baseline (issue 12; also `examples/tasks/single-6dof.toml`):
/// `plate-6dof-arm`'s S3 alone, a single 6-DOF particle stage with S2's budget (16 000
/// particles) over the whole table from the first sweep, exploring by S1's raster until
/// its first contact with the object, then probing the features of its estimate.
pub const SINGLE_6DOF_TOML: &str = include_str!("../../../../examples/tasks/single-6dof.toml");

/// [`SINGLE_6DOF_TOML`] over the human experiment's whole uncertainty (its table grown by
/// 6 cm; also `examples/tasks/single-6dof-human.toml`), the decoupling table's baseline.
pub const SINGLE_6DOF_HUMAN_TOML: &str =
    include_str!("../../../../examples/tasks/single-6dof-human.toml");

/// [`SINGLE_6DOF_HUMAN_TOML`] with ten times the particles (160 000; also
/// `examples/tasks/single-6dof-human-10x.toml`).
pub const SINGLE_6DOF_HUMAN_10X_TOML: &str =
    include_str!("../../../../examples/tasks/single-6dof-human-10x.toml");

/// [`SINGLE_6DOF_HUMAN_TOML`] with annealed updates (`resampling.anneal`; also
/// `examples/tasks/single-6dof-human-annealed.toml`), the decoupling table's annealed row.
pub const SINGLE_6DOF_HUMAN_ANNEALED_TOML: &str =
    include_str!("../../../../examples/tasks/single-6dof-human-annealed.toml");

/// The built-in tasks: each shipped task file under its `name`.
const BUILTINS: [(&str, &str); 16] = [
    ("paper-rectangle", PAPER_RECTANGLE_TOML),
    ("paper-rectangle-info", PAPER_RECTANGLE_INFO_TOML),
    ("paper-rectangle-fixed", PAPER_RECTANGLE_FIXED_TOML),
    ("paper-rectangle-arm", ARM_RECTANGLE_TOML),
    (
        "paper-rectangle-arm-frictionless",
        ARM_RECTANGLE_FRICTIONLESS_TOML,
    ),
    ("plate-6dof", PLATE_6DOF_TOML),
    ("plate-6dof-grid", PLATE_6DOF_GRID_TOML),
    ("plate-6dof-arm", PLATE_6DOF_ARM_TOML),
    ("plate-6dof-info", PLATE_6DOF_INFO_TOML),
    ("human-experiment", HUMAN_EXPERIMENT_TOML),
    ("human-experiment-info", HUMAN_EXPERIMENT_INFO_TOML),
    ("human-experiment-joint", HUMAN_EXPERIMENT_JOINT_TOML),
    ("single-6dof", SINGLE_6DOF_TOML),
    ("single-6dof-human", SINGLE_6DOF_HUMAN_TOML),
    ("single-6dof-human-10x", SINGLE_6DOF_HUMAN_10X_TOML),
    (
        "single-6dof-human-annealed",
        SINGLE_6DOF_HUMAN_ANNEALED_TOML,
    ),
];

impl TaskSpec {
    /// The names of the built-in tasks, for [`builtin`](Self::builtin): the task files of
    /// `examples/tasks/`, each under its `name` field.
    pub fn builtin_names() -> Vec<&'static str> {
        BUILTINS.iter().map(|(n, _)| *n).collect()
    }

    /// A built-in task by name (see [`builtin_names`](Self::builtin_names)), as its file
    /// gives it (16 000 particles). An unknown name is an error that names it and lists the
    /// built-in ones.
    pub fn builtin(name: &str) -> Result<Self> {
        match BUILTINS.iter().find(|(n, _)| *n == name) {
            Some((_, text)) => Self::from_toml_str(text),
            None => Err(DdafsError::InvalidArgument {
                name: "name",
                reason: format!(
                    "no built-in task {name:?}; built-in: {}",
                    Self::builtin_names().join(", ")
                ),
            }),
        }
    }

    /// Parses and validates a task from TOML text. Errors name the field and the problem.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let spec: TaskSpec = toml::from_str(text).map_err(|e| DdafsError::InvalidArgument {
            name: "task",
            reason: e.to_string().trim().to_string(),
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Serialises the task to TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a task spec serialises to TOML")
    }

    /// The paper's task (Section V): S1 a grid and raster until the first contact, then S2
    /// with `particles` particles and the open-loop face sequence, stopping at 5 mm / 5° or
    /// after four contacts. `paper_mode` selects the paper's hand-off and pruning-only
    /// filter instead of ddafs's contact hand-off and resample-move.
    pub fn paper_rectangle(particles: usize, paper_mode: bool) -> Result<Self> {
        let mut spec = Self::from_toml_str(PAPER_RECTANGLE_TOML)?;
        spec.set_particles(particles, paper_mode)?;
        Ok(spec)
    }

    /// The arm's rectangle task ([`ARM_RECTANGLE_TOML`]) with `particles` particles, or
    /// the paper's filter with `paper_mode` (which also turns the spurious mixture off).
    pub fn arm_rectangle(particles: usize, paper_mode: bool) -> Result<Self> {
        let mut spec = Self::from_toml_str(ARM_RECTANGLE_TOML)?;
        spec.set_particles(particles, paper_mode)?;
        Ok(spec)
    }

    /// Sets the policy of every particle subtask: `"open-loop"` (the paper's face sequence,
    /// V-D.3) or `"info"` (Eq. 1, with [`InfoPolicySpec::with_lengths`]'s defaults),
    /// keeping its standoff and depth. A policy already of that kind is kept as it is.
    pub fn set_policy(&mut self, policy: &str) -> Result<()> {
        for (i, s) in self.subtasks.iter_mut().enumerate() {
            if !matches!(s.estimator, EstimatorSpec::Particles { .. }) {
                continue;
            }
            let (standoff, depth) = match &s.policy {
                PolicySpec::OpenLoop { standoff, depth } => (*standoff, *depth),
                PolicySpec::Info(p) => (p.standoff, p.depth),
                PolicySpec::Raster { .. }
                | PolicySpec::Features { .. }
                | PolicySpec::EdgeTouches { .. }
                | PolicySpec::TopProbes { .. }
                | PolicySpec::TableTouches { .. } => continue,
            };
            s.policy = match (policy, &s.policy) {
                ("open-loop", PolicySpec::OpenLoop { .. }) | ("info", PolicySpec::Info(_)) => {
                    continue
                }
                ("open-loop", _) => PolicySpec::OpenLoop { standoff, depth },
                ("info", _) => PolicySpec::Info(InfoPolicySpec::with_lengths(standoff, depth)),
                (other, _) => {
                    return Err(spec_error(
                        &format!("subtasks[{i}].policy"),
                        format!("unknown policy {other:?}; expected \"open-loop\" or \"info\""),
                    ))
                }
            };
        }
        self.validate()
    }

    /// Sets the particle count of every particle subtask and, with `paper_mode`, switches
    /// them to the paper's filter: hand-off from the grid, the linear no-contact model
    /// (Eq. 11–13), pruning only, and the particles' own covariance (no
    /// `covariance_inflation`), with the stop rule's `sigmas` scaled by √inflation so that
    /// it bounds the particles' spread as before.
    pub fn set_particles(&mut self, particles: usize, paper_mode: bool) -> Result<()> {
        for s in &mut self.subtasks {
            if let EstimatorSpec::Particles {
                count,
                handoff,
                no_contact,
                vertex_normals,
                stop_sigma,
                resampling,
                friction,
                spurious_contact,
                ..
            } = &mut s.estimator
            {
                *count = particles;
                if paper_mode {
                    *handoff = Handoff::Grid;
                    *no_contact = NoContactSpec::Linear;
                    *vertex_normals = false;
                    *stop_sigma = None;
                    *resampling = ResamplingSpec::paper();
                    *friction = None;
                    *spurious_contact = 0.0;
                }
            }
        }
        if paper_mode {
            // The paper's filter reports the particles' own spread (no inflation); the stop
            // rule keeps the same bound on that spread (k·√c standard deviations).
            let c = self.consistency.covariance_inflation;
            if c != 1.0 {
                for s in &mut self.subtasks {
                    if matches!(s.estimator, EstimatorSpec::Particles { .. }) {
                        s.stop.sigmas *= c.sqrt();
                    }
                }
            }
            // The paper's stop rule and its refusal of an update no particle survives.
            self.consistency = crate::task::consistency::ConsistencySpec::paper();
            self.reprobe = crate::task::reprobe::ReprobeSpec::paper();
        }
        self.validate()
    }

    /// The number of leading table subtasks (`table-edges` and `support-plane`), which
    /// [`Localizer3`](crate::task::Localizer3) runs before the object's.
    pub fn table_count(&self) -> usize {
        self.subtasks
            .iter()
            .take_while(|s| s.model.is_table())
            .count()
    }

    /// The number of planar subtasks after the table's (those whose model is not a mesh).
    pub fn planar_count(&self) -> usize {
        self.subtasks[self.table_count()..]
            .iter()
            .take_while(|s| s.model != GeometricModel::Mesh && !s.model.is_table())
            .count()
    }

    /// Whether the task ends in a 6-DOF (mesh) subtask, which
    /// [`Localizer3`](crate::task::Localizer3) runs.
    pub fn is_spatial(&self) -> bool {
        self.subtasks
            .iter()
            .any(|s| s.model == GeometricModel::Mesh)
    }

    /// The object's part of the task: its subtasks after the table's, its object DOFs,
    /// without the `[table]` prior; the task itself if it has no table subtask.
    pub fn object_part(&self) -> Self {
        let mut p = self.clone();
        p.subtasks.drain(..self.table_count());
        p.dofs.retain(|d| !d.is_table());
        p.table = None;
        p
    }

    /// The planar part of the task: its planar subtasks (after the table's) and DOFs,
    /// without `planar_height` and the `[table]` prior; the task itself if it is planar.
    pub fn planar_part(&self) -> Self {
        let mut p = self.object_part();
        p.subtasks.truncate(self.planar_count());
        p.dofs.retain(|d| d.is_planar());
        p.planar_height = None;
        p
    }

    /// σ_n in radians.
    pub fn sigma_n(&self) -> Real {
        self.sigma_n_deg.to_radians()
    }

    /// Checks the task for consistency; errors name the field.
    pub fn validate(&self) -> Result<()> {
        let pos = |field: &str, v: Real| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(spec_error(field, format!("must be positive, got {v}")))
            }
        };
        pos("tip_radius", self.tip_radius)?;
        pos("sigma_p", self.sigma_p)?;
        pos("sigma_n_deg", self.sigma_n_deg)?;
        self.checks.validate()?;
        self.consistency.validate()?;
        self.reprobe.validate()?;
        if self.dofs.is_empty() {
            return Err(spec_error("dofs", "must name at least one DOF".into()));
        }
        if let Some(r) = self.initial_region {
            crate::geometry::Bounds::new(r[0], r[1], r[2], r[3])
                .map_err(|e| spec_error("initial_region", e.to_string()))?;
        }
        if self.subtasks.is_empty() {
            return Err(spec_error(
                "subtasks",
                "must hold at least one subtask".into(),
            ));
        }
        let tables = self.table_count();
        crate::task::chain_checks::validate_table_part(self, tables)?;
        if tables > 0 {
            return self.object_part().validate_object(tables);
        }
        self.validate_object(0)
    }

    /// [`validate`](Self::validate)'s checks of the object's subtasks, for the object part
    /// of a task whose first `offset` subtasks (the table's) were removed: field names
    /// count from the whole task's first subtask.
    fn validate_object(&self, offset: usize) -> Result<()> {
        let pos = |field: &str, v: Real| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(spec_error(field, format!("must be positive, got {v}")))
            }
        };
        if self.subtasks.is_empty() {
            return Err(spec_error(
                "subtasks",
                "must hold at least one subtask after the table's".into(),
            ));
        }
        // The Localizer runs a grid, optionally followed by one particle subtask that it
        // enters on S1's first contact, and a 6-DOF task then one mesh subtask
        // ([`Localizer3`](crate::task::Localizer3)), or the mesh subtask alone (a single
        // 6-DOF stage over the whole search region); refuse what it would not run as written.
        let planar = self.planar_count();
        if planar > 2 {
            return Err(spec_error(
                "subtasks",
                format!(
                    "holds {planar} planar subtasks; the Localizer runs at most two (a grid, then particles)"
                ),
            ));
        }
        if self.subtasks.len() > planar + 1 {
            return Err(spec_error(
                "subtasks",
                format!(
                    "holds {} subtasks after the planar ones; at most one 6-DOF (mesh) subtask may follow them, last",
                    self.subtasks.len() - planar
                ),
            ));
        }
        if self.is_spatial() {
            if planar == 1 {
                return Err(spec_error(
                    &format!("subtasks[{}]", planar + offset),
                    "a 6-DOF (mesh) subtask needs a grid and a particle subtask before it, or none (a single 6-DOF stage over the whole search region)".into(),
                ));
            }
            if let Some(h) = self.planar_height {
                if !(h.is_finite() && h > 0.0 && h < 1.0) {
                    return Err(spec_error(
                        "planar_height",
                        format!("must be a fraction of the mesh's height within (0, 1), got {h}"),
                    ));
                }
            }
        } else if self.planar_height.is_some() {
            return Err(spec_error(
                "planar_height",
                "applies to a 6-DOF task (one with a mesh subtask) only".into(),
            ));
        }
        if self.subtasks.len() >= 2 && self.subtasks[0].trigger != Trigger::FirstContact {
            return Err(spec_error(
                &format!("subtasks[{offset}].trigger"),
                format!(
                    "{:?}: the grid hands off to the particles on its first contact only; use \"first-contact\"",
                    self.subtasks[0].trigger
                ),
            ));
        }
        for (i, s) in self.subtasks.iter().enumerate() {
            let f = |name: &str| format!("subtasks[{}].{name}", i + offset);
            // The caps on sizes that drive allocation come first: nothing below is built
            // from a size above them.
            check_subtask_limits(s, &f)?;
            if let Some(d) = s.target_dofs.iter().find(|d| !self.dofs.contains(d)) {
                let why = if d.is_table() {
                    "only a table-edges subtask, before the object's, observes the table's pose"
                        .to_string()
                } else {
                    format!("it is not one of the task's dofs {:?}", self.dofs)
                };
                return Err(spec_error(&f("target_dofs"), format!("{d:?}: {why}")));
            }
            match (&s.estimator, s.model) {
                (EstimatorSpec::Grid { spacing, .. }, GeometricModel::BoundingCircle) => {
                    spacing.validate(&f("estimator.spacing"))?;
                    if i > 0 {
                        return Err(spec_error(
                            &f("estimator"),
                            "a grid estimator can only be the first subtask".into(),
                        ));
                    }
                }
                (
                    EstimatorSpec::Particles {
                        count,
                        resampling,
                        no_contact,
                        stop_sigma,
                        friction,
                        spurious_contact,
                        ..
                    },
                    GeometricModel::Polygon,
                ) => {
                    if let Some(fr) = friction {
                        fr.build(&f("estimator.friction"))?;
                    }
                    if !(spurious_contact.is_finite() && (0.0..1.0).contains(spurious_contact)) {
                        return Err(spec_error(
                            &f("estimator.spurious_contact"),
                            format!("must be within [0, 1), got {spurious_contact}"),
                        ));
                    }
                    if let NoContactSpec::Exponential(k) = no_contact {
                        pos(&f("estimator.no_contact.exponential"), *k)?;
                    }
                    if let Some(v) = stop_sigma {
                        pos(&f("estimator.stop_sigma"), *v)?;
                    }
                    if *count == 0 {
                        return Err(spec_error(
                            &f("estimator.count"),
                            "must be at least 1".into(),
                        ));
                    }
                    let r = resampling;
                    r.validate(&f("estimator.resampling"))?;
                    if let Some(k) = &r.kld {
                        k.validate(&f("estimator.resampling.kld"))?;
                    }
                    if r.anneal.is_some() {
                        return Err(spec_error(
                            &f("estimator.resampling.anneal"),
                            "annealed updates are the 6-DOF belief's (particles-6dof); remove `anneal`".into(),
                        ));
                    }
                    if i == 0 {
                        return Err(spec_error(
                            &f("estimator"),
                            "particles need a grid subtask before them to draw from".into(),
                        ));
                    }
                }
                (
                    EstimatorSpec::Particles6 {
                        count,
                        no_contact_scale,
                        no_contact_floor,
                        stop_sigma,
                        distance_grid,
                        resampling: r,
                        ..
                    },
                    GeometricModel::Mesh,
                ) => {
                    if *count == 0 {
                        return Err(spec_error(
                            &f("estimator.count"),
                            "must be at least 1".into(),
                        ));
                    }
                    pos(&f("estimator.no_contact_scale"), *no_contact_scale)?;
                    if !(no_contact_floor.is_finite() && (0.0..1.0).contains(no_contact_floor)) {
                        return Err(spec_error(
                            &f("estimator.no_contact_floor"),
                            format!("must be within [0, 1), got {no_contact_floor}"),
                        ));
                    }
                    if let Some(v) = stop_sigma {
                        pos(&f("estimator.stop_sigma"), *v)?;
                    }
                    if let Some(h) = distance_grid {
                        pos(&f("estimator.distance_grid"), *h)?;
                    }
                    r.validate(&f("estimator.resampling"))?;
                    if r.kld.is_some() {
                        return Err(spec_error(
                            &f("estimator.resampling.kld"),
                            "the 6-DOF belief keeps a fixed count; remove `kld`".into(),
                        ));
                    }
                    if let Some(a) = &r.anneal {
                        a.validate(&f("estimator.resampling.anneal"))?;
                        if !r.default_move_schedule() {
                            return Err(spec_error(
                                &f("estimator.resampling.anneal"),
                                "annealed stages move every particle `move_steps` times; remove `move_particles` and `move_until_accepted`, or `anneal`".into(),
                            ));
                        }
                    }
                    // First, they are a single stage drawn from the whole search region.
                    if i > 0
                        && !matches!(
                            self.subtasks[i - 1].estimator,
                            EstimatorSpec::Particles { .. }
                        )
                    {
                        return Err(spec_error(
                            &f("estimator"),
                            "6-DOF particles need a planar particle subtask before them to draw from, or none (a single 6-DOF stage)".into(),
                        ));
                    }
                }
                (EstimatorSpec::LinearGaussian { .. }, m) => {
                    return Err(spec_error(
                        &f("estimator"),
                        format!(
                            "a linear-gaussian estimator runs the table's subtasks (table-edges, support-plane), which come before the object's; this one's model is {m:?}"
                        ),
                    ));
                }
                (EstimatorSpec::Grid { .. }, m)
                | (EstimatorSpec::Particles { .. }, m)
                | (EstimatorSpec::Particles6 { .. }, m) => {
                    return Err(spec_error(
                        &f("model"),
                        format!("{m:?} does not fit the estimator (grid: bounding-circle, particles: polygon, particles-6dof: mesh)"),
                    ));
                }
            }
            match (&s.prior, s.model) {
                (Some(p), GeometricModel::Mesh) => p.validate(&f("prior"))?,
                (None, GeometricModel::Mesh) => {
                    return Err(spec_error(
                        &f("prior"),
                        "a mesh subtask needs the prior range of z, roll and pitch".into(),
                    ))
                }
                (Some(_), m) => {
                    return Err(spec_error(
                        &f("prior"),
                        format!("only a mesh subtask takes a prior; this one's model is {m:?}"),
                    ))
                }
                (None, _) => {}
            }
            if s.model != GeometricModel::Mesh {
                if let Some(d) = s.target_dofs.iter().find(|d| !d.is_planar()) {
                    return Err(spec_error(
                        &f("target_dofs"),
                        format!("{d:?} needs a mesh subtask; a planar one estimates x, y and yaw"),
                    ));
                }
            }
            crate::task::chain_checks::check_estimator_holds(s, &f)?;
            if let Some(d) = s
                .target_dofs
                .iter()
                .find(|d| !s.model.observes().contains(d))
            {
                let what = if d.is_table() {
                    "only a table-edges subtask, before the object's, observes the table's pose"
                        .to_string()
                } else {
                    format!("it observes {:?}", s.model.observes())
                };
                return Err(spec_error(
                    &f("target_dofs"),
                    format!(
                        "{d:?} cannot be observed by the {:?} model: {what}",
                        s.model
                    ),
                ));
            }
            match (&s.policy, &s.estimator) {
                (PolicySpec::Raster { pitch }, EstimatorSpec::Grid { .. }) => {
                    if let Some(p) = pitch {
                        p.validate(&f("policy.pitch"))?;
                    }
                }
                (PolicySpec::OpenLoop { standoff, depth }, EstimatorSpec::Particles { .. }) => {
                    standoff.validate(&f("policy.standoff"))?;
                    depth.validate(&f("policy.depth"))?;
                }
                (PolicySpec::Info(p), EstimatorSpec::Particles { .. }) => {
                    p.standoff.validate(&f("policy.standoff"))?;
                    p.depth.validate(&f("policy.depth"))?;
                    if !(p.min_gain.is_finite() && p.min_gain >= 0.0) {
                        return Err(spec_error(
                            &f("policy.min_gain"),
                            format!("must be non-negative, got {}", p.min_gain),
                        ));
                    }
                    // Everything else is checked by building the policy for a unit shape.
                    let unit = ConvexPolygon::rectangle(1.0, 1.0)?;
                    p.build(&unit, self.sigma_p)
                        .map_err(|e| spec_error(&f("policy"), e.to_string()))?;
                }
                (
                    PolicySpec::Features {
                        standoff,
                        depth,
                        features,
                        info,
                        ..
                    },
                    EstimatorSpec::Particles6 { .. },
                ) => {
                    pos(&f("policy.standoff"), *standoff)?;
                    pos(&f("policy.depth"), *depth)?;
                    if let Some(e) = s.policy.exploration(&f("policy"))? {
                        if i > 0 {
                            return Err(spec_error(
                                &f("policy.explore"),
                                format!(
                                    "{:?}: only a single-stage mesh subtask (no planar subtask before it) explores; after {:?} the features are aimed at its particles",
                                    e.as_str(),
                                    self.subtasks[i - 1].name
                                ),
                            ));
                        }
                    }
                    if let Some(i) = info {
                        if i.hypotheses == 0 || i.hypotheses > 1 << 20 {
                            return Err(spec_error(
                                &f("policy.info.hypotheses"),
                                format!("must be from 1 to 2^20, got {}", i.hypotheses),
                            ));
                        }
                        if !(0.0..=1.0).contains(&i.max_blocked) {
                            return Err(spec_error(
                                &f("policy.info.max_blocked"),
                                format!("must be within [0, 1], got {}", i.max_blocked),
                            ));
                        }
                        i.weights
                            .validate()
                            .map_err(|e| spec_error(&f("policy.info.weights"), e.to_string()))?;
                    }
                    for (k, ft) in features.iter().enumerate() {
                        let field = f(&format!("policy.features[{k}]"));
                        if ft.point.iter().chain(&ft.normal).any(|v| !v.is_finite()) {
                            return Err(spec_error(&field, format!("must be finite, got {ft:?}")));
                        }
                        let n2: Real = ft.normal.iter().map(|v| v * v).sum();
                        if n2 < 1e-18 {
                            return Err(spec_error(
                                &format!("{field}.normal"),
                                "must not be zero".into(),
                            ));
                        }
                    }
                }
                (p, _) => {
                    return Err(spec_error(
                        &f("policy"),
                        format!(
                            "{p:?} does not fit the estimator (grid: raster, particles: open-loop or info, particles-6dof: features)"
                        ),
                    ));
                }
            }
            let MotionSpec::Guarded { speed } = s.motion else {
                return Err(spec_error(
                    &f("motion"),
                    format!("{:?}: the object's subtasks sweep with guarded motion; vertical probes are the support plane's", s.motion),
                ));
            };
            pos(&f("motion.speed"), speed)?;
            crate::task::chain_checks::check_stop_bounds(&s.stop, &f)?;
            if s.trigger == Trigger::Converged
                && i + 1 < self.subtasks.len()
                && s.stop.max_linear.is_none()
                && s.stop.max_angular.is_none()
            {
                return Err(spec_error(
                    &f("trigger"),
                    "'converged' needs stop.max_linear or stop.max_angular".into(),
                ));
            }
            crate::task::chain_checks::check_trigger_can_fire(s, i + 1 < self.subtasks.len(), &f)?;
        }
        Ok(())
    }

    /// Checks the sizes that `shape` and the search `region` give the grid and the raster
    /// against [`MAX_GRID_NODES`](crate::limits::MAX_GRID_NODES) and
    /// [`MAX_RASTER_COLUMNS`](crate::limits::MAX_RASTER_COLUMNS); errors name the field.
    pub fn validate_sizes(
        &self,
        shape: &ConvexPolygon,
        region: &crate::geometry::Bounds,
    ) -> Result<()> {
        use crate::limits::{check_limit, MAX_GRID_NODES, MAX_RASTER_COLUMNS};
        for (i, s) in self.subtasks.iter().enumerate() {
            if let EstimatorSpec::Grid { spacing, .. } = &s.estimator {
                let h = spacing.resolve(shape);
                let nodes =
                    (region.width() / h).ceil().max(1.0) * (region.height() / h).ceil().max(1.0);
                check_limit(
                    &format!("subtasks[{i}].estimator.spacing (grid nodes)"),
                    nodes,
                    "MAX_GRID_NODES",
                    MAX_GRID_NODES,
                )?;
                let pitch = match &s.policy {
                    PolicySpec::Raster { pitch: Some(p) } => p.resolve(shape),
                    _ => h,
                };
                check_limit(
                    &format!("subtasks[{i}].policy.pitch (raster columns)"),
                    (region.width() / pitch).ceil(),
                    "MAX_RASTER_COLUMNS",
                    MAX_RASTER_COLUMNS,
                )?;
            }
        }
        Ok(())
    }

    /// Checks that the task fits `shape` (the grid spacing below its short side).
    pub fn validate_for(&self, shape: &ConvexPolygon) -> Result<()> {
        for (i, s) in self.subtasks.iter().enumerate() {
            if let EstimatorSpec::Grid { spacing, .. } = &s.estimator {
                let h = spacing.resolve(shape);
                if h >= shape.short_side() {
                    return Err(spec_error(
                        &format!("subtasks[{i}].estimator.spacing"),
                        format!(
                            "resolves to {h} m, not smaller than the object's short side {} m",
                            shape.short_side()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The caps of [`crate::limits`] on one subtask's sizes that drive allocation or work.
fn check_subtask_limits(s: &SubtaskSpec, f: &dyn Fn(&str) -> String) -> Result<()> {
    use crate::limits::*;
    let n = |v: usize| v as f64;
    if let EstimatorSpec::Particles {
        count, resampling, ..
    } = &s.estimator
    {
        check_limit(
            &f("estimator.count"),
            n(*count),
            "MAX_PARTICLES",
            MAX_PARTICLES,
        )?;
        check_limit(
            &f("estimator.resampling.move_steps"),
            n(resampling.move_steps),
            "MAX_MOVE_STEPS",
            MAX_MOVE_STEPS,
        )?;
    }
    if let EstimatorSpec::Particles6 {
        count, resampling, ..
    } = &s.estimator
    {
        check_limit(
            &f("estimator.count"),
            n(*count),
            "MAX_PARTICLES",
            MAX_PARTICLES,
        )?;
        check_limit(
            &f("estimator.resampling.move_steps"),
            n(resampling.move_steps),
            "MAX_MOVE_STEPS",
            MAX_MOVE_STEPS,
        )?;
    }
    if let PolicySpec::Features { features, .. } = &s.policy {
        check_limit(
            &f("policy.features (length)"),
            n(features.len()),
            "MAX_CANDIDATE_OFFSETS",
            MAX_CANDIDATE_OFFSETS,
        )?;
    }
    if let PolicySpec::Info(p) = &s.policy {
        check_limit(
            &f("policy.offsets (length)"),
            n(p.offsets.len()),
            "MAX_CANDIDATE_OFFSETS",
            MAX_CANDIDATE_OFFSETS,
        )?;
        check_limit(
            &f("policy.angles_deg (length)"),
            n(p.angles_deg.len()),
            "MAX_CANDIDATE_OFFSETS",
            MAX_CANDIDATE_OFFSETS,
        )?;
        check_limit(&f("policy.modes"), n(p.modes), "MAX_MODES", MAX_MODES)?;
    }
    let stop = &s.stop;
    for (name, v) in [
        ("stop.max_sweeps", stop.max_sweeps),
        ("stop.max_contacts", stop.max_contacts),
        ("stop.min_contacts", Some(stop.min_contacts)),
    ] {
        if let Some(v) = v {
            check_limit(&f(name), n(v), "MAX_SWEEPS", MAX_SWEEPS)?;
        }
    }
    Ok(())
}

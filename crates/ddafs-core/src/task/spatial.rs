//! The 6-DOF task runner: the planar subtasks (S1, S2) on the mesh's footprint, then S3's
//! particles over SE(3) on the mesh and its support plate (the paper's last step, to "the
//! geometric features of the object", Section IV).
//!
//! Every sweep is 3-D. The planar subtasks' sweeps run parallel to the support plate as
//! the task last estimated it, `planar_height` of the mesh's height above it: a touch of
//! the plate (a contact whose normal is within 45° of the plate's) is not the object's,
//! so the planar subtask does not see it; it refits the plate and the same planar sweep
//! runs again, lifted. Every observation is also kept in 3-D: at the hand-off, S3's
//! particles are S2's (x, y, yaw) with z, roll and pitch from the subtask's prior; the
//! plate touches weigh them (evidence S2 never saw), and every planar sweep joins the
//! history their moves are judged by (evidence S2's weights already hold).
//!
//! A task whose object part is the mesh subtask alone is a single 6-DOF stage
//! ([`crate::task::single_stage`]): S3 starts at the first sweep from a prior over the whole
//! search region and, with `explore = "raster"`, sweeps S1's raster (lifted as the planar
//! sweeps are) until its first contact with the object; every raster sweep weighs its
//! particles as any S3 sweep does.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3 as NVector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::belief::{Evidence3, Models3, ParticleBelief3, ResampleConfig};
use crate::error::{DdafsError, Result};
use crate::geometry::pose3::{Point3, Pose3};
use crate::geometry::{Bounds, Mesh, Sweep, Sweep3};
use crate::math::{Point2, Real, Vector2};
use crate::models::{Contact, Contact3, ContactModel3, NoContactModel3};
use crate::observation::{GuardedSweep, Observation};
use crate::planning::info3::{face_features, Choice3, FeatureInfoPolicy};
use crate::planning::probes3::{auto_features, Feature, FeaturePolicy};
use crate::task::checkpoint3::Journal3;
use crate::task::localizer::{Event, EventKind, FinishReason, Localizer};
use crate::task::single_stage::{region_poses, ExploreRaster};
use crate::task::spec::{EstimatorSpec, Exploration, PolicySpec, SubtaskSpec, TaskSpec};
use crate::task::table::{poses_on_top, TableChain, TableEstimate};

/// Most times one planar sweep is lifted and run again after touching the plate.
pub const MAX_PLATE_RETRIES: usize = 4;

/// A guarded 3-D sweep for the robot: move the tip from the sweep's start towards its end
/// at `speed`, stopping at the first contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GuardedSweep3 {
    /// The planned sweep.
    pub sweep: Sweep3,
    /// Commanded tip speed, metres per second.
    pub speed: Real,
}

/// The outcome of a guarded 3-D sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation3 {
    /// The sweep as travelled: from its start to where the tip stopped.
    pub travelled: Sweep3,
    /// The contact at the stop, if the sweep ended in one (table frame).
    pub contact: Option<Contact3>,
    /// The tip touched something at the start and could not move.
    pub blocked: bool,
}

impl Observation3 {
    /// A sweep that ran its full length without contact.
    pub fn free(sweep: Sweep3) -> Self {
        Self {
            travelled: sweep,
            contact: None,
            blocked: false,
        }
    }

    /// The observation as evidence for S3.
    pub fn evidence(&self) -> Evidence3 {
        if self.blocked {
            return Evidence3::Blocked {
                start: self.travelled.start(),
            };
        }
        match self.contact {
            None => Evidence3::Free(self.travelled),
            Some(contact) => Evidence3::Contact {
                travelled: self.travelled,
                contact,
            },
        }
    }
}

/// The support plate as the task estimates it: `z = a + b x + c y` (table frame), a ridge
/// least-squares fit of the plate touches with the prior's z and tilt as its scales.
#[derive(Clone, Debug, PartialEq)]
pub struct PlateFit {
    points: Vec<Point3>,
    coef: [Real; 3],
    /// The table top's estimate the fit refines, if the table's subtasks made one.
    base: Option<[Real; 3]>,
    sigma_p: Real,
    prior_z: Real,
    prior_tilt: Real,
}

impl PlateFit {
    fn new(sigma_p: Real, prior_z: Real, prior_tilt: Real) -> Self {
        Self {
            points: Vec::new(),
            coef: [0.0; 3],
            base: None,
            sigma_p,
            prior_z: prior_z.max(1e-4),
            prior_tilt: prior_tilt.max(1e-4),
        }
    }

    /// The plate's height at `(x, y)`.
    pub fn height(&self, x: Real, y: Real) -> Real {
        self.coef[0] + self.coef[1] * x + self.coef[2] * y
    }

    /// The plate touches so far, table frame.
    pub fn points(&self) -> &[Point3] {
        &self.points
    }

    /// Makes the table's top estimate (`z` at the table's `centre`, `roll`, `pitch`, with
    /// their covariance) the plate's: the fit then refines it, with its spread as the
    /// prior's scales.
    pub(crate) fn set_prior_top(&mut self, top: [Real; 3], cov: [[Real; 3]; 3], centre: [Real; 2]) {
        let (b, c) = crate::models::table::top_slopes(top[1], top[2]);
        let base = [top[0] - b * centre[0] - c * centre[1], b, c];
        self.base = Some(base);
        self.coef = base;
        self.prior_z = cov[0][0].max(0.0).sqrt().max(1e-4);
        self.prior_tilt = cov[1][1].max(cov[2][2]).max(0.0).sqrt().tan().max(1e-4);
    }

    fn add(&mut self, p: Point3, centre: Point2) {
        self.points.push(p);
        let base = self.base.unwrap_or([0.0; 3]);
        // Ridge regression about `centre` (the object's estimate): z = a' + b (x − cx) +
        // c (y − cy), with priors a' ~ N(0, prior_z²), b, c ~ N(0, prior_tilt²).
        let mut m = Matrix3::zeros();
        let mut v = NVector3::zeros();
        let w = 1.0 / (self.sigma_p * self.sigma_p);
        for q in &self.points {
            let phi = NVector3::new(1.0, q.x - centre.x, q.y - centre.y);
            m += phi * phi.transpose() * w;
            v += phi * (q.z - (base[0] + base[1] * q.x + base[2] * q.y)) * w;
        }
        m[(0, 0)] += 1.0 / (self.prior_z * self.prior_z);
        m[(1, 1)] += 1.0 / (self.prior_tilt * self.prior_tilt);
        m[(2, 2)] += 1.0 / (self.prior_tilt * self.prior_tilt);
        if let Some(ch) = m.cholesky() {
            let c = ch.solve(&v);
            let fit = [c[0] - c[1] * centre.x - c[2] * centre.y, c[1], c[2]];
            self.coef = match self.base {
                None => fit,
                Some(b) => [b[0] + fit[0], b[1] + fit[1], b[2] + fit[2]],
            };
        }
    }
}

/// S3's state: the 6-DOF belief, its policy and counters.
#[derive(Clone, Debug)]
struct Stage3 {
    belief: ParticleBelief3,
    policy: Policy3,
    /// A single stage's raster, until its first contact with the object.
    explore: Option<ExploreRaster>,
    sweeps: usize,
    contacts: usize,
}

/// S3's policy: the features in order, or the information-driven choice among them.
#[derive(Clone, Debug)]
enum Policy3 {
    Order(FeaturePolicy),
    Info(Box<FeatureInfoPolicy>),
}

/// Runs a 6-DOF [`TaskSpec`] (one whose last subtask is a mesh subtask) for a [`Mesh`] on
/// its support plate over a table: plans 3-D sweeps and takes their 3-D outcomes. The
/// mesh subtask follows S1 and S2, or is the object's only subtask (a single 6-DOF stage,
/// [`crate::task::single_stage`]).
///
/// Cloning copies the whole state: the clone plans and updates exactly as the original.
#[derive(Clone)]
pub struct Localizer3 {
    spec: TaskSpec,
    mesh: Arc<Mesh>,
    table: Bounds,
    /// The search region: the task's `initial_region`, or the table.
    region: Bounds,
    /// The planar Localizer running S1 and S2; `None` for a single 6-DOF stage.
    planar: Option<Localizer>,
    rng: ChaCha8Rng,
    plate: PlateFit,
    /// The planar sweep being run in 3-D, and how often it has been lifted.
    planar_pending: Option<(GuardedSweep, usize)>,
    pending: Option<GuardedSweep3>,
    /// Every planar observation in 3-D except the plate touches.
    planar_history: Vec<Evidence3>,
    /// The plate touches, as evidence.
    plate_evidence: Vec<Evidence3>,
    s3: Option<Stage3>,
    events: Vec<Event>,
    finish: Option<FinishReason>,
    observations: usize,
    /// Where the tip stopped after the last observation taken.
    tip: Option<Point3>,
    /// What [`Localizer3::checkpoint`] saves and replays (see [`crate::task::checkpoint3`]).
    pub(crate) journal: Journal3,
    /// The table's subtasks, run first, if the task has any.
    table_chain: Option<Box<TableChain>>,
    /// What they estimated once they ended: the object's subtasks then run in this table
    /// frame, and their sweeps and observations are mapped to and from the robot frame.
    table_estimate: Option<TableEstimate>,
}

impl Localizer3 {
    /// A localizer for `mesh` on `table`, reproducible from `seed`. Errors: a task that is
    /// not 6-DOF or is invalid, whose planar part does not fit the mesh's footprint, or
    /// whose exploration raster has too many columns for it.
    pub fn new(spec: &TaskSpec, mesh: Arc<Mesh>, table: Bounds, seed: u64) -> Result<Self> {
        spec.validate()?;
        if !spec.is_spatial() {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!(
                    "{:?} has no 6-DOF (mesh) subtask; run it with the planar Localizer",
                    spec.name
                ),
            });
        }
        let planar = match spec.planar_count() {
            0 => None,
            _ => Some(Localizer::new(
                &spec.planar_part(),
                mesh.footprint(),
                table,
                seed,
            )?),
        };
        let region = match spec.initial_region {
            Some(r) => Bounds::new(r[0], r[1], r[2], r[3])?,
            None => table,
        };
        let table_chain = TableChain::new(spec, table)?.map(Box::new);
        let sub = spec.subtasks.last().expect("validated: a mesh subtask");
        // A single stage's raster is built now, so that one too fine for the region is
        // refused before the task runs.
        let field = format!("subtasks[{}].policy", spec.subtasks.len() - 1);
        if let Some(Exploration::Raster) = sub.policy.exploration(&field)? {
            ExploreRaster::new(region, mesh.footprint())?;
        }
        let prior = sub.prior.expect("validated: a mesh subtask has a prior");
        let ranges = prior.ranges();
        let z = ranges[0].0.abs().max(ranges[0].1.abs());
        let tilt = [ranges[1], ranges[2]]
            .iter()
            .map(|r| r.0.abs().max(r.1.abs()))
            .fold(0.0, Real::max)
            .tan();
        // The features are built now, so that a mesh the policy cannot probe is refused
        // before the task runs; so is the distance grid (built once per mesh and spacing).
        features_for(sub, &mesh, spec.tip_radius)?;
        if let EstimatorSpec::Particles6 {
            distance_grid: Some(h),
            no_contact_scale,
            ..
        } = sub.estimator
        {
            mesh.distance_grid(h, spec.tip_radius + no_contact_scale + 2.0 * h)?;
        }
        Ok(Self {
            spec: spec.clone(),
            mesh,
            table,
            region,
            planar,
            // S3's stream is its own: the planar Localizer keeps the seed's.
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5333_5333_5333_5333),
            plate: PlateFit::new(spec.sigma_p, z, tilt),
            planar_pending: None,
            pending: None,
            planar_history: Vec::new(),
            plate_evidence: Vec::new(),
            s3: None,
            events: Vec::new(),
            finish: None,
            observations: 0,
            tip: None,
            journal: Journal3::new(table, seed),
            table_chain,
            table_estimate: None,
        })
    }

    /// The table's subtasks' estimate: their current one while they run, the one the
    /// object's subtasks use once they ended; `None` if the task has no table subtask.
    pub fn table_estimate(&self) -> Option<TableEstimate> {
        match (&self.table_estimate, &self.table_chain) {
            (Some(e), _) => Some(e.clone()),
            (None, Some(c)) => Some(c.estimate()),
            (None, None) => None,
        }
    }

    /// The table's subtasks, if the task has any (their events, their estimate).
    pub fn table_chain(&self) -> Option<&TableChain> {
        self.table_chain.as_deref()
    }

    /// Whether the table's subtasks are running.
    fn in_table(&self) -> bool {
        self.table_chain.as_ref().is_some_and(|c| !c.is_done())
    }

    /// The table frame in the robot frame, once the table's subtasks ended.
    fn frame(&self) -> Option<Isometry3<Real>> {
        self.table_estimate.as_ref().map(|e| e.frame())
    }

    /// Ends the table's subtasks: their estimate places the object's subtasks, and the
    /// top's posterior (if they estimated it) becomes the plate's prior.
    fn finish_table(&mut self) {
        let Some(chain) = &self.table_chain else {
            return;
        };
        let est = chain.estimate();
        if let (Some(top), Some(cov)) = (est.top, est.top_cov) {
            let c = self.table.center();
            self.plate.set_prior_top(top, cov, [c.x, c.y]);
        }
        self.table_estimate = Some(est);
    }

    /// An action of the object's subtasks (table frame) in the robot frame.
    fn to_robot(&self, a: GuardedSweep3) -> GuardedSweep3 {
        match self.frame() {
            None => a,
            Some(f) => GuardedSweep3 {
                sweep: Sweep3::new(f * a.sweep.start(), f * a.sweep.end(), a.sweep.radius())
                    .expect("an isometry keeps a valid sweep valid"),
                speed: a.speed,
            },
        }
    }

    /// The task being run.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// The object.
    pub fn mesh(&self) -> &Arc<Mesh> {
        &self.mesh
    }

    /// The planar Localizer running S1 and S2 on the mesh's footprint; `None` for a single
    /// 6-DOF stage (a task whose object part is the mesh subtask alone).
    pub fn planar(&self) -> Option<&Localizer> {
        self.planar.as_ref()
    }

    /// The search region: the task's `initial_region`, or the table (the table frame).
    pub fn region(&self) -> Bounds {
        self.region
    }

    /// Whether a single stage is still exploring: sweeping its raster, before its first
    /// contact with the object.
    pub fn is_exploring(&self) -> bool {
        !self.is_done() && self.s3.as_ref().is_some_and(|s| s.explore.is_some())
    }

    /// S3's belief, once S3 has started.
    pub fn particles3(&self) -> Option<&ParticleBelief3> {
        self.s3.as_ref().map(|s| &s.belief)
    }

    /// What S3's information-driven policy would choose now, with its gain estimated from
    /// `hypotheses` particles (`None`: the task's count): the candidates' terms of Eq. 1.
    /// `None` before S3, while a single stage explores, after the task, with the open-loop
    /// policy, or when no candidate fits the table (when every one is likely blocked, the
    /// least likely is chosen). Changes nothing (for studies of the policy, e.g. what the
    /// sub-sample costs in decisions).
    pub fn s3_choice(&self, hypotheses: Option<usize>) -> Option<Choice3> {
        if self.is_done() || self.is_exploring() {
            return None;
        }
        let s3 = self.s3.as_ref()?;
        let Policy3::Info(p) = &s3.policy else {
            return None;
        };
        let mut p = (**p).clone();
        if let Some(h) = hypotheses {
            p.hypotheses = h.max(1);
        }
        let map = s3.belief.map_estimate().to_isometry();
        p.plan(
            &s3.belief,
            &self.mesh,
            &map,
            self.spec.tip_radius,
            &self.table,
            self.tip,
        )
    }

    /// The support plate as estimated from its touches.
    pub fn plate(&self) -> &PlateFit {
        &self.plate
    }

    /// The index of the running subtask (the last once the task has ended).
    pub fn subtask_index(&self) -> usize {
        if let Some(c) = self.table_chain.as_ref().filter(|c| !c.is_done()) {
            return c.index();
        }
        self.spec.table_count() + self.object_subtask_index()
    }

    fn object_subtask_index(&self) -> usize {
        let n = self.spec.subtasks.len() - self.spec.table_count();
        let Some(planar) = &self.planar else {
            return n - 1;
        };
        match planar.subtask() {
            _ if self.s3.is_some() || self.finish.is_some() => n - 1,
            crate::task::SubtaskState::Running { index } => index,
            _ => self.spec.planar_count() - 1,
        }
    }

    /// Whether the task has ended.
    pub fn is_done(&self) -> bool {
        self.finish.is_some()
    }

    /// Why the task ended, if it did.
    pub fn finish_reason(&self) -> Option<FinishReason> {
        self.finish
    }

    /// The table subtasks' events, the planar subtasks', then S3's (each event's `sweep`
    /// counts every 3-D observation).
    pub fn events(&self) -> Vec<Event> {
        let mut e = self
            .table_chain
            .as_ref()
            .map_or_else(Vec::new, |c| c.events().to_vec());
        if let Some(p) = &self.planar {
            e.extend(p.events().iter().cloned());
        }
        e.extend(self.events.iter().cloned());
        e
    }

    /// The sweep planned and not yet observed, if any.
    pub fn pending(&self) -> Option<GuardedSweep3> {
        if self.in_table() {
            return self.table_chain.as_ref().and_then(|c| c.pending());
        }
        self.pending.map(|a| self.to_robot(a))
    }

    fn event(&mut self, kind: EventKind, message: String) {
        self.events.push(Event {
            sweep: self.observations,
            kind,
            message,
        });
    }

    fn sub3(&self) -> &SubtaskSpec {
        self.spec.subtasks.last().expect("a mesh subtask")
    }

    /// A planar sweep lifted onto the plate estimate.
    fn lift(&self, s: &Sweep) -> Result<Sweep3> {
        let h = self.spec.planar_height.unwrap_or(0.5) * self.mesh.height();
        let (a, b) = (s.start(), s.end());
        Sweep3::new(
            Point3::new(a.x, a.y, self.plate.height(a.x, a.y) + h),
            Point3::new(b.x, b.y, self.plate.height(b.x, b.y) + h),
            s.radius(),
        )
    }

    /// The next guarded 3-D sweep, or `None` once the task has ended. Calling it twice
    /// without an observation returns the same sweep.
    pub fn next_action(&mut self) -> Option<GuardedSweep3> {
        if self.is_done() {
            return None;
        }
        if self.in_table() {
            let chain = self.table_chain.as_mut().expect("in the table's subtasks");
            let had = chain.pending().is_some();
            match chain.next_action() {
                Ok(Some(a)) => {
                    if !had {
                        self.journal.plan();
                    }
                    return Some(a);
                }
                Ok(None) => self.finish_table(),
                Err(e) => {
                    self.event(EventKind::PolicyError, format!("table subtask: {e}"));
                    self.finish = Some(FinishReason::PolicyError);
                    return None;
                }
            }
        } else if self.table_chain.is_some() && self.table_estimate.is_none() {
            self.finish_table();
        }
        self.next_object_action().map(|a| self.to_robot(a))
    }

    /// The object's subtasks' next sweep, table frame.
    fn next_object_action(&mut self) -> Option<GuardedSweep3> {
        if let Some(p) = self.pending {
            return Some(p);
        }
        self.journal.plan();
        if self.s3.is_none() {
            match self.planar.as_mut().map(Localizer::next_action) {
                // A single stage starts at its first sweep (after the table's subtasks).
                None => {
                    if let Err(e) = self.start_single() {
                        self.event(EventKind::PolicyError, format!("single stage: {e}"));
                        self.finish = Some(FinishReason::PolicyError);
                        return None;
                    }
                }
                Some(Some(gs)) => {
                    let tries = match self.planar_pending {
                        Some((p, k)) if p == gs => k,
                        _ => 0,
                    };
                    match self.lift(&gs.sweep) {
                        Ok(sweep) => {
                            self.planar_pending = Some((gs, tries));
                            let a = GuardedSweep3 {
                                sweep,
                                speed: gs.speed,
                            };
                            self.pending = Some(a);
                            return Some(a);
                        }
                        Err(e) => {
                            self.event(EventKind::PolicyError, format!("lifting a sweep: {e}"));
                            self.finish = Some(FinishReason::PolicyError);
                            return None;
                        }
                    }
                }
                Some(None) => {
                    if let Err(e) = self.start_s3() {
                        self.event(EventKind::PolicyError, format!("S3 hand-off: {e}"));
                        self.finish = Some(FinishReason::PolicyError);
                    }
                    if self.is_done() {
                        return None;
                    }
                }
            }
        }
        let r = self.spec.tip_radius;
        let table = self.table;
        let speed = self.sub3().motion.speed();
        let tip = self.tip;
        if let Some(x) = &self.s3.as_ref().expect("S3 running").explore {
            return self.next_raster_leg(x.leg(r), speed);
        }
        let s3 = self.s3.as_mut().expect("S3 running");
        let map = s3.belief.map_estimate().to_isometry();
        let planned = match &mut s3.policy {
            Policy3::Order(p) => p.plan(&map, r, &table).map(|(_, s)| s),
            Policy3::Info(p) => p
                .plan(&s3.belief, &self.mesh, &map, r, &table, tip)
                .map(|c| c.sweep),
        };
        match planned {
            Some(sweep) => {
                let a = GuardedSweep3 { sweep, speed };
                self.pending = Some(a);
                Some(a)
            }
            None => {
                self.event(
                    EventKind::PolicyError,
                    "no feature's probe lies over the table at the estimate".into(),
                );
                self.finish = Some(FinishReason::PolicyError);
                None
            }
        }
    }

    /// A single stage's next raster sweep: `leg` lifted onto the plate estimate; `None`
    /// (and the task ends, not found) once the raster is complete.
    fn next_raster_leg(&mut self, leg: Option<Sweep>, speed: Real) -> Option<GuardedSweep3> {
        let Some(leg) = leg else {
            self.event(
                EventKind::NotFound,
                format!(
                    "{}'s raster covered the search region without touching the object: object not found",
                    self.sub3().name
                ),
            );
            self.finish = Some(FinishReason::NotFound);
            return None;
        };
        match self.lift(&leg) {
            Ok(sweep) => {
                let a = GuardedSweep3 { sweep, speed };
                self.pending = Some(a);
                Some(a)
            }
            Err(e) => {
                self.event(EventKind::PolicyError, format!("lifting a sweep: {e}"));
                self.finish = Some(FinishReason::PolicyError);
                None
            }
        }
    }

    /// The mesh subtask's estimator models.
    fn models3(&self, sub: &SubtaskSpec) -> Result<Models3> {
        let EstimatorSpec::Particles6 {
            no_contact_scale,
            no_contact_floor,
            stop_sigma,
            plate,
            joint_faces,
            distance_grid,
            ..
        } = sub.estimator
        else {
            unreachable!("validated: the last subtask is particles-6dof");
        };
        // The grid reaches past the mesh by the tip, the depth scale and two cells: every
        // query that can change a likelihood lies inside it.
        let grid = match distance_grid {
            None => None,
            Some(h) => Some(
                self.mesh
                    .distance_grid(h, self.spec.tip_radius + no_contact_scale + 2.0 * h)?,
            ),
        };
        Ok(Models3 {
            contact: ContactModel3::new(self.spec.sigma_p, self.spec.sigma_n())?
                .with_stop_sigma(stop_sigma)?
                .with_joint_faces(joint_faces),
            no_contact: NoContactModel3::new(no_contact_scale)?.with_floor(no_contact_floor)?,
            plate,
            grid,
        })
    }

    /// The mesh subtask's policy: its features in order, or the information-driven choice
    /// among them (and the mesh's faces).
    fn policy3(&self, sub: &SubtaskSpec) -> Result<Policy3> {
        let EstimatorSpec::Particles6 {
            stop_sigma, plate, ..
        } = sub.estimator
        else {
            unreachable!("validated: the last subtask is particles-6dof");
        };
        let PolicySpec::Features {
            standoff,
            depth,
            info,
            ..
        } = sub.policy
        else {
            unreachable!("validated: a mesh subtask has the features policy")
        };
        let r = self.spec.tip_radius;
        let features = features_for(sub, &self.mesh, r)?;
        Ok(match info {
            None => Policy3::Order(FeaturePolicy::new(features, standoff, depth)?),
            Some(i) => {
                let mut candidates = features;
                if i.faces {
                    for f in face_features(&self.mesh, r)? {
                        let dup = candidates.iter().any(|c| {
                            (c.point - f.point).norm() < r && c.normal.dot(&f.normal) > 0.99
                        });
                        if !dup {
                            candidates.push(f);
                        }
                    }
                }
                // The stop's position is what a probe measures along its axis, with the
                // stop term's spread (S3's stop_sigma), else the contact point's.
                let sigma = stop_sigma.filter(|s| *s > 0.0).unwrap_or(self.spec.sigma_p);
                Policy3::Info(Box::new(FeatureInfoPolicy::new(
                    candidates,
                    standoff,
                    depth,
                    i.hypotheses,
                    sigma,
                    i.weights,
                    i.max_blocked,
                    plate,
                )?))
            }
        })
    }

    /// Starts a single 6-DOF stage: its particles drawn from the prior over the whole
    /// search region (x and y uniform over it, yaw over the full turn; z, roll and pitch
    /// from the table top's posterior if the table's subtasks estimated it, else uniform
    /// over the subtask's prior), from S3's own stream; its raster if it explores.
    fn start_single(&mut self) -> Result<()> {
        let sub = self.sub3().clone();
        let EstimatorSpec::Particles6 { count, .. } = sub.estimator else {
            unreachable!("validated: the last subtask is particles-6dof");
        };
        let models = self.models3(&sub)?;
        let poses = region_poses(&self.region, count, &mut self.rng);
        let log_w = vec![0.0; count];
        let top = self
            .table_estimate
            .as_ref()
            .and_then(|e| e.top.zip(e.top_cov));
        let r = self.spec.tip_radius;
        let belief = match top {
            Some((top, cov)) => {
                let c = self.table.center();
                let poses3 = poses_on_top(&poses, top, cov, [c.x, c.y], &mut self.rng)?;
                ParticleBelief3::from_poses(self.mesh.clone(), &poses3, &log_w, r, models)?
            }
            None => ParticleBelief3::from_planar_poses(
                self.mesh.clone(),
                &poses,
                &log_w,
                sub.prior.expect("validated").ranges(),
                r,
                models,
                &mut self.rng,
            )?,
        };
        let policy = self.policy3(&sub)?;
        let field = format!("subtasks[{}].policy", self.spec.subtasks.len() - 1);
        let explore = match sub.policy.exploration(&field)? {
            None => None,
            Some(Exploration::Raster) => {
                Some(ExploreRaster::new(self.region, self.mesh.footprint())?)
            }
        };
        let how = match &explore {
            None => "probing the features of its estimate from the first sweep".to_string(),
            Some(x) => format!(
                "exploring by a raster of {} legs until its first contact",
                x.legs()
            ),
        };
        self.s3 = Some(Stage3 {
            belief,
            policy,
            explore,
            sweeps: 0,
            contacts: 0,
        });
        let b = self.region;
        self.event(
            EventKind::Start,
            format!(
                "start {} with {count} particles over x [{:.3}, {:.3}], y [{:.3}, {:.3}] and the full turn of yaw, {how}",
                sub.name,
                b.x_min(),
                b.x_max(),
                b.y_min(),
                b.y_max()
            ),
        );
        Ok(())
    }

    /// Starts S3 once the planar subtasks have ended (or ends the task if S1 found
    /// nothing).
    fn start_s3(&mut self) -> Result<()> {
        let Some(planar_loc) = &self.planar else {
            unreachable!("S3's hand-off follows the planar subtasks");
        };
        if planar_loc.finish_reason() == Some(FinishReason::NotFound) {
            self.finish = Some(FinishReason::NotFound);
            return Ok(());
        }
        let Some(planar) = planar_loc.particles() else {
            self.finish = Some(
                planar_loc
                    .finish_reason()
                    .unwrap_or(FinishReason::PolicyError),
            );
            return Ok(());
        };
        let sub = self.sub3().clone();
        let EstimatorSpec::Particles6 {
            count, resampling, ..
        } = sub.estimator
        else {
            unreachable!("validated: the last subtask is particles-6dof");
        };
        let models = self.models3(&sub)?;
        let prior = sub.prior.expect("validated").ranges();
        // The footprint may be more symmetric than the mesh (a V-block's rectangle): S2's
        // yaw is then known only modulo the footprint's period, and each of its particles
        // stands for every copy. The copies beyond the mesh's own symmetry are added, with
        // the same weight, for S3's evidence to tell apart.
        let (poses, log_w) = symmetric_copies(
            &planar.poses(),
            planar.log_weights(),
            self.mesh.footprint().symmetry(),
            self.mesh.symmetry().order(),
        );
        let top = self
            .table_estimate
            .as_ref()
            .and_then(|e| e.top.zip(e.top_cov));
        let mut belief = match top {
            // The table's subtasks estimated the top: z, roll and pitch are drawn from it.
            Some((top, cov)) => {
                let c = self.table.center();
                let poses3 = poses_on_top(&poses, top, cov, [c.x, c.y], &mut self.rng)?;
                ParticleBelief3::from_poses(
                    self.mesh.clone(),
                    &poses3,
                    &log_w,
                    self.spec.tip_radius,
                    models,
                )?
            }
            None => ParticleBelief3::from_planar_poses(
                self.mesh.clone(),
                &poses,
                &log_w,
                prior,
                self.spec.tip_radius,
                models,
                &mut self.rng,
            )?,
        };
        belief.resample_with(
            &ResampleConfig {
                jitter_scale: 0.0,
                particles: Some(count),
                move_steps: 0,
                ..resample_config(&resampling)
            },
            &mut self.rng,
        )?;
        for e in self.planar_history.clone() {
            belief.extend_history(e)?;
        }
        let mut taken = 0;
        for e in self.plate_evidence.clone() {
            let backup = belief.clone();
            match belief.update(e) {
                Ok(_) => taken += 1,
                Err(err) => {
                    belief = backup;
                    self.event(EventKind::Ignored, format!("plate touch not taken: {err}"));
                }
            }
        }
        let policy = self.policy3(&sub)?;
        let mut s3 = Stage3 {
            belief,
            policy,
            explore: None,
            sweeps: 0,
            contacts: 0,
        };
        if let Some(msg) = maybe_resample(&mut s3.belief, &resampling, count, &mut self.rng)? {
            self.event(EventKind::Resample, msg);
        }
        self.s3 = Some(s3);
        self.event(
            EventKind::Switch,
            format!(
                "start {} with {count} particles ({} planar sweeps in its history, {taken} plate touches)",
                sub.name,
                self.planar_history.len()
            ),
        );
        Ok(())
    }

    /// Takes the outcome of the last planned sweep. In the planar subtasks, a touch of the
    /// plate refits it (the same planar sweep is then planned again, lifted, at most
    /// [`MAX_PLATE_RETRIES`] times); anything else goes to the planar Localizer, projected
    /// on the table (the contact's point and the horizontal part of its normal). In S3, the
    /// observation weighs the 6-DOF particles, which are resampled (resample-move) when
    /// their effective sample size falls below the threshold, and the stop rule is checked.
    ///
    /// Errors: the task has ended; no sweep pending; a radius not the tip's; what the
    /// planar Localizer refuses; every S3 particle vanishing. On error nothing changes.
    pub fn observe(&mut self, obs: &Observation3) -> Result<()> {
        let before = self.observations;
        let r = self.observe_unjournaled(obs);
        // Journaled once taken (an error raised after that, by S3's hand-off, included).
        if self.observations > before {
            self.journal.observed(obs);
            // A blocked sweep never left its start.
            self.tip = Some(if obs.blocked {
                obs.travelled.start()
            } else {
                obs.travelled.end()
            });
        }
        r
    }

    fn observe_unjournaled(&mut self, obs: &Observation3) -> Result<()> {
        if self.is_done() {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "the task has ended".into(),
            });
        }
        if self.in_table() {
            let r = self.spec.tip_radius;
            if (obs.travelled.radius() - r).abs() > 1e-9 * r {
                return Err(DdafsError::RadiusMismatch {
                    sweep: obs.travelled.radius(),
                    belief: r,
                });
            }
            let chain = self.table_chain.as_mut().expect("in the table's subtasks");
            chain.observe(obs)?;
            self.observations += 1;
            return Ok(());
        }
        match self.frame() {
            Some(f) => {
                let inv = f.inverse();
                let local = Observation3 {
                    travelled: Sweep3::new(
                        inv * obs.travelled.start(),
                        inv * obs.travelled.end(),
                        obs.travelled.radius(),
                    )?,
                    contact: match obs.contact {
                        None => None,
                        Some(c) => {
                            Some(Contact3::new(inv * c.point(), c.normal().map(|n| inv * n))?)
                        }
                    },
                    blocked: obs.blocked,
                };
                self.observe_object(&local)
            }
            None => self.observe_object(obs),
        }
    }

    /// Takes an observation of the object's subtasks, table frame.
    fn observe_object(&mut self, obs: &Observation3) -> Result<()> {
        let Some(pending) = self.pending else {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "no sweep is pending: call next_action first".into(),
            });
        };
        let r = self.spec.tip_radius;
        if (obs.travelled.radius() - r).abs() > 1e-9 * r {
            return Err(DdafsError::RadiusMismatch {
                sweep: obs.travelled.radius(),
                belief: r,
            });
        }
        if (obs.travelled.start() - pending.sweep.start()).norm() > 1e-6 {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: format!(
                    "the sweep starts at {:?}, not at the pending sweep's start {:?}",
                    obs.travelled.start(),
                    pending.sweep.start()
                ),
            });
        }
        if self.s3.is_some() {
            return self.observe_s3(obs);
        }
        let (planned, tries) = self.planar_pending.expect("a planar sweep is pending");
        if let (Some(c), false) = (obs.contact, obs.blocked) {
            if is_plate_touch(&c, &obs.travelled) {
                if tries >= MAX_PLATE_RETRIES {
                    self.observations += 1;
                    self.event(
                        EventKind::PolicyError,
                        format!("the planar sweep touched the plate {} times", tries + 1),
                    );
                    self.finish = Some(FinishReason::PolicyError);
                    self.pending = None;
                    return Ok(());
                }
                self.observations += 1;
                let centre = self
                    .planar
                    .as_ref()
                    .expect("a planar sweep is pending")
                    .estimate()
                    .pose()
                    .position();
                self.plate.add(c.point(), centre);
                self.plate_evidence.push(obs.evidence());
                self.event(
                    EventKind::Ignored,
                    format!(
                        "the plate at ({:.4}, {:.4}, {:.4}): refitted, the sweep runs again lifted",
                        c.point().x,
                        c.point().y,
                        c.point().z
                    ),
                );
                self.planar_pending = Some((planned, tries + 1));
                self.pending = None;
                return Ok(());
            }
        }
        let obs2 = project(obs, &planned.sweep)?;
        let planar = self.planar.as_mut().expect("a planar sweep is pending");
        planar.observe(&obs2)?;
        let done = planar.is_done();
        self.observations += 1;
        self.planar_history.push(obs.evidence());
        self.pending = None;
        self.planar_pending = None;
        if done {
            self.start_s3()?;
        }
        Ok(())
    }

    fn observe_s3(&mut self, obs: &Observation3) -> Result<()> {
        let sub = self.sub3().clone();
        let EstimatorSpec::Particles6 {
            count, resampling, ..
        } = sub.estimator
        else {
            unreachable!("validated")
        };
        let backup = self.s3.clone();
        let pending = self.pending;
        let rng_backup = self.rng.clone();
        let s3 = self.s3.as_mut().expect("S3 running");
        let updated = match &resampling.anneal {
            None => s3.belief.update(obs.evidence()).map(|_| None),
            Some(a) => s3
                .belief
                .update_annealed(
                    obs.evidence(),
                    &a.config(),
                    &ResampleConfig {
                        particles: Some(count),
                        ..resample_config(&resampling)
                    },
                    &mut self.rng,
                )
                .map(|s| (s.betas.len() > 1).then_some(s.betas.len())),
        };
        let stages = match updated {
            Ok(v) => v,
            Err(e) => {
                self.s3 = backup;
                self.rng = rng_backup;
                return Err(e);
            }
        };
        let s3 = self.s3.as_mut().expect("S3 running");
        s3.sweeps += 1;
        if obs.contact.is_some() || obs.blocked {
            s3.contacts += usize::from(obs.contact.is_some());
        }
        let exploring = s3.explore.is_some();
        if let (Policy3::Order(p), false) = (&mut s3.policy, exploring) {
            p.advance();
        }
        self.observations += 1;
        self.pending = None;
        let msg = maybe_resample(&mut s3.belief, &resampling, count, &mut self.rng);
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                self.s3 = backup;
                self.observations -= 1;
                self.pending = pending;
                return Err(e);
            }
        };
        if let Some(k) = stages {
            self.event(
                EventKind::Resample,
                format!(
                    "annealed update in {k} stages, resampled to {count} particles between them"
                ),
            );
        }
        if let Some(m) = msg {
            self.event(EventKind::Resample, m);
        }
        if exploring {
            self.explored(obs, &sub.name);
            if self.is_done() {
                return Ok(());
            }
        }
        let s3 = self.s3.as_ref().expect("S3 running");
        let stop = &sub.stop;
        let k = stop.sigmas;
        let converged = s3.contacts >= stop.min_contacts
            && (stop.max_linear.is_some() || stop.max_angular.is_some())
            && s3.belief.is_converged(
                stop.max_linear.map_or(Real::INFINITY, |v| v / k),
                stop.max_angular.map_or(Real::INFINITY, |v| v / k),
            );
        let reason = if converged {
            Some((FinishReason::Converged, EventKind::Converged, "converged"))
        } else if stop.max_contacts.is_some_and(|m| s3.contacts >= m) {
            Some((
                FinishReason::ContactBudget,
                EventKind::BudgetSpent,
                "contact budget spent",
            ))
        } else if stop.max_sweeps.is_some_and(|m| s3.sweeps >= m) {
            Some((
                FinishReason::SweepBudget,
                EventKind::BudgetSpent,
                "sweep budget spent",
            ))
        } else {
            None
        };
        if let Some((reason, kind, why)) = reason {
            self.finish = Some(reason);
            self.event(kind, format!("{} finished: {why}", sub.name));
        }
        Ok(())
    }

    /// A single stage's raster after its sweep `obs` was taken by the belief: a contact
    /// with the object ends the exploration (the features follow); a touch of the plate
    /// refits it and the leg runs again lifted (at most [`MAX_PLATE_RETRIES`] times, then
    /// the task ends with a policy error, as S1's); a free or blocked sweep moves on to
    /// the next leg.
    fn explored(&mut self, obs: &Observation3, name: &str) {
        let s3 = self.s3.as_mut().expect("S3 running");
        let x = s3.explore.as_mut().expect("exploring");
        match (obs.contact, obs.blocked) {
            (Some(c), false) if is_plate_touch(&c, &obs.travelled) => {
                let tries = x.touched_plate();
                let m = s3.belief.mean();
                self.plate.add(c.point(), Point2::new(m.x, m.y));
                if tries > MAX_PLATE_RETRIES {
                    self.event(
                        EventKind::PolicyError,
                        format!("{name}'s raster sweep touched the plate {tries} times"),
                    );
                    self.finish = Some(FinishReason::PolicyError);
                }
            }
            (Some(c), false) => {
                s3.explore = None;
                let p = c.point();
                self.event(
                    EventKind::Switch,
                    format!(
                        "{name} touched the object at ({:.4}, {:.4}, {:.4}): the raster ends, the features follow",
                        p.x, p.y, p.z
                    ),
                );
            }
            (_, true) => {
                x.swept();
                self.event(
                    EventKind::Blocked,
                    format!("{name}'s raster sweep blocked at its start"),
                );
            }
            (None, false) => x.swept(),
        }
    }

    /// The current estimate as a 6-DOF pose: S3's mean once it runs; before, the planar
    /// estimate at the plate's height (roll and pitch 0), or for a single stage before its
    /// first sweep, the search region's centre on the plate (yaw 0).
    pub fn estimate(&self) -> Pose3 {
        let local = self.estimate_in_table();
        match &self.table_estimate {
            None => local,
            Some(e) => Pose3 {
                x: e.pose[0] + e.pose[2].cos() * local.x - e.pose[2].sin() * local.y,
                y: e.pose[1] + e.pose[2].sin() * local.x + e.pose[2].cos() * local.y,
                z: local.z,
                roll: local.roll,
                pitch: local.pitch,
                yaw: crate::math::wrap_angle(local.yaw + e.pose[2]),
            },
        }
    }

    /// [`estimate`](Self::estimate) in the table frame the table's subtasks estimated
    /// (the same as `estimate` for a task without them).
    pub fn estimate_in_table(&self) -> Pose3 {
        match (&self.s3, &self.planar) {
            (Some(s), _) => s.belief.mean(),
            (None, None) => {
                let c = self.region.center();
                Pose3 {
                    x: c.x,
                    y: c.y,
                    z: self.plate.height(c.x, c.y),
                    roll: 0.0,
                    pitch: 0.0,
                    yaw: 0.0,
                }
            }
            (None, Some(planar)) => {
                let e = planar.estimate().pose();
                Pose3 {
                    x: e.x,
                    y: e.y,
                    z: self.plate.height(e.x, e.y),
                    roll: 0.0,
                    pitch: 0.0,
                    yaw: e.yaw,
                }
            }
        }
    }

    /// The covariance of [`estimate`](Self::estimate) in S3 (in the tangent space at the
    /// mean, [`ParticleBelief3::covariance`]); `None` before S3.
    pub fn covariance(&self) -> Option<Matrix6<Real>> {
        let c = self.s3.as_ref().map(|s| s.belief.covariance())?;
        Some(match &self.table_estimate {
            None => c,
            Some(e) => {
                // The touches measured the object in the robot frame: its covariance turns
                // with the table frame (a rotation about z changes only x and y, and adds
                // to the yaw: R_z(γ) R_z(ψ) R_y(θ) R_x(φ) = R_z(γ + ψ) R_y(θ) R_x(φ)).
                let mut j = Matrix6::identity();
                let (sn, cs) = e.pose[2].sin_cos();
                j[(0, 0)] = cs;
                j[(0, 1)] = -sn;
                j[(1, 0)] = sn;
                j[(1, 1)] = cs;
                j * c * j.transpose()
            }
        })
    }

    /// Sweeps run so far (3-D observations taken, plate touches included).
    pub fn total_sweeps(&self) -> usize {
        self.observations
    }

    /// S3's random stream's position, for checkpoint fingerprints.
    pub(crate) fn rng_word_pos(&self) -> u128 {
        self.rng.get_word_pos()
    }
}

/// Each planar pose in `k / gcd(k, m)` copies, its yaw stepped by `2π / k`, where `k` is
/// the footprint's rotational symmetry and `m` the mesh's order about the vertical (the
/// mesh's symmetries need no copies: its errors are taken modulo them); pose by pose, in
/// order.
fn symmetric_copies(
    poses: &[crate::math::Pose2],
    log_w: &[Real],
    footprint_order: u32,
    mesh_order: u32,
) -> (Vec<crate::math::Pose2>, Vec<Real>) {
    let gcd = |mut a: u32, mut b: u32| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a.max(1)
    };
    let k = footprint_order.max(1);
    let copies = k / gcd(k, mesh_order.max(1));
    let step = std::f64::consts::TAU / k as Real;
    let mut p = Vec::with_capacity(poses.len() * copies as usize);
    let mut w = Vec::with_capacity(p.capacity());
    for (q, lw) in poses.iter().zip(log_w) {
        for c in 0..copies {
            p.push(crate::math::Pose2 {
                yaw: crate::math::wrap_angle(q.yaw + c as Real * step),
                ..*q
            });
            w.push(*lw);
        }
    }
    (p, w)
}

/// Resamples `belief` if its effective sample size is below the threshold; the event's
/// message if it did.
fn maybe_resample(
    belief: &mut ParticleBelief3,
    rs: &crate::task::spec::ResamplingSpec,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Option<String>> {
    if rs.ess_threshold <= 0.0 || belief.effective_sample_size() >= rs.ess_threshold * count as Real
    {
        return Ok(None);
    }
    belief.resample_with(
        &ResampleConfig {
            particles: Some(count),
            ..resample_config(rs)
        },
        rng,
    )?;
    Ok(Some(format!("resampled to {count} particles")))
}

fn resample_config(rs: &crate::task::spec::ResamplingSpec) -> ResampleConfig {
    ResampleConfig {
        jitter_scale: rs.jitter_scale,
        max_std_noise_scale: Some(rs.max_std_noise_scale),
        move_steps: rs.move_steps,
        move_particles: rs.move_particles,
        move_until_accepted: rs.move_until_accepted,
        ..ResampleConfig::default()
    }
}

/// The mesh subtask's features: the task's, or the mesh's own.
fn features_for(sub: &SubtaskSpec, mesh: &Mesh, radius: Real) -> Result<Vec<Feature>> {
    let PolicySpec::Features { features, .. } = &sub.policy else {
        unreachable!("validated: a mesh subtask has the features policy")
    };
    let f = if features.is_empty() {
        auto_features(mesh, radius)?
    } else {
        features.iter().map(Feature::from_spec).collect()
    };
    if f.is_empty() {
        return Err(DdafsError::InvalidArgument {
            name: "mesh",
            reason: "no feature of the mesh can be probed (no side, top or plate point)".into(),
        });
    }
    Ok(f)
}

/// Whether a contact is on the plate (or another surface facing up) rather than on the
/// object's side: its normal within 45° of +z, or without a normal, its point below the
/// tip's centre by more than 0.7 tip radii.
fn is_plate_touch(c: &Contact3, travelled: &Sweep3) -> bool {
    match c.normal() {
        Some(n) => n.z > std::f64::consts::FRAC_1_SQRT_2 * n.norm(),
        None => c.point().z < travelled.end().z - 0.7 * travelled.radius(),
    }
}

/// A 3-D observation of a lifted planar sweep, seen by the planar subtasks: its travel
/// projected on the table (from the planned sweep's start), the contact's point and the
/// horizontal part of its normal.
fn project(obs: &Observation3, planned: &Sweep) -> Result<Observation> {
    let (a, b) = (obs.travelled.start(), obs.travelled.end());
    let start = planned.start();
    let travelled = if obs.blocked {
        Sweep::disc(start, planned.radius())?
    } else {
        let end = Point2::new(b.x, b.y);
        if (end - start).norm() < 1e-12 {
            Sweep::new(
                start,
                start + (planned.end() - start) * 1e-9,
                planned.radius(),
            )?
        } else {
            Sweep::new(Point2::new(a.x, a.y), end, planned.radius())?
        }
    };
    let contact = match obs.contact {
        None => None,
        Some(c) => {
            let p = c.point();
            let n = c.normal().and_then(|n| {
                let h = Vector2::new(n.x, n.y);
                (h.norm() > 1e-9).then(|| h / h.norm())
            });
            Some(Contact::new(Point2::new(p.x, p.y), n)?)
        }
    };
    Ok(Observation {
        travelled,
        contact,
        blocked: obs.blocked,
    })
}

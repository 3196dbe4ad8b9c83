//! The targets: task TOML (parse, round trip, then a [`Localizer`] driven for a few steps)
//! and MCAP logs (read strictly and leniently, then replayed).
//!
//! Inputs that parse are run on a copy clamped to the harness's budget ([`Budget`]: particle
//! count, resample moves, candidate offsets, angles and modes, grid nodes), so that an
//! execution takes milliseconds; the caps of `ddafs_core::limits` are checked on the input
//! as given, before the clamp.

use std::path::Path;

use ddafs_core::task::spec::{EstimatorSpec, PolicySpec};
use ddafs_core::{
    Bounds, Contact, ConvexPolygon, Localizer, Observation, Point2, Pose2, Sweep, TaskSpec, Vector2,
};
use ddafs_sim::record::{self, RecordOptions, ReplayOptions};
use ddafs_sim::{ArmConfig, IdealSensor, Scenario, SensorKind, World};
use rand::{Rng, SeedableRng};

use crate::engine::{fnv, normalise, Outcome, Target};
use crate::mutate::{self, FuzzRng, McapMsg};

/// How much work one execution may do with an accepted input.
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    /// Particles per particle subtask (larger counts are clamped to this).
    pub particles: usize,
    /// `next_action`/`observe` steps per localizer.
    pub steps: usize,
    /// Grid nodes above which the localizer is not run.
    pub grid_nodes: f64,
    /// Observations replayed from a log.
    pub replay_observations: usize,
}

impl Budget {
    /// The budget of a release build.
    pub fn release() -> Self {
        Self {
            particles: 1000,
            steps: 10,
            grid_nodes: 50_000.0,
            replay_observations: 10,
        }
    }

    /// A smaller budget, for `cargo test` in the dev profile.
    pub fn test() -> Self {
        Self {
            particles: 150,
            steps: 6,
            grid_nodes: 5_000.0,
            replay_observations: 5,
        }
    }
}

/// The task files of `examples/tasks`.
pub const EXAMPLE_TASKS: &[&str] = &[
    include_str!("../../../examples/tasks/rectangle.toml"),
    include_str!("../../../examples/tasks/rectangle-info.toml"),
];

fn shapes() -> Vec<(ConvexPolygon, Bounds)> {
    let mut out = Vec::new();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).ok();
    let small = Bounds::new(-0.2, -0.2, 0.3, 0.3).ok();
    let rect = ConvexPolygon::rectangle(0.25, 0.15).ok();
    let thin = ConvexPolygon::rectangle(0.3, 0.02).ok();
    let tri = ConvexPolygon::new(vec![
        Point2::new(-0.06, -0.05),
        Point2::new(0.1, -0.04),
        Point2::new(-0.02, 0.09),
    ])
    .ok();
    for (s, t) in [
        (rect.clone(), table),
        (tri, table),
        (thin, small),
        (rect, small),
    ] {
        if let (Some(s), Some(t)) = (s, t) {
            out.push((s, t));
        }
    }
    out
}

/// `spec` clamped to `b`; `None` if its grid is above the budget for this shape and table.
pub fn budgeted(
    spec: &TaskSpec,
    shape: &ConvexPolygon,
    table: &Bounds,
    b: &Budget,
) -> Option<TaskSpec> {
    let mut s = spec.clone();
    let region = match s.initial_region {
        Some(r) => Bounds::new(r[0], r[1], r[2], r[3]).ok()?,
        None => *table,
    };
    for sub in &mut s.subtasks {
        if let EstimatorSpec::Grid { spacing, .. } = &sub.estimator {
            let h = spacing.resolve(shape);
            let nodes = (region.width() / h).ceil() * (region.height() / h).ceil();
            if nodes.is_nan() || nodes > b.grid_nodes {
                return None;
            }
        }
        if let PolicySpec::Raster { pitch: Some(p) } = &sub.policy {
            let columns = region.width() / p.resolve(shape);
            if columns.is_nan() || columns > b.grid_nodes {
                return None;
            }
        }
        if let EstimatorSpec::Particles {
            count, resampling, ..
        } = &mut sub.estimator
        {
            *count = (*count).min(b.particles);
            resampling.move_steps = resampling.move_steps.min(3);
        }
        if let PolicySpec::Info(p) = &mut sub.policy {
            p.offsets.truncate(5);
            p.angles_deg.truncate(3);
            p.modes = p.modes.min(3);
            p.max_hypotheses = Some(p.max_hypotheses.unwrap_or(b.particles).min(b.particles));
        }
    }
    Some(s)
}

fn finite_estimate(loc: &Localizer) -> Result<(), String> {
    let e = loc.estimate();
    if e.x.is_finite() && e.y.is_finite() && e.yaw.is_none_or(f64::is_finite) {
        Ok(())
    } else {
        Err(format!(
            "non-finite estimate ({}, {}, {:?}) after {} sweeps",
            e.x,
            e.y,
            e.yaw,
            loc.total_sweeps()
        ))
    }
}

/// An observation for `planned`: mostly what an ideal sensor reports against `world`, else
/// one a careless or hostile controller would send.
fn observation(rng: &mut FuzzRng, world: Option<&World>, planned: &Sweep) -> Option<Observation> {
    let s = planned.start();
    let f = planned.end();
    let r = planned.radius();
    let dir = (f - s).try_normalize(1e-15).unwrap_or(Vector2::x());
    match (rng.random_range(0..10), world) {
        (0..=5, Some(w)) => IdealSensor {
            sigma_p: 0.003,
            sigma_n: 0.08,
            stop: ddafs_sim::StopError::default(),
        }
        .execute(w, planned, rng)
        .ok(),
        (6, _) => Some(Observation {
            travelled: *planned,
            contact: None,
            blocked: true,
        }),
        (7, _) => {
            // A contact part way, its normal along the motion or opposing it, the point
            // possibly far from the stop.
            let t = rng.random_range(0.0..1.0);
            let stop = s + (f - s) * t;
            let off = if rng.random() {
                Vector2::new(0.5, -0.5)
            } else {
                Vector2::zeros()
            };
            let n = if rng.random() { dir } else { -dir };
            let travelled = Sweep::new(s, stop, r).ok()?;
            let c = Contact::new(stop + dir * r + off, Some(n)).ok()?;
            Some(Observation::contact(travelled, c))
        }
        (8, _) => {
            // Another tip radius, or a sweep elsewhere.
            let travelled = if rng.random() {
                Sweep::new(s, f, r * 2.0).ok()?
            } else {
                Sweep::new(s + Vector2::new(0.2, 0.0), f, r).ok()?
            };
            Some(Observation::free(travelled))
        }
        _ => Some(Observation::free(*planned)),
    }
}

/// Drives a localizer for `spec` on `shape` and `table` for `b.steps` steps. `Ok` carries
/// the outcome kind, `Err` a failed oracle.
fn drive(
    spec: &TaskSpec,
    shape: &ConvexPolygon,
    table: &Bounds,
    seed: u64,
    b: &Budget,
) -> Result<String, String> {
    let Some(spec) = budgeted(spec, shape, table, b) else {
        return Ok("over the harness budget".into());
    };
    let mut loc = match Localizer::new(&spec, shape, *table, seed) {
        Ok(l) => l,
        Err(e) => {
            return Ok(format!(
                "Localizer::new refused: {}",
                normalise(&e.to_string())
            ))
        }
    };
    let mut rng = FuzzRng::seed_from_u64(seed);
    let region = loc.region();
    let pose = Pose2 {
        x: rng.random_range(region.x_min()..=region.x_max()),
        y: rng.random_range(region.y_min()..=region.y_max()),
        yaw: rng.random_range(-3.2..3.2),
    };
    let world = World::new(*table, shape.clone(), pose).ok();
    let mut refused = 0;
    let mut steps = 0;
    for _ in 0..b.steps {
        let Some(action) = loc.next_action() else {
            break;
        };
        steps += 1;
        let Some(obs) = observation(&mut rng, world.as_ref(), &action.sweep) else {
            continue;
        };
        if loc.observe(&obs).is_err() {
            refused += 1;
        }
        finite_estimate(&loc)?;
    }
    let _ = loc.events();
    Ok(format!(
        "{:?}, particles {}, {} steps, {} refused",
        loc.subtask(),
        loc.particles().is_some(),
        steps.min(3),
        refused.min(2)
    ))
}

/// Task TOML: [`TaskSpec::from_toml_str`], a round trip through
/// [`TaskSpec::to_toml_string`], then [`Localizer::new`] on a few shapes and tables and a
/// few `next_action`/`observe` steps.
pub struct TaskToml {
    /// Work allowed per execution.
    pub budget: Budget,
}

impl Target for TaskToml {
    fn name(&self) -> &'static str {
        "task-toml"
    }

    fn extension(&self) -> &'static str {
        "toml"
    }

    fn seeds(&self) -> Vec<Vec<u8>> {
        let mut out: Vec<Vec<u8>> = EXAMPLE_TASKS
            .iter()
            .map(|t| t.as_bytes().to_vec())
            .collect();
        if let Ok(mut t) = TaskSpec::paper_rectangle(500, true) {
            out.push(t.to_toml_string().into_bytes());
            if t.set_policy("info").is_ok() {
                out.push(t.to_toml_string().into_bytes());
            }
        }
        out
    }

    fn run(&self, input: &[u8]) -> Outcome {
        let Ok(text) = std::str::from_utf8(input) else {
            return Outcome::Rejected("not UTF-8".into());
        };
        let spec = match TaskSpec::from_toml_str(text) {
            Ok(s) => s,
            Err(e) => return Outcome::Rejected(normalise(&e.to_string())),
        };
        let again = spec.to_toml_string();
        match TaskSpec::from_toml_str(&again) {
            Ok(s) if s == spec => {}
            Ok(_) => return Outcome::Bug("to_toml_string does not round-trip".into()),
            Err(e) => {
                return Outcome::Bug(format!(
                    "to_toml_string gives a task that does not parse: {e}"
                ))
            }
        }
        let h = fnv(input);
        let all = shapes();
        let mut kinds = Vec::new();
        for k in 0..2 {
            let (shape, table) = &all[(h as usize + k) % all.len()];
            match drive(&spec, shape, table, h.wrapping_add(k as u64), &self.budget) {
                Ok(kind) => kinds.push(kind),
                Err(m) => return Outcome::Bug(m),
            }
        }
        Outcome::Accepted(kinds.join(" | "))
    }

    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        if rng.random_bool(0.75) {
            mutate::mutate_text(rng, input, corpus);
        } else {
            mutate::mutate_bytes(rng, input, corpus);
        }
    }

    fn max_len(&self) -> usize {
        64 << 10
    }
}

/// MCAP logs: [`record::read_log_bytes`] strict and lenient, then [`record::replay`] (with
/// the log's setup, or the paper's task, rectangle and table without one; on some inputs
/// with contacts computed from the wrench stream).
pub struct Mcap {
    /// Work allowed per execution.
    pub budget: Budget,
    /// The seeds' messages, for message-level mutations.
    pub parsed: Vec<Vec<McapMsg>>,
    /// The seed files.
    pub files: Vec<Vec<u8>>,
}

impl Mcap {
    /// Records the seed corpus: short episodes (few particles, small clouds) with the ideal
    /// and the arm sensor, open-loop and info policies; each also re-encoded uncompressed
    /// without CRCs, so that byte mutations reach the messages.
    pub fn new(budget: Budget) -> Self {
        let dir = std::env::temp_dir().join(format!("ddafs-fuzz-seeds-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let mut files = Vec::new();
        let pose = Pose2 {
            x: 0.45,
            y: 0.55,
            yaw: 0.4,
        };
        let opts = RecordOptions {
            max_cloud_points: 32,
            ..Default::default()
        };
        let mut k = 0;
        for policy in ["open-loop", "info"] {
            for arm in [false, true] {
                let Ok(mut task) = TaskSpec::paper_rectangle(budget.particles.min(400), false)
                else {
                    continue;
                };
                if task.set_policy(policy).is_err() {
                    continue;
                }
                let Ok(mut sc) = Scenario::paper(1.0, pose) else {
                    continue;
                };
                if arm {
                    sc.sensor = SensorKind::Arm(ArmConfig::default());
                }
                let p = dir.join(format!("seed-{k}.mcap"));
                k += 1;
                if record::record_episode(&task, &sc, 7, &p, opts).is_ok() {
                    if let Ok(b) = std::fs::read(&p) {
                        files.push(b);
                    }
                }
                let _ = std::fs::remove_file(&p);
            }
        }
        let _ = std::fs::remove_dir(&dir);
        let mut parsed = Vec::new();
        let mut rng = FuzzRng::seed_from_u64(1);
        let mut out = Vec::new();
        for f in files {
            let Some(msgs) = mutate::parse_mcap(&f) else {
                continue;
            };
            // The arm's 1 kHz streams (/wrench, and /tf with the tip per sample) make files
            // of megabytes: of each topic with more than 200 messages, keep the last 20
            // before each observation (the stop and its averaging window).
            let mut per_topic: std::collections::HashMap<&str, usize> = Default::default();
            for m in &msgs {
                *per_topic.entry(m.topic.as_str()).or_default() += 1;
            }
            let busy: std::collections::HashSet<String> = per_topic
                .into_iter()
                .filter(|(_, n)| *n > 200)
                .map(|(t, _)| t.to_string())
                .collect();
            if busy.is_empty() {
                out.push(f);
                out.push(mutate::write_mcap(&mut rng, &msgs));
                parsed.push(msgs);
                continue;
            }
            let mut kept = Vec::new();
            let mut window: std::collections::VecDeque<McapMsg> = Default::default();
            for m in msgs {
                if busy.contains(&m.topic) {
                    window.push_back(m);
                    if window.len() > 20 * busy.len() {
                        window.pop_front();
                    }
                    continue;
                }
                if m.topic == "/ddafs/observation" {
                    kept.extend(window.drain(..));
                }
                kept.push(m);
            }
            for _ in 0..2 {
                let b = mutate::write_mcap(&mut rng, &kept);
                if !b.is_empty() {
                    out.push(b);
                }
            }
            parsed.push(kept);
        }
        let files: Vec<Vec<u8>> = out.into_iter().filter(|b| !b.is_empty()).collect();
        Self {
            budget,
            parsed,
            files,
        }
    }
}

impl Target for Mcap {
    fn name(&self) -> &'static str {
        "mcap"
    }

    fn extension(&self) -> &'static str {
        "mcap"
    }

    fn seeds(&self) -> Vec<Vec<u8>> {
        if std::env::var_os("DDAFS_FUZZ_SLOW").is_some() {
            let sizes: Vec<usize> = self.files.iter().map(|f| f.len()).collect();
            eprintln!("mcap seed sizes: {sizes:?}");
        }
        let mut out = self.files.clone();
        out.push(b"\x89MCAP0\r\n".to_vec());
        out
    }

    fn run(&self, input: &[u8]) -> Outcome {
        let path = Path::new("fuzz-input.mcap");
        let strict = record::read_log_bytes(path, input, false);
        let lenient = record::read_log_bytes(path, input, true);
        let mut log = match (lenient, &strict) {
            (Ok(l), _) => l,
            (Err(e), _) => return Outcome::Rejected(normalise(&e.to_string())),
        };
        let strict_kind = if strict.is_ok() { "clean" } else { "damaged" };
        log.observations.truncate(self.budget.replay_observations);
        let shape = ConvexPolygon::rectangle(0.25, 0.15).ok();
        let table = Bounds::new(0.0, 0.0, 1.0, 1.0).ok();
        let mut opts = ReplayOptions {
            lenient: true,
            ..Default::default()
        };
        if let Some(setup) = &mut log.setup {
            let shape = ConvexPolygon::new(
                setup
                    .shape
                    .iter()
                    .map(|v| Point2::new(v[0], v[1]))
                    .collect(),
            );
            let table = Bounds::new(
                setup.table[0],
                setup.table[1],
                setup.table[2],
                setup.table[3],
            );
            if let (Ok(shape), Ok(table)) = (shape, table) {
                match budgeted(&setup.task, &shape, &table, &self.budget) {
                    Some(t) => setup.task = t,
                    None => {
                        return Outcome::Accepted(format!(
                            "{strict_kind}, setup over the harness budget"
                        ))
                    }
                }
            }
        } else {
            let Ok(task) = TaskSpec::paper_rectangle(self.budget.particles.min(300), false) else {
                return Outcome::Bug("the paper task does not build".into());
            };
            opts.task = Some(task);
            opts.shape = shape;
            opts.table = table;
        }
        if !log.wrenches.is_empty() && fnv(input).is_multiple_of(3) {
            opts.contacts_from_wrenches = Some(ArmConfig::default());
        }
        match record::replay(&log, &opts) {
            Ok(r) => {
                let e = r.estimate;
                if !(e.x.is_finite() && e.y.is_finite() && e.yaw.is_none_or(f64::is_finite)) {
                    return Outcome::Bug(format!("replay gives a non-finite estimate {e:?}"));
                }
                Outcome::Accepted(format!(
                    "{strict_kind}, replay {:?}, lost {}, setup {}, wrenches {}",
                    r.state,
                    r.lost.is_some(),
                    log.setup.is_some(),
                    !log.wrenches.is_empty()
                ))
            }
            Err(e) => Outcome::Rejected(format!("replay: {}", normalise(&e.to_string()))),
        }
    }

    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        mutate::mutate_mcap(rng, input, corpus, &self.parsed);
    }

    fn max_len(&self) -> usize {
        1 << 20
    }
}

/// rosbag2 bags: [`record::read_any_bytes`] (an MCAP file of CDR messages is read as a bag:
/// wrenches, TF, the guarded-move topic), then [`record::replay`] with contacts from the
/// wrenches, the paper's task, rectangle and table; moves from the Bool topic or, on some
/// inputs, from the tool's motion.
pub struct Rosbag {
    /// Work allowed per execution.
    pub budget: Budget,
    /// The seeds' messages, for message-level mutations.
    pub parsed: Vec<Vec<McapMsg>>,
    /// The seed files.
    pub files: Vec<Vec<u8>>,
}

/// A small valid bag: a free guarded move and one that ends in a contact (the force rises
/// past the arm's 50 N threshold), 1 kHz wrenches and TF, marked on `/ddafs/guarded_move`
/// (without the marks when `marks` is false: moves from motion).
pub fn seed_bag(marks: bool) -> Vec<McapMsg> {
    use record::ros_msgs::{
        schema_text, BoolMsg, Header, Quaternion, RosMessage, TfMessage, TransformStamped, Vector3,
        WrenchStamped,
    };
    let ms = 1_000_000u64;
    let msg = |topic: &str, ty: &str, t: u64, data: Vec<u8>| McapMsg {
        topic: topic.into(),
        schema: Some((
            ty.into(),
            "ros2msg".into(),
            schema_text(ty).unwrap_or_default().into_bytes(),
        )),
        encoding: "cdr".into(),
        log_time: t,
        data,
    };
    let tip = |t: u64, x: f64, y: f64, z: f64| TfMessage {
        transforms: vec![TransformStamped {
            header: Header::new(t, "table"),
            child_frame_id: "tip".into(),
            translation: Vector3::new(x, y, z),
            rotation: Quaternion::default(),
        }],
    };
    let mut out = Vec::new();
    let mut t = 0;
    // Move 0 along y = 0.9 (free), move 1 along y = 0.5 towards +x ending on a face.
    for (m, y, force_from) in [(0u64, 0.9, usize::MAX), (1, 0.5, 30)] {
        let start = t;
        if marks {
            out.push(msg(
                "/ddafs/guarded_move",
                BoolMsg::TYPE,
                t,
                BoolMsg { data: true }.encode(),
            ));
        }
        out.push(msg(
            "/tf",
            TfMessage::TYPE,
            t,
            tip(t, 0.1, y, 0.05).encode(),
        ));
        for k in 1..=40usize {
            t = start + k as u64 * ms;
            let x = 0.1 + 0.0005 * k as f64;
            out.push(msg("/tf", TfMessage::TYPE, t, tip(t, x, y, 0.05).encode()));
            let f = if k >= force_from {
                10.0 * (k - force_from + 1) as f64
            } else {
                0.3
            };
            let w = WrenchStamped {
                header: Header::new(t, "ft_sensor"),
                force: Vector3::new(f, 0.0, 0.1),
                torque: Vector3::new(0.0, 0.2 * f, 0.0),
            };
            out.push(msg("/wrench", WrenchStamped::TYPE, t, w.encode()));
        }
        if marks {
            out.push(msg(
                "/ddafs/guarded_move",
                BoolMsg::TYPE,
                t,
                BoolMsg { data: false }.encode(),
            ));
        }
        // A lifted transfer to the next start.
        t += 100 * ms;
        out.push(msg(
            "/tf",
            TfMessage::TYPE,
            t,
            tip(t, 0.12, y, 0.15).encode(),
        ));
        t += 100 * ms;
        out.push(msg(
            "/tf",
            TfMessage::TYPE,
            t,
            tip(t, 0.1, 0.5, 0.15).encode(),
        ));
        t += 100 * ms + m;
    }
    out
}

impl Rosbag {
    /// The seed corpus: [`seed_bag`] with and without its marks, each written compressed and
    /// uncompressed.
    pub fn new(budget: Budget) -> Self {
        let mut rng = FuzzRng::seed_from_u64(2);
        let parsed = vec![seed_bag(true), seed_bag(false)];
        let mut files = Vec::new();
        for msgs in &parsed {
            for _ in 0..2 {
                let b = mutate::write_mcap(&mut rng, msgs);
                if !b.is_empty() {
                    files.push(b);
                }
            }
        }
        Self {
            budget,
            parsed,
            files,
        }
    }
}

impl Target for Rosbag {
    fn name(&self) -> &'static str {
        "rosbag"
    }

    fn extension(&self) -> &'static str {
        "mcap"
    }

    fn seeds(&self) -> Vec<Vec<u8>> {
        self.files.clone()
    }

    fn run(&self, input: &[u8]) -> Outcome {
        let path = Path::new("fuzz-input.mcap");
        let Ok(task) = TaskSpec::paper_rectangle(self.budget.particles.min(300), false) else {
            return Outcome::Bug("the paper task does not build".into());
        };
        let mut opts = ReplayOptions {
            lenient: true,
            task: Some(task),
            shape: ConvexPolygon::rectangle(0.25, 0.15).ok(),
            table: Bounds::new(0.0, 0.0, 1.0, 1.0).ok(),
            contacts_from_wrenches: Some(ArmConfig::default()),
            ..Default::default()
        };
        if fnv(input).is_multiple_of(2) {
            opts.bag.moves = record::MoveSource::Motion;
        }
        let mut log = match record::read_any_bytes(path, input, &opts) {
            Ok(l) => l,
            Err(e) => return Outcome::Rejected(normalise(&e.to_string())),
        };
        if !log.bag {
            return Outcome::Accepted("not a bag".into());
        }
        log.observations.truncate(self.budget.replay_observations);
        // Setups in a mutated bag are ignored: the harness's task runs.
        log.setup = None;
        match record::replay(&log, &opts) {
            Ok(r) => {
                let e = r.estimate;
                if !(e.x.is_finite() && e.y.is_finite() && e.yaw.is_none_or(f64::is_finite)) {
                    return Outcome::Bug(format!("replay gives a non-finite estimate {e:?}"));
                }
                Outcome::Accepted(format!(
                    "bag, {} moves, replay {:?}, lost {}",
                    log.observations.len(),
                    r.state,
                    r.lost.is_some()
                ))
            }
            Err(e) => Outcome::Rejected(format!("replay: {}", normalise(&e.to_string()))),
        }
    }

    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        mutate::mutate_mcap(rng, input, corpus, &self.parsed);
    }

    fn max_len(&self) -> usize {
        1 << 20
    }
}

/// Checkpoints: [`Localizer::restore`] (after [`Localizer::inspect_checkpoint`], to skip
/// tasks above the harness budget), [`ddafs_core::GridBelief::from_bytes`] and
/// [`ddafs_core::ParticleBelief::from_bytes`] on every input. Half the inputs get their
/// checksum recomputed first (by the input's hash), so that mutations reach the CBOR
/// payload and the validation behind it rather than stopping at the checksum. A restored
/// value's checkpoint must restore to one with the same checkpoint (the input itself may
/// encode its values non-canonically); a restored Localizer must have a finite estimate and
/// take a few more `next_action`/`observe` steps.
pub struct Checkpoint {
    /// Work allowed per execution.
    pub budget: Budget,
}

/// `bytes` with its trailing checksum recomputed (see [`ddafs_core::checkpoint`]).
pub fn reseal(bytes: &mut [u8]) {
    use ddafs_core::checkpoint::TRAILER_LEN;
    if bytes.len() >= TRAILER_LEN {
        let n = bytes.len() - TRAILER_LEN;
        let h = ddafs_core::checkpoint::checksum(&bytes[..n]);
        bytes[n..].copy_from_slice(&h.to_le_bytes());
    }
}

impl Target for Checkpoint {
    fn name(&self) -> &'static str {
        "checkpoint"
    }

    fn extension(&self) -> &'static str {
        "ckpt"
    }

    fn seeds(&self) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        let all = shapes();
        for (k, policy) in ["open-loop", "info"].into_iter().enumerate() {
            let Ok(mut spec) = TaskSpec::paper_rectangle(self.budget.particles.min(200), k == 1)
            else {
                continue;
            };
            if spec.set_policy(policy).is_err() {
                continue;
            }
            let (shape, table) = &all[k % all.len()];
            // Seeds within the harness budget, so that the unmutated ones are restored.
            let Some(spec) = budgeted(&spec, shape, table, &self.budget) else {
                continue;
            };
            let Ok(mut loc) = Localizer::new(&spec, shape, *table, 5 + k as u64) else {
                continue;
            };
            let mut rng = FuzzRng::seed_from_u64(k as u64);
            let region = loc.region();
            let pose = Pose2 {
                x: 0.5 * (region.x_min() + region.x_max()),
                y: 0.5 * (region.y_min() + region.y_max()),
                yaw: 0.3,
            };
            let world = World::new(*table, shape.clone(), pose).ok();
            for step in 0..self.budget.steps {
                if let Ok(b) = loc.checkpoint() {
                    if step % 3 == 0 {
                        out.push(b);
                    }
                }
                let Some(a) = loc.next_action() else { break };
                if let Some(obs) = observation(&mut rng, world.as_ref(), &a.sweep) {
                    let _ = loc.observe(&obs);
                }
            }
            if let Ok(b) = loc.checkpoint() {
                out.push(b);
            }
            if let Some(p) = loc.particles() {
                if let Ok(b) = p.to_bytes() {
                    out.push(b);
                }
            }
            if let Some(g) = loc.grid() {
                if let Ok(b) = g.to_bytes() {
                    out.push(b);
                }
            }
        }
        out.push(b"DDAFS-CK".to_vec());
        out
    }

    fn run(&self, input: &[u8]) -> Outcome {
        let mut bytes = input.to_vec();
        if fnv(input) & 1 == 0 {
            reseal(&mut bytes);
        }
        let mut kinds = Vec::new();
        match ddafs_core::GridBelief::from_bytes(&bytes) {
            Ok(g) => {
                // The input may encode its values non-canonically; their canonical bytes
                // must round-trip exactly.
                let b1 = g.to_bytes().ok();
                let b2 = b1
                    .as_deref()
                    .and_then(|b| ddafs_core::GridBelief::from_bytes(b).ok())
                    .and_then(|h| h.to_bytes().ok());
                if b1.is_none() || b1 != b2 {
                    return Outcome::Bug("a restored grid does not round-trip".into());
                }
                kinds.push("grid".to_string());
            }
            Err(e) => kinds.push(format!("grid: {}", normalise(&e.to_string()))),
        }
        match ddafs_core::ParticleBelief::from_bytes(&bytes) {
            Ok(p) => {
                let b1 = p.to_bytes().ok();
                let b2 = b1
                    .as_deref()
                    .and_then(|b| ddafs_core::ParticleBelief::from_bytes(b).ok())
                    .and_then(|q| q.to_bytes().ok());
                if b1.is_none() || b1 != b2 {
                    return Outcome::Bug("restored particles do not round-trip".into());
                }
                let m = p.mean();
                if !(m.x.is_finite() && m.y.is_finite() && m.yaw.is_finite()) {
                    return Outcome::Bug("restored particles have a non-finite mean".into());
                }
                kinds.push("particles".to_string());
            }
            Err(e) => kinds.push(format!("particles: {}", normalise(&e.to_string()))),
        }
        let info = match Localizer::inspect_checkpoint(&bytes) {
            Ok(i) => i,
            Err(e) => {
                let msg = normalise(&e.to_string());
                return if kinds.iter().any(|k| k == "grid" || k == "particles") {
                    Outcome::Accepted(kinds.join(" | "))
                } else {
                    Outcome::Rejected(msg)
                };
            }
        };
        match budgeted(&info.spec, &info.shape, &info.table, &self.budget) {
            Some(s) if s == info.spec && info.steps <= 4 * self.budget.steps => {}
            _ => return Outcome::Accepted("over the harness budget".into()),
        }
        let mut loc = match Localizer::restore(&bytes) {
            Ok(l) => l,
            Err(e) => return Outcome::Rejected(normalise(&e.to_string())),
        };
        let b1 = match loc.checkpoint() {
            Ok(b) => b,
            Err(e) => return Outcome::Bug(format!("a restored Localizer cannot checkpoint: {e}")),
        };
        match Localizer::restore(&b1).and_then(|l| l.checkpoint()) {
            Ok(b2) if b2 == b1 => {}
            Ok(_) => return Outcome::Bug("a restored Localizer does not round-trip".into()),
            Err(e) => {
                return Outcome::Bug(format!(
                    "a restored Localizer's checkpoint does not restore: {e}"
                ))
            }
        }
        if let Err(m) = finite_estimate(&loc) {
            return Outcome::Bug(m);
        }
        let mut rng = FuzzRng::seed_from_u64(fnv(input));
        for _ in 0..3 {
            let Some(a) = loc.next_action() else { break };
            if let Some(obs) = observation(&mut rng, None, &a.sweep) {
                let _ = loc.observe(&obs);
            }
            if let Err(m) = finite_estimate(&loc) {
                return Outcome::Bug(m);
            }
        }
        Outcome::Accepted(format!(
            "restored {:?}, {} steps",
            loc.subtask(),
            info.steps.min(4)
        ))
    }

    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        mutate::mutate_bytes(rng, input, corpus);
    }

    fn max_len(&self) -> usize {
        1 << 20
    }
}

/// Mesh files: [`ddafs_sim::mesh_file::mesh_from_stl`] and
/// [`ddafs_sim::mesh_file::mesh_from_obj`] on every input, with and without the scale and
/// place-on-base options. A mesh that passes validation must have a finite positive volume
/// and bounding radius, a footprint of positive area, and finite signed distances.
pub struct MeshFiles;

/// A mesh as binary STL (80-byte header, count, 50 bytes a triangle).
pub fn binary_stl(mesh: &ddafs_core::geometry::Mesh) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b[..5].copy_from_slice(b"ddafs");
    b.extend_from_slice(&(mesh.triangles().len() as u32).to_le_bytes());
    for t in mesh.triangles() {
        for _ in 0..3 {
            // The normal is recomputed by the reader: zeros are allowed.
            b.extend_from_slice(&0f32.to_le_bytes());
        }
        for &i in t {
            let v = mesh.vertices()[i as usize];
            for c in [v.x, v.y, v.z] {
                b.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

/// A mesh as ASCII STL.
pub fn ascii_stl(mesh: &ddafs_core::geometry::Mesh) -> Vec<u8> {
    let mut s = String::from("solid ddafs\n");
    for t in mesh.triangles() {
        s.push_str("facet normal 0 0 0\nouter loop\n");
        for &i in t {
            let v = mesh.vertices()[i as usize];
            s.push_str(&format!(
                "vertex {} {} {}\n",
                v.x as f32, v.y as f32, v.z as f32
            ));
        }
        s.push_str("endloop\nendfacet\n");
    }
    s.push_str("endsolid ddafs\n");
    s.into_bytes()
}

/// A mesh as Wavefront OBJ (1-based indices).
pub fn obj(mesh: &ddafs_core::geometry::Mesh) -> Vec<u8> {
    let mut s = String::from("# ddafs\no part\n");
    for v in mesh.vertices() {
        s.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
    }
    for t in mesh.triangles() {
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s.into_bytes()
}

fn check_mesh(m: &ddafs_core::geometry::Mesh) -> Result<(), String> {
    let (v, r) = (m.volume(), m.bounding_radius());
    if !(v.is_finite() && v > 0.0 && r.is_finite() && r > 0.0) {
        return Err(format!(
            "a valid mesh has volume {v} and bounding radius {r}"
        ));
    }
    let area = m.footprint().area();
    if area.is_nan() || area <= 0.0 {
        return Err("a valid mesh has an empty footprint".into());
    }
    let c = m.centroid();
    for p in [
        c,
        c + ddafs_core::geometry::Vector3::new(10.0 * r, 0.0, 0.0),
        ddafs_core::geometry::Point3::new(0.0, 0.0, -1.0),
    ] {
        let d = m.signed_distance(&p);
        if !d.is_finite() {
            return Err(format!("signed distance {d} at {p:?}"));
        }
    }
    Ok(())
}

impl Target for MeshFiles {
    fn name(&self) -> &'static str {
        "mesh"
    }

    fn extension(&self) -> &'static str {
        "mesh"
    }

    fn seeds(&self) -> Vec<Vec<u8>> {
        use ddafs_core::geometry::Mesh;
        let mut out = Vec::new();
        let meshes = [
            Mesh::cuboid(0.2, 0.1, 0.05),
            Mesh::l_bracket(0.12, 0.08, 0.06, 0.015),
            ConvexPolygon::rectangle(0.1, 0.05).and_then(|p| Mesh::extrude(&p, 0.04)),
        ];
        for m in meshes.into_iter().flatten() {
            out.push(binary_stl(&m));
            out.push(ascii_stl(&m));
            out.push(obj(&m));
        }
        out
    }

    fn run(&self, input: &[u8]) -> Outcome {
        use ddafs_sim::mesh_file::{mesh_from_obj, mesh_from_stl, MeshReadOptions};
        let options = if fnv(input) & 1 == 0 {
            MeshReadOptions::default()
        } else {
            MeshReadOptions {
                scale: 0.001,
                place_on_base: true,
            }
        };
        let mut kinds = Vec::new();
        for (format, read) in [
            ("stl", mesh_from_stl as fn(&[u8], &MeshReadOptions) -> _),
            ("obj", mesh_from_obj),
        ] {
            match read(input, &options) {
                Ok(m) => {
                    if let Err(e) = check_mesh(&m) {
                        return Outcome::Bug(format!("{format}: {e}"));
                    }
                    kinds.push(format!(
                        "{format}: {} triangles",
                        m.triangles().len().min(64)
                    ));
                }
                Err(e) => kinds.push(format!("{format}: {}", normalise(&e.to_string()))),
            }
        }
        if kinds.iter().any(|k| k.contains("triangles")) {
            Outcome::Accepted(kinds.join(" | "))
        } else {
            Outcome::Rejected(kinds.join(" | "))
        }
    }

    fn mutate(&self, rng: &mut FuzzRng, input: &mut Vec<u8>, corpus: &[Vec<u8>]) {
        mutate::mutate_bytes(rng, input, corpus);
    }

    fn max_len(&self) -> usize {
        1 << 18
    }
}

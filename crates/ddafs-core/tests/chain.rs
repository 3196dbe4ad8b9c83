//! Chains of subtasks through the public API (`human-experiment`): the table's subtasks
//! (its sides, then its top) before S1, S2 and S3; the hand-off of each DOF's posterior;
//! skipping; the task file's errors for an inconsistent chain; and the table's estimate
//! placing the object's subtasks, with an exact in-test sensor for a table placed in the
//! robot frame (its vertical sides and its tilted top, and the mesh on it).

#[allow(dead_code)] // the helpers the other 6-DOF tests use too
mod plate;
use plate::{sense, v_block};

use std::sync::Arc;

use ddafs_core::geometry::pose3::{rotation_error, Isometry3};
use ddafs_core::geometry::{Mesh, Point3, Pose3, Sweep3, Vector3};
use ddafs_core::models::Contact3;
use ddafs_core::task::{EventKind, Localizer3, Observation3, HUMAN_EXPERIMENT_TOML};
use ddafs_core::{Bounds, TaskSpec};
use nalgebra::{Translation3, UnitQuaternion};

fn table() -> Bounds {
    Bounds::new(0.0, 0.0, 0.8, 0.6).unwrap()
}

/// The task with fewer particles, for the dev profile.
fn small_text() -> String {
    HUMAN_EXPERIMENT_TOML
        .replacen("count = 16000,", "count = 1500,", 1)
        .replacen(
            "count = 4000, no_contact_scale",
            "count = 600, no_contact_scale",
            1,
        )
}

fn small() -> TaskSpec {
    TaskSpec::from_toml_str(&small_text()).unwrap()
}

/// A scene: the table frame at `table_pose` (x, y, yaw) in the robot frame, the object at
/// `pose` in the table frame (its z, roll and pitch are the top's).
struct Scene {
    frame: Isometry3,
    mesh: Arc<Mesh>,
    pose: Pose3,
    table: Bounds,
}

impl Scene {
    fn new(table_pose: [f64; 3], pose: Pose3) -> Self {
        Self {
            frame: Isometry3::from_parts(
                Translation3::new(table_pose[0], table_pose[1], 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), table_pose[2]),
            ),
            mesh: v_block(),
            pose,
            table: table(),
        }
    }

    fn top_height(&self, x: f64, y: f64) -> f64 {
        let iso = self.pose.to_isometry();
        let n = iso * Vector3::z();
        let o = iso.translation.vector;
        o.z - (n.x * (x - o.x) + n.y * (y - o.y)) / n.z
    }

    /// The exact outcome of `planned` (robot frame): the table's sides (vertical, down to
    /// 0.3 m under the top), then the mesh and the top (`plate::sense`), in the table frame.
    fn sense(&self, planned: &Sweep3) -> Observation3 {
        let inv = self.frame.inverse();
        let local =
            Sweep3::new(inv * planned.start(), inv * planned.end(), planned.radius()).unwrap();
        let iso = self.pose.to_isometry();
        let mut obs = sense(&self.mesh, &iso, &self.table, &local);
        let (s, dir, len, r) = (
            local.start(),
            local.direction(),
            local.length(),
            local.radius(),
        );
        let t = &self.table;
        let sides = [
            ([-1.0, 0.0], t.x_min()),
            ([1.0, 0.0], t.x_max()),
            ([0.0, -1.0], t.y_min()),
            ([0.0, 1.0], t.y_max()),
        ];
        let travel = if obs.contact.is_some() {
            obs.travelled.length()
        } else {
            len
        };
        let mut best: Option<(f64, Point3, Vector3)> = None;
        for (n, c) in sides {
            let d0 = n[0] * s.x + n[1] * s.y - (n[0] + n[1]) * c;
            let dd = n[0] * dir.x + n[1] * dir.y;
            if d0 < r || dd >= 0.0 {
                continue;
            }
            let tt = (d0 - r) / -dd;
            let centre = s + dir * tt;
            let point = centre - Vector3::new(n[0], n[1], 0.0) * r;
            let inside = t.x_min() - 1e-9 <= point.x
                && point.x <= t.x_max() + 1e-9
                && t.y_min() - 1e-9 <= point.y
                && point.y <= t.y_max() + 1e-9;
            let h = self.top_height(point.x, point.y);
            if inside
                && point.z < h
                && point.z > h - 0.3
                && tt < travel
                && best.is_none_or(|b| tt < b.0)
            {
                best = Some((tt, point, Vector3::new(n[0], n[1], 0.0)));
            }
        }
        if let Some((tt, point, normal)) = best {
            obs = Observation3 {
                travelled: local.truncated(tt),
                contact: Some(Contact3::new(point, Some(normal)).unwrap()),
                blocked: false,
            };
        }
        let f = self.frame;
        Observation3 {
            travelled: Sweep3::new(f * obs.travelled.start(), f * obs.travelled.end(), r).unwrap(),
            contact: obs
                .contact
                .map(|c| Contact3::new(f * c.point(), c.normal().map(|n| f * n)).unwrap()),
            blocked: obs.blocked,
        }
    }

    /// The object's true pose in the robot frame.
    fn truth_robot(&self) -> Isometry3 {
        self.frame * self.pose.to_isometry()
    }
}

fn pose(x: f64, y: f64, yaw: f64) -> Pose3 {
    Pose3::new(x, y, 0.006, 1.5f64.to_radians(), -1.0f64.to_radians(), yaw).unwrap()
}

/// Runs `loc` against `scene` while `keep` holds, at most `max` sweeps.
fn run(
    loc: &mut Localizer3,
    scene: &Scene,
    max: usize,
    keep: impl Fn(&Localizer3) -> bool,
) -> usize {
    let mut n = 0;
    while n < max && keep(loc) {
        let Some(a) = loc.next_action() else { break };
        let obs = scene.sense(&a.sweep);
        loc.observe(&obs).unwrap();
        n += 1;
    }
    n
}

#[test]
fn the_table_subtasks_estimate_a_placed_table_and_hand_each_posterior_on() {
    let spec = small();
    assert_eq!(spec.table_count(), 3);
    assert_eq!(spec.subtasks.len(), 6);
    let truth = [0.021, -0.017, 2.2f64.to_radians()];
    let scene = Scene::new(truth, pose(0.45, 0.3, 0.7));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 3).unwrap();
    let prior = loc.table_estimate().unwrap();
    // The prior: uniform ±3 cm and ±3° taken as Gaussians of the same variance.
    let sd = |c: &[[f64; 3]; 3], k: usize| c[k][k].sqrt();
    assert!((sd(&prior.pose_cov, 0) - 0.06 / 12f64.sqrt()).abs() < 1e-12);
    assert_eq!(loc.subtask_index(), 0);
    // The long side: table_y and table_yaw, and table_x left as it was.
    run(&mut loc, &scene, 20, |l| l.subtask_index() == 0);
    let after_long = loc.table_estimate().unwrap();
    assert_eq!(loc.subtask_index(), 1);
    assert!(
        (after_long.pose[1] - truth[1]).abs() < 2e-3,
        "{after_long:?}"
    );
    assert!(
        (after_long.pose[2] - truth[2]).abs() < 0.3f64.to_radians(),
        "{after_long:?}"
    );
    assert!(
        sd(&after_long.pose_cov, 1) < 3e-3 && sd(&after_long.pose_cov, 2) < 0.5f64.to_radians()
    );
    // A touch of the side at y = 0 says next to nothing of table_x.
    assert!(sd(&after_long.pose_cov, 0) > 0.9 * sd(&prior.pose_cov, 0));
    assert!(after_long.top.is_none());
    // The short side: table_x, with the long side's posterior kept.
    run(&mut loc, &scene, 20, |l| l.subtask_index() == 1);
    let after_short = loc.table_estimate().unwrap();
    assert_eq!(loc.subtask_index(), 2);
    for (k, t) in truth.iter().enumerate() {
        assert!(
            (after_short.pose[k] - t).abs() < 3e-3,
            "{k}: {after_short:?}"
        );
    }
    assert!(sd(&after_short.pose_cov, 0) < 3e-3);
    assert!(
        (sd(&after_short.pose_cov, 1) - sd(&after_long.pose_cov, 1)).abs()
            < 0.5 * sd(&after_long.pose_cov, 1)
    );
    // The top: z, roll and pitch at the table's centre.
    run(&mut loc, &scene, 20, |l| l.subtask_index() == 2);
    assert_eq!(loc.subtask_index(), 3, "S1 runs next");
    let est = loc.table_estimate().unwrap();
    let top = est.top.unwrap();
    let c = table().center();
    assert!(
        (top[0] - scene.top_height(c.x, c.y)).abs() < 2e-3,
        "{top:?}"
    );
    // The top's tilt in the table frame: its normal's fixed-axis angles at yaw 0.
    let n = scene.pose.to_isometry() * Vector3::z();
    let (roll, pitch) = ((-n.y).asin(), n.x.atan2(n.z));
    assert!(
        (top[1] - roll).abs() < 0.3f64.to_radians(),
        "{top:?} vs {roll} {pitch}"
    );
    assert!(
        (top[2] - pitch).abs() < 0.3f64.to_radians(),
        "{top:?} vs {roll} {pitch}"
    );
    // The table's pose is what the sides left.
    assert_eq!(est.pose, after_short.pose);
    let kinds: Vec<_> = loc.events().iter().map(|e| e.kind).collect();
    assert_eq!(
        kinds.iter().filter(|k| **k == EventKind::Switch).count(),
        3,
        "{:?}",
        loc.events()
    );
}

#[test]
fn the_object_subtasks_run_in_the_estimated_table_frame() {
    let spec = small();
    let truth = [-0.024, 0.012, -2.5f64.to_radians()];
    let scene = Scene::new(truth, pose(0.5, 0.32, 1.1));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 5).unwrap();
    run(&mut loc, &scene, 60, |l| l.subtask_index() < 3);
    let est = loc.table_estimate().unwrap();
    // S1's first sweep is the raster's, lifted onto the top, placed by the estimated frame:
    // the same sweep in the table frame as the Localizer3 of the object's part alone makes
    // with the top's estimate.
    let a = loc.next_action().unwrap();
    let f = est.frame();
    let local = Sweep3::new(
        f.inverse() * a.sweep.start(),
        f.inverse() * a.sweep.end(),
        a.sweep.radius(),
    )
    .unwrap();
    let t = table();
    assert!(
        local.start().x >= t.x_min() - 0.05 && local.start().x <= t.x_max() + 0.05,
        "{local:?}"
    );
    assert_eq!(loc.pending(), Some(a));
    // A table estimate off by 1 cm would move every sweep of the object by 1 cm: the
    // frame is what places them.
    let mut shifted = est.clone();
    shifted.pose[0] += 0.01;
    let moved = shifted.frame() * local.start();
    assert!(((moved - a.sweep.start()).norm() - 0.01).abs() < 1e-9);
    // End to end: the object's pose in the robot frame.
    run(&mut loc, &scene, 120, |l| !l.is_done());
    assert!(loc.is_done());
    let e = loc.estimate();
    let truth = scene.truth_robot();
    let got = e.to_isometry();
    let d = (got.translation.vector - truth.translation.vector).norm();
    assert!(d < 0.01, "robot-frame error {d} m: {e:?}");
    let truth_pose = Pose3::from_isometry(&truth);
    assert!(rotation_error(&e, &truth_pose, &scene.mesh.symmetry()) < 5f64.to_radians());
    // The table-frame estimate composed with the table's is the robot-frame one.
    let composed = est.frame() * loc.estimate_in_table().to_isometry();
    assert!((composed.translation.vector - got.translation.vector).norm() < 1e-9);
}

#[test]
fn a_subtask_whose_dofs_already_meet_its_stop_rule_is_skipped() {
    // The table's pose known to ±1 mm and ±0.05°: both sides' subtasks are skipped.
    let text = small_text()
        .replacen("x = [-0.03, 0.03]", "x = [-0.001, 0.001]", 1)
        .replacen("y = [-0.03, 0.03]", "y = [-0.001, 0.001]", 1)
        .replacen("yaw_deg = [-3.0, 3.0]", "yaw_deg = [-0.05, 0.05]", 1);
    let spec = TaskSpec::from_toml_str(&text).unwrap();
    let scene = Scene::new([0.0, 0.0, 0.0], pose(0.4, 0.3, 0.2));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 1).unwrap();
    assert_eq!(loc.subtask_index(), 2, "the top runs first");
    let skipped: Vec<_> = loc
        .events()
        .into_iter()
        .filter(|e| e.kind == EventKind::Skipped)
        .collect();
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(skipped[0].message.contains("long-side") && skipped[1].message.contains("short-side"));
    // The first action is a vertical probe.
    let a = loc.next_action().unwrap();
    let d = a.sweep.direction();
    assert!(d.z < -0.999, "{d:?}");
    // Without skipping (the wide prior), the first is a horizontal sweep towards y-min.
    let mut wide = Localizer3::new(&small(), scene.mesh.clone(), table(), 1).unwrap();
    let b = wide.next_action().unwrap().sweep.direction();
    assert!(b.z.abs() < 1e-12 && b.y > 0.999, "{b:?}");
}

#[test]
fn a_probe_landing_on_the_object_is_dropped() {
    // The object under the first probe (the corner 5 cm in from x_min, y_min).
    let spec = small();
    let scene = Scene::new([0.0, 0.0, 0.0], pose(0.09, 0.09, 0.0));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 2).unwrap();
    run(&mut loc, &scene, 60, |l| l.subtask_index() < 3);
    let top = loc.table_estimate().unwrap().top.unwrap();
    let c = table().center();
    assert!(
        (top[0] - scene.top_height(c.x, c.y)).abs() < 2e-3,
        "{top:?}: {:?}",
        loc.events()
    );
    assert!(
        loc.events().iter().any(|e| e.kind == EventKind::Ignored
            && (e.message.contains("dropped") || e.message.contains("blocked"))),
        "{:?}",
        loc.events()
    );
}

fn err(text: &str) -> String {
    match TaskSpec::from_toml_str(text) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn an_inconsistent_chain_is_refused_naming_the_field() {
    let base = small_text();
    // A DOF targeted before anything can observe it: the sides do not see the top.
    let e = err(&base.replacen(
        "target_dofs = [\"table_y\", \"table_yaw\"]",
        "target_dofs = [\"table_y\", \"z\"]",
        1,
    ));
    assert!(
        e.contains("subtasks[0].target_dofs") && e.contains("cannot be observed"),
        "{e}"
    );
    // ... nor the table's pose by the object's models.
    let e = err(&base.replacen(
        "target_dofs = [\"x\", \"y\", \"yaw\"]",
        "target_dofs = [\"x\", \"y\", \"table_yaw\"]",
        1,
    ));
    assert!(
        e.contains("subtasks[4].target_dofs") && e.contains("table"),
        "{e}"
    );
    // ... nor table_x by touches of the side along x.
    let e = err(&base.replacen("edges = [\"x-min\"]", "edges = [\"y-max\"]", 1));
    assert!(
        e.contains("subtasks[1].policy") && e.contains("TableX"),
        "{e}"
    );
    // ... nor table_yaw by one touch.
    let e = err(&base.replacen("touches = 3", "touches = 1", 1));
    assert!(
        e.contains("subtasks[0].policy") && e.contains("TableYaw"),
        "{e}"
    );
    // A grid over more than the DOFs it can hold.
    let e = err(&base.replacen(
        "target_dofs = [\"x\", \"y\"]",
        "target_dofs = [\"x\", \"y\", \"yaw\"]",
        1,
    ));
    assert!(
        e.contains("subtasks[3].target_dofs") && e.contains("grid holds"),
        "{e}"
    );
    // A trigger that can never fire: bounds on angles only for a subtask of lengths.
    let e = err(&base.replacen(
        "stop = { max_linear = 0.005, sigmas = 2.0, min_contacts = 2, max_sweeps = 6 }",
        "stop = { max_angular = 0.01, sigmas = 2.0, min_contacts = 2, max_sweeps = 6 }",
        1,
    ));
    assert!(
        e.contains("subtasks[1].trigger") && e.contains("never fire"),
        "{e}"
    );
    // ... or more contacts than its sweep budget.
    let e = err(&base.replacen(
        "min_contacts = 2, max_sweeps = 6",
        "min_contacts = 7, max_sweeps = 6",
        1,
    ));
    assert!(
        e.contains("subtasks[1].trigger") && e.contains("never fire"),
        "{e}"
    );
    // The table's subtasks come first.
    let parts: Vec<&str> = base.split("[[subtasks]]").collect();
    let reordered = format!(
        "{}[[subtasks]]{}[[subtasks]]{}[[subtasks]]{}[[subtasks]]{}[[subtasks]]{}[[subtasks]]{}",
        parts[0], parts[1], parts[2], parts[4], parts[3], parts[5], parts[6]
    );
    let e = err(&reordered);
    assert!(e.contains("subtasks[3]") && e.contains("come first"), "{e}");
    // The table's DOFs need the [table] prior.
    let start = base.find("[table]").unwrap();
    let end = base[start..].find("[[subtasks]]").unwrap() + start;
    let e = err(&format!("{}{}", &base[..start], &base[end..]));
    assert!(e.contains("table") && e.contains("prior"), "{e}");
    // Probes by a horizontal sweep, and the top without its prior.
    let e = err(&base.replacen(
        "motion = { kind = \"probe\", speed = 0.02 }",
        "motion = { kind = \"guarded\", speed = 0.02 }",
        1,
    ));
    assert!(e.contains("subtasks[2].motion"), "{e}");
    let e = err(&base.replacen("below_top = 0.06", "below_top = 0.01", 1));
    assert!(e.contains("subtasks[0].policy.below_top"), "{e}");
    // An object subtask's errors still count from the whole task.
    let e = err(&base.replacen("count = 1500,", "count = 0,", 1));
    assert!(e.contains("subtasks[4].estimator.count"), "{e}");
    // A planar task cannot hold the table's subtasks (no 3-D motion).
    let parts: Vec<&str> = base.split("[[subtasks]]").collect();
    let planar = format!(
        "{}[[subtasks]]{}[[subtasks]]{}[[subtasks]]{}",
        parts[0], parts[1], parts[4], parts[5]
    )
    .replace("planar_height = 0.5", "");
    let e = err(&planar);
    assert!(e.contains("6-DOF"), "{e}");
}

#[test]
fn the_builtin_is_the_shipped_file_and_round_trips() {
    let t = TaskSpec::builtin("human-experiment").unwrap();
    assert_eq!(t.subtasks.len(), 6);
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    // The object's part alone is a valid 6-DOF task.
    let o = t.object_part();
    assert_eq!(o.table_count(), 0);
    o.validate().unwrap();
    assert_eq!(t.planar_part().subtasks.len(), 2);
}

#[test]
fn a_checkpoint_in_the_table_subtasks_resumes_identically() {
    let spec = small();
    let scene = Scene::new([0.012, 0.02, -1.4f64.to_radians()], pose(0.3, 0.35, 2.0));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 11).unwrap();
    run(&mut loc, &scene, 4, |_| true);
    assert_eq!(loc.subtask_index(), 1, "in the short side's subtask");
    let bytes = loc.checkpoint().unwrap();
    let mut back = Localizer3::restore(&bytes).unwrap();
    assert_eq!(back.table_estimate(), loc.table_estimate());
    assert_eq!(back.events(), loc.events());
    for _ in 0..12 {
        let (a, b) = (loc.next_action().unwrap(), back.next_action().unwrap());
        assert_eq!(a, b);
        let obs = scene.sense(&a.sweep);
        loc.observe(&obs).unwrap();
        back.observe(&obs).unwrap();
    }
    assert!(loc.subtask_index() >= 3);
    assert_eq!(back.table_estimate(), loc.table_estimate());
    assert_eq!(back.estimate(), loc.estimate());
    // A refused observation leaves the chain unchanged.
    let a = loc.next_action().unwrap();
    let before = loc.clone().checkpoint().unwrap();
    let bad = Sweep3::new(
        a.sweep.start() + Vector3::new(0.01, 0.0, 0.0),
        a.sweep.end(),
        a.sweep.radius(),
    )
    .unwrap();
    assert!(loc.observe(&Observation3::free(bad)).is_err());
    assert_eq!(loc.checkpoint().unwrap(), before);
}

#[test]
fn a_single_stage_after_the_table_subtasks_draws_its_prior_on_the_estimated_top() {
    // The human experiment's table subtasks, then its S3 alone, exploring.
    let text = small_text();
    let parts: Vec<&str> = text.split("[[subtasks]]").collect();
    let s3 = parts.last().unwrap().replacen(
        "kind = \"features\",",
        "kind = \"features\", explore = \"raster\",",
        1,
    );
    let single = format!("{}[[subtasks]]{s3}", parts[..=3].join("[[subtasks]]"));
    let spec = TaskSpec::from_toml_str(&single).unwrap();
    assert_eq!((spec.table_count(), spec.planar_count()), (3, 0));
    let scene = Scene::new([0.01, -0.008, 1f64.to_radians()], pose(0.5, 0.3, 0.4));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 3).unwrap();
    assert!(loc.planar().is_none());
    // The table's subtasks, up to the single stage's first sweep.
    let mut n = 0;
    let a = loop {
        let a = loc.next_action().unwrap();
        if loc.particles3().is_some() {
            break a;
        }
        loc.observe(&scene.sense(&a.sweep)).unwrap();
        n += 1;
        assert!(n < 40, "the table's subtasks did not end");
    };
    let b = loc.particles3().unwrap();
    assert_eq!(loc.subtask_index(), 3);
    assert!(loc.is_exploring());
    let top = loc.table_estimate().unwrap();
    assert!(top.top.is_some());
    // x and y over the table, yaw over the turn; z, roll and pitch on the top as the
    // table's subtasks estimated it (each particle's height the top's under it, within
    // what the top's posterior spreads), not the prior's ±10 mm and ±2°.
    let poses = b.poses();
    let lo = |f: fn(&Pose3) -> f64| poses.iter().map(f).fold(f64::INFINITY, f64::min);
    let hi = |f: fn(&Pose3) -> f64| poses.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    assert!(lo(|p| p.x) < 0.01 && hi(|p| p.x) > 0.79);
    assert!(lo(|p| p.y) < 0.01 && hi(|p| p.y) > 0.59);
    assert!(lo(|p| p.yaw) < -3.1 && hi(|p| p.yaw) > 3.1);
    let (mut dz2, mut dt2) = (0.0, 0.0);
    for p in &poses {
        let dz = p.z - scene.top_height(p.x, p.y);
        // The top's tilt is 1.8°: the object's roll and pitch are its tilt at its yaw.
        let dt = (p.roll.powi(2) + p.pitch.powi(2)).sqrt().to_degrees() - 1.8;
        assert!(dz.abs() < 0.008 && dt.abs() < 1.0, "{p:?}: {dz} m, {dt}°");
        dz2 += dz * dz;
        dt2 += dt * dt;
    }
    let n = poses.len() as f64;
    let (dz, dt) = ((dz2 / n).sqrt(), (dt2 / n).sqrt());
    eprintln!("rms height {dz} m, tilt {dt}° off the true top");
    // The prior alone would put them 5.8 mm (z) and about 1° (tilt) off, rms.
    assert!(dz < 0.0025 && dt < 0.4, "rms {dz} m, {dt}°");
    // Its first sweep is the raster's first leg (x = 0.05 in the table frame), planned in
    // the robot frame.
    let inv = top.frame().inverse();
    let (s, e) = (inv * a.sweep.start(), inv * a.sweep.end());
    assert!(
        (s.x - 0.05).abs() < 1e-9 && (e.x - 0.05).abs() < 1e-9,
        "{s:?} {e:?}"
    );
    assert!(s.y.abs() < 1e-9 && (e.y - 0.6).abs() < 1e-9);
}

// The information-driven choice of the table's touches (`choice = "info"`, Eq. 1–3).

use ddafs_core::planning::RewardWeights;
use ddafs_core::task::{TableAim, TableChain, TableChoice, TableEdge, HUMAN_EXPERIMENT_INFO_TOML};

/// `human-experiment-info` with fewer particles, for the dev profile.
fn small_info_text() -> String {
    HUMAN_EXPERIMENT_INFO_TOML
        .replacen("count = 16000,", "count = 1500,", 1)
        .replacen(
            "count = 4000, no_contact_scale",
            "count = 600, no_contact_scale",
            1,
        )
}

const LONG_SIDE_INFO: &str = "policy = { kind = \"edge-touches\", edges = [\"y-min\"], touches = 3, standoff = 0.02, below_top = 0.06, margin = 0.1, choice = \"info\" }";

/// The info task with the long side's policy replaced by `policy`.
fn with_long_side(policy: &str) -> String {
    let t = small_info_text();
    assert!(t.contains(LONG_SIDE_INFO));
    t.replacen(LONG_SIDE_INFO, policy, 1)
}

/// Runs the chain against `scene` until it leaves subtask `index` (at most `max` sweeps).
fn run_chain(chain: &mut TableChain, scene: &Scene, index: usize, max: usize) -> usize {
    let mut n = 0;
    while n < max && !chain.is_done() && chain.index() == index {
        let Some(a) = chain.next_action().unwrap() else {
            break;
        };
        chain.observe(&scene.sense(&a.sweep)).unwrap();
        n += 1;
    }
    n
}

#[test]
fn uncertain_only_in_yaw_the_info_choice_touches_the_long_side_far_from_the_pivot() {
    // The table's offsets known exactly, its yaw within ±3°; one subtask over both the
    // long side (y-min, 0.8 m) and a short one (x-min, 0.6 m), pure information.
    let sides = "policy = { kind = \"edge-touches\", edges = [\"y-min\", \"x-min\"], touches = 2, standoff = 0.02, below_top = 0.06, margin = 0.1, choice = \"info\", weights = { information = 1.0, motion = 0.0, computation = 0.0 } }";
    let text = with_long_side(sides)
        .replacen("x = [-0.03, 0.03]", "x = [0.0, 0.0]", 1)
        .replacen("y = [-0.03, 0.03]", "y = [0.0, 0.0]", 1)
        .replacen(
            "target_dofs = [\"table_y\", \"table_yaw\"]",
            "target_dofs = [\"table_yaw\"]",
            1,
        );
    let spec = TaskSpec::from_toml_str(&text).unwrap();
    assert_eq!(
        spec.subtasks[0].policy.table_choice("p").unwrap(),
        TableChoice::Info
    );
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    assert_eq!(chain.index(), 0);
    chain.next_action().unwrap().unwrap();
    let c = chain.last_choice().unwrap().clone();
    // 9 candidates along each side, from 0.1 to 0.7 (y-min) and 0.1 to 0.5 (x-min).
    assert_eq!(c.scored().len(), 18);
    // By hand: the table turns about its frame's origin, the corner (0, 0), so a touch of
    // y-min at x (the tip's centre r outside it) moves by −x per radian of yaw, one of
    // x-min at y by y: I = ½ ln(1 + ℓ² σ_γ² / σ²), σ_γ² = (6°)² / 12 and σ = 2 mm.
    let var_yaw = 6f64.to_radians().powi(2) / 12.0;
    let gain = |lever: f64| 0.5 * (1.0 + lever * lever * var_yaw / (0.002f64 * 0.002)).ln();
    for (aim, t) in c.scored() {
        let lever = match aim {
            TableAim::Edge { along, .. } => *along,
            TableAim::Top { .. } => unreachable!("a side's subtask"),
        };
        assert!(
            (t.information - gain(lever)).abs() < 1e-6,
            "{aim:?}: {} vs {}",
            t.information,
            gain(lever)
        );
    }
    // The best: the long side's far end, 0.7 m from the pivot (2.36 nats), before the
    // short side's (0.5 m, 2.03 nats) and the long side's middle (0.4 m, 1.82 nats).
    let (aim, t) = c.chosen();
    let TableAim::Edge { edge, along } = aim else {
        unreachable!("a side's subtask")
    };
    assert!(
        edge == TableEdge::YMin && (along - 0.7).abs() < 1e-9,
        "{c:?}"
    );
    assert!((t.information - gain(0.7)).abs() < 1e-6 && gain(0.7) > gain(0.5) + 0.3);
    // The sweep goes there: square at y-min, 0.7 m along it.
    let a = chain.pending().unwrap().sweep;
    assert!((a.start().x - 0.7).abs() < 1e-9 && (a.end().x - 0.7).abs() < 1e-9);
    assert!(a.direction().y > 0.999, "{a:?}");
}

#[test]
fn the_first_probe_of_the_top_is_a_corner_with_the_gain_worked_by_hand() {
    // The sides known: the top's subtask runs first.
    let text = small_info_text()
        .replacen("x = [-0.03, 0.03]", "x = [0.0, 0.0]", 1)
        .replacen("y = [-0.03, 0.03]", "y = [0.0, 0.0]", 1)
        .replacen("yaw_deg = [-3.0, 3.0]", "yaw_deg = [0.0, 0.0]", 1);
    let spec = TaskSpec::from_toml_str(&text).unwrap();
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    assert_eq!(chain.index(), 2);
    chain.next_action().unwrap().unwrap();
    let c = chain.last_choice().unwrap();
    assert_eq!(c.scored().len(), 25);
    // I = ½ ln(1 + hᵀΣh/σ²) with h = (1, y − cy, −(x − cx)) at a level top: the corners
    // (0.35 m and 0.25 m from the centre) are the best, and the first of them is chosen.
    let (vz, vt) = (0.02f64.powi(2) / 12.0, 4f64.to_radians().powi(2) / 12.0);
    for (aim, t) in c.scored() {
        let TableAim::Top { x, y } = *aim else {
            unreachable!("the top's subtask")
        };
        let s = vz + ((x - 0.4).powi(2) + (y - 0.3).powi(2)) * vt;
        let want = 0.5 * (1.0 + s / (0.002f64 * 0.002)).ln();
        assert!((t.information - want).abs() < 1e-6, "{aim:?}");
    }
    assert_eq!(c.chosen().0, TableAim::Top { x: 0.05, y: 0.05 });
}

#[test]
fn motion_cost_changes_the_choice_when_the_weights_say_so() {
    // The long side's subtask (table_y and table_yaw), three touches among nine points,
    // after its first touch: information alone sends the tip to the far end, a heavy
    // motion weight keeps it near where it stopped.
    let scene = Scene::new([0.01, -0.012, 1.5f64.to_radians()], pose(0.45, 0.3, 0.7));
    let second = |weights: &str| {
        let policy = LONG_SIDE_INFO.replacen(
            "choice = \"info\"",
            &format!("choice = \"info\", weights = {weights}"),
            1,
        );
        let spec = TaskSpec::from_toml_str(&with_long_side(&policy)).unwrap();
        let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
        let a = chain.next_action().unwrap().unwrap();
        let first = chain.last_choice().unwrap().chosen().0;
        chain.observe(&scene.sense(&a.sweep)).unwrap();
        chain.next_action().unwrap().unwrap();
        (first, chain.last_choice().unwrap().clone())
    };
    let along = |a: TableAim| match a {
        TableAim::Edge { along, .. } => along,
        TableAim::Top { .. } => unreachable!("a side's subtask"),
    };
    let (first, info) = second("{ information = 1.0, motion = 0.0, computation = 0.0 }");
    let (first_m, thrifty) = second("{ information = 1.0, motion = 5.0, computation = 0.0 }");
    // Information alone starts at the far end (the most leverage on the yaw), then goes to
    // the other end, 0.6 m away.
    assert!((along(first) - 0.7).abs() < 1e-9, "{first:?}");
    let (a, t) = info.chosen();
    assert!((along(a) - 0.1).abs() < 1e-9, "{info:?}");
    // Before any touch the tip is nowhere and the motion is the sweep alone, longer where
    // the side's 3σ band is wider (far from the pivot): the heavy motion weight starts
    // nearer the pivot, then stays next to where the tip stopped, for less information.
    assert!(along(first_m) < along(first), "{first_m:?}");
    let (b, u) = thrifty.chosen();
    assert!(
        (along(b) - along(first_m)).abs() < 0.1,
        "{first_m:?} then {thrifty:?}"
    );
    let far = thrifty
        .scored()
        .iter()
        .map(|(a, _)| (along(*a) - along(first_m)).abs())
        .fold(0.0, f64::max);
    assert!(far > 0.3, "a candidate far from the tip was on offer");
    assert!(u.motion_raw < t.motion_raw, "{u:?} vs {t:?}");
    // Each reward is Eq. 1 with the motion normalised by the costliest candidate.
    let max_m = thrifty
        .scored()
        .iter()
        .map(|(_, t)| t.motion_raw)
        .fold(0.0, f64::max);
    for (_, t) in thrifty.scored() {
        assert!((t.motion - t.motion_raw / max_m).abs() < 1e-12);
        assert!((t.reward - (t.information - 5.0 * t.motion)).abs() < 1e-12);
    }
    // The motion is the path over the subtask's speed (0.02 m/s): seconds, not metres.
    assert!(t.motion_raw > 0.6 / 0.02, "{t:?}");
}

#[test]
fn the_default_is_the_pattern_bit_for_bit() {
    let spec = small();
    for (i, s) in spec.subtasks[..3].iter().enumerate() {
        assert_eq!(
            s.policy
                .table_choice(&format!("subtasks[{i}].policy"))
                .unwrap(),
            TableChoice::Pattern
        );
    }
    assert!(!TaskSpec::builtin("human-experiment")
        .unwrap()
        .to_toml_string()
        .contains("choice"));
    // "pattern" written out is the same task and the same sweeps.
    let explicit = small_text()
        .replace("margin = 0.1 }", "margin = 0.1, choice = \"pattern\" }")
        .replacen(
            "standoff = 0.02 }",
            "standoff = 0.02, choice = \"pattern\" }",
            1,
        );
    let spec_p = TaskSpec::from_toml_str(&explicit).unwrap();
    let scene = Scene::new([0.015, -0.02, 2f64.to_radians()], pose(0.4, 0.3, 0.5));
    let mut a = TableChain::new(&spec, table()).unwrap().unwrap();
    let mut b = TableChain::new(&spec_p, table()).unwrap().unwrap();
    let mut n = 0;
    while let Some(s) = a.next_action().unwrap() {
        assert_eq!(b.next_action().unwrap(), Some(s));
        let obs = scene.sense(&s.sweep);
        a.observe(&obs).unwrap();
        b.observe(&obs).unwrap();
        n += 1;
        assert!(n < 40);
    }
    assert!(b.next_action().unwrap().is_none());
    assert_eq!(a.estimate(), b.estimate());
    assert_eq!(a.events(), b.events());
    assert!(a.last_choice().is_none());
    // The info choice takes other touches, with the same number planned.
    let info = TaskSpec::from_toml_str(&small_info_text()).unwrap();
    let mut c = TableChain::new(&info, table()).unwrap().unwrap();
    let first = c.next_action().unwrap().unwrap();
    assert_ne!(
        Some(first),
        TableChain::new(&spec, table())
            .unwrap()
            .unwrap()
            .next_action()
            .unwrap()
    );
    assert!(c.events()[0]
        .message
        .contains("3 planned touches, each chosen by Eq. 1 among 9 candidates"));
}

#[test]
fn the_info_chain_estimates_the_placed_table_and_the_built_in_is_the_file() {
    let t = TaskSpec::builtin("human-experiment-info").unwrap();
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    for s in &t.subtasks[..3] {
        assert_eq!(s.policy.table_choice("p").unwrap(), TableChoice::Info);
        assert_eq!(s.policy.table_weights(), RewardWeights::default());
    }
    // The object's subtasks are the pattern file's.
    let p = TaskSpec::builtin("human-experiment").unwrap();
    assert_eq!(t.object_part().subtasks, p.object_part().subtasks);
    let spec = TaskSpec::from_toml_str(&small_info_text()).unwrap();
    let truth = [0.021, -0.017, 2.2f64.to_radians()];
    let scene = Scene::new(truth, pose(0.45, 0.3, 0.7));
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    let n: Vec<usize> = (0..3)
        .map(|i| run_chain(&mut chain, &scene, i, 30))
        .collect();
    assert!(chain.is_done(), "{:?}", chain.events());
    // As many touches as planned (3, 2, 5) when each lands, within the caps.
    assert_eq!(n, vec![3, 2, 5], "{:?}", chain.events());
    let est = chain.estimate();
    for (k, t) in truth.iter().enumerate() {
        assert!((est.pose[k] - t).abs() < 3e-3, "{k}: {est:?}");
    }
    let top = est.top.unwrap();
    let c = table().center();
    assert!(
        (top[0] - scene.top_height(c.x, c.y)).abs() < 2e-3,
        "{top:?}"
    );
    let switches = chain
        .events()
        .iter()
        .filter(|e| e.kind == EventKind::Switch)
        .count();
    assert_eq!(switches, 3, "{:?}", chain.events());
    // Every choice is Eq. 1's best among the candidates.
    let last = chain.last_choice().unwrap();
    let best = last
        .scored()
        .iter()
        .map(|(_, t)| t.reward)
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(last.chosen().1.reward, best);
}

#[test]
fn the_choice_fields_errors_name_them() {
    let base = small_text();
    let e = err(&base.replacen("margin = 0.1 }", "margin = 0.1, choice = \"greedy\" }", 1));
    assert!(
        e.contains("subtasks[0].policy.choice") && e.contains("\"pattern\" or \"info\""),
        "{e}"
    );
    let e = err(&base.replacen(
        "standoff = 0.02 }",
        "standoff = 0.02, choice = \"best\" }",
        1,
    ));
    assert!(e.contains("subtasks[2].policy.choice"), "{e}");
    // Weights apply to the info choice only ...
    let w = "weights = { information = 1.0, motion = 0.1, computation = 0.0 }";
    let e = err(&base.replacen("margin = 0.1 }", &format!("margin = 0.1, {w} }}"), 1));
    assert!(
        e.contains("subtasks[0].policy.weights") && e.contains("\"info\" only"),
        "{e}"
    );
    // ... and must be non-negative.
    let info = small_info_text();
    let e = err(&info.replacen(
        "standoff = 0.02, choice = \"info\" }",
        "standoff = 0.02, choice = \"info\", weights = { information = 1.0, motion = -1.0, computation = 0.0 } }",
        1,
    ));
    assert!(
        e.contains("subtasks[2].policy.weights") && e.contains("weights.motion"),
        "{e}"
    );
    // An unknown field is still refused.
    let e = err(&info.replacen(
        "choice = \"info\" }",
        "choice = \"info\", candidates = 4 }",
        1,
    ));
    assert!(e.contains("candidates"), "{e}");
}

#[test]
fn a_probe_of_the_info_choice_that_lands_on_the_object_is_not_chosen_again() {
    // The object at the top's first corner (0.05, 0.05), where the sides leave the tip:
    // the probe there starts inside it and is blocked.
    let spec = TaskSpec::from_toml_str(&small_info_text()).unwrap();
    let scene = Scene::new([0.0, 0.0, 0.0], pose(0.09, 0.09, 0.0));
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    let mut spent_seen = Vec::new();
    let mut n = 0;
    while let Some(a) = chain.next_action().unwrap() {
        if chain.index() == 2 {
            let c = chain.last_choice().unwrap();
            // A spent candidate is never the one chosen.
            assert!(c.chosen().1.reward.is_finite(), "{c:?}");
            spent_seen.push(
                c.scored()
                    .iter()
                    .filter(|(_, t)| t.reward == f64::NEG_INFINITY)
                    .count(),
            );
        }
        chain.observe(&scene.sense(&a.sweep)).unwrap();
        n += 1;
        assert!(n < 40);
    }
    assert!(
        chain
            .events()
            .iter()
            .any(|e| e.kind == EventKind::Ignored && e.message.contains("blocked")),
        "{:?}",
        chain.events()
    );
    // The corner under the object is spent once its probe gave nothing.
    assert_eq!(spent_seen.first(), Some(&0), "{spent_seen:?}");
    assert!(spent_seen.iter().skip(1).all(|&k| k == 1), "{spent_seen:?}");
    let c = chain.last_choice().unwrap();
    let spent: Vec<TableAim> = c
        .scored()
        .iter()
        .filter(|(_, t)| t.reward == f64::NEG_INFINITY)
        .map(|(a, _)| *a)
        .collect();
    assert!(
        matches!(spent[..], [TableAim::Top { x, y }] if (x - 0.05).abs() < 1e-9 && (y - 0.05).abs() < 1e-9),
        "{spent:?}: {:?}",
        chain.events()
    );
    // Five probes taken elsewhere after the blocked one: six sweeps, and the top right.
    assert_eq!(spent_seen.len(), 6, "{:?}", chain.events());
    let top = chain.estimate().top.unwrap();
    let centre = table().center();
    assert!(
        (top[0] - scene.top_height(centre.x, centre.y)).abs() < 2e-3,
        "{top:?}"
    );
}

// The joint table subtask (model `table`, policy `table-touches`): one Gaussian over the
// table's pose and its top, whose touches of the sides and probes of the top Eq. 1 chooses
// side by side.

use ddafs_core::task::HUMAN_EXPERIMENT_JOINT_TOML;

/// `human-experiment-joint` with fewer particles, for the dev profile.
fn small_joint_text() -> String {
    HUMAN_EXPERIMENT_JOINT_TOML
        .replacen("count = 16000,", "count = 1500,", 1)
        .replacen(
            "count = 4000, no_contact_scale",
            "count = 600, no_contact_scale",
            1,
        )
}

const JOINT_POLICY: &str = "policy = { kind = \"table-touches\", edges = [\"y-min\", \"x-min\"], touches = 5, probes = 5, standoff = 0.02, below_top = 0.06, margin = 0.1, top_margin = 0.05, probe_speed = 0.02 }";

/// The joint task with its table's prior ranges `(x, y, yaw_deg)`, its top's `(z, roll_deg,
/// pitch_deg)` (each a TOML range) and its policy `policy`.
fn joint_with(table: [&str; 3], top: [&str; 3], policy: &str) -> String {
    let t = small_joint_text();
    assert!(t.contains(JOINT_POLICY));
    let prior = "prior = { z = [-0.01, 0.01], roll_deg = [-2.0, 2.0], pitch_deg = [-2.0, 2.0] }";
    let i = t.find("name = \"table\"").unwrap();
    let (head, tail) = t.split_at(i);
    let tail = tail
        .replacen(
            prior,
            &format!(
                "prior = {{ z = {}, roll_deg = {}, pitch_deg = {} }}",
                top[0], top[1], top[2]
            ),
            1,
        )
        .replacen(JOINT_POLICY, policy, 1);
    head.replacen("x = [-0.03, 0.03]", &format!("x = {}", table[0]), 1)
        .replacen("y = [-0.03, 0.03]", &format!("y = {}", table[1]), 1)
        .replacen(
            "yaw_deg = [-3.0, 3.0]",
            &format!("yaw_deg = {}", table[2]),
            1,
        )
        + &tail
}

/// The first choice of the joint subtask of `text`.
fn first_joint_choice(text: &str) -> ddafs_core::task::TableInfoChoice {
    let spec = TaskSpec::from_toml_str(text).unwrap();
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    assert_eq!(chain.index(), 0);
    chain.next_action().unwrap().unwrap();
    chain.last_choice().unwrap().clone()
}

const EXACT: &str = "[0.0, 0.0]";

#[test]
fn the_joint_choice_probes_the_top_when_it_is_the_uncertain_part_and_touches_a_side_for_the_yaw() {
    let var = |deg: f64| deg.to_radians().powi(2) / 12.0;
    let sigma2 = 0.002f64 * 0.002;
    // (a) The table's pose known, the top within ±10 mm and ±2°: the gain over all six is
    // the top's, I = ½ ln(1 + hᵀΣh/σ²) with h = (1, y − cy, −(x − cx)) on a level top (as in
    // the top's own subtask), and a side's touch gains nothing (its h is the pose's).
    let c = first_joint_choice(&joint_with(
        [EXACT, EXACT, EXACT],
        ["[-0.01, 0.01]", "[-2.0, 2.0]", "[-2.0, 2.0]"],
        JOINT_POLICY,
    ));
    // 9 candidates along each of the two sides, then the 25 of the top's grid.
    assert_eq!(c.scored().len(), 18 + 25);
    let (vz, vt) = (0.02f64.powi(2) / 12.0, var(4.0));
    for (aim, t) in c.scored() {
        let want = match *aim {
            TableAim::Top { x, y } => {
                let s = vz + ((x - 0.4).powi(2) + (y - 0.3).powi(2)) * vt;
                0.5 * (1.0 + s / sigma2).ln()
            }
            TableAim::Edge { .. } => 0.0,
        };
        assert!((t.information - want).abs() < 1e-6, "{aim:?}: {t:?}");
    }
    assert_eq!(c.chosen().0, TableAim::Top { x: 0.05, y: 0.05 });
    // (b) The top known and the table's offsets too, its yaw within ±3°: a touch of y-min
    // at x (the tip's centre r outside it) moves by −x per radian, one of x-min at y by y,
    // I = ½ ln(1 + ℓ² σ_γ² / σ²); a probe of the level top gains nothing (its height does
    // not change when the table turns under it). The far end of the long side is chosen.
    let c = first_joint_choice(&joint_with(
        [EXACT, EXACT, "[-3.0, 3.0]"],
        [EXACT, EXACT, EXACT],
        JOINT_POLICY,
    ));
    for (aim, t) in c.scored() {
        let want = match *aim {
            TableAim::Edge { along, .. } => 0.5 * (1.0 + along * along * var(6.0) / sigma2).ln(),
            TableAim::Top { .. } => 0.0,
        };
        assert!((t.information - want).abs() < 1e-6, "{aim:?}: {t:?}");
    }
    let (aim, t) = c.chosen();
    assert!(
        matches!(aim, TableAim::Edge { edge: TableEdge::YMin, along } if (along - 0.7).abs() < 1e-9),
        "{c:?}"
    );
    assert!((t.information - 0.5 * (1.0 + 0.49 * var(6.0) / sigma2).ln()).abs() < 1e-6);
    // (c) Both uncertain, the yaw within ±3° and the top's height within ±10 mm (its tilt
    // known): 2.36 nats at the long side's far end against 1.12 for any probe.
    let c = first_joint_choice(&joint_with(
        [EXACT, EXACT, "[-3.0, 3.0]"],
        ["[-0.01, 0.01]", EXACT, EXACT],
        JOINT_POLICY,
    ));
    let best = |top: bool| {
        c.scored()
            .iter()
            .filter(|(a, _)| matches!(a, TableAim::Top { .. }) == top)
            .map(|(_, t)| t.information)
            .fold(f64::MIN, f64::max)
    };
    assert!((best(true) - 0.5 * (1.0 + vz / sigma2).ln()).abs() < 1e-6);
    assert!((best(false) - 0.5 * (1.0 + 0.49 * var(6.0) / sigma2).ln()).abs() < 1e-6);
    assert!(matches!(c.chosen().0, TableAim::Edge { .. }), "{c:?}");
}

#[test]
fn a_slower_probe_or_a_motion_weight_changes_the_choice_when_the_gains_are_close() {
    // The yaw within ±3° and the top's height within ±37 mm, the rest known: the long
    // side's far end gains ½ ln(1 + 0.49 σ_γ²/σ²) = 2.364 nats, a probe anywhere
    // ½ ln(1 + σ_z²/σ²) = 2.373, 0.01 more.
    let run = |policy: &str| {
        first_joint_choice(&joint_with(
            [EXACT, EXACT, "[-3.0, 3.0]"],
            ["[-0.037, 0.037]", EXACT, EXACT],
            policy,
        ))
    };
    let probe =
        |c: &ddafs_core::task::TableInfoChoice| matches!(c.chosen().0, TableAim::Top { .. });
    let var_yaw = 6f64.to_radians().powi(2) / 12.0;
    let (edge_gain, probe_gain) = (
        0.5 * (1.0 + 0.49 * var_yaw / 4e-6).ln(),
        0.5 * (1.0 + 0.074f64.powi(2) / 12.0 / 4e-6).ln(),
    );
    assert!(probe_gain > edge_gain && probe_gain - edge_gain < 0.015);
    // At the same speed the probe's sweep (its 3σ band and standoff, 0.17 m) is a little
    // shorter than the far touch's (0.18 m): the probe wins.
    let same = run(JOINT_POLICY);
    assert!(probe(&same), "{same:?}");
    assert!((same.chosen().1.information - probe_gain).abs() < 1e-6);
    let far = same
        .scored()
        .iter()
        .find(|(a, _)| matches!(a, TableAim::Edge { edge: TableEdge::YMin, along } if (along - 0.7).abs() < 1e-9))
        .unwrap()
        .1;
    assert!((far.information - edge_gain).abs() < 1e-6);
    // Half the probes' speed doubles their time, the sides' is unchanged: the far touch's
    // normalised motion cost is then about half a probe's, which outweighs the 0.01 nats at
    // w_m = 0.1, and the choice goes to the side.
    let slow_policy = JOINT_POLICY.replacen("probe_speed = 0.02", "probe_speed = 0.01", 1);
    let slow = run(&slow_policy);
    assert!(!probe(&slow), "{slow:?}");
    assert!(
        matches!(slow.chosen().0, TableAim::Edge { edge: TableEdge::YMin, along } if (along - 0.7).abs() < 1e-9)
    );
    for ((aim, t), (_, u)) in slow.scored().iter().zip(same.scored()) {
        // Before any touch the motion is the sweep alone, in seconds at its kind's speed.
        let ratio = match aim {
            TableAim::Top { .. } => 2.0,
            TableAim::Edge { .. } => 1.0,
        };
        assert!(
            (t.motion_raw - ratio * u.motion_raw).abs() < 1e-9,
            "{aim:?}"
        );
        assert_eq!(t.information, u.information);
        // Eq. 1 at the default weights, the motion normalised by the costliest candidate.
        assert!((t.reward - (t.information - 0.1 * t.motion)).abs() < 1e-12);
    }
    // Without a motion weight the slow probe wins again on its gain.
    let free = run(&slow_policy.replacen(
        "probe_speed = 0.01 }",
        "probe_speed = 0.01, weights = { information = 1.0, motion = 0.0, computation = 0.0 } }",
        1,
    ));
    assert!(probe(&free), "{free:?}");
    // The sweep planned is at the kind's speed.
    let spec = TaskSpec::from_toml_str(&joint_with(
        [EXACT, EXACT, "[-3.0, 3.0]"],
        ["[-0.037, 0.037]", EXACT, EXACT],
        &slow_policy,
    ))
    .unwrap();
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    assert_eq!(chain.next_action().unwrap().unwrap().speed, 0.02);
}

#[test]
fn the_joint_posterior_is_the_information_form_at_its_mode() {
    use ddafs_core::models::{EdgeTouch, PlacedTopProbe, ScalarMeasurement, TableMeasurement};
    use nalgebra::{DMatrix, DVector};
    let spec = TaskSpec::from_toml_str(&small_joint_text()).unwrap();
    let truth = [0.021, -0.017, 2.2f64.to_radians()];
    let scene = Scene::new(truth, pose(0.45, 0.3, 0.7));
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    // The measurements as the model takes them: the stop position (the tip's centre, r
    // outside the side or above the top) with the stop's 2 mm.
    let (r, sigma, c) = (0.0125, 0.002, table().center());
    let mut evidence = Vec::new();
    let mut kinds = Vec::new();
    while let Some(a) = chain.next_action().unwrap() {
        let aim = chain.last_choice().unwrap().chosen().0;
        let obs = scene.sense(&a.sweep);
        chain.observe(&obs).unwrap();
        let p = obs.travelled.end();
        assert!(obs.contact.is_some() && !obs.blocked, "{aim:?}");
        evidence.push(match aim {
            TableAim::Edge { edge, .. } => {
                TableMeasurement::Edge(EdgeTouch::new([p.x, p.y], edge, 0.0, r, sigma).unwrap())
            }
            TableAim::Top { .. } => TableMeasurement::PlacedTop(
                PlacedTopProbe::new([p.x, p.y, p.z], [c.x, c.y], r, sigma).unwrap(),
            ),
        });
        kinds.push(matches!(aim, TableAim::Top { .. }));
        assert!(evidence.len() < 30);
    }
    // Both kinds were taken, and nothing was dropped.
    assert!(
        kinds.iter().any(|k| *k) && kinds.iter().any(|k| !*k),
        "{kinds:?}"
    );
    assert!(chain.events().iter().all(|e| e.kind != EventKind::Ignored));
    let est = chain.estimate();
    let top = est.top.unwrap();
    let mu = DVector::from_vec(vec![
        est.pose[0],
        est.pose[1],
        est.pose[2],
        top[0],
        top[1],
        top[2],
    ]);
    // The prior: the [table] ranges and the top's, uniform taken as Gaussian.
    let var = |w: f64| w * w / 12.0;
    let prior_info = DMatrix::from_diagonal(&DVector::from_vec(vec![
        1.0 / var(0.06),
        1.0 / var(0.06),
        1.0 / var(6f64.to_radians()),
        1.0 / var(0.02),
        1.0 / var(4f64.to_radians()),
        1.0 / var(4f64.to_radians()),
    ]));
    // The information form at the mode: Λ = Λ₀ + Σ JᵢJᵢᵀ/σ², and the mode solves
    // Λ₀ (μ₀ − μ) + Σ Jᵢ (vᵢ − hᵢ(μ))/σ² = 0 (μ₀ = 0), Jᵢ by central differences.
    let mut info = prior_info.clone();
    let mut g = -(&prior_info * &mu);
    for m in &evidence {
        let mut j = DVector::zeros(6);
        for k in 0..6 {
            let (mut up, mut down) = (mu.clone(), mu.clone());
            up[k] += 1e-7;
            down[k] -= 1e-7;
            j[k] = (m.predict(up.as_slice()) - m.predict(down.as_slice())) / 2e-7;
        }
        info += &j * j.transpose() / (sigma * sigma);
        g += &j * ((m.value() - m.predict(mu.as_slice())) / (sigma * sigma));
    }
    let cov = info.clone().try_inverse().unwrap();
    // The Newton step from the chain's mean is nothing.
    let step = &cov * &g;
    assert!(step.amax() < 1e-9, "{step}");
    for i in 0..3 {
        for j in 0..3 {
            let (p, t) = (cov[(i, j)], cov[(3 + i, 3 + j)]);
            assert!(
                (est.pose_cov[i][j] - p).abs() < 1e-6 * cov[(i, i)],
                "{i} {j}"
            );
            assert!(
                (est.top_cov.unwrap()[i][j] - t).abs() < 1e-6 * cov[(3 + i, 3 + i)],
                "{i} {j}"
            );
        }
    }
    // The probes' placement couples the pose and the top: the joint covariance's
    // off-diagonal block is not zero (the top is tilted), though small.
    let cross = cov.view((0, 3), (3, 3)).amax();
    assert!(cross > 0.0, "{cov}");
    // And the answer is right: the table within 3 mm and 0.3°, the top's height within
    // 2 mm, its tilt within 0.3°.
    for (k, t) in truth.iter().enumerate() {
        assert!((est.pose[k] - t).abs() < 3e-3, "{k}: {est:?}");
    }
    assert!(
        (top[0] - scene.top_height(c.x, c.y)).abs() < 2e-3,
        "{top:?}"
    );
    let n = scene.pose.to_isometry() * Vector3::z();
    let (roll, pitch) = ((-n.y).asin(), n.x.atan2(n.z));
    assert!((top[1] - roll).abs() < 0.3f64.to_radians(), "{top:?}");
    assert!((top[2] - pitch).abs() < 0.3f64.to_radians(), "{top:?}");
    // The stop rule met: 2σ within 5 mm and 1° on all six.
    for k in 0..3 {
        let bound = if k == 2 { 1f64.to_radians() } else { 0.005 };
        assert!(2.0 * est.pose_cov[k][k].sqrt() <= bound);
        let bound = if k == 0 { 0.005 } else { 1f64.to_radians() };
        assert!(2.0 * est.top_cov.unwrap()[k][k].sqrt() <= bound);
    }
    assert_eq!(
        chain.events().last().unwrap().message,
        "table met its stop rule"
    );
}

#[test]
fn the_joint_subtask_hands_the_pose_and_the_top_on_to_the_object() {
    let spec = TaskSpec::from_toml_str(&small_joint_text()).unwrap();
    assert_eq!(spec.table_count(), 1);
    let truth = [0.021, -0.017, 2.2f64.to_radians()];
    let scene = Scene::new(truth, pose(0.45, 0.3, 0.7));
    let mut loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 3).unwrap();
    let prior = loc.table_estimate().unwrap();
    // The prior: the [table] ranges and the subtask's top prior.
    assert!((prior.pose_cov[0][0] - 0.06f64.powi(2) / 12.0).abs() < 1e-15);
    assert!((prior.top_cov.unwrap()[0][0] - 0.02f64.powi(2) / 12.0).abs() < 1e-15);
    run(&mut loc, &scene, 30, |l| l.subtask_index() == 0);
    assert_eq!(loc.subtask_index(), 1, "S1 runs next: {:?}", loc.events());
    let est = loc.table_estimate().unwrap();
    assert_eq!(Some(&est), loc.table_chain().map(|c| c.estimate()).as_ref());
    for (k, t) in truth.iter().enumerate() {
        assert!((est.pose[k] - t).abs() < 3e-3, "{k}: {est:?}");
    }
    let c = table().center();
    assert!((est.top.unwrap()[0] - scene.top_height(c.x, c.y)).abs() < 2e-3);
    // S1's first sweep is planned in the estimated table frame.
    let a = loc.next_action().unwrap();
    let inv = est.frame().inverse();
    let s = inv * a.sweep.start();
    assert!(s.x > 0.0 && s.x < 0.1 && s.y.abs() < 1e-9, "{s:?}");
}

#[test]
fn the_joint_subtasks_errors_name_the_field() {
    let base = small_joint_text();
    let pattern = small_text();
    let block = |name: &str| {
        let i = pattern
            .find(&format!("[[subtasks]]\nname = \"{name}\""))
            .unwrap();
        let j = i + pattern[i + 1..].find("[[subtasks]]").unwrap() + 1;
        pattern[i..j].to_string()
    };
    let joint_at = base.find("[[subtasks]]\nname = \"table\"").unwrap();
    let s1_at = base.find("[[subtasks]]\nname = \"S1\"").unwrap();
    // A joint subtask after a table-edges one ...
    let mut t = base.clone();
    t.insert_str(joint_at, &block("long-side"));
    let e = err(&t);
    assert!(
        e.contains("subtasks[1].model") && e.contains("comes first"),
        "{e}"
    );
    // ... or before a support-plane one.
    let mut t = base.clone();
    t.insert_str(s1_at, &block("top"));
    let e = err(&t);
    assert!(
        e.contains("subtasks[1].model") && e.contains("already estimates"),
        "{e}"
    );
    // A stop rule bounding angles over lengths only.
    let e = err(&base.replacen(
        "target_dofs = [\"table_x\", \"table_y\", \"table_yaw\", \"z\", \"roll\", \"pitch\"]",
        "target_dofs = [\"table_x\", \"table_y\", \"z\"]",
        1,
    ));
    assert!(e.contains("subtasks[0].stop.max_angular"), "{e}");
    // Bad weights, a probe speed, the motion, the prior, an unknown field.
    let e = err(&base.replacen(
        "probe_speed = 0.02 }",
        "probe_speed = 0.02, weights = { information = 1.0, motion = -0.1, computation = 0.0 } }",
        1,
    ));
    assert!(
        e.contains("subtasks[0].policy.weights") && e.contains("weights.motion"),
        "{e}"
    );
    let e = err(&base.replacen("probe_speed = 0.02", "probe_speed = 0.0", 1));
    assert!(e.contains("subtasks[0].policy.probe_speed"), "{e}");
    let e = err(&base.replacen("top_margin = 0.05", "top_margin = -0.05", 1));
    assert!(e.contains("subtasks[0].policy.top_margin"), "{e}");
    let e = err(&base.replacen(
        "motion = { kind = \"guarded\", speed = 0.02 }\npolicy = { kind = \"table-touches\"",
        "motion = { kind = \"probe\", speed = 0.02 }\npolicy = { kind = \"table-touches\"",
        1,
    ));
    assert!(
        e.contains("subtasks[0].motion") && e.contains("probe_speed"),
        "{e}"
    );
    // (The joint subtask's prior comes before S3's.)
    let e = err(&base.replacen(
        "prior = { z = [-0.01, 0.01], roll_deg = [-2.0, 2.0], pitch_deg = [-2.0, 2.0] }\n",
        "",
        1,
    ));
    assert!(e.contains("subtasks[0].prior"), "{e}");
    let e = err(&base.replacen(
        "probe_speed = 0.02",
        "probe_speed = 0.02, choice = \"info\"",
        1,
    ));
    assert!(e.contains("choice"), "{e}");
    let e = err(&base.replacen("probes = 5,", "probes = 2,", 1));
    assert!(e.contains("subtasks[0].policy.probes"), "{e}");
    let e = err(&base.replacen("edges = [\"y-min\", \"x-min\"]", "edges = [\"y-min\"]", 1));
    assert!(
        e.contains("subtasks[0].policy") && e.contains("TableX"),
        "{e}"
    );
    // The policy and the model must fit.
    let e = err(&base.replacen("model = \"table\"", "model = \"table-edges\"", 1));
    assert!(e.contains("subtasks[0]"), "{e}");
    let e = err(&base.replacen("kind = \"table-touches\", edges = [\"y-min\", \"x-min\"], touches = 5, probes = 5, standoff = 0.02, below_top = 0.06, margin = 0.1, top_margin = 0.05, probe_speed = 0.02", "kind = \"top-probes\", probes = 5, margin = 0.05, standoff = 0.02", 1));
    assert!(
        e.contains("subtasks[0].policy") && e.contains("table-touches"),
        "{e}"
    );
}

#[test]
fn the_joint_built_in_is_the_shipped_file() {
    let t = TaskSpec::builtin("human-experiment-joint").unwrap();
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    assert_eq!(t.table_count(), 1);
    assert_eq!(
        t.subtasks[0].policy.table_choice("p").unwrap(),
        TableChoice::Info
    );
    let p = TaskSpec::builtin("human-experiment").unwrap();
    assert_eq!(t.object_part().subtasks, p.object_part().subtasks);
    // The stop rule's bounds are the three separate subtasks'.
    for s in &p.subtasks[..3] {
        assert_eq!(s.stop.sigmas, t.subtasks[0].stop.sigmas);
        assert!(s.stop.max_linear == t.subtasks[0].stop.max_linear);
        assert!(
            s.stop.max_angular.is_none() || s.stop.max_angular == t.subtasks[0].stop.max_angular
        );
    }
}

#[test]
fn a_joint_subtask_skips_when_met_and_spends_a_probe_on_the_object() {
    // The table's pose and its top known well within the bounds: the joint subtask is
    // skipped and S1 runs first.
    let text = joint_with(
        ["[-0.001, 0.001]", "[-0.001, 0.001]", "[-0.05, 0.05]"],
        ["[-0.001, 0.001]", "[-0.05, 0.05]", "[-0.05, 0.05]"],
        JOINT_POLICY,
    );
    let spec = TaskSpec::from_toml_str(&text).unwrap();
    let scene = Scene::new([0.0, 0.0, 0.0], pose(0.4, 0.3, 0.2));
    let loc = Localizer3::new(&spec, scene.mesh.clone(), table(), 1).unwrap();
    assert_eq!(loc.subtask_index(), 1, "S1 runs first");
    let skipped: Vec<_> = loc
        .events()
        .into_iter()
        .filter(|e| e.kind == EventKind::Skipped)
        .collect();
    assert!(
        skipped.len() == 1 && skipped[0].message.contains("table"),
        "{skipped:?}"
    );
    // The object at the top's first corner: the probe there is blocked (it starts inside
    // the object), its candidate is spent and never chosen again, and the top is found
    // from the other probes.
    let spec = TaskSpec::from_toml_str(&small_joint_text()).unwrap();
    let scene = Scene::new([0.0, 0.0, 0.0], pose(0.09, 0.09, 0.0));
    let mut chain = TableChain::new(&spec, table()).unwrap().unwrap();
    let corner = TableAim::Top { x: 0.05, y: 0.05 };
    let mut spent_after = None;
    let mut n = 0;
    while let Some(a) = chain.next_action().unwrap() {
        let c = chain.last_choice().unwrap();
        assert!(c.chosen().1.reward.is_finite(), "{c:?}");
        if let Some(k) = spent_after {
            assert!(n > k && c.chosen().0 != corner);
            let (_, t) = c.scored().iter().find(|(a, _)| *a == corner).unwrap();
            assert_eq!(t.reward, f64::NEG_INFINITY);
        }
        let chosen = c.chosen().0;
        let obs = scene.sense(&a.sweep);
        if chosen == corner {
            assert!(obs.blocked || obs.contact.is_some());
            spent_after = Some(n);
        }
        chain.observe(&obs).unwrap();
        n += 1;
        assert!(n < 30);
    }
    assert!(spent_after.is_some(), "{:?}", chain.events());
    assert!(
        chain.events().iter().any(|e| e.kind == EventKind::Ignored
            && (e.message.contains("dropped") || e.message.contains("blocked"))),
        "{:?}",
        chain.events()
    );
    let top = chain.estimate().top.unwrap();
    let c = table().center();
    assert!(
        (top[0] - scene.top_height(c.x, c.y)).abs() < 2e-3,
        "{top:?}"
    );
}

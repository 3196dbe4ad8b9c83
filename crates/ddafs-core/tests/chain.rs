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

//! Recording a chain episode (issue 12): the human experiment's task on a placed table,
//! read back with the `mcap` crate. Each subtask's belief on its own topic (the table
//! subtasks' Gaussians ending at `Localizer3::table_estimate()`), the true and estimated
//! table frames in `/tf`, the sweeps and contacts drawn in the robot frame, and the replay
//! reproducing the episode and its table estimate bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ddafs_core::task::{Dof, EstimatorSpec, GeometricModel, TableEstimate};
use ddafs_core::TaskSpec;
use ddafs_sim::human_experiment::human_experiment_scene;
use ddafs_sim::record::topics3::{subtask_topic, TableBeliefMsg, BELIEF_LEAF, SCENE_LEAF};
use ddafs_sim::record::{
    read_log3, record_episode3_with, replay3_file, topics, RecordOptions, ReplayOptions,
};
use foxglove::messages::{FrameTransform, FrameTransforms, PointCloud, SceneUpdate};
use foxglove::Decode;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The human experiment's task cut short for the dev profile: fewer particles and S3 cut
/// to two sweeps; the table's subtasks as they are.
fn short_chain() -> TaskSpec {
    let mut t = TaskSpec::builtin("human-experiment").unwrap();
    for s in &mut t.subtasks {
        match &mut s.estimator {
            EstimatorSpec::Particles {
                count, resampling, ..
            } => {
                *count = 800;
                if let Some(k) = &mut resampling.kld {
                    k.min_count = 400;
                }
            }
            EstimatorSpec::Particles6 {
                count, resampling, ..
            } => {
                *count = 200;
                resampling.move_steps = 1;
            }
            _ => {}
        }
    }
    t.subtasks.last_mut().unwrap().stop.max_sweeps = Some(2);
    t.validate().unwrap();
    t
}

/// Every message as the `mcap` crate reads it: (topic, schema name, log time, data).
fn messages(path: &Path) -> Vec<Msg> {
    let buf = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            (
                m.channel.topic.clone(),
                schema,
                m.log_time,
                m.data.into_owned(),
            )
        })
        .collect()
}

type Msg = (String, String, u64, Vec<u8>);

/// The messages on `topic`, in order.
fn on<'a>(msgs: &'a [Msg], topic: &'a str) -> impl Iterator<Item = &'a Msg> + 'a {
    msgs.iter().filter(move |m| m.0 == topic)
}

fn yaw_of(f: &FrameTransform) -> f64 {
    let q = f.rotation.unwrap();
    assert!(q.x.abs() < 1e-15 && q.y.abs() < 1e-15, "{q:?}");
    2.0 * q.z.atan2(q.w)
}

fn frame<'a>(tf: &'a FrameTransforms, parent: &str, child: &str) -> &'a FrameTransform {
    tf.transforms
        .iter()
        .find(|f| f.child_frame_id == child)
        .filter(|f| f.parent_frame_id == parent)
        .unwrap_or_else(|| panic!("no {parent}→{child} in {tf:?}"))
}

fn flat(c: &[[f64; 3]; 3]) -> [f64; 9] {
    std::array::from_fn(|k| c[k / 3][k % 3])
}

#[test]
fn a_chain_episode_on_a_placed_table_records_each_subtask_and_the_table_frames() {
    let task = short_chain();
    let mut sc = human_experiment_scene(&mut ChaCha8Rng::seed_from_u64(7)).unwrap();
    sc.tip_radius = task.tip_radius;
    let tp = sc.table_pose;
    assert!(tp.x != 0.0 && tp.y != 0.0 && tp.yaw != 0.0, "{tp:?}");
    let dir = std::env::temp_dir().join(format!("ddafs-record-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path: PathBuf = dir.join("chain.mcap");
    // The table's estimate after every sweep, as the estimator itself gives it.
    let mut after: Vec<Option<TableEstimate>> = Vec::new();
    // The subtask running after every sweep.
    let mut running: Vec<usize> = Vec::new();
    let rec = record_episode3_with(&task, &sc, 2, &path, RecordOptions::default(), &mut |s| {
        after.push(s.localizer.table_estimate());
        running.push(s.localizer.subtask_index());
    })
    .unwrap();
    let n = rec.sweeps.len();
    assert_eq!(after.len(), n);
    let table_count = task.table_count();
    assert_eq!(table_count, 3);
    let table_sweeps = rec.sweeps.iter().filter(|s| s.subtask < 3).count();
    assert!(table_sweeps >= 9 && n > table_sweeps + 2, "{rec:?}");
    let last_table = after.last().unwrap().clone().unwrap();
    assert!(last_table.top.is_some());

    let msgs = messages(&path);
    let mut schemas: BTreeMap<&str, &str> = BTreeMap::new();
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for (t, s, _, _) in &msgs {
        schemas.insert(t, s);
        *counts.entry(t).or_default() += 1;
    }
    let count = |t: &str| counts.get(t).copied().unwrap_or(0);

    // One belief topic per subtask, of its belief's kind; a drawing per table subtask.
    for (i, sub) in task.subtasks.iter().enumerate() {
        let topic = subtask_topic(i, &sub.name, BELIEF_LEAF);
        let want = match sub.estimator {
            EstimatorSpec::LinearGaussian { .. } => "ddafs.TableBelief",
            EstimatorSpec::Grid { .. } => "foxglove.Grid",
            _ => "foxglove.PointCloud",
        };
        assert_eq!(schemas.get(topic.as_str()).copied(), Some(want), "{topic}");
        assert!(count(&topic) > 0, "{topic}");
        if i < table_count {
            let scene = subtask_topic(i, &sub.name, SCENE_LEAF);
            assert_eq!(
                schemas.get(scene.as_str()).copied(),
                Some("foxglove.SceneUpdate")
            );
            assert_eq!(count(&scene), count(&topic));
        }
    }
    assert_eq!(
        subtask_topic(0, "long-side", BELIEF_LEAF),
        "/ddafs/subtask/0-long-side/belief"
    );
    assert_eq!(
        subtask_topic(7, "a b/c", SCENE_LEAF),
        "/ddafs/subtask/7-a_b_c/scene"
    );

    // The table subtasks' Gaussian beliefs: the right DOFs; while running, the estimator's
    // own after the sweep they were published at; the first one's prior at t = 0; the
    // last ones the table's final estimate, bit for bit.
    let mut last: Vec<Option<TableBeliefMsg>> = vec![None; table_count];
    for (i, sub) in task.subtasks[..table_count].iter().enumerate() {
        let topic = subtask_topic(i, &sub.name, BELIEF_LEAF);
        let beliefs: Vec<(u64, TableBeliefMsg)> = on(&msgs, &topic)
            .map(|(_, _, t, d)| (*t, serde_json::from_slice(d).unwrap()))
            .collect();
        assert!(beliefs.windows(2).all(|w| w[0].0 <= w[1].0));
        for (_, b) in &beliefs {
            assert_eq!(
                (b.subtask, b.name.as_str(), b.model),
                (i, sub.name.as_str(), sub.model)
            );
            let dofs = match b.model {
                GeometricModel::TableEdges => [Dof::TableX, Dof::TableY, Dof::TableYaw],
                _ => [Dof::Z, Dof::Roll, Dof::Pitch],
            };
            assert_eq!(b.dofs, dofs);
            if b.running && b.sweeps > 0 {
                let e = after[b.sweeps - 1].as_ref().unwrap();
                match b.model {
                    GeometricModel::TableEdges => {
                        assert_eq!(b.mean, e.pose);
                        assert_eq!(b.covariance, flat(&e.pose_cov));
                    }
                    _ => {
                        assert_eq!(Some(b.mean), e.top);
                        assert_eq!(Some(b.covariance), e.top_cov.as_ref().map(flat));
                    }
                }
            }
        }
        // Every change is a new message: no two in a row the same.
        assert!(beliefs.windows(2).all(|w| w[0].1.mean != w[1].1.mean
            || w[0].1.covariance != w[1].1.covariance
            || w[0].1.running != w[1].1.running));
        last[i] = beliefs.last().map(|(_, b)| b.clone());
    }
    let first: TableBeliefMsg = serde_json::from_slice(
        &on(&msgs, &subtask_topic(0, "long-side", BELIEF_LEAF))
            .next()
            .unwrap()
            .3,
    )
    .unwrap();
    assert_eq!((first.sweeps, first.running), (0, true));
    // The [table] prior's centre.
    assert_eq!(first.mean, [0.0, 0.0, 0.0]);
    assert_eq!(
        on(&msgs, &subtask_topic(0, "long-side", BELIEF_LEAF))
            .next()
            .unwrap()
            .2,
        0
    );
    let short = last[1].as_ref().unwrap();
    assert!(!short.running);
    assert_eq!(short.mean, last_table.pose);
    assert_eq!(short.covariance, flat(&last_table.pose_cov));
    let top = last[2].as_ref().unwrap();
    assert!(!top.running);
    assert_eq!(Some(top.mean), last_table.top);
    assert_eq!(Some(top.covariance), last_table.top_cov.as_ref().map(flat));
    assert_eq!(top.centre, Some([0.25, 0.4]));
    // The estimate found the placed table.
    assert!(
        (last_table.pose[0] - tp.x).abs() < 0.005,
        "{last_table:?} {tp:?}"
    );
    assert!(
        (last_table.pose[1] - tp.y).abs() < 0.005,
        "{last_table:?} {tp:?}"
    );
    assert!(
        (last_table.pose[2] - tp.yaw).abs() < 0.0175,
        "{last_table:?} {tp:?}"
    );
    // The drawing of the long side's belief: the table's outline at its mean, robot frame.
    let drawn = SceneUpdate::decode(
        &on(&msgs, &subtask_topic(0, "long-side", SCENE_LEAF))
            .last()
            .unwrap()
            .3[..],
    )
    .unwrap();
    let e = &drawn.entities[0];
    assert_eq!(e.frame_id, "world");
    let pos = e.lines[0].pose.unwrap().position.unwrap();
    let lm = last[0].as_ref().unwrap().mean;
    assert_eq!([pos.x, pos.y], [lm[0], lm[1]]);
    assert_eq!(e.lines[0].points.len(), 4);

    // S1's grid, S2's and S3's particles: the combined topics' messages, on their own.
    let s1 = subtask_topic(3, "S1", BELIEF_LEAF);
    let s2 = subtask_topic(4, "S2", BELIEF_LEAF);
    let s3 = subtask_topic(5, "S3", BELIEF_LEAF);
    assert_eq!(count(&s1), count(topics::GRID));
    // After each sweep S1 ran (the last: the posterior it handed over, seen in the table
    // frame the chain estimated) or that left it running (its prior, once the table's last
    // sweep ended their subtasks), and not during the table's sweeps.
    let s1_sweeps = (0..n)
        .filter(|&k| rec.sweeps[k].subtask == 3 || running[k] == 3)
        .count();
    assert!(s1_sweeps > 1);
    assert_eq!(count(topics::GRID), s1_sweeps);
    assert_eq!(count(&s2) + count(&s3), count(topics::PARTICLES));
    assert!(count(&s2) > 0 && count(&s3) > 0);
    let grids: Vec<_> = on(&msgs, topics::GRID).map(|m| &m.3).collect();
    assert!(on(&msgs, &s1).map(|m| &m.3).eq(grids.iter().copied()));
    let clouds: Vec<_> = on(&msgs, topics::PARTICLES).map(|m| &m.3).collect();
    assert!(on(&msgs, &s2)
        .chain(on(&msgs, &s3))
        .map(|m| &m.3)
        .eq(clouds.iter().copied()));
    let pc = PointCloud::decode(&on(&msgs, &s3).last().unwrap().3[..]).unwrap();
    assert_eq!(pc.frame_id, "table_estimate");
    assert_eq!(pc.data.len(), 28 * 200);

    // /tf: the true table at the scenario's pose, the estimated one at the chain's
    // estimate after each sweep (at t = 0, the prior's centre), both under `world`.
    let tfs: Vec<FrameTransforms> = on(&msgs, topics::TF)
        .map(|m| FrameTransforms::decode(&m.3[..]).unwrap())
        .collect();
    assert_eq!(tfs.len(), n + 1);
    for (k, tf) in tfs.iter().enumerate() {
        let t = frame(tf, "world", "table");
        let v = t.translation.unwrap();
        assert_eq!([v.x, v.y, v.z], [tp.x, tp.y, 0.0]);
        assert!((yaw_of(t) - tp.yaw).abs() < 1e-12);
        let e = frame(tf, "world", "table_estimate");
        let v = e.translation.unwrap();
        let want = if k == 0 {
            [0.0; 3]
        } else {
            after[k - 1].as_ref().unwrap().pose
        };
        assert_eq!([v.x, v.y, v.z], [want[0], want[1], 0.0]);
        assert!((yaw_of(e) - want[2]).abs() < 1e-12);
        frame(tf, "table", "object_true");
    }
    // The tip and the estimate in the robot frame.
    let log = read_log3(&path, false).unwrap();
    let lt = tfs.last().unwrap();
    let tip = frame(lt, "world", "tip").translation.unwrap();
    let last_obs = &log.observations.last().unwrap().1;
    assert_eq!([tip.x, tip.y, tip.z], last_obs.travelled.end);
    let oe = frame(lt, "world", "object_estimate").translation.unwrap();
    let le = &log.estimates.last().unwrap().1;
    assert_eq!([oe.x, oe.y, oe.z], [le.x, le.y, le.z]);

    // The scene: the sweeps and contacts drawn where the robot made them (its frame), the
    // table and the plate in the true table frame.
    let scene = SceneUpdate::decode(&on(&msgs, topics::SCENE).last().unwrap().3[..]).unwrap();
    let ent = |id: &str| scene.entities.iter().find(|e| e.id == id).unwrap();
    assert_eq!(ent("table").frame_id, "table");
    assert_eq!(ent("plate").frame_id, "table");
    let planned = ent("sweeps_planned");
    assert_eq!(planned.frame_id, "world");
    let pts: Vec<[f64; 3]> = planned.lines[0]
        .points
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    let want: Vec<[f64; 3]> = rec.sweeps.iter().flat_map(|s| s.planned).collect();
    assert_eq!(pts, want);
    let executed = ent("sweeps_executed");
    assert_eq!(executed.frame_id, "world");
    let ends: Vec<[f64; 3]> = executed.lines[0]
        .points
        .iter()
        .skip(1)
        .step_by(2)
        .map(|p| [p.x, p.y, p.z])
        .collect();
    let travelled: Vec<[f64; 3]> = log
        .observations
        .iter()
        .map(|(_, o)| o.travelled.end)
        .collect();
    assert_eq!(ends, travelled);
    let contacts = ent("contacts");
    assert_eq!(contacts.frame_id, "world");
    let spheres: Vec<[f64; 3]> = contacts
        .spheres
        .iter()
        .map(|s| {
            let p = s.pose.unwrap().position.unwrap();
            [p.x, p.y, p.z]
        })
        .collect();
    let want: Vec<[f64; 3]> = rec
        .sweeps
        .iter()
        .filter_map(|s| s.contact.map(|c| c[0]))
        .collect();
    assert_eq!(spheres, want);
    // Through /tf's true table frame, the long side's touches (of its y-min side) land on
    // that side: a robot-frame contact is in the right place.
    let (s, c) = tp.yaw.sin_cos();
    let mut sides = 0;
    for sw in rec.sweeps.iter().filter(|s| s.subtask == 0) {
        if let Some([p, _]) = sw.contact {
            let (dx, dy) = (p[0] - tp.x, p[1] - tp.y);
            let y_table = -s * dx + c * dy;
            assert!(
                (y_table - sc.table.y_min()).abs() < 0.01,
                "{p:?}: {y_table}"
            );
            sides += 1;
        }
    }
    assert!(sides >= 3);

    // The setup carries the table's true pose; read_log3 the table beliefs.
    let setup = log.setup.as_ref().unwrap();
    assert_eq!(setup.table_pose, Some([tp.x, tp.y, tp.yaw]));
    assert_eq!(setup.truth_robot, Some(rec.truth));
    assert_eq!(setup.truth, Some(sc.pose.to_array()));
    let recorded_beliefs: usize = (0..table_count)
        .map(|i| count(&subtask_topic(i, &task.subtasks[i].name, BELIEF_LEAF)))
        .sum();
    assert_eq!(log.table_beliefs.len(), recorded_beliefs);

    // Replay reproduces the episode and the table's estimate, bit for bit.
    let (_, r) = replay3_file(&path, &ReplayOptions::default()).unwrap();
    assert_eq!(r.matches_recording, Some(true), "{r:?}");
    assert_eq!(r.table_matches_recording, Some(true), "{r:?}");
    assert_eq!(r.table_estimate.as_ref(), Some(&last_table));
    assert_eq!(r.plan_mismatches, 0);
    assert_eq!(r.observations_used, n);
    assert_eq!(r.estimate.to_array(), rec.estimate);
    std::fs::remove_dir_all(&dir).ok();
}

//! `Localizer3` checkpoints: a 6-DOF Localizer restored from its checkpoint, taken in S1,
//! in S2 and a few sweeps into S3, goes on exactly as the original; refused observations
//! are not journaled; truncated, corrupt and other kinds' bytes are refused with typed
//! errors, and a checkpoint that replays to another state is refused. The sensor is the
//! exact one of `tests/spatial.rs` (a sphere cast against the mesh and the plate).

mod plate;
use plate::{sense, small_task, table, v_block};

use ciborium::value::Value;
use ddafs_core::checkpoint::{checksum, kind_of, seal, Kind, FORMAT_VERSION, HEADER_LEN};
use ddafs_core::geometry::{Pose3, Sweep3, Vector3};
use ddafs_core::task::{Localizer3, Observation3};
use ddafs_core::{DdafsError, Localizer, TaskSpec};

// ---------------------------------------------------------------------------------------
// Helpers (as in tests/spatial.rs).

fn truth() -> Pose3 {
    Pose3::new(
        0.25,
        0.4,
        0.005,
        2f64.to_radians(),
        (-1.5f64).to_radians(),
        0.8,
    )
    .unwrap()
}

/// One step: plan, sense, observe. False once the task has ended.
fn step(loc: &mut Localizer3) -> bool {
    let Some(a) = loc.next_action() else {
        return false;
    };
    let obs = sense(loc.mesh(), &truth().to_isometry(), &table(), &a.sweep);
    loc.observe(&obs).unwrap();
    true
}

/// The two are in the same state, bit for bit (this plans a sweep on both).
fn same_state(a: &mut Localizer3, b: &mut Localizer3) {
    let bits = |l: &Localizer3| l.estimate().to_array().map(f64::to_bits);
    assert_eq!(bits(a), bits(b));
    assert_eq!(a.covariance(), b.covariance());
    assert_eq!(a.subtask_index(), b.subtask_index());
    assert_eq!(a.total_sweeps(), b.total_sweeps());
    assert_eq!(a.finish_reason(), b.finish_reason());
    assert_eq!(a.events(), b.events());
    assert_eq!(a.plate(), b.plate());
    assert_eq!(a.pending(), b.pending());
    match (a.particles3(), b.particles3()) {
        (None, None) => {}
        (Some(p), Some(q)) => {
            assert_eq!(p.log_weights(), q.log_weights());
            assert_eq!(p.poses(), q.poses());
        }
        _ => panic!("S3 runs in only one of them"),
    }
    assert_eq!(
        a.planar().map(|p| p.estimate()),
        b.planar().map(|p| p.estimate())
    );
    assert_eq!(a.next_action(), b.next_action());
}

/// Restores `original` from its checkpoint, checks that the restored one checkpoints to the
/// same bytes, then runs both for `steps` more steps (or to the end), comparing them after
/// each.
fn resume_and_compare(original: &mut Localizer3, steps: usize) -> Localizer3 {
    let bytes = original.checkpoint().unwrap();
    assert_eq!(kind_of(&bytes), Some(Kind::Localizer3));
    let mut restored = Localizer3::restore(&bytes).unwrap();
    assert_eq!(restored.checkpoint().unwrap(), bytes);
    same_state(original, &mut restored);
    for _ in 0..steps {
        let (a, b) = (step(original), step(&mut restored));
        assert_eq!(a, b);
        same_state(original, &mut restored);
        if !a {
            break;
        }
    }
    restored
}

/// Runs `loc` until `until` holds (at most 100 steps).
fn run_until(loc: &mut Localizer3, until: impl Fn(&Localizer3) -> bool) {
    for _ in 0..100 {
        if until(loc) {
            return;
        }
        assert!(step(loc), "the task ended first: {:?}", loc.events());
    }
    panic!("not reached in 100 steps");
}

/// `bytes` with its payload replaced by `edit` of its CBOR value, sealed again.
fn edited(bytes: &[u8], edit: impl FnOnce(&mut Vec<(Value, Value)>)) -> Vec<u8> {
    let n = bytes.len() - 8;
    let mut v: Value = ciborium::de::from_reader(&bytes[HEADER_LEN..n]).unwrap();
    let Value::Map(fields) = &mut v else {
        panic!("the payload is not a map")
    };
    edit(fields);
    let mut payload = Vec::new();
    ciborium::ser::into_writer(&v, &mut payload).unwrap();
    seal(Kind::Localizer3, &payload).unwrap()
}

fn field<'a>(fields: &'a mut [(Value, Value)], name: &str) -> &'a mut Value {
    &mut fields
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some(name))
        .unwrap_or_else(|| panic!("no field {name:?}"))
        .1
}

fn restore_err(bytes: &[u8]) -> DdafsError {
    match Localizer3::restore(bytes) {
        Ok(_) => panic!("restored"),
        Err(e) => e,
    }
}

// ---------------------------------------------------------------------------------------
// Tests.

#[test]
fn restored_in_s1_s2_and_s3_goes_on_identically() {
    let task = small_task(1000, 500);
    let mut loc = Localizer3::new(&task, v_block(), table(), 3).unwrap();
    // A fresh Localizer3, and one with its first sweep planned.
    resume_and_compare(&mut loc, 0);
    loc.next_action();
    resume_and_compare(&mut loc, 0);
    // S1, two sweeps in, with a sweep pending.
    step(&mut loc);
    step(&mut loc);
    assert_eq!(loc.subtask_index(), 0);
    loc.next_action();
    assert!(loc.pending().is_some());
    resume_and_compare(&mut loc, 2);
    // S2, one sweep in, nothing pending.
    run_until(&mut loc, |l| l.subtask_index() == 1);
    step(&mut loc);
    assert!(loc.planar().unwrap().particles().is_some() && loc.particles3().is_none());
    assert!(loc.pending().is_none());
    resume_and_compare(&mut loc, 2);
    // S3, three sweeps in, a sweep pending: both run to the end identically.
    run_until(&mut loc, |l| l.particles3().is_some());
    for _ in 0..3 {
        step(&mut loc);
    }
    assert!(!loc.is_done(), "S3 should not end in three sweeps");
    loc.next_action();
    let restored = resume_and_compare(&mut loc, 200);
    assert!(loc.is_done() && restored.is_done());
    assert!(loc.finish_reason().is_some());
    // A finished Localizer3 checkpoints and restores too.
    resume_and_compare(&mut loc, 1);
}

#[test]
fn a_refused_observation_is_not_journaled() {
    let task = small_task(600, 300);
    let mut loc = Localizer3::new(&task, v_block(), table(), 5).unwrap();
    step(&mut loc);
    let a = loc.next_action().unwrap();
    let before = loc.checkpoint().unwrap();
    let r = task.tip_radius;
    let s = a.sweep;
    let wrong_r = Observation3::free(Sweep3::new(s.start(), s.end(), 2.0 * r).unwrap());
    assert!(matches!(
        loc.observe(&wrong_r),
        Err(DdafsError::RadiusMismatch { .. })
    ));
    let shifted = Vector3::new(0.01, 0.0, 0.0);
    let wrong_start = Observation3::free(Sweep3::new(s.start() + shifted, s.end(), r).unwrap());
    assert!(loc.observe(&wrong_start).is_err());
    // next_action with a sweep pending changes nothing either.
    assert_eq!(loc.next_action(), Some(a));
    assert_eq!(loc.checkpoint().unwrap(), before);
    let mut restored = Localizer3::restore(&before).unwrap();
    same_state(&mut loc, &mut restored);
}

#[test]
fn truncated_corrupt_and_wrong_version_checkpoints_are_refused() {
    let task = small_task(400, 200);
    let mut loc = Localizer3::new(&task, v_block(), table(), 2).unwrap();
    // Up to the first contact, and one sweep after it.
    for k in 0.. {
        assert!(k < 100, "no contact in 100 sweeps");
        let a = loc.next_action().expect("the task ended first");
        let obs = sense(loc.mesh(), &truth().to_isometry(), &table(), &a.sweep);
        loc.observe(&obs).unwrap();
        if obs.contact.is_some() {
            break;
        }
    }
    step(&mut loc);
    let bytes = loc.checkpoint().unwrap();

    let mut other = bytes.clone();
    other[8..10].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    match restore_err(&other) {
        DdafsError::CheckpointVersion {
            found, supported, ..
        } => {
            assert_eq!(found, FORMAT_VERSION + 1);
            assert_eq!(supported, FORMAT_VERSION);
        }
        e => panic!("{e}"),
    }

    for n in (0..bytes.len()).step_by(11) {
        let e = restore_err(&bytes[..n]);
        assert!(matches!(e, DdafsError::CorruptCheckpoint { .. }), "{e}");
    }
    let e = restore_err(&bytes[..bytes.len() - 1]);
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = restore_err(b"DDAFS-CK");
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = restore_err(b"garbage, not a checkpoint");
    assert!(e.to_string().contains("not a ddafs checkpoint"), "{e}");
    let e = restore_err(&[]);
    assert!(e.to_string().contains("not a ddafs checkpoint"), "{e}");
    let mut long = bytes.clone();
    long.push(0);
    let e = restore_err(&long);
    assert!(e.to_string().contains("trailing"), "{e}");

    // Every single-bit flip past the header fails the checksum.
    for i in (HEADER_LEN..bytes.len()).step_by(13) {
        let mut b = bytes.clone();
        b[i] ^= 1 << (i % 8);
        let e = restore_err(&b);
        assert!(e.to_string().contains("checksum"), "{e}");
    }

    // Corrupt payloads with a valid checksum: refused (or, rarely, a valid other state),
    // never a panic.
    let reseal = |mut b: Vec<u8>| {
        let n = b.len() - 8;
        let h = checksum(&b[..n]);
        b[n..].copy_from_slice(&h.to_le_bytes());
        b
    };
    let mut refused = 0;
    let stride = (bytes.len() / 60).max(1);
    for i in (HEADER_LEN..bytes.len() - 8).step_by(stride) {
        let mut b = bytes.clone();
        b[i] = b[i].wrapping_add(1 + (i % 200) as u8);
        match Localizer3::restore(&reseal(b)) {
            Err(DdafsError::CorruptCheckpoint { .. }) => refused += 1,
            Err(e) => panic!("not a CorruptCheckpoint: {e}"),
            Ok(_) => {}
        }
    }
    assert!(refused > 0);

    // Invalid contents with a valid envelope: each names what is wrong.
    let e = restore_err(&edited(&bytes, |f| {
        *field(f, "task_toml") = Value::Text("name = 3".into());
    }));
    assert!(e.to_string().contains("task:"), "{e}");
    let e = restore_err(&edited(&bytes, |f| {
        let Value::Array(tris) = field(f, "triangles") else {
            panic!()
        };
        tris.pop();
    }));
    assert!(e.to_string().contains("mesh:"), "{e}");
    let e = restore_err(&edited(&bytes, |f| {
        *field(f, "table") = Value::Array(vec![Value::Float(1.0); 4]);
    }));
    assert!(e.to_string().contains("table:"), "{e}");
    // An observation whose contact's normal is not a unit vector.
    let e = restore_err(&edited(&bytes, |f| {
        let Value::Array(steps) = field(f, "steps") else {
            panic!()
        };
        let normal = steps
            .iter_mut()
            .find_map(|s| {
                let Value::Map(m) = s else { return None };
                let Value::Map(o) = &mut m[0].1 else {
                    return None;
                };
                let c = field(o, "contact");
                let Value::Map(c) = c else { return None };
                Some(field(c, "normal"))
            })
            .expect("an observation with a contact");
        *normal = Value::Array(vec![
            Value::Float(2.0),
            Value::Float(0.0),
            Value::Float(0.0),
        ]);
    }));
    assert!(e.to_string().contains("journal entry"), "{e}");
    assert!(e.to_string().contains("unit vector"), "{e}");
}

#[test]
fn the_other_localizers_checkpoints_are_refused_with_their_kind_named() {
    let task = small_task(400, 200);
    let mesh = v_block();
    let mut loc3 = Localizer3::new(&task, mesh.clone(), table(), 1).unwrap();
    step(&mut loc3);
    let b3 = loc3.checkpoint().unwrap();
    let mut planar = Localizer::new(&task.planar_part(), mesh.footprint(), table(), 1).unwrap();
    planar.next_action();
    let b2 = planar.checkpoint().unwrap();
    assert_eq!(kind_of(&b2), Some(Kind::Localizer));
    assert_eq!(kind_of(&b3), Some(Kind::Localizer3));
    assert_eq!(kind_of(b"nonsense bytes, long enough"), None);

    let e = restore_err(&b2);
    assert!(matches!(e, DdafsError::CorruptCheckpoint { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("it holds a Localizer checkpoint, not a 6-DOF Localizer checkpoint"),
        "{e}"
    );
    let e = Localizer::restore(&b3).err().expect("refused");
    assert!(matches!(e, DdafsError::CorruptCheckpoint { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("it holds a 6-DOF Localizer checkpoint, not a Localizer checkpoint"),
        "{e}"
    );
    assert!(Localizer::inspect_checkpoint(&b3).is_err());
}

#[test]
fn a_checkpoint_that_replays_differently_is_refused() {
    let task = small_task(600, 300);
    let mut loc = Localizer3::new(&task, v_block(), table(), 4).unwrap();
    run_until(&mut loc, |l| l.subtask_index() == 1);
    step(&mut loc);
    step(&mut loc);
    let bytes = loc.checkpoint().unwrap();
    assert!(Localizer3::restore(&bytes).is_ok());

    // The recorded fingerprint altered: the replay does not reach it.
    let e = restore_err(&edited(&bytes, |f| {
        let Value::Map(fp) = field(f, "fingerprint") else {
            panic!()
        };
        let Value::Integer(n) = *field(fp, "events") else {
            panic!()
        };
        *field(fp, "events") = Value::Integer((i128::from(n) as u64 + 1).into());
    }));
    let msg = e.to_string();
    assert!(msg.contains("replays to another state"), "{msg}");
    assert!(msg.contains("events"), "{msg}");

    // The same journal under another seed: S2's particles differ, so its sweeps do.
    let e = restore_err(&edited(&bytes, |f| {
        *field(f, "seed") = Value::Integer(5.into());
    }));
    let msg = e.to_string();
    assert!(
        msg.contains("replays to another state") || msg.contains("refused on replay"),
        "{msg}"
    );

    // A journal with its last observation dropped.
    let e = restore_err(&edited(&bytes, |f| {
        let Value::Array(steps) = field(f, "steps") else {
            panic!()
        };
        let last = steps
            .iter()
            .rposition(|s| matches!(s, Value::Map(_)))
            .unwrap();
        steps.remove(last);
    }));
    let msg = e.to_string();
    assert!(msg.contains("replays to another state"), "{msg}");
    assert!(msg.contains("observations"), "{msg}");
}

#[test]
fn restored_after_plate_touches_goes_on_identically() {
    // Planar sweeps at 20 % of the mesh's height run into the plate, raised and tilted:
    // the plate fit and its touches are replayed too.
    let text = small_task(600, 300).to_toml_string();
    assert_eq!(text.matches("planar_height = 0.5").count(), 1, "{text}");
    let task =
        TaskSpec::from_toml_str(&text.replacen("planar_height = 0.5", "planar_height = 0.2", 1))
            .unwrap();
    let mut loc = Localizer3::new(&task, v_block(), table(), 5).unwrap();
    run_until(&mut loc, |l| !l.plate().points().is_empty());
    resume_and_compare(&mut loc, 0);
    step(&mut loc);
    resume_and_compare(&mut loc, 4);
    assert!(!loc.plate().points().is_empty());
}

#[test]
fn an_info_policy_localizer3_restores_mid_s3_and_chooses_alike() {
    // S3 choosing its probes by Eq. 1 (the task's `policy.info`): the restored one plans
    // the same probes, tip position included, to the end.
    let text = small_task(1000, 500).to_toml_string().replace(
        "[subtasks.policy]\nkind = \"features\"",
        "[subtasks.policy]\nkind = \"features\"\ninfo = { hypotheses = 64 }",
    );
    let task = TaskSpec::from_toml_str(&text).unwrap();
    let ddafs_core::task::PolicySpec::Features { info, .. } = &task.subtasks.last().unwrap().policy
    else {
        panic!("S3 has the features policy");
    };
    assert_eq!(info.unwrap().hypotheses, 64, "{text}");
    let mut loc = Localizer3::new(&task, v_block(), table(), 5).unwrap();
    run_until(&mut loc, |l| l.particles3().is_some());
    step(&mut loc);
    step(&mut loc);
    let choice = loc.s3_choice(None).expect("the info policy chooses");
    assert_eq!(loc.s3_choice(None), Some(choice.clone()));
    let mut restored = resume_and_compare(&mut loc, 200);
    assert!(loc.is_done() && restored.is_done());
    assert!(restored.next_action().is_none());
}

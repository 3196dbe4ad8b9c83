//! Localizer checkpoints: a Localizer restored from its checkpoint, taken after S1 and after
//! two S2 sweeps, goes on exactly as the original; wrong versions, truncated and corrupt
//! bytes are refused with typed errors, and nothing panics.

use ddafs_core::checkpoint::{checksum, FORMAT_VERSION, HEADER_LEN};
use ddafs_core::{Bounds, ConvexPolygon, DdafsError, Localizer, Pose2, SubtaskState, TaskSpec};
use ddafs_sim::{IdealSensor, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn setup() -> (TaskSpec, ConvexPolygon, Bounds, World) {
    let task = TaskSpec::paper_rectangle(1500, false).unwrap();
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    let pose = Pose2::new(0.62, 0.41, 0.7).unwrap();
    let world = World::new(table, shape.clone(), pose).unwrap();
    (task, shape, table, world)
}

fn sensor() -> IdealSensor {
    IdealSensor {
        sigma_p: 0.005,
        sigma_n: 6f64.to_radians(),
        stop: ddafs_sim::StopError::default(),
    }
}

/// One step: plan, execute, observe. False once the task has ended.
fn step(loc: &mut Localizer, world: &World, rng: &mut ChaCha8Rng) -> bool {
    let Some(a) = loc.next_action() else {
        return false;
    };
    let obs = sensor().execute(world, &a.sweep, rng).unwrap();
    loc.observe(&obs).unwrap();
    true
}

fn same_state(a: &mut Localizer, b: &mut Localizer) {
    let (ea, eb) = (a.estimate(), b.estimate());
    assert_eq!(ea.x.to_bits(), eb.x.to_bits());
    assert_eq!(ea.y.to_bits(), eb.y.to_bits());
    assert_eq!(ea.yaw.map(f64::to_bits), eb.yaw.map(f64::to_bits));
    assert_eq!(ea.covariance, eb.covariance);
    assert_eq!(a.subtask(), b.subtask());
    assert_eq!(a.events(), b.events());
    assert_eq!(a.next_action(), b.next_action());
}

/// Resumes `original` from its checkpoint and checks both go on identically to the end.
fn resume_and_compare(original: &mut Localizer, world: &World, rng: &ChaCha8Rng) {
    let bytes = original.checkpoint().unwrap();
    let mut restored = Localizer::restore(&bytes).unwrap();
    same_state(original, &mut restored);
    assert_eq!(restored.checkpoint().unwrap(), bytes);
    let (mut ra, mut rb) = (rng.clone(), rng.clone());
    for _ in 0..40 {
        let (a, b) = (
            step(original, world, &mut ra),
            step(&mut restored, world, &mut rb),
        );
        assert_eq!(a, b);
        same_state(original, &mut restored);
        if !a {
            break;
        }
    }
    assert_eq!(original.finish_reason(), restored.finish_reason());
}

#[test]
fn restored_after_s1_and_after_two_s2_sweeps_goes_on_identically() {
    let (task, shape, table, world) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut loc = Localizer::new(&task, &shape, table, 11).unwrap();
    // A checkpoint of a fresh Localizer.
    let mut fresh = Localizer::restore(&loc.checkpoint().unwrap()).unwrap();
    same_state(&mut loc, &mut fresh);
    // S1 until the hand-off.
    while loc.subtask() == (SubtaskState::Running { index: 0 }) {
        assert!(step(&mut loc, &world, &mut rng));
    }
    assert_eq!(loc.subtask(), SubtaskState::Running { index: 1 });
    let mut after_s1 = Localizer::restore(&loc.checkpoint().unwrap()).unwrap();
    same_state(&mut loc, &mut after_s1);
    // Two S2 sweeps, then a checkpoint with a sweep pending.
    let mut later = Localizer::new(&task, &shape, table, 11).unwrap();
    let mut rng2 = ChaCha8Rng::seed_from_u64(3);
    while later.subtask() == (SubtaskState::Running { index: 0 }) {
        step(&mut later, &world, &mut rng2);
    }
    let before = later.total_sweeps();
    step(&mut later, &world, &mut rng2);
    step(&mut later, &world, &mut rng2);
    assert_eq!(later.total_sweeps(), before + 2);
    assert!(later.particles().is_some());
    later.next_action();
    assert!(later.pending().is_some());
    resume_and_compare(&mut later, &world, &rng2);
    resume_and_compare(&mut loc, &world, &rng);
}

#[test]
fn wrong_version_truncated_and_corrupt_checkpoints_are_refused() {
    let (task, shape, table, world) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut loc = Localizer::new(&task, &shape, table, 2).unwrap();
    for _ in 0..6 {
        step(&mut loc, &world, &mut rng);
    }
    let bytes = loc.checkpoint().unwrap();

    let mut other = bytes.clone();
    other[8..10].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    match Localizer::restore(&other) {
        Err(DdafsError::CheckpointVersion {
            found, supported, ..
        }) => {
            assert_eq!(found, FORMAT_VERSION + 1);
            assert_eq!(supported, FORMAT_VERSION);
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("restored a checkpoint of another version"),
    }

    for n in (0..bytes.len()).step_by(7) {
        let e = Localizer::restore(&bytes[..n]).err().expect("truncated");
        assert!(matches!(e, DdafsError::CorruptCheckpoint { .. }), "{e}");
    }
    let e = Localizer::restore(&bytes[..bytes.len() - 1]).err().unwrap();
    assert!(e.to_string().contains("truncated"), "{e}");

    // Every single-bit flip in the payload fails the checksum.
    for i in (HEADER_LEN..bytes.len() - 8).step_by(5) {
        let mut b = bytes.clone();
        b[i] ^= 1 << (i % 8);
        let e = Localizer::restore(&b).err().expect("corrupt");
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
    for i in (HEADER_LEN..bytes.len() - 8).step_by(3) {
        let mut b = bytes.clone();
        b[i] = b[i].wrapping_add(1 + (i % 200) as u8);
        if Localizer::restore(&reseal(b)).is_err() {
            refused += 1;
        }
    }
    assert!(refused > 0);

    // An observation changed so that it still decodes: the replay's fingerprint differs.
    let e = Localizer::restore(b"DDAFS-CK").err().unwrap();
    assert!(e.to_string().contains("truncated"), "{e}");
    let e = Localizer::restore(&loc_grid_bytes()).err().unwrap();
    assert!(e.to_string().contains("not a Localizer checkpoint"), "{e}");
}

fn loc_grid_bytes() -> Vec<u8> {
    let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
    ddafs_core::GridBelief::new(table, 0.1, &shape, 0.0125)
        .unwrap()
        .to_bytes()
        .unwrap()
}

#[test]
fn a_checkpoint_that_replays_differently_is_refused() {
    use ciborium::value::Value;
    let (task, shape, table, world) = setup();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut loc = Localizer::new(&task, &shape, table, 4).unwrap();
    while loc.particles().is_none() {
        step(&mut loc, &world, &mut rng);
    }
    step(&mut loc, &world, &mut rng);
    let bytes = loc.checkpoint().unwrap();
    let info = Localizer::inspect_checkpoint(&bytes).unwrap();
    assert_eq!(info.seed, 4);
    assert_eq!(info.observations, loc.total_sweeps());
    assert_eq!(info.spec, task);
    // The same journal under another seed: S2's particles differ, so the replay does not
    // reach the recorded state.
    let n = bytes.len() - 8;
    let mut v: Value = ciborium::de::from_reader(&bytes[HEADER_LEN..n]).unwrap();
    let Value::Map(fields) = &mut v else {
        panic!("payload is not a map")
    };
    for (k, val) in fields.iter_mut() {
        if k.as_text() == Some("seed") {
            *val = Value::Integer(5.into());
        }
    }
    let mut payload = Vec::new();
    ciborium::ser::into_writer(&v, &mut payload).unwrap();
    let b =
        ddafs_core::checkpoint::seal(ddafs_core::checkpoint::Kind::Localizer, &payload).unwrap();
    let e = Localizer::restore(&b).err().expect("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("replays to another state") || msg.contains("refused on replay"),
        "{msg}"
    );
}

#[test]
fn a_checkpoint_taken_while_a_contact_is_held_for_confirmation_resumes_identically() {
    // The arm's task re-probes: S1's hand-off contact is held for a confirmation sweep.
    let (_, shape, table, world) = setup();
    let task = TaskSpec::arm_rectangle(1000, false).unwrap();
    assert!(task.reprobe.enabled());
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut loc = Localizer::new(&task, &shape, table, 3).unwrap();
    let mut held = false;
    for _ in 0..200 {
        if loc.confirming() {
            held = true;
            break;
        }
        assert!(step(&mut loc, &world, &mut rng));
    }
    assert!(held, "no contact was held for confirmation");
    let mut restored = Localizer::restore(&loc.checkpoint().unwrap()).unwrap();
    assert!(restored.confirming());
    same_state(&mut loc, &mut restored);
    resume_and_compare(&mut loc, &world, &rng);
}

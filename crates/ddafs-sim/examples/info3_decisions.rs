//! What S3's information-driven policy loses by estimating the gain from a sub-sample of
//! the particles: over the `plate-6dof-info` episodes of the `plate-6dof` campaign's poses,
//! at every S3 decision, the choice from 64, 256 (the task's) and 1024 particles against
//! the choice from all of them, and the gain (under all particles) the sub-sample's choice
//! gives up.
//!
//! `cargo run --release -p ddafs-sim --example info3_decisions -- [EPISODES] [SEED]`

use std::sync::Arc;

use ddafs_core::geometry::pose3::Pose3;
use ddafs_core::{Bounds, Localizer3, TaskSpec};
use ddafs_sim::episode3::{plate_part, random_pose3, PLATE_TABLE};
use ddafs_sim::{IdealSensor3, StopError, World3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() {
    let mut args = std::env::args().skip(1);
    let episodes: usize = args.next().map_or(20, |a| a.parse().expect("EPISODES"));
    let seed: u64 = args.next().map_or(1, |a| a.parse().expect("SEED"));
    let task = TaskSpec::builtin("plate-6dof-info").expect("built-in");
    let mesh = Arc::new(plate_part().expect("the V-block"));
    let t = PLATE_TABLE;
    let table = Bounds::new(t[0], t[1], t[2], t[3]).expect("table");
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6D0F_6D0F);
    let poses: Vec<Pose3> = (0..episodes)
        .map(|_| random_pose3(&mesh, &table, &mut rng))
        .collect();
    let counts = [64usize, 256, 1024];
    let mut same = [0usize; 3];
    let mut lost = [0.0f64; 3];
    let mut decisions = 0usize;
    let mut best_gain = 0.0;
    for (i, truth) in poses.iter().enumerate() {
        let ep_seed = seed.wrapping_add(i as u64);
        let world = World3::new(table, mesh.clone(), *truth).expect("world");
        let sensor = IdealSensor3 {
            sigma_p: 0.005,
            sigma_n: 6f64.to_radians(),
            stop: StopError::default(),
        };
        let mut srng = ChaCha8Rng::seed_from_u64(ep_seed ^ 0x05EE_D0F5_E450_u64);
        let mut loc = Localizer3::new(&task, mesh.clone(), table, ep_seed).expect("localizer");
        while let Some(a) = loc.next_action() {
            if let Some(full) = loc.s3_choice(Some(usize::MAX)) {
                decisions += 1;
                best_gain += full.terms.information;
                for (k, &m) in counts.iter().enumerate() {
                    let c = loc.s3_choice(Some(m)).expect("a choice");
                    if c.index == full.index {
                        same[k] += 1;
                    }
                    // The gain of the sub-sample's choice, under all particles.
                    let g = full
                        .scored
                        .iter()
                        .find(|(j, _)| *j == c.index)
                        .map_or(0.0, |(_, t)| t.information);
                    lost[k] += full.terms.information - g;
                }
            }
            let obs = sensor.execute(&world, &a.sweep, &mut srng).expect("sensor");
            if loc.observe(&obs).is_err() {
                break;
            }
        }
    }
    println!("{episodes} episodes (seed {seed}), {decisions} S3 decisions, mean best gain {:.3} nats (all particles)", best_gain / decisions.max(1) as f64);
    println!("| particles | same choice as all | gain given up, mean (nats) |");
    println!("|---|---|---|");
    for (k, m) in counts.iter().enumerate() {
        println!(
            "| {m} | {:.1}% | {:.4} |",
            100.0 * same[k] as f64 / decisions.max(1) as f64,
            lost[k] / decisions.max(1) as f64
        );
    }
}

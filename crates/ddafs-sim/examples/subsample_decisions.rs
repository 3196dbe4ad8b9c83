//! How often the information-driven policy's choice changes when the gain is estimated
//! from a sub-sample of the particles (`max_hypotheses`) instead of all of them.
//!
//! Runs `paper-fig8` scenes (random poses, 16 000 particles, the info policy) and, at every
//! S2 decision, chooses with all particles and with sub-samples of 500, 1000, 2000 and 4000.
//!
//! ```text
//! cargo run --release -p ddafs-sim --example subsample_decisions [EPISODES]
//! ```

use ddafs_core::planning::GainConfig;
use ddafs_core::task::PolicySpec;
use ddafs_core::{Localizer, Pose2, TaskSpec};
use ddafs_sim::{IdealRobot, IdealSensor, Robot, Scenario, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    let episodes: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut task = TaskSpec::paper_rectangle(16_000, false).expect("built-in task");
    task.set_policy("info").expect("info policy");
    let PolicySpec::Info(spec) = task.subtasks[1].policy.clone() else {
        unreachable!()
    };
    let sizes = [500usize, 1000, 2000, 4000];
    let mut same = [0usize; 4];
    let mut decisions = 0usize;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for e in 0..episodes {
        let truth = Pose2::new(
            rng.random_range(0.2..0.8),
            rng.random_range(0.2..0.8),
            rng.random_range(0.0..std::f64::consts::PI),
        )
        .expect("finite pose");
        let sc = Scenario::paper(1.0, truth).expect("on the table");
        let world = World::new(sc.table, sc.shape.clone(), sc.pose).expect("world");
        let mut robot = IdealRobot::new(
            world,
            IdealSensor {
                sigma_p: sc.sigma_p,
                sigma_n: sc.sigma_n,
                stop: ddafs_sim::StopError::default(),
            },
            ChaCha8Rng::seed_from_u64(e as u64),
        );
        let mut loc = Localizer::new(&task, &sc.shape, sc.table, e as u64).expect("localizer");
        let mut tip = None;
        while let Some(a) = loc.next_action() {
            if let Some(b) = loc.particles() {
                let full = spec.build(&sc.shape, task.sigma_p).expect("policy");
                let pick = full
                    .choose(b, Some(&sc.table), tip)
                    .expect("choice")
                    .candidate;
                decisions += 1;
                for (k, &m) in sizes.iter().enumerate() {
                    let mut p = full.clone();
                    p.gain = GainConfig {
                        max_hypotheses: Some(m),
                        ..p.gain
                    };
                    let c = p.choose(b, Some(&sc.table), tip).expect("choice").candidate;
                    same[k] += usize::from(c == pick);
                }
            }
            let obs = robot.execute(&a).expect("sweep");
            tip = Some(obs.travelled.end());
            if loc.observe(&obs).is_err() {
                break;
            }
        }
    }
    println!("{decisions} S2 decisions over {episodes} episodes (16 000 particles)");
    for (k, &m) in sizes.iter().enumerate() {
        println!(
            "  sub-sample {m:>5}: same choice as all particles in {:.1}% ({} of {decisions})",
            100.0 * same[k] as f64 / decisions.max(1) as f64,
            same[k]
        );
    }
}

//! The arm's 3-D contact estimates against the truth, per stage, over the `plate-6dof`
//! campaign's poses: each contact's distance from the scene's surface (the mesh or the
//! plate, in the true pose), the angle between its normal and the true one at the stop
//! (`ArmRobot::last_true_contact`), and the point's distance from the true witness.
//!
//! `cargo run --release -p ddafs-sim --example arm3_contacts -- EPISODES [KEY=VALUE ...]`
//! with arm settings as `--arm` takes them, e.g. `friction_cone=0` or `friction_bound=0.2`.

use std::sync::Arc;

use ddafs_core::geometry::pose3::{Point3, Pose3};
use ddafs_core::{Bounds, Localizer3, TaskSpec};
use ddafs_sim::episode3::{plate_part, random_pose3, PLATE_TABLE};
use ddafs_sim::{ArmConfig, ArmRobot, World3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let episodes: usize = args.next().map_or(10, |a| a.parse().expect("EPISODES"));
    let settings: Vec<String> = args.collect();
    let mut cfg = ArmConfig {
        record_wrenches: false,
        ..ArmConfig::default()
    };
    cfg.apply(&settings).expect("arm settings");
    let task = TaskSpec::builtin("plate-6dof").expect("built-in");
    let mesh = Arc::new(plate_part().expect("the V-block"));
    let t = PLATE_TABLE;
    let table = Bounds::new(t[0], t[1], t[2], t[3]).expect("table");
    let mut rng = ChaCha8Rng::seed_from_u64(1 ^ 0x6D0F_6D0F);
    let poses: Vec<Pose3> = (0..episodes)
        .map(|_| random_pose3(&mesh, &table, &mut rng))
        .collect();
    // Per stage: (distance from the surface, normal error in degrees, point to witness).
    let mut stats: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); task.subtasks.len()];
    let mut missing = vec![0usize; task.subtasks.len()];
    for (i, truth) in poses.iter().enumerate() {
        let seed = 1 + i as u64;
        let world = World3::new(table, mesh.clone(), *truth).expect("world");
        let arm_rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA53D_A53D_0006_u64);
        let mut arm = ArmRobot::spatial(&world, task.tip_radius, cfg, arm_rng).expect("arm");
        let mut loc = Localizer3::new(&task, mesh.clone(), table, seed).expect("localizer");
        let iso = truth.to_isometry();
        let origin = Point3::from(iso.translation.vector);
        while let Some(a) = loc.next_action() {
            let stage = loc.subtask_index();
            let obs = arm.execute3(&a).expect("arm");
            if let (Some(c), Some((witness, n))) = (obs.contact, arm.last_true_contact()) {
                let p = c.point();
                let d_mesh = mesh.signed_distance(&iso.inverse_transform_point(&p));
                let d_plate = (p - origin).dot(&world.plate_normal());
                let d = if d_mesh.abs() < d_plate.abs() {
                    d_mesh
                } else {
                    d_plate
                };
                match c.normal() {
                    Some(m) => stats[stage].push((
                        d,
                        m.dot(&n).clamp(-1.0, 1.0).acos().to_degrees(),
                        (p - witness).norm(),
                    )),
                    None => missing[stage] += 1,
                }
            }
            if loc.observe(&obs).is_err() {
                break;
            }
        }
    }
    println!("{episodes} episodes of plate-6dof with the arm {settings:?}");
    println!("| stage | contacts | off the surface, mean ± sd (mm) | normal error median / p90 (°) | point to witness, median (mm) | without a normal |");
    println!("|---|---|---|---|---|---|");
    for (k, s) in stats.iter().enumerate() {
        let m = s.len().max(1) as f64;
        let mean = s.iter().map(|x| x.0).sum::<f64>() / m;
        let sd = (s.iter().map(|x| (x.0 - mean).powi(2)).sum::<f64>() / m).sqrt();
        let mut ang: Vec<f64> = s.iter().map(|x| x.1).collect();
        ang.sort_by(f64::total_cmp);
        let p90 = ang.get(ang.len() * 9 / 10).copied().unwrap_or(f64::NAN);
        let mut w: Vec<f64> = s.iter().map(|x| x.2).collect();
        println!(
            "| {} | {} | {:.2} ± {:.2} | {:.1} / {:.1} | {:.2} | {} |",
            task.subtasks[k].name,
            s.len(),
            mean * 1e3,
            sd * 1e3,
            median(&mut ang.clone()),
            p90,
            median(&mut w) * 1e3,
            missing[k]
        );
    }
}

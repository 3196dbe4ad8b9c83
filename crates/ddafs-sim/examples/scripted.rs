//! The main job for now: S1 then S2 on a scripted sequence of sweeps, with the ideal sensor.
//!
//! S1 sweeps a boustrophedon raster over a 1 m table (columns stepped by the grid spacing,
//! just under the object's short side) until the first contact. S2 then draws 16 000
//! particles from the grid posterior and approaches the four faces of its current estimate,
//! each along its inward normal from a 10 cm standoff, resampling when the effective sample
//! size falls below half. It prints the estimate against the truth and asserts that the
//! error is within the paper's 5 mm and 5°.
//!
//! Run: `cargo run --release -p ddafs-sim --example scripted [-- x y yaw_deg seed]`

use ddafs_core::math::wrap_to_period;
use ddafs_core::prelude::*;
use ddafs_sim::{IdealSensor, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn main() -> Result<()> {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let truth = Pose2::new(
        *args.first().unwrap_or(&0.62),
        *args.get(1).unwrap_or(&0.41),
        args.get(2).unwrap_or(&40.0).to_radians(),
    )?;
    let seed = *args.get(3).unwrap_or(&1.0) as u64;
    let r = 0.0125;
    let shape = ConvexPolygon::rectangle(0.25, 0.15)?;
    let table = Bounds::new(0.0, 0.0, 1.0, 1.0)?;
    let world = World::new(table, shape.clone(), truth)?;
    let sensor = IdealSensor {
        sigma_p: 0.005,
        sigma_n: 6f64.to_radians(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);

    // S1: grid over the table, raster until the first contact.
    let spacing = 0.99 * shape.short_side();
    let mut grid = GridBelief::new(table, spacing, &shape, r)?;
    let (dx, _) = grid.cell_size();
    let mut waypoints = Vec::new();
    let mut k = 0;
    loop {
        let x = table.x_min() + (k as f64 + 0.5) * dx;
        if x > table.x_max() {
            break;
        }
        let (y0, y1) = if k % 2 == 0 { (0.0, 1.0) } else { (1.0, 0.0) };
        waypoints.push(Point2::new(x, y0));
        waypoints.push(Point2::new(x, y1));
        k += 1;
    }
    let mut first_contact = None;
    for (i, w) in waypoints.windows(2).enumerate() {
        let planned = Sweep::new(w[0], w[1], r)?;
        let obs = sensor.execute(&world, &planned, &mut rng)?;
        grid.update(&obs.travelled, obs.contact.as_ref())?;
        let m = grid.mean();
        println!(
            "S1 sweep {i:2}: ({:.3}, {:.3}) -> ({:.3}, {:.3}) {}  grid mean ({:.3}, {:.3}) entropy {:.2}",
            w[0].x,
            w[0].y,
            obs.travelled.end().x,
            obs.travelled.end().y,
            if obs.contact.is_some() { "CONTACT" } else { "no contact" },
            m.x,
            m.y,
            grid.entropy()
        );
        if obs.contact.is_some() {
            first_contact = Some(obs);
            break;
        }
    }
    let Some(first) = first_contact else {
        println!("no contact during S1: the object is not on the table");
        return Ok(());
    };

    // S2: particles from the grid, the open-loop face sequence.
    let n = 16_000;
    let mut belief = ParticleBelief::from_grid(&grid, n, ContactModel::PAPER, &mut rng)?;
    // The first contact's point and normal are S2 evidence too (S1 only used its presence).
    if std::env::var("FIRST").is_ok() {
        belief.update(&first.travelled, first.contact.as_ref())?;
    }
    let js: f64 = std::env::var("JS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1.0);
    let cfg = ResampleConfig {
        jitter_scale: js,
        ..Default::default()
    };
    let first_on = std::env::var("FIRST").is_ok();
    if first_on {
        belief.resample_with(&cfg, &mut rng)?;
    }
    let standoff = 0.1;
    let mut contacts = 0;
    let mut history = vec![first];
    let mut attempts = 0;
    let max_contacts: usize = std::env::var("NC")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    while contacts < max_contacts && attempts < 3 * max_contacts {
        let est = belief.mean();
        let face = shape.faces()[attempts % shape.faces().len()];
        attempts += 1;
        let mid = est.transform_point(&nalgebra::center(&face.a, &face.b));
        let (s, c) = est.yaw.sin_cos();
        let normal = Vector2::new(
            c * face.normal.x - s * face.normal.y,
            s * face.normal.x + c * face.normal.y,
        );
        let start = mid + normal * (standoff + r);
        let end = mid - normal * standoff;
        let planned = Sweep::new(start, end, r)?;
        let obs = sensor.execute(&world, &planned, &mut rng)?;
        let summary = belief.update(&obs.travelled, obs.contact.as_ref())?;
        history.push(obs);
        if obs.contact.is_some() {
            contacts += 1;
        }
        let ess = belief.effective_sample_size();
        eprintln!("  ess {ess:.0}");
        if ess < 0.5 * belief.len() as f64 {
            if js >= 0.0 {
                belief.resample_with(&cfg, &mut rng)?;
            }
        }
        let m = belief.mean();
        println!(
            "S2 sweep {attempts}: face {} {}  {} particles ({} pruned)  estimate ({:.4}, {:.4}, {:.2}°)",
            (attempts - 1) % shape.faces().len(),
            if obs.contact.is_some() { "CONTACT" } else { "no contact" },
            summary.remaining,
            summary.pruned,
            m.x,
            m.y,
            m.yaw.to_degrees()
        );
    }
    let est = belief.mean();
    {
        let mut two = ParticleBelief::new(
            &shape,
            &[truth, est, belief.map_estimate()],
            r,
            None,
            ContactModel::PAPER,
        )?;
        for o in &history {
            let _ = two.update(&o.travelled, o.contact.as_ref());
        }
        eprintln!(
            "replay log w truth/mean/map: {:?} n={}",
            two.log_weights(),
            two.len()
        );
    }
    let e_t = (est.x - truth.x).hypot(est.y - truth.y);
    let e_yaw = wrap_to_period(est.yaw - truth.yaw, shape.yaw_period()).abs();
    println!(
        "truth    ({:.4}, {:.4}, {:.2}°)\nestimate ({:.4}, {:.4}, {:.2}°)\nerror    {:.2} mm, {:.2}°",
        truth.x,
        truth.y,
        truth.yaw.to_degrees(),
        est.x,
        est.y,
        est.yaw.to_degrees(),
        e_t * 1e3,
        e_yaw.to_degrees()
    );
    assert!(
        e_t <= 0.005 && e_yaw <= 5f64.to_radians(),
        "localisation failed"
    );
    Ok(())
}

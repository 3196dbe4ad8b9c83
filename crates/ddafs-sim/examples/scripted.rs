//! The main job for now: S1 then S2 on a scripted sequence of sweeps, with the ideal sensor.
//!
//! S1 sweeps a boustrophedon raster over a 1 m table (columns stepped by the grid spacing,
//! just under the object's short side) until the first contact. S2 then draws 16 000
//! particles where that contact says the object is (set `DDAFS_PAPER_HANDOFF=1` for the
//! paper's draw from the grid with uniform yaw), and approaches the four faces of its current
//! estimate, each along its inward normal from a 10 cm standoff, with resample-move steps
//! when the effective sample size falls below half. It prints the estimate against the
//! truth; on its default scene it asserts that the error is within the paper's 5 mm and 5°.
//! With σ_P = 5 mm and four S2 contacts, that holds for about half of arbitrary scenes: the
//! exact posterior itself is often more than 5 mm off (see the README).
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
    let mut s1_sweeps = Vec::new();
    for (i, w) in waypoints.windows(2).enumerate() {
        let planned = Sweep::new(w[0], w[1], r)?;
        let obs = sensor.execute(&world, &planned, &mut rng)?;
        grid.update(&obs.travelled, obs.contact.as_ref())?;
        s1_sweeps.push(obs.travelled);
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

    // S2: particles from the grid, then the open-loop face sequence.
    let n = 16_000;
    let first_contact = first.contact.expect("S1 ended in a contact");
    let mut belief = if std::env::var_os("DDAFS_PAPER_HANDOFF").is_some() {
        // The paper's hand-off (V-D.1): the grid posterior with uniform yaw, then the contact.
        let mut b = ParticleBelief::from_grid(&grid, n, ContactModel::PAPER, &mut rng)?;
        b.update(&first.travelled, Some(&first_contact))?;
        b
    } else {
        // ddafs: sample where the first contact says the object is, then the sweep's
        // no-contact part.
        let mut b = ParticleBelief::from_grid_and_contact(
            &grid,
            &first_contact,
            n,
            ContactModel::PAPER,
            &mut rng,
        )?;
        b.update(&first.travelled, None)?;
        b
    };
    // S1's earlier sweeps are evidence the particles already reflect (through the grid);
    // recorded, they keep resample-move steps out of the swept regions.
    for sw in &s1_sweeps[..s1_sweeps.len() - 1] {
        belief.add_evidence(sw, None)?;
    }
    let regularised = ResampleConfig {
        particles: Some(n),
        move_steps: 5,
        max_std_noise_scale: Some(1.0),
        ..ResampleConfig::default()
    };
    belief.resample_with(&regularised, &mut rng)?;
    // Each approach starts 10 cm outside a face of the current estimate and runs along the
    // face's inward normal to the far side of the estimated object, so that it still finds
    // the object when the estimate is rotated or shifted.
    let standoff = 0.1;
    let depth = 2.0 * shape.bounding_radius();
    let mut contacts = 0;
    let mut sweeps = 0;
    while contacts < 4 && sweeps < 8 {
        let est = belief.mean();
        let k = sweeps % shape.faces().len();
        let face = shape.faces()[k];
        sweeps += 1;
        let mid = est.transform_point(&nalgebra::center(&face.a, &face.b));
        let (s, c) = est.yaw.sin_cos();
        let normal = Vector2::new(
            c * face.normal.x - s * face.normal.y,
            s * face.normal.x + c * face.normal.y,
        );
        // A start inside the object (the estimate is still off) blocks the tip: back off.
        let mut back = standoff + r;
        let obs = loop {
            let planned = Sweep::new(mid + normal * back, mid - normal * depth, r)?;
            let obs = sensor.execute(&world, &planned, &mut rng)?;
            if !obs.blocked || back > 1.0 {
                break obs;
            }
            back *= 2.0;
        };
        if obs.blocked {
            continue;
        }
        let summary = belief.update(&obs.travelled, obs.contact.as_ref())?;
        if obs.contact.is_some() {
            contacts += 1;
        }
        if belief.effective_sample_size() < 0.5 * n as f64 {
            belief.resample_with(&regularised, &mut rng)?;
        }
        let m = belief.mean();
        println!(
            "S2 sweep {sweeps}: face {k} {:10}  {} particles ({} pruned)  estimate ({:.4}, {:.4}, {:.2}°)",
            if obs.contact.is_some() { "CONTACT" } else { "no contact" },
            summary.remaining,
            summary.pruned,
            m.x,
            m.y,
            m.yaw.to_degrees()
        );
    }
    let est = belief.mean();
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
    let success = e_t <= 0.005 && e_yaw <= 5f64.to_radians();
    println!(
        "{}",
        if success {
            "SUCCESS (5 mm, 5°)"
        } else {
            "FAILURE (5 mm, 5°)"
        }
    );
    if args.is_empty() {
        assert!(
            success,
            "the default scene must localise within 5 mm and 5°"
        );
    }
    Ok(())
}

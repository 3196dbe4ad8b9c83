//! What the 6-DOF integration tests share: the plate task with fewer particles, the
//! V-block, the robot table, and an exact sensor written here (a sphere cast against the
//! mesh and a closed-form cast against the plate), independent of the models under test.

use std::sync::Arc;

use ddafs_core::geometry::pose3::Isometry3;
use ddafs_core::geometry::{Mesh, Point3, Sweep3, Vector3};
use ddafs_core::models::Contact3;
use ddafs_core::task::{Observation3, PLATE_6DOF_TOML};
use ddafs_core::{Bounds, Point2, TaskSpec};

/// The plate task's text with fewer particles (S2 `s2`, S3 `s3`), for the dev profile.
pub fn small_task_text(s2: usize, s3: usize) -> String {
    let t = PLATE_6DOF_TOML.replacen("count = 16000,", &format!("count = {s2},"), 1);
    let t = t.replacen(
        "count = 4000, no_contact_scale",
        &format!("count = {s3}, no_contact_scale"),
        1,
    );
    assert_ne!(t, PLATE_6DOF_TOML);
    t
}

/// The plate task with fewer particles (S2 `s2`, S3 `s3`).
pub fn small_task(s2: usize, s3: usize) -> TaskSpec {
    TaskSpec::from_toml_str(&small_task_text(s2, s3)).unwrap()
}

/// The off-centre V-block of the `plate-6dof` campaign.
pub fn v_block() -> Arc<Mesh> {
    Arc::new(Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap())
}

/// The robot table, 0.5 × 0.8 m.
pub fn table() -> Bounds {
    Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap()
}

/// The exact sensor: the tip's sphere cast along `planned` against the mesh at `iso`
/// (`Sweep3::cast`) and against the plate (the object frame's z = 0 plane, over the
/// table), whichever it touches first; the true contact point and normal.
pub fn sense(mesh: &Mesh, iso: &Isometry3, table: &Bounds, planned: &Sweep3) -> Observation3 {
    let r = planned.radius();
    let (s, dir, len) = (planned.start(), planned.direction(), planned.length());
    let mut best = planned
        .cast(mesh, iso)
        .map(|h| (h.travel, h.point, h.normal));
    let n = iso * Vector3::z();
    let z0 = (s - Point3::from(iso.translation.vector)).dot(&n);
    let dz = dir.dot(&n);
    let t = if z0 <= r {
        Some(0.0)
    } else if dz < 0.0 {
        Some((z0 - r) / -dz)
    } else {
        None
    };
    if let Some(t) = t.filter(|t| *t <= len) {
        let point = s + dir * t - n * r;
        if table.contains(&Point2::new(point.x, point.y)) && best.is_none_or(|b| t < b.0) {
            best = Some((t, point, n));
        }
    }
    match best {
        None => Observation3::free(*planned),
        Some((t, _, _)) if t <= 0.0 => Observation3 {
            travelled: *planned,
            contact: None,
            blocked: true,
        },
        Some((t, point, normal)) => Observation3 {
            travelled: planned.truncated(t),
            contact: Some(Contact3::new(point, Some(normal)).unwrap()),
            blocked: false,
        },
    }
}

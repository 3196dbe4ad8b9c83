//! Caps on the sizes that drive allocation, so that a hostile task file or argument cannot
//! make ddafs allocate gigabytes (issue 10, "Inputs nobody should trust").
//!
//! A value above a cap is refused with [`DdafsError::LimitExceeded`], which names the field,
//! the value and the limit. The caps are far above anything the paper's tasks use (a few
//! hundred grid nodes, 2000 to 16000 particles, a dozen sweeps).

use crate::error::{DdafsError, Result};

/// Most particles a task's particle subtask may ask for (about 0.5 GB of particles and
/// their history).
pub const MAX_PARTICLES: usize = 10_000_000;

/// Most nodes of S1's grid: `ceil(width / spacing) × ceil(height / spacing)` over the
/// search region (two `f64` per node: 256 MiB at the cap).
pub const MAX_GRID_NODES: usize = 1 << 24;

/// Most columns of S1's raster: `ceil(width / pitch)` over the search region.
pub const MAX_RASTER_COLUMNS: usize = 1 << 20;

/// Most aim offsets (`offsets`) or approach angles (`angles_deg`) of an info policy.
pub const MAX_CANDIDATE_OFFSETS: usize = 256;

/// Most sweeps a stop rule may allow (`stop.max_sweeps`, `stop.max_contacts`,
/// `stop.min_contacts`).
pub const MAX_SWEEPS: usize = 1_000_000;

/// Most Metropolis–Hastings moves after a resampling (`resampling.move_steps`): each move
/// re-weighs every particle against the whole history.
pub const MAX_MOVE_STEPS: usize = 10_000;

/// Most stages of an annealed 6-DOF update (`resampling.anneal.max_stages`): each stage
/// past the last resamples and moves every particle against the whole history.
pub const MAX_ANNEAL_STAGES: usize = 64;

/// Most modes an info policy aims candidates at (`policy.modes`).
pub const MAX_MODES: usize = 1024;

/// Most triangles of a [`Mesh`](crate::geometry::Mesh) (and most vertices): about 100 MB
/// of vertices, indices, BVH and adjacency at the cap.
pub const MAX_MESH_TRIANGLES: usize = 1 << 20;

/// `Ok` if `value <= max`, else [`DdafsError::LimitExceeded`] naming `name` and `limit`.
pub fn check_limit(name: &str, value: f64, limit: &'static str, max: usize) -> Result<()> {
    // NaN (a length ratio of 0/0) is refused too.
    if value <= max as f64 {
        Ok(())
    } else {
        Err(DdafsError::LimitExceeded {
            name: name.to_string(),
            value,
            limit,
            max,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limit_errors_name_field_value_and_limit() {
        assert!(check_limit("count", 10.0, "MAX_PARTICLES", MAX_PARTICLES).is_ok());
        let e = check_limit("count", 4e9, "MAX_PARTICLES", MAX_PARTICLES).unwrap_err();
        assert_eq!(
            e.to_string(),
            "count = 4000000000 exceeds the limit MAX_PARTICLES = 10000000"
        );
        assert!(check_limit("nodes", f64::NAN, "MAX_GRID_NODES", MAX_GRID_NODES).is_err());
        assert!(check_limit("nodes", f64::INFINITY, "MAX_GRID_NODES", MAX_GRID_NODES).is_err());
    }
}

#[cfg(test)]
mod task_tests {
    //! The caps as a hostile task file meets them: each refused with the field and the limit.

    use crate::{Bounds, ConvexPolygon, DdafsError, Localizer, TaskSpec};

    fn task_with(from: &str, to: &str) -> String {
        let t = crate::task::spec::PAPER_RECTANGLE_TOML;
        assert!(t.contains(from), "{from}");
        t.replacen(from, to, 1)
    }

    fn limit_of(e: &DdafsError) -> &'static str {
        match e {
            DdafsError::LimitExceeded { limit, .. } => limit,
            other => panic!("not a limit error: {other}"),
        }
    }

    #[test]
    fn four_billion_particles_are_refused_by_name() {
        let t = task_with("count = 16000", "count = 4000000000");
        let e = TaskSpec::from_toml_str(&t).unwrap_err();
        assert_eq!(limit_of(&e), "MAX_PARTICLES");
        assert!(
            e.to_string()
                .contains("subtasks[1].estimator.count = 4000000000"),
            "{e}"
        );
    }

    #[test]
    fn a_nanometre_grid_spacing_is_refused_before_allocating() {
        // Before: 1e18 nodes were refused only above 2^32, and 2^32 nodes (64 GiB) were not.
        let t = task_with("spacing = { short_side = 0.99 }", "spacing = 1e-9");
        let spec = TaskSpec::from_toml_str(&t).unwrap();
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let e = Localizer::new(&spec, &shape, table, 1).err().unwrap();
        assert_eq!(limit_of(&e), "MAX_GRID_NODES");
        assert!(
            e.to_string().contains("subtasks[0].estimator.spacing"),
            "{e}"
        );
        // Just above the cap: 4097 × 4097 nodes.
        let h = 1.0 / 4096.5;
        let t = task_with("spacing = { short_side = 0.99 }", &format!("spacing = {h}"));
        let spec = TaskSpec::from_toml_str(&t).unwrap();
        let e = Localizer::new(&spec, &shape, table, 1).err().unwrap();
        assert_eq!(limit_of(&e), "MAX_GRID_NODES");
        // The grid itself refuses it too.
        let e = crate::GridBelief::new(table, 1e-9, &shape, 0.0125).unwrap_err();
        assert_eq!(limit_of(&e), "MAX_GRID_NODES");
    }

    #[test]
    fn a_tiny_raster_pitch_is_refused_before_allocating() {
        // Before: 1e-300 gave usize::MAX columns and a capacity-overflow panic.
        let t = task_with(
            "policy = { kind = \"raster\" }",
            "policy = { kind = \"raster\", pitch = 1e-300 }",
        );
        let spec = TaskSpec::from_toml_str(&t).unwrap();
        let shape = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        let table = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let e = Localizer::new(&spec, &shape, table, 1).err().unwrap();
        assert_eq!(limit_of(&e), "MAX_RASTER_COLUMNS");
        assert!(e.to_string().contains("subtasks[0].policy.pitch"), "{e}");
        let e = crate::planning::raster::RasterPolicy::new(table, 1e-300).unwrap_err();
        assert_eq!(limit_of(&e), "MAX_RASTER_COLUMNS");
    }

    #[test]
    fn candidate_lists_modes_moves_and_sweep_budgets_are_capped() {
        let info = crate::task::PAPER_RECTANGLE_INFO_TOML;
        let offsets = format!("offsets = [{}]", vec!["0.0"; 300].join(", "));
        for (from, to, limit, field) in [
            (
                "offsets = [-0.3, 0.0, 0.3]",
                offsets.as_str(),
                "MAX_CANDIDATE_OFFSETS",
                "policy.offsets",
            ),
            ("modes = 3", "modes = 100000", "MAX_MODES", "policy.modes"),
            (
                "move_steps = 5",
                "move_steps = 1000000000",
                "MAX_MOVE_STEPS",
                "resampling.move_steps",
            ),
            (
                "max_sweeps = 12",
                "max_sweeps = 18446744073709551615",
                "MAX_SWEEPS",
                "stop.max_sweeps",
            ),
            (
                "min_contacts = 3",
                "min_contacts = 9000000000",
                "MAX_SWEEPS",
                "stop.min_contacts",
            ),
        ] {
            assert!(info.contains(from), "{from}");
            let e = TaskSpec::from_toml_str(&info.replacen(from, to, 1)).unwrap_err();
            assert_eq!(limit_of(&e), limit, "{e}");
            assert!(e.to_string().contains(field), "{e}");
        }
        // At the caps, accepted.
        let at = format!("offsets = [{}]", vec!["0.0"; 256].join(", "));
        assert!(
            TaskSpec::from_toml_str(&info.replacen("offsets = [-0.3, 0.0, 0.3]", &at, 1)).is_ok()
        );
    }
}

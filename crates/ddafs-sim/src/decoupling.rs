//! The `decoupling` preset: the paper's central claim measured (issue 12). Decoupling the
//! DOFs (the D-DAFS chain: the table's edges and top, then S1, S2 and S3) against one
//! 6-DOF particle stage over the whole uncertainty from the first sweep, with the chain's
//! particle budget, with ten times it and with annealed updates, on the same scenes of the
//! human experiment ([`crate::human_experiment`]) and the same episode seeds for every row.
//!
//! Each row reports success at 5 mm and 5°, converged-wrong answers, sweeps, the tip's
//! path, the estimator's compute per episode and per sweep (the [`Plate6Summary`]'s
//! fields), the wall time of the row, and its peak heap: the most bytes the row held live
//! at once above what the process held when it began, counted by the `ddafs-heap` meter
//! where it is the global allocator (the `ddafs` program and the Python extension), with
//! the row's episodes running in parallel (the peak covers every episode running at once).

use serde::Serialize;

use ddafs_core::task::EstimatorSpec;
use ddafs_core::{DdafsError, Result, TaskSpec};

use crate::episode3::Plate6Summary;
use crate::human_experiment::run_human_experiment;
use crate::scenario::SensorKind;

/// The preset's name.
pub const DECOUPLING: &str = "decoupling";

/// The preset's rows: (row name, built-in task). `chain` is the D-DAFS chain of the human
/// experiment; `single-6dof` one 6-DOF particle stage with the chain's budget (16 000
/// particles, the chain's S2 count) over the whole uncertainty; `single-6dof-10x` the
/// same with 160 000; `single-6dof-annealed` the 16 000-particle stage with annealed
/// updates (`resampling.anneal`).
pub const DECOUPLING_ROWS: [(&str, &str); 4] = [
    ("chain", "human-experiment"),
    ("single-6dof", "single-6dof-human"),
    ("single-6dof-10x", "single-6dof-human-10x"),
    ("single-6dof-annealed", "single-6dof-human-annealed"),
];

/// The rows of the preset, with their tasks, in order.
pub fn decoupling_rows() -> Result<Vec<(String, TaskSpec)>> {
    DECOUPLING_ROWS
        .iter()
        .map(|(row, task)| Ok((row.to_string(), TaskSpec::builtin(task)?)))
        .collect()
}

/// One row of the decoupling table.
#[derive(Clone, Debug, Serialize)]
pub struct DecouplingRow {
    /// The row's name (`chain`, `single-6dof`, `single-6dof-10x`, `single-6dof-annealed`).
    pub row: String,
    /// Its task's name.
    pub task: String,
    /// The largest particle count of any of its subtasks (the particle budget).
    pub particles: usize,
    /// Its subtasks' names, in order.
    pub subtasks: Vec<String>,
    /// The row's wall time, seconds (the machine's, unlike every other field but the
    /// compute times).
    pub wall_s: f64,
    /// The most heap bytes the row held live at once above the process's live bytes when
    /// it began; `None` where the heap meter is not the global allocator.
    pub peak_heap_bytes: Option<usize>,
    /// The row's episodes, summarised (success, sweeps, path, compute; every record).
    pub summary: Plate6Summary,
}

/// The decoupling campaign's result.
#[derive(Clone, Debug, Serialize)]
pub struct DecouplingSummary {
    /// `"decoupling"`.
    pub preset: String,
    /// Scenes, the same for every row.
    pub episodes: usize,
    /// The base seed: scene `i` and its episode seed `seed + i` are the same in every row.
    pub seed: u64,
    /// The rows, in order.
    pub rows: Vec<DecouplingRow>,
}

/// The particle budget of `task`: its largest particle count (0 without particles).
pub fn particle_budget(task: &TaskSpec) -> usize {
    task.subtasks
        .iter()
        .filter_map(|s| match &s.estimator {
            EstimatorSpec::Particles { count, .. } => Some(*count),
            EstimatorSpec::Particles6 { count, .. } => Some(*count),
            _ => None,
        })
        .max()
        .unwrap_or(0)
}

/// Runs `rows` (name, task; each a 6-DOF task) on the same `episodes` scenes of the human
/// experiment drawn from `seed`, with `sensor` (the arm at its defaults if `None`), one
/// row after the other, each row's episodes in parallel on `threads` threads (results
/// independent of it). Errors: no row, a planar task, an invalid task or scene; nothing is
/// returned for a campaign that fails part way. No scene (`episodes` 0) is an error.
pub fn run_decoupling(
    rows: &[(String, TaskSpec)],
    sensor: Option<SensorKind>,
    episodes: usize,
    seed: u64,
    threads: Option<usize>,
    progress: &(dyn Fn() + Sync),
) -> Result<DecouplingSummary> {
    if rows.is_empty() {
        return Err(DdafsError::InvalidArgument {
            name: "rows",
            reason: "the decoupling campaign needs at least one row".into(),
        });
    }
    if episodes == 0 {
        return Err(DdafsError::InvalidArgument {
            name: "episodes",
            reason: "the decoupling campaign needs at least one scene, got 0".into(),
        });
    }
    for (name, task) in rows {
        if !task.is_spatial() {
            return Err(DdafsError::InvalidArgument {
                name: "task",
                reason: format!(
                    "row {name:?}: the decoupling campaign runs 6-DOF tasks (a mesh subtask last); {:?} is planar",
                    task.name
                ),
            });
        }
        task.validate()?;
    }
    let mut out = Vec::with_capacity(rows.len());
    for (name, task) in rows {
        let baseline = ddafs_heap::reset_peak();
        let t0 = std::time::Instant::now();
        let summary = run_human_experiment(task, sensor, episodes, seed, threads, progress)?;
        let wall_s = t0.elapsed().as_secs_f64();
        let peak_heap_bytes = ddafs_heap::peak_above(baseline);
        out.push(DecouplingRow {
            row: name.clone(),
            task: task.name.clone(),
            particles: particle_budget(task),
            subtasks: task.subtasks.iter().map(|s| s.name.clone()).collect(),
            wall_s,
            peak_heap_bytes,
            summary,
        });
    }
    Ok(DecouplingSummary {
        preset: DECOUPLING.into(),
        episodes,
        seed,
        rows: out,
    })
}

/// The decoupling table in Markdown: a row per row of the campaign.
pub fn decoupling_table(s: &DecouplingSummary) -> String {
    let mut t = String::from(
        "| row | task | particles | success (5 mm, 5°) | converged wrong | median error | sweeps | path | compute per episode | compute per sweep | peak heap | wall |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &s.rows {
        let p = &r.summary;
        let heap = match r.peak_heap_bytes {
            Some(b) => format!("{:.0} MB", b as f64 / 1e6),
            None => "not metered".into(),
        };
        t += &format!(
            "| {} | {} | {} | {}/{} | {} | {:.2} mm, {:.2}° | {:.1} | {:.2} m | {:.2} s | {:.1} ms | {} | {:.0} s |\n",
            r.row,
            r.task,
            r.particles,
            p.successes,
            p.episodes,
            p.converged_wrong,
            p.median_translation * 1e3,
            p.median_rotation.to_degrees(),
            p.mean_sweeps,
            p.mean_path_m,
            p.mean_compute_s,
            p.mean_compute_per_sweep_s * 1e3,
            heap,
            r.wall_s
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rows_are_the_chain_and_the_single_stage_at_one_and_ten_times_its_budget() {
        let rows = decoupling_rows().unwrap();
        let names: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "chain",
                "single-6dof",
                "single-6dof-10x",
                "single-6dof-annealed"
            ]
        );
        let budgets: Vec<usize> = rows.iter().map(|(_, t)| particle_budget(t)).collect();
        assert_eq!(budgets, [16_000, 16_000, 160_000, 16_000]);
        // The annealed row differs from the single stage only in its annealing.
        let mut annealed = rows[3].1.clone();
        let mut single = rows[1].1.clone();
        let mut found = 0;
        for s in &mut annealed.subtasks {
            if let EstimatorSpec::Particles6 { resampling, .. } = &mut s.estimator {
                found += usize::from(resampling.anneal.take().is_some());
            }
        }
        assert_eq!(found, 1);
        annealed.name.clear();
        single.name.clear();
        assert_eq!(annealed, single);
        // The chain decouples: the table's subtasks, then S1, S2 and S3; the single stage
        // is one particle subtask (after its raster).
        assert!(rows[0].1.table_count() >= 2, "{:?}", rows[0].1.name);
        assert_eq!(rows[1].1.table_count(), 0);
    }

    #[test]
    fn a_planar_row_or_no_row_is_refused_by_name() {
        let e = run_decoupling(&[], None, 1, 1, Some(1), &|| {}).unwrap_err();
        assert!(e.to_string().contains("at least one row"), "{e}");
        let planar = TaskSpec::builtin("paper-rectangle").unwrap();
        let e = run_decoupling(&[("flat".into(), planar)], None, 1, 1, Some(1), &|| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"flat\"") && e.contains("planar"), "{e}");
    }
}

//! Campaigns in batches: a campaign as cells of explicit episodes (pose and seed each), so
//! that any scheduler (the Python bindings' executors: in-process, `concurrent.futures`,
//! Dask, Ray) can run them in batches and get the same numbers as `ddafs campaign`.
//!
//! [`CampaignRequest::plan`] expands a preset into [`PlannedCell`]s whose episodes carry
//! the pose and seed that [`run_campaign`](crate::run_campaign) and
//! [`run_trials`](crate::trials::run_trials) give them: both depend on the base seed, the
//! cell and the episode's index only, never on which worker runs it. [`run_batch`] runs
//! any subset of them; [`summarise_cell`] turns a cell's records into the summary
//! `ddafs campaign --json` prints for it.

use ddafs_core::{Pose2, Result, TaskSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::campaign::{random_pose, summarise, Cell, CellSummary};
use crate::episode::{run_episode, EpisodeRecord};
use crate::request::CampaignRequest;
use crate::scenario::Scenario;
use crate::trials::{is_trial_preset, paper_robot_poses, TrialCellSummary};

/// The golden-ratio multiplier the campaigns mix episode indices with.
const MIX: u64 = 0x9E37_79B9_7F4A_7C15;

/// One episode of a campaign: its index in the cell, the object's true pose and the seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeSpec {
    /// Index of the episode in its cell.
    pub index: usize,
    /// The object's true pose.
    pub pose: Pose2,
    /// The episode's seed (Localizer and sensor).
    pub seed: u64,
}

/// The seed of episode `k` of a cell with base seed `seed` (as every preset derives it).
pub fn episode_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add(1_000_003u64.wrapping_mul(k as u64))
}

/// Episodes `range` of a simulation cell: poses drawn as [`run_campaign`](crate::run_campaign)
/// draws them (from the base seed, the index and the table side `table_m`, so that cells
/// that differ in particles or mode face the same scenes), seeds by [`episode_seed`].
pub fn study_episodes(
    scenario: &Scenario,
    table_m: f64,
    seed: u64,
    range: std::ops::Range<usize>,
) -> Vec<EpisodeSpec> {
    range
        .map(|k| {
            let mut prng =
                ChaCha8Rng::seed_from_u64(seed ^ (k as u64).wrapping_mul(MIX) ^ table_m.to_bits());
            EpisodeSpec {
                index: k,
                pose: random_pose(scenario, &mut prng),
                seed: episode_seed(seed, k),
            }
        })
        .collect()
}

/// A cell of a planned campaign.
#[derive(Clone, Debug)]
pub struct PlannedCell {
    /// The task, the scene and the labels of the summary.
    pub cell: Cell,
    /// For a robot-trial cell, its label and sensor name.
    pub trial: Option<(String, String)>,
    /// Its episodes, in index order.
    pub episodes: Vec<EpisodeSpec>,
}

/// A campaign as explicit episodes.
#[derive(Clone, Debug)]
pub struct CampaignPlan {
    /// The preset's name.
    pub preset: String,
    /// Whether it is a robot-trial preset (its JSON carries `poses_deg`).
    pub trials: bool,
    /// The fixed poses of `paper-robot` (x, y, yaw in degrees); empty otherwise.
    pub poses_deg: Vec<[f64; 3]>,
    /// The cells.
    pub cells: Vec<PlannedCell>,
}

impl CampaignRequest {
    /// The request as explicit episodes: the same cells, poses and seeds as
    /// [`CampaignRequest::run`]. Errors as for `run`.
    pub fn plan(&self) -> Result<CampaignPlan> {
        if is_trial_preset(&self.preset) {
            let cells = self.trial_cells()?;
            let fixed = self.preset == "paper-robot";
            let poses = match cells.first() {
                Some(c) if fixed => paper_robot_poses(&c.cell.scenario, self.seed),
                _ => Vec::new(),
            };
            let n = if fixed {
                poses.len() * self.runs
            } else {
                self.episodes
            };
            let planned = cells
                .into_iter()
                .map(|tc| {
                    let episodes = (0..n)
                        .map(|k| EpisodeSpec {
                            index: k,
                            pose: if fixed {
                                poses[k / self.runs]
                            } else {
                                let mut prng = ChaCha8Rng::seed_from_u64(
                                    self.seed ^ (k as u64).wrapping_mul(MIX),
                                );
                                random_pose(&tc.cell.scenario, &mut prng)
                            },
                            seed: episode_seed(self.seed, k),
                        })
                        .collect();
                    PlannedCell {
                        cell: tc.cell,
                        trial: Some((tc.label, tc.sensor)),
                        episodes,
                    }
                })
                .collect();
            Ok(CampaignPlan {
                preset: self.preset.clone(),
                trials: true,
                poses_deg: poses
                    .iter()
                    .map(|p| [p.x, p.y, p.yaw.to_degrees()])
                    .collect(),
                cells: planned,
            })
        } else {
            let cells = self.study_cells()?;
            let planned = cells
                .into_iter()
                .map(|cell| {
                    let episodes =
                        study_episodes(&cell.scenario, cell.table_m, self.seed, 0..self.episodes);
                    PlannedCell {
                        cell,
                        trial: None,
                        episodes,
                    }
                })
                .collect();
            Ok(CampaignPlan {
                preset: self.preset.clone(),
                trials: false,
                poses_deg: Vec::new(),
                cells: planned,
            })
        }
    }
}

/// Runs `task` on each `(scenario, episode)`: the scenario with the episode's pose, with
/// the episode's seed, in parallel on the current rayon pool. The records come back in
/// the order given; results do not depend on the thread count.
pub fn run_batch(task: &TaskSpec, items: &[(Scenario, EpisodeSpec)]) -> Result<Vec<EpisodeRecord>> {
    items
        .par_iter()
        .map(|(scenario, e)| {
            let mut s = scenario.clone();
            s.pose = e.pose;
            run_episode(task, &s, e.seed)
        })
        .collect()
}

/// The summary of a cell's records: a [`CellSummary`], with the label and sensor of a
/// robot-trial cell, as `ddafs campaign --json` prints it.
pub fn summarise_cell(cell: &PlannedCell, records: &[EpisodeRecord]) -> serde_json::Value {
    let summary: CellSummary = summarise(&cell.cell, records);
    let v = match &cell.trial {
        Some((label, sensor)) => serde_json::to_value(TrialCellSummary {
            label: label.clone(),
            sensor: sensor.clone(),
            summary,
        }),
        None => serde_json::to_value(summary),
    };
    v.unwrap_or(serde_json::Value::Null)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_run_in_any_batches_summarises_as_the_campaign() {
        let mut r = CampaignRequest::new("paper-robot-random");
        r.episodes = 3;
        r.sensor = Some("ideal".into());
        r.task = Some((
            "built-in".into(),
            TaskSpec::paper_rectangle(300, false).unwrap(),
        ));
        let plan = r.plan().unwrap();
        assert_eq!(plan.cells.len(), 1);
        let c = &plan.cells[0];
        // Episodes in two uneven batches, the second first.
        let items: Vec<(Scenario, EpisodeSpec)> = c
            .episodes
            .iter()
            .map(|e| (c.cell.scenario.clone(), *e))
            .collect();
        let mut b = run_batch(&c.cell.task, &items[1..]).unwrap();
        let mut a = run_batch(&c.cell.task, &items[..1]).unwrap();
        a.append(&mut b);
        let mine = summarise_cell(c, &a);
        let outcome = r.run(&|| {}).unwrap();
        let theirs = serde_json::to_value(&outcome).unwrap();
        let strip = |mut v: serde_json::Value| {
            let m = v.as_object_mut().unwrap();
            for k in ["sweep_compute_ms", "s1_sweep_compute_ms"] {
                m.remove(k);
            }
            v
        };
        assert_eq!(strip(mine), strip(theirs["cells"][0].clone()));
    }
}

//! Campaigns: many episodes per configuration, run in parallel, summarised.

use ddafs_core::{Pose2, Result, TaskSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::episode::{run_episode, EpisodeRecord};
use crate::scenario::Scenario;

/// One configuration of a campaign: a task on a scene family.
#[derive(Clone, Debug)]
pub struct Cell {
    /// Side of the square table, metres.
    pub table_m: f64,
    /// S2 particle count (for the record).
    pub particles: usize,
    /// "paper" or "ddafs" (for the record).
    pub mode: String,
    /// Policy name (for the record).
    pub policy: String,
    /// The task to run.
    pub task: TaskSpec,
    /// The scene; its pose is replaced by a random one per episode.
    pub scenario: Scenario,
}

impl Cell {
    /// Runs `base` in this cell instead of the preset's task: with the cell's particle
    /// count, the paper's particle filter in `paper` cells, and `policy` (if given) as its
    /// S2 policy; the cell's policy name follows the task's.
    pub fn use_task(&mut self, base: &TaskSpec, policy: Option<&str>) -> Result<()> {
        let mut t = base.clone();
        t.set_particles(self.particles, self.mode == "paper")?;
        if let Some(p) = policy {
            t.set_policy(p)?;
        }
        if let Some(last) = t.subtasks.last() {
            self.policy = last.policy.name().into();
        }
        self.task = t;
        Ok(())
    }
}

/// How many episodes, from which seed, on how many threads.
#[derive(Clone, Copy, Debug)]
pub struct CampaignConfig {
    /// Episodes per cell.
    pub episodes: usize,
    /// Base seed; episode `k` of cell `c` derives its own.
    pub seed: u64,
    /// Worker threads (`None`: rayon's default, one per core).
    pub threads: Option<usize>,
}

/// Median, 90th percentile and maximum.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Stats {
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Stats {
    /// The statistics of `v` (zeros if empty).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self {
                median: 0.0,
                p90: 0.0,
                max: 0.0,
                mean: 0.0,
            };
        }
        let mut s = v.to_vec();
        s.sort_by(|a, b| a.total_cmp(b));
        let rank = |q: f64| s[((q * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
        let median = if s.len() % 2 == 1 {
            s[s.len() / 2]
        } else {
            0.5 * (s[s.len() / 2 - 1] + s[s.len() / 2])
        };
        Self {
            median,
            p90: rank(0.9),
            max: *s.last().expect("non-empty"),
            mean: s.iter().sum::<f64>() / s.len() as f64,
        }
    }
}

/// The summary of one cell.
#[derive(Clone, Debug, Serialize)]
pub struct CellSummary {
    /// Table side, metres.
    pub table_m: f64,
    /// S2 particles.
    pub particles: usize,
    /// "paper" or "ddafs".
    pub mode: String,
    /// Policy name.
    pub policy: String,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes within 5 mm and 5°.
    pub successes: usize,
    /// Episodes in which S1 found the object.
    pub found: usize,
    /// Translation error, metres.
    pub error_translation_m: Stats,
    /// Yaw error, radians.
    pub error_yaw_rad: Stats,
    /// Sweeps per episode.
    pub sweeps: Stats,
    /// S2 sweeps per episode.
    pub s2_sweeps: Stats,
    /// Path length per episode, metres.
    pub path_length_m: Stats,
    /// Estimator time per S2 sweep, milliseconds.
    pub sweep_compute_ms: Stats,
    /// Estimator time per S1 sweep, milliseconds.
    pub s1_sweep_compute_ms: Stats,
    /// The worst episodes by translation error (up to five), to rerun with `ddafs demo`.
    pub worst: Vec<EpisodeBrief>,
    /// What the arm's simulated sensor faults did, summed over the episodes (all zero
    /// without faults).
    pub faults: crate::faults::FaultCounts,
    /// Episodes whose task ended "converged": the stop rule's bounds met with the
    /// consistency diagnostic silent.
    pub converged: usize,
    /// Of those, the ones with the diagnostic still silent at the end and the truth outside
    /// the estimate's 3σ ellipsoid ([`EpisodeRecord::is_converged_wrong`]): a confident
    /// wrong answer that the diagnostic did not flag.
    pub converged_wrong: usize,
    /// Those episodes (up to ten, in episode order), to rerun with `ddafs demo`.
    pub converged_wrong_episodes: Vec<EpisodeBrief>,
    /// Episodes that ended "inconsistent": the diagnostic said the evidence contradicts the
    /// estimate.
    pub inconsistent: usize,
    /// The Localizer's events of every kind, summed over the episodes (collapse re-seeds,
    /// rejected observations, back-offs, resamplings, ...), by
    /// [`EventKind`](ddafs_core::task::EventKind) name.
    pub events: std::collections::BTreeMap<String, usize>,
    /// Every episode's (translation error m, yaw error rad), in episode order, for
    /// histograms (not serialised).
    #[serde(skip)]
    pub error_samples: Vec<[f64; 2]>,
}

/// Enough of an episode to rerun it: `ddafs demo --seed SEED --pose X Y YAW_DEG`.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeBrief {
    /// The episode's seed.
    pub seed: u64,
    /// The true pose (x, y, yaw in degrees).
    pub pose_deg: [f64; 3],
    /// Translation error, metres.
    pub error_translation_m: f64,
    /// Yaw error, degrees.
    pub error_yaw_deg: f64,
    /// The truth's Mahalanobis distance from the estimate in its reported covariance
    /// ([`EpisodeRecord::truth_sigmas`]).
    pub truth_sigmas: f64,
}

impl EpisodeBrief {
    /// The brief of an episode's record.
    pub fn of(r: &EpisodeRecord) -> Self {
        Self {
            seed: r.seed,
            pose_deg: [r.truth.x, r.truth.y, r.truth.yaw.to_degrees()],
            error_translation_m: r.error_translation,
            error_yaw_deg: r.error_yaw.to_degrees(),
            truth_sigmas: r.truth_sigmas,
        }
    }
}

/// A whole campaign.
#[derive(Clone, Debug, Serialize)]
pub struct CampaignSummary {
    /// The preset's name.
    pub preset: String,
    /// One summary per cell.
    pub cells: Vec<CellSummary>,
}

/// Draws a pose with the whole object on the table and yaw uniform over `[0, π)`.
pub fn random_pose<R: Rng + ?Sized>(scenario: &Scenario, rng: &mut R) -> Pose2 {
    let t = scenario.table;
    loop {
        let q = Pose2 {
            x: t.x_min() + rng.random::<f64>() * t.width(),
            y: t.y_min() + rng.random::<f64>() * t.height(),
            yaw: rng.random::<f64>() * std::f64::consts::PI,
        };
        let mut s = scenario.clone();
        s.pose = q;
        if s.validate().is_ok() {
            return q;
        }
    }
}

/// Runs every cell's episodes (in parallel over episodes) and summarises them.
/// `progress` is called once per finished episode.
pub fn run_campaign(
    preset: &str,
    cells: &[Cell],
    config: &CampaignConfig,
    progress: &(dyn Fn() + Sync),
) -> Result<CampaignSummary> {
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(t) = config.threads {
            b = b.num_threads(t.max(1));
        }
        b.build()
            .map_err(|e| ddafs_core::DdafsError::InvalidArgument {
                name: "threads",
                reason: e.to_string(),
            })?
    };
    pool.install(|| {
        let mut out = Vec::with_capacity(cells.len());
        for (ci, cell) in cells.iter().enumerate() {
            let records: Vec<Result<EpisodeRecord>> = (0..config.episodes)
                .into_par_iter()
                .map(|k| {
                    // The pose depends on the table and episode only, so that cells that
                    // differ in particles or mode face the same scenes.
                    let mut prng = ChaCha8Rng::seed_from_u64(
                        config.seed
                            ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                            ^ cell.table_m.to_bits(),
                    );
                    let mut s = cell.scenario.clone();
                    s.pose = random_pose(&s, &mut prng);
                    let seed = config.seed.wrapping_add(1_000_003 * k as u64);
                    let r = run_episode(&cell.task, &s, seed);
                    progress();
                    r
                })
                .collect();
            let records: Vec<EpisodeRecord> = records.into_iter().collect::<Result<_>>()?;
            let _ = ci;
            out.push(summarise(cell, &records));
        }
        Ok(CampaignSummary {
            preset: preset.to_string(),
            cells: out,
        })
    })
}

/// The summary of a cell's records.
pub fn summarise(cell: &Cell, records: &[EpisodeRecord]) -> CellSummary {
    let et: Vec<f64> = records.iter().map(|r| r.error_translation).collect();
    let ey: Vec<f64> = records.iter().map(|r| r.error_yaw).collect();
    let sw: Vec<f64> = records.iter().map(|r| r.sweeps.len() as f64).collect();
    let s2: Vec<f64> = records
        .iter()
        .map(|r| r.sweeps_of(1).count() as f64)
        .collect();
    let pl: Vec<f64> = records.iter().map(|r| r.path_length).collect();
    let c2: Vec<f64> = records
        .iter()
        .flat_map(|r| r.sweeps_of(1).map(|s| s.compute_s * 1e3))
        .collect();
    let c1: Vec<f64> = records
        .iter()
        .flat_map(|r| r.sweeps_of(0).map(|s| s.compute_s * 1e3))
        .collect();
    CellSummary {
        table_m: cell.table_m,
        particles: cell.particles,
        mode: cell.mode.clone(),
        policy: cell.policy.clone(),
        episodes: records.len(),
        successes: records.iter().filter(|r| r.success).count(),
        found: records.iter().filter(|r| r.found).count(),
        error_translation_m: Stats::of(&et),
        error_yaw_rad: Stats::of(&ey),
        sweeps: Stats::of(&sw),
        s2_sweeps: Stats::of(&s2),
        path_length_m: Stats::of(&pl),
        sweep_compute_ms: Stats::of(&c2),
        s1_sweep_compute_ms: Stats::of(&c1),
        worst: {
            let mut v: Vec<&EpisodeRecord> = records.iter().collect();
            v.sort_by(|a, b| b.error_translation.total_cmp(&a.error_translation));
            v.iter().take(5).map(|r| EpisodeBrief::of(r)).collect()
        },
        error_samples: records
            .iter()
            .map(|r| [r.error_translation, r.error_yaw])
            .collect(),
        faults: records.iter().map(|r| r.faults).sum(),
        converged: records.iter().filter(|r| r.converged).count(),
        inconsistent: records
            .iter()
            .filter(|r| r.finish_reason == Some("inconsistent"))
            .count(),
        events: {
            let mut m = std::collections::BTreeMap::new();
            for r in records {
                for e in &r.events {
                    *m.entry(e.kind.as_str().to_string()).or_insert(0) += 1;
                }
            }
            m
        },
        converged_wrong: records.iter().filter(|r| r.is_converged_wrong()).count(),
        converged_wrong_episodes: records
            .iter()
            .filter(|r| r.is_converged_wrong())
            .take(10)
            .map(EpisodeBrief::of)
            .collect(),
    }
}

/// One row of the ablation: ddafs's task with one departure from the paper switched off.
#[derive(Clone, Debug)]
pub struct Ablation {
    /// The row's name, used as the cell's mode (`--mode NAME` runs it alone).
    pub name: &'static str,
    /// What was switched off, as the task-file setting that does it.
    pub setting: &'static str,
    /// The task.
    pub task: TaskSpec,
}

/// ddafs's task (`base`, in `ddafs` mode) with each departure from the paper switched off
/// alone, through the task-file field that selects it, then all of them (`paper`, the
/// paper's filter). The first row is `base` itself.
pub fn ablations(base: &TaskSpec) -> Result<Vec<Ablation>> {
    use ddafs_core::task::{EstimatorSpec, Handoff, HandoffPrior, NoContactSpec};
    type Edit = fn(&mut TaskSpec);
    fn particles(t: &mut TaskSpec, f: impl Fn(&mut EstimatorSpec)) {
        for s in &mut t.subtasks {
            if matches!(s.estimator, EstimatorSpec::Particles { .. }) {
                f(&mut s.estimator);
            }
        }
    }
    let rows: [(&'static str, &'static str, Edit); 12] = [
        ("ddafs", "(all of ddafs's departures)", |_| {}),
        ("no-contact-handoff", "handoff = \"grid\"", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { handoff, .. } = e {
                    *handoff = Handoff::Grid;
                }
            })
        }),
        ("no-region-prior", "handoff_prior = \"support\"", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { handoff_prior, .. } = e {
                    *handoff_prior = HandoffPrior::Support;
                }
            })
        }),
        (
            "no-resampling",
            "resampling = { ess_threshold = 0.0 }",
            |t| {
                particles(t, |e| {
                    if let EstimatorSpec::Particles { resampling, .. } = e {
                        resampling.ess_threshold = 0.0;
                    }
                })
            },
        ),
        ("no-moves", "resampling = { move_steps = 0 }", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { resampling, .. } = e {
                    resampling.move_steps = 0;
                }
            })
        }),
        ("linear-no-contact", "no_contact = \"linear\"", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { no_contact, .. } = e {
                    *no_contact = NoContactSpec::Linear;
                }
            })
        }),
        ("no-vertex-normals", "vertex_normals = false", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { vertex_normals, .. } = e {
                    *vertex_normals = false;
                }
            })
        }),
        ("no-stop-evidence", "stop_sigma absent", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { stop_sigma, .. } = e {
                    *stop_sigma = None;
                }
            })
        }),
        (
            "every-particle-moves",
            "resampling.move_particles = \"all\", move_until_accepted absent (five moves of every particle)",
            |t| {
                particles(t, |e| {
                    if let EstimatorSpec::Particles { resampling, .. } = e {
                        resampling.move_particles = ddafs_core::belief::MoveParticles::All;
                        resampling.move_until_accepted = None;
                    }
                })
            },
        ),
        ("fixed-count", "resampling.kld absent (the paper's fixed count)", |t| {
            particles(t, |e| {
                if let EstimatorSpec::Particles { resampling, .. } = e {
                    resampling.kld = None;
                }
            })
        }),
        ("no-peak-search", "[consistency] peak_sigmas = 0", |t| {
            t.consistency.peak_sigmas = 0.0;
        }),
        (
            "paper-stop-rule",
            "stop = { sigmas = 1/√covariance_inflation, min_contacts = 0, ... } (1σ of the particles)",
            |t| {
                // One of the particles' standard deviations, whatever the reported
                // covariance's inflation.
                let c = t.consistency.covariance_inflation;
                if let Some(s) = t.subtasks.last_mut() {
                    s.stop.sigmas = 1.0 / c.sqrt();
                    s.stop.min_contacts = 0;
                }
            },
        ),
    ];
    let mut out = Vec::new();
    for (name, setting, edit) in rows {
        let mut task = base.clone();
        edit(&mut task);
        task.validate()?;
        out.push(Ablation {
            name,
            setting,
            task,
        });
    }
    let mut paper = base.clone();
    let n = match paper.subtasks.last().map(|s| &s.estimator) {
        Some(EstimatorSpec::Particles { count, .. }) => *count,
        _ => 16_000,
    };
    paper.set_particles(n, true)?;
    if let Some(s) = paper.subtasks.last_mut() {
        s.stop.sigmas = 1.0;
        s.stop.min_contacts = 0;
    }
    out.push(Ablation {
        name: "paper",
        setting: "all of the above (the paper's filter and stop rule)",
        task: paper,
    });
    Ok(out)
}

/// The cells of a named preset: `paper-fig8` (1 m table) or `paper-fig9` (1 m and 2 m),
/// each with 2000–16 000 particles in `paper` and `ddafs` modes; `ablation` (1 m table,
/// 2000 and 16 000 particles), one cell per [`ablations`] row, named by its mode.
pub fn preset_cells(preset: &str, policy: &str) -> Result<Vec<Cell>> {
    if policy != "open-loop" && policy != "info" {
        return Err(ddafs_core::DdafsError::InvalidArgument {
            name: "policy",
            reason: format!("unknown policy {policy:?}; available: open-loop, info"),
        });
    }
    let tables: &[f64] = match preset {
        "paper-fig8" => &[1.0],
        "paper-fig9" => &[1.0, 2.0],
        "ablation" => {
            let mut cells = Vec::new();
            for particles in [2000usize, 16000] {
                let mut base = TaskSpec::paper_rectangle(particles, false)?;
                base.set_policy(policy)?;
                for a in ablations(&base)? {
                    cells.push(Cell {
                        table_m: 1.0,
                        particles,
                        mode: a.name.into(),
                        policy: policy.into(),
                        task: a.task,
                        scenario: Scenario::paper(
                            1.0,
                            Pose2 {
                                x: 0.5,
                                y: 0.5,
                                yaw: 0.0,
                            },
                        )?,
                    });
                }
            }
            return Ok(cells);
        }
        other => {
            return Err(ddafs_core::DdafsError::InvalidArgument {
                name: "preset",
                reason: format!(
                    "unknown preset {other:?}; expected paper-fig8, paper-fig9, ablation, paper-robot, paper-robot-random or robot-heldout"
                ),
            })
        }
    };
    let mut cells = Vec::new();
    for &table_m in tables {
        for &particles in &[2000usize, 4000, 8000, 16000] {
            for (mode, paper) in [("paper", true), ("ddafs", false)] {
                cells.push(Cell {
                    table_m,
                    particles,
                    mode: mode.into(),
                    policy: policy.into(),
                    task: {
                        let mut t = TaskSpec::paper_rectangle(particles, paper)?;
                        t.set_policy(policy)?;
                        t
                    },
                    scenario: Scenario::paper(
                        table_m,
                        Pose2 {
                            x: table_m / 2.0,
                            y: table_m / 2.0,
                            yaw: 0.0,
                        },
                    )?,
                });
            }
        }
    }
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_task_file_replaces_a_cells_task_with_its_count_mode_and_policy() {
        let mut cells = preset_cells("paper-fig8", "open-loop").unwrap();
        let mut base = TaskSpec::paper_rectangle(100, false).unwrap();
        base.name = "mine".into();
        base.set_policy("info").unwrap();
        for c in &mut cells {
            c.use_task(&base, None).unwrap();
            assert_eq!(c.task.name, "mine");
            assert_eq!(c.policy, "info");
            let paper = TaskSpec::paper_rectangle(c.particles, c.mode == "paper").unwrap();
            assert_eq!(c.task.subtasks[1].estimator, paper.subtasks[1].estimator);
        }
        cells[0].use_task(&base, Some("open-loop")).unwrap();
        assert_eq!(cells[0].policy, "open-loop");
        assert!(matches!(
            cells[0].use_task(&base, Some("guess")),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "task", reason, .. })
                if reason.contains("unknown policy \"guess\"")
        ));
    }

    #[test]
    fn converged_wrong_counts_only_episodes_the_diagnostic_left_silent() {
        let mut cells = preset_cells("paper-fig8", "open-loop").unwrap();
        cells.retain(|c| c.particles == 2000 && c.mode == "paper");
        let cell = &cells[0];
        let mut records = Vec::new();
        for k in 0..6u64 {
            let mut s = cell.scenario.clone();
            s.pose = Pose2 {
                x: 0.3 + 0.07 * k as f64,
                y: 0.45,
                yaw: 0.5 * k as f64,
            };
            records.push(crate::episode::run_episode(&cell.task, &s, 11 + k).unwrap());
        }
        // A converged-wrong episode, then the same one flagged by the diagnostic, then
        // the same one within 3σ.
        let mut r = records[0].clone();
        r.converged = true;
        r.consistency.consistent = true;
        r.truth_sigmas = 4.0;
        let mut flagged = r.clone();
        flagged.consistency.consistent = false;
        let mut within = r.clone();
        within.truth_sigmas = 2.9;
        assert!(r.is_converged_wrong());
        assert!(!flagged.is_converged_wrong() && !within.is_converged_wrong());
        records.extend([r.clone(), flagged, within]);
        let c = summarise(cell, &records);
        let expect: Vec<u64> = records
            .iter()
            .filter(|r| r.converged && r.consistency.consistent && r.truth_sigmas > 3.0)
            .map(|r| r.seed)
            .collect();
        assert_eq!(c.converged_wrong, expect.len());
        assert!(c.converged_wrong >= 1);
        let listed: Vec<u64> = c.converged_wrong_episodes.iter().map(|b| b.seed).collect();
        assert_eq!(listed, expect);
        assert!(c
            .converged_wrong_episodes
            .iter()
            .all(|b| b.truth_sigmas > 3.0));
    }

    #[test]
    fn stats_have_median_p90_max_and_mean() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0]);
        assert_eq!((s.median, s.p90, s.max, s.mean), (2.5, 4.0, 4.0, 2.5));
        let e = Stats::of(&[]);
        assert_eq!((e.median, e.mean), (0.0, 0.0));
    }

    #[test]
    fn stats_and_a_tiny_campaign() {
        let s = Stats::of(&[3.0, 1.0, 2.0, 10.0]);
        assert_eq!(s.median, 2.5);
        assert_eq!(s.p90, 10.0);
        assert_eq!(s.max, 10.0);
        let mut cells = preset_cells("paper-fig8", "open-loop").unwrap();
        cells.retain(|c| c.particles == 2000);
        let cfg = CampaignConfig {
            episodes: 2,
            seed: 3,
            threads: Some(2),
        };
        let a = run_campaign("paper-fig8", &cells, &cfg, &|| {}).unwrap();
        assert_eq!(a.cells.len(), 2);
        assert!(a.cells.iter().all(|c| c.episodes == 2 && c.found == 2));
        for c in &a.cells {
            eprintln!(
                "{} mode: {}/{} successes, max {:.3} mm, max {:.3}°",
                c.mode,
                c.successes,
                c.episodes,
                c.error_translation_m.max * 1e3,
                c.error_yaw_rad.max.to_degrees()
            );
        }
        // Achieved (seed 3, 2000 particles, ideal sensor with its default stop noise):
        // paper mode 0/2, max 43.5 mm / 7.4°; ddafs mode 2/2, max 2.4 mm / 3.7°.
        let (paper, ddafs) = (&a.cells[0], &a.cells[1]);
        assert_eq!(
            (paper.mode.as_str(), ddafs.mode.as_str()),
            ("paper", "ddafs")
        );
        assert_eq!(ddafs.successes, 2);
        assert!(
            ddafs.error_translation_m.max < 0.006 && ddafs.error_yaw_rad.max < 9f64.to_radians()
        );
        assert!(
            paper.error_translation_m.max < 0.1 && paper.error_yaw_rad.max < 18f64.to_radians()
        );
        let cfg1 = CampaignConfig {
            threads: Some(1),
            ..cfg
        };
        let b = run_campaign("paper-fig8", &cells, &cfg1, &|| {}).unwrap();
        for (x, y) in a.cells.iter().zip(&b.cells) {
            assert_eq!(x.error_translation_m, y.error_translation_m);
        }
        assert!(matches!(
            preset_cells("nope", "open-loop"),
            Err(ddafs_core::DdafsError::InvalidArgument { name: "preset", reason, .. })
                if reason.contains("unknown preset \"nope\"")
        ));
    }
}

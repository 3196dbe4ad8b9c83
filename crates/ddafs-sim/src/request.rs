//! What `ddafs campaign` is asked to run, as a value: the CLI, `ddafs report` and tests run
//! the same code from it, and it renders itself back as the command line that reproduces it.

use ddafs_core::{DdafsError, Result, TaskSpec};
use serde::Serialize;

use crate::campaign::{preset_cells, run_campaign, CampaignConfig, CampaignSummary};
use crate::decoupling::DECOUPLING;
use crate::trials::{is_trial_preset, run_trials, trial_cells, trial_sensor, TrialSummary};

/// The arguments of one `ddafs campaign` run.
#[derive(Clone, Debug, PartialEq)]
pub struct CampaignRequest {
    /// The preset: `paper-fig8`, `paper-fig9`, `ablation`, `paper-robot`,
    /// `paper-robot-random`, `robot-heldout`, `plate-6dof`, `human-experiment` or
    /// `decoupling`.
    pub preset: String,
    /// Episodes per cell (`paper-robot`: ignored, 9 poses × `runs`).
    pub episodes: usize,
    /// Runs per pose (`paper-robot`).
    pub runs: usize,
    /// Base seed.
    pub seed: u64,
    /// Worker threads (`None`: one per core). Results do not depend on it.
    pub threads: Option<usize>,
    /// S2 policy (`open-loop` or `info`); the preset's (open-loop) or the task file's if
    /// `None`.
    pub policy: Option<String>,
    /// A task replacing the preset's, with the path it was read from (for the command line).
    pub task: Option<(String, TaskSpec)>,
    /// Only the cells with these particle counts (simulation presets).
    pub particles: Vec<usize>,
    /// Only the cells of this mode (`paper` or `ddafs`; the ablation's and the
    /// decoupling preset's rows by name).
    pub mode: Option<String>,
    /// The sensor (`ideal`, `ideal-exact`, `arm`, or `both` for the robot presets); the
    /// preset's default if `None`.
    pub sensor: Option<String>,
    /// Arm settings, `key=value`.
    pub arm: Vec<String>,
    /// Sensor faults of the arm: profiles (`harsh`, `none`) or `key=value`, in order
    /// ([`crate::Faults::apply`]); they need the arm.
    pub faults: Vec<String>,
}

impl CampaignRequest {
    /// A request for `preset` with the CLI's defaults: 100 episodes, 3 runs, seed 1.
    pub fn new(preset: &str) -> Self {
        Self {
            preset: preset.into(),
            episodes: 100,
            runs: 3,
            seed: 1,
            threads: None,
            policy: None,
            task: None,
            particles: Vec::new(),
            mode: None,
            sensor: None,
            arm: Vec::new(),
            faults: Vec::new(),
        }
    }

    /// The `ddafs campaign ...` command line that runs this request (without `--threads`,
    /// which does not change the results).
    pub fn command_line(&self) -> String {
        let mut c = format!("ddafs campaign --preset {}", self.preset);
        if self.preset == "paper-robot" {
            if self.runs != 3 {
                c += &format!(" --runs {}", self.runs);
            }
        } else if self.episodes != 100 {
            c += &format!(" --episodes {}", self.episodes);
        }
        if self.seed != 1 {
            c += &format!(" --seed {}", self.seed);
        }
        if let Some(p) = &self.policy {
            c += &format!(" --policy {p}");
        }
        if let Some((path, _)) = &self.task {
            c += &format!(" --task {path}");
        }
        if !self.particles.is_empty() {
            let v: Vec<String> = self.particles.iter().map(|p| p.to_string()).collect();
            c += &format!(" --particles {}", v.join(","));
        }
        if let Some(m) = &self.mode {
            c += &format!(" --mode {m}");
        }
        if let Some(s) = &self.sensor {
            c += &format!(" --sensor {s}");
        }
        for a in &self.arm {
            c += &format!(" --arm {a}");
        }
        for f in &self.faults {
            c += &format!(" --faults {f}");
        }
        c
    }

    /// Runs the request. Errors name the bad argument: an unknown preset, policy, mode or
    /// sensor; `--particles` on a robot preset or matching no cell; an invalid task.
    pub fn run(&self, progress: &(dyn Fn() + Sync)) -> Result<CampaignOutcome> {
        if self.preset == PLATE_6DOF && self.sensor.as_deref() == Some("both") {
            // The same poses and seeds with the ideal sensor and then the arm (its settings
            // and faults apply to the arm alone).
            // The arm's settings and faults are checked before the ideal run starts.
            trial_sensor("arm", &self.arm)?.apply_faults(&self.faults)?;
            let mut ideal = self.clone();
            ideal.sensor = Some("ideal".into());
            ideal.arm.clear();
            ideal.faults.clear();
            let mut arm = self.clone();
            arm.sensor = Some("arm".into());
            Ok(CampaignOutcome::Plate6Sensors(vec![
                ("ideal".into(), ideal.run_plate6(progress)?),
                ("arm".into(), arm.run_plate6(progress)?),
            ]))
        } else if self.preset == PLATE_6DOF {
            self.run_plate6(progress).map(CampaignOutcome::Plate6)
        } else if self.preset == HUMAN_EXPERIMENT {
            self.run_human(progress).map(CampaignOutcome::Plate6)
        } else if self.preset == DECOUPLING {
            self.run_decoupling(progress)
                .map(CampaignOutcome::Decoupling)
        } else if is_trial_preset(&self.preset) {
            self.run_trials(progress).map(CampaignOutcome::Trials)
        } else {
            self.run_study(progress).map(CampaignOutcome::Study)
        }
    }

    /// The number of episodes the request runs (for progress bars).
    pub fn total_episodes(&self) -> Result<usize> {
        if self.preset == HUMAN_EXPERIMENT {
            Ok(self.episodes)
        } else if self.preset == DECOUPLING {
            Ok(self.decoupling_rows()?.len() * self.episodes)
        } else if self.preset == PLATE_6DOF {
            Ok(if self.sensor.as_deref() == Some("both") {
                2 * self.episodes
            } else {
                self.episodes
            })
        } else if is_trial_preset(&self.preset) {
            let n = if self.preset == "paper-robot" {
                9 * self.runs
            } else {
                self.episodes
            };
            Ok(self.trial_cells()?.len() * n)
        } else {
            Ok(self.study_cells()?.len() * self.episodes)
        }
    }

    /// The `plate-6dof` preset: the task (the built-in one, or `--task`, which must be
    /// 6-DOF), the sensor (`ideal` by default, `ideal-exact`, or `arm` with its `--arm`
    /// settings and `--faults`; `both` is [`CampaignRequest::run`]'s) and the V-block.
    fn run_plate6(&self, progress: &(dyn Fn() + Sync)) -> Result<crate::episode3::Plate6Summary> {
        self.refuse_task_file_arguments(&[("mode", self.mode.is_some())])?;
        let name = self.sensor.as_deref().unwrap_or("ideal");
        if name != "arm" {
            for (flag, set) in [
                ("arm", !self.arm.is_empty()),
                ("faults", !self.faults.is_empty()),
            ] {
                if set {
                    return Err(arg_error(
                        if flag == "arm" { "arm" } else { "faults" },
                        format!("--{flag} settings need --sensor arm on preset {PLATE_6DOF} (its sensor is {name:?})"),
                    ));
                }
            }
        }
        let mut sensor = trial_sensor(name, &self.arm)?;
        sensor.apply_faults(&self.faults)?;
        let task = match &self.task {
            Some((_, t)) => t.clone(),
            None => TaskSpec::builtin(PLATE_6DOF)?,
        };
        let mesh = std::sync::Arc::new(crate::episode3::plate_part()?);
        crate::episode3::run_plate6(
            &task,
            mesh,
            sensor,
            self.episodes,
            self.seed,
            self.threads,
            progress,
        )
    }

    /// The `human-experiment` preset: the task (the built-in one, or `--task`, a 6-DOF task
    /// that may begin with the table's subtasks), the sensor (`arm` by default with its
    /// `--arm` settings and `--faults`, or `ideal`, `ideal-exact`) and the human
    /// experiment's random scenes.
    fn run_human(&self, progress: &(dyn Fn() + Sync)) -> Result<crate::episode3::Plate6Summary> {
        self.refuse_task_file_arguments(&[("mode", self.mode.is_some())])?;
        let sensor = self.arm_by_default()?;
        let task = match &self.task {
            Some((_, t)) => t.clone(),
            None => TaskSpec::builtin(HUMAN_EXPERIMENT)?,
        };
        if !task.is_spatial() {
            return Err(arg_error(
                "task",
                format!("preset {HUMAN_EXPERIMENT} runs a 6-DOF task (a mesh subtask last); {:?} is planar", task.name),
            ));
        }
        crate::human_experiment::run_human_experiment(
            &task,
            Some(sensor),
            self.episodes,
            self.seed,
            self.threads,
            progress,
        )
    }

    /// Refuses `--particles` and `--policy` (and the `extra` flags that are set) on a
    /// 6-DOF preset, whose task files set them, naming the flag.
    fn refuse_task_file_arguments(&self, extra: &[(&'static str, bool)]) -> Result<()> {
        let base = [
            ("particles", !self.particles.is_empty()),
            ("policy", self.policy.is_some()),
        ];
        for (name, set) in base.iter().chain(extra) {
            if *set {
                return Err(arg_error(
                    name,
                    format!(
                        "preset {} takes no --{name}: its task file sets it",
                        self.preset
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The sensor of a preset whose default is the arm (`human-experiment`,
    /// `decoupling`): `--sensor` (`arm`, `ideal` or `ideal-exact`) with the arm's `--arm`
    /// settings and `--faults`, which need the arm.
    fn arm_by_default(&self) -> Result<crate::SensorKind> {
        let name = self.sensor.as_deref().unwrap_or("arm");
        if name != "arm" && (!self.arm.is_empty() || !self.faults.is_empty()) {
            return Err(arg_error(
                if self.arm.is_empty() { "faults" } else { "arm" },
                format!(
                    "--arm and --faults need the arm on preset {} (its sensor is {name:?})",
                    self.preset
                ),
            ));
        }
        let mut sensor = trial_sensor(name, &self.arm)?;
        sensor.apply_faults(&self.faults)?;
        Ok(sensor)
    }

    /// The `decoupling` preset's rows: all of [`crate::decoupling::DECOUPLING_ROWS`], or
    /// the one `--mode` names. `--task` is refused (the rows are the comparison).
    fn decoupling_rows(&self) -> Result<Vec<(String, TaskSpec)>> {
        self.refuse_task_file_arguments(&[])?;
        if self.task.is_some() {
            return Err(arg_error(
                "task",
                format!("preset {DECOUPLING} runs its own rows' tasks (the chain and the single 6-DOF stage); run --preset human-experiment --task FILE for another task"),
            ));
        }
        let mut rows = crate::decoupling::decoupling_rows()?;
        retain_mode(&mut rows, self.mode.as_deref(), &self.preset, |r| &r.0)?;
        Ok(rows)
    }

    /// The `decoupling` preset: its rows on the human experiment's scenes, with the arm
    /// at its defaults unless `--sensor` says otherwise.
    fn run_decoupling(
        &self,
        progress: &(dyn Fn() + Sync),
    ) -> Result<crate::decoupling::DecouplingSummary> {
        let rows = self.decoupling_rows()?;
        self.decoupling_on(&rows, progress)
    }

    /// The `decoupling` preset's campaign on `rows` (name, 6-DOF task) instead of its own:
    /// the same scenes, seeds and sensor arguments (Python's `ddafs.decoupling` runs a
    /// study's own rows through it). Errors name the bad argument.
    pub fn run_decoupling_rows(
        &self,
        rows: &[(String, TaskSpec)],
        progress: &(dyn Fn() + Sync),
    ) -> Result<crate::decoupling::DecouplingSummary> {
        self.refuse_task_file_arguments(&[
            ("mode", self.mode.is_some()),
            ("task", self.task.is_some()),
        ])?;
        self.decoupling_on(rows, progress)
    }

    fn decoupling_on(
        &self,
        rows: &[(String, TaskSpec)],
        progress: &(dyn Fn() + Sync),
    ) -> Result<crate::decoupling::DecouplingSummary> {
        let sensor = self.arm_by_default()?;
        crate::decoupling::run_decoupling(
            rows,
            Some(sensor),
            self.episodes,
            self.seed,
            self.threads,
            progress,
        )
    }

    fn policy(&self) -> &str {
        self.policy.as_deref().unwrap_or("open-loop")
    }

    pub(crate) fn study_cells(&self) -> Result<Vec<crate::campaign::Cell>> {
        let mut cells = preset_cells(&self.preset, self.policy())?;
        retain_mode(&mut cells, self.mode.as_deref(), &self.preset, |c| &c.mode)?;
        if !self.particles.is_empty() {
            cells.retain(|c| self.particles.contains(&c.particles));
            if cells.is_empty() {
                return Err(arg_error(
                    "particles",
                    format!(
                        "{:?}: no cell of preset {} has these counts",
                        self.particles, self.preset
                    ),
                ));
            }
        }
        if !self.faults.is_empty() && self.sensor.as_deref() != Some("arm") {
            return Err(arg_error(
                "faults",
                format!(
                    "faults need --sensor arm on preset {} (its sensor is the ideal one)",
                    self.preset
                ),
            ));
        }
        if let Some(name) = &self.sensor {
            let mut kind = trial_sensor(name, &self.arm)?;
            kind.apply_faults(&self.faults)?;
            for c in &mut cells {
                c.scenario.sensor = kind;
                c.scenario.validate()?;
            }
        } else if !self.arm.is_empty() {
            return Err(arg_error(
                "arm",
                format!(
                    "arm settings need --sensor arm on preset {} (its sensor is the ideal one)",
                    self.preset
                ),
            ));
        }
        if let Some((_, base)) = &self.task {
            if self.preset == "ablation" {
                return Err(arg_error(
                    "task",
                    "the ablation preset builds its own tasks from the paper's".into(),
                ));
            }
            for c in &mut cells {
                c.use_task(base, self.policy.as_deref())?;
            }
        }
        Ok(cells)
    }

    fn run_study(&self, progress: &(dyn Fn() + Sync)) -> Result<CampaignSummary> {
        let cells = self.study_cells()?;
        let cfg = CampaignConfig {
            episodes: self.episodes,
            seed: self.seed,
            threads: self.threads,
        };
        run_campaign(&self.preset, &cells, &cfg, progress)
    }

    pub(crate) fn trial_cells(&self) -> Result<Vec<crate::trials::TrialCell>> {
        if !self.particles.is_empty() {
            return Err(arg_error(
                "particles",
                format!(
                    "preset {} runs 16 000 particles only; --particles applies to paper-fig8, paper-fig9 and ablation",
                    self.preset
                ),
            ));
        }
        let sensor = self.sensor.clone().unwrap_or_else(|| {
            if self.preset == "robot-heldout" {
                "both".into()
            } else {
                "arm".into()
            }
        });
        let sensors: Vec<&str> = match sensor.as_str() {
            "both" => vec!["ideal", "arm"],
            s => vec![s],
        };
        let mut cells = trial_cells(&self.preset, self.policy(), &sensors, &self.arm)?;
        if !self.faults.is_empty() {
            // The faults go to the arm's cells; an ideal sensor has none.
            let mut arm_cells = 0;
            for c in &mut cells {
                if let crate::SensorKind::Arm(_) = c.cell.scenario.sensor {
                    c.cell.scenario.sensor.apply_faults(&self.faults)?;
                    arm_cells += 1;
                }
            }
            if arm_cells == 0 {
                return Err(arg_error(
                    "faults",
                    "faults need the arm sensor (--sensor arm or both)".into(),
                ));
            }
        }
        retain_mode(&mut cells, self.mode.as_deref(), &self.preset, |c| {
            &c.cell.mode
        })?;
        if let Some((_, base)) = &self.task {
            for c in &mut cells {
                c.cell.use_task(base, self.policy.as_deref())?;
            }
        }
        Ok(cells)
    }

    fn run_trials(&self, progress: &(dyn Fn() + Sync)) -> Result<TrialSummary> {
        let cells = self.trial_cells()?;
        run_trials(
            &self.preset,
            &cells,
            self.episodes,
            self.runs,
            self.seed,
            self.threads,
            progress,
        )
    }
}

/// The result of a [`CampaignRequest`].
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum CampaignOutcome {
    /// A simulation preset (`paper-fig8`, `paper-fig9`, `ablation`).
    Study(CampaignSummary),
    /// A robot-trial preset.
    Trials(TrialSummary),
    /// The 6-DOF `plate-6dof` preset.
    Plate6(crate::episode3::Plate6Summary),
    /// The 6-DOF preset with `--sensor both`: the ideal sensor's summary and the arm's, on
    /// the same poses and seeds, with their sensor's name.
    Plate6Sensors(Vec<(String, crate::episode3::Plate6Summary)>),
    /// The `decoupling` preset: the chain against the single 6-DOF stage.
    Decoupling(crate::decoupling::DecouplingSummary),
}

/// The 6-DOF preset's name.
pub const PLATE_6DOF: &str = "plate-6dof";

/// The human experiment's preset: the table's subtasks, then the part, with the arm.
pub const HUMAN_EXPERIMENT: &str = "human-experiment";

impl CampaignOutcome {
    /// Every cell's summary with its label (the trial label and sensor, or the table, the
    /// particle count and the mode), in order.
    pub fn cells(&self) -> Vec<(String, &crate::campaign::CellSummary)> {
        match self {
            CampaignOutcome::Study(s) => s
                .cells
                .iter()
                .map(|c| {
                    (
                        format!("{} m, {} particles, {}", c.table_m, c.particles, c.mode),
                        c,
                    )
                })
                .collect(),
            CampaignOutcome::Trials(t) => t
                .cells
                .iter()
                .map(|c| (format!("{}, {}", c.label, c.sensor), &c.summary))
                .collect(),
            CampaignOutcome::Plate6(_)
            | CampaignOutcome::Plate6Sensors(_)
            | CampaignOutcome::Decoupling(_) => Vec::new(),
        }
    }
}

/// Keeps the cells of `mode` (all if `None`); an error naming the preset's modes if none is.
fn retain_mode<T>(
    cells: &mut Vec<T>,
    mode: Option<&str>,
    preset: &str,
    mode_of: impl Fn(&T) -> &String,
) -> Result<()> {
    let Some(m) = mode else {
        return Ok(());
    };
    let known: Vec<String> = cells.iter().map(|c| mode_of(c).clone()).collect();
    cells.retain(|c| mode_of(c) == m);
    if cells.is_empty() {
        return Err(arg_error(
            "mode",
            format!("{m:?} is not a mode of preset {preset}; its modes: {known:?}"),
        ));
    }
    Ok(())
}

fn arg_error(name: &'static str, reason: String) -> DdafsError {
    DdafsError::InvalidArgument { name, reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_lines_reproduce_the_request() {
        let mut r = CampaignRequest::new("paper-fig8");
        assert_eq!(r.command_line(), "ddafs campaign --preset paper-fig8");
        r.episodes = 30;
        r.seed = 4;
        r.particles = vec![2000, 4000];
        r.mode = Some("ddafs".into());
        r.sensor = Some("ideal-exact".into());
        assert_eq!(
            r.command_line(),
            "ddafs campaign --preset paper-fig8 --episodes 30 --seed 4 --particles 2000,4000 --mode ddafs --sensor ideal-exact"
        );
        let mut t = CampaignRequest::new("paper-robot");
        t.policy = Some("info".into());
        t.arm = vec!["friction=0.5".into()];
        t.faults = vec!["harsh".into()];
        assert_eq!(
            t.command_line(),
            "ddafs campaign --preset paper-robot --policy info --arm friction=0.5 --faults harsh"
        );
    }

    #[test]
    fn arguments_a_preset_cannot_use_are_refused_by_name() {
        let mut r = CampaignRequest::new("paper-robot");
        r.particles = vec![2000];
        let e = r.total_episodes().unwrap_err().to_string();
        assert!(e.contains("particles") && e.contains("16 000"), "{e}");
        let mut r = CampaignRequest::new("paper-fig8");
        r.mode = Some("fast".into());
        let e = r.total_episodes().unwrap_err().to_string();
        assert!(e.contains("\"fast\"") && e.contains("ddafs"), "{e}");
        let mut r = CampaignRequest::new("paper-fig8");
        r.arm = vec!["friction=0.5".into()];
        let e = r.total_episodes().unwrap_err().to_string();
        assert!(e.contains("--sensor arm"), "{e}");
        let mut r = CampaignRequest::new("paper-fig8");
        r.faults = vec!["harsh".into()];
        let e = r.total_episodes().unwrap_err().to_string();
        assert!(e.contains("faults need --sensor arm"), "{e}");
        let mut r = CampaignRequest::new("robot-heldout");
        r.sensor = Some("ideal".into());
        r.faults = vec!["harsh".into()];
        let e = r.total_episodes().unwrap_err().to_string();
        assert!(e.contains("faults need the arm"), "{e}");
        let mut r = CampaignRequest::new("paper-robot");
        r.mode = Some("ddafs".into());
        assert_eq!(r.total_episodes().unwrap(), 27);
    }
}

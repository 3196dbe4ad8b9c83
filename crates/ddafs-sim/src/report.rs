//! `ddafs report`: every results table of the README and `docs/results/`, regenerated from
//! the commands that produce it.
//!
//! Each [`Section`] runs one or more [`CampaignRequest`]s (or the arm's sensing statistics),
//! and carries its table, the exact `ddafs` commands, and its deterministic figures
//! (success counts, errors, sweep counts). Written out, a section is a Markdown page and a
//! JSON file beside it with the figures, the commands, the machine and the commit.
//! `ddafs report --check` re-runs sections and compares their figures with the committed
//! JSON: campaigns are reproducible from their seeds on any thread count, so the figures
//! must agree to floating-point noise ([`CHECK_RELATIVE_TOLERANCE`]); timings are shown but
//! never checked.

use std::collections::BTreeMap;

use ddafs_core::{DdafsError, Result};
use serde::{Deserialize, Serialize};

use crate::arm::{sensing_errors, ArmConfig};
use crate::campaign::{ablations, CellSummary};
use crate::request::{CampaignOutcome, CampaignRequest};

/// Relative tolerance of `--check` on a figure (campaigns are deterministic; this absorbs
/// the last bits of libm differences between machines).
pub const CHECK_RELATIVE_TOLERANCE: f64 = 1e-6;

/// Seeds of the robot-trial ranges (`paper-robot` on each).
pub const ROBOT_SEEDS: std::ops::RangeInclusive<u64> = 1..=10;

/// A Markdown table.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Table {
    /// Column headings.
    pub header: Vec<String>,
    /// Rows of cells.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!("| {} |\n", self.header.join(" | "));
        s += &format!("|{}\n", "---|".repeat(self.header.len()));
        for r in &self.rows {
            s += &format!("| {} |\n", r.join(" | "));
        }
        s
    }
}

/// One regenerated table with what produced it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Section {
    /// Short name (`fig9`, `robot`, ...), the file name under `docs/results/`.
    pub id: String,
    /// Heading.
    pub title: String,
    /// What is measured, with which sensor settings.
    pub intro: String,
    /// The commands whose output the table is.
    pub commands: Vec<String>,
    /// The table.
    pub table: Table,
    /// The deterministic figures, by name (checked by `--check`).
    pub figures: BTreeMap<String, f64>,
    /// Wall time of the section on this machine, seconds.
    pub elapsed_s: f64,
    /// The machine it ran on.
    #[serde(default)]
    pub machine: String,
    /// The commit it ran on.
    #[serde(default)]
    pub commit: String,
}

impl Section {
    /// A section not yet run anywhere: no wall time, machine or commit.
    fn new(
        id: &str,
        title: &str,
        intro: &str,
        commands: Vec<String>,
        table: Table,
        figures: BTreeMap<String, f64>,
    ) -> Self {
        Self {
            id: id.into(),
            title: title.into(),
            intro: intro.into(),
            commands,
            table,
            figures,
            elapsed_s: 0.0,
            machine: String::new(),
            commit: String::new(),
        }
    }
}

/// The sections `ddafs report` knows, in the order it runs them.
pub const SECTIONS: &[&str] = &[
    "regression",
    "sensing",
    "fig9",
    "fig9-exact",
    "fig8-info",
    "ablation",
    "robot",
    "robot-random",
    "heldout",
    "faults",
    "plate6",
    "speed",
];

/// The sections cheap enough for CI's `ddafs report --check`.
pub const CHEAP_SECTIONS: &[&str] = &["regression", "sensing"];

fn err(reason: String) -> DdafsError {
    DdafsError::InvalidArgument {
        name: "report",
        reason,
    }
}

fn mm(v: f64) -> String {
    format!("{:.2}", v * 1e3)
}

fn deg(v: f64) -> String {
    format!("{:.2}", v.to_degrees())
}

/// The accuracy columns of a campaign cell.
fn accuracy_cells(c: &CellSummary) -> Vec<String> {
    vec![
        format!("{}/{}", c.successes, c.episodes),
        format!(
            "{} / {} / {}",
            mm(c.error_translation_m.median),
            mm(c.error_translation_m.p90),
            mm(c.error_translation_m.max)
        ),
        format!(
            "{} / {}",
            deg(c.error_yaw_rad.median),
            deg(c.error_yaw_rad.p90)
        ),
        format!("{:.2}", c.s2_sweeps.mean),
        format!(
            "{} ({}) / {}",
            c.converged, c.converged_wrong, c.inconsistent
        ),
    ]
}

const ACCURACY_HEADER: [&str; 5] = [
    "success",
    "error median / p90 / max (mm)",
    "yaw median / p90 (°)",
    "S2 sweeps (mean)",
    "converged (truth outside 3σ) / inconsistent",
];

fn record_cell(figures: &mut BTreeMap<String, f64>, key: &str, c: &CellSummary) {
    let mut put = |k: &str, v: f64| {
        figures.insert(format!("{key}.{k}"), v);
    };
    put("successes", c.successes as f64);
    put("episodes", c.episodes as f64);
    put("found", c.found as f64);
    put("error_median_mm", c.error_translation_m.median * 1e3);
    put("error_p90_mm", c.error_translation_m.p90 * 1e3);
    put("error_max_mm", c.error_translation_m.max * 1e3);
    put("yaw_median_deg", c.error_yaw_rad.median.to_degrees());
    put("yaw_p90_deg", c.error_yaw_rad.p90.to_degrees());
    put("s2_sweeps_mean", c.s2_sweeps.mean);
    put("converged", c.converged as f64);
    put("converged_wrong", c.converged_wrong as f64);
    put("inconsistent", c.inconsistent as f64);
    for k in ["collapse", "rejected", "lost"] {
        put(
            &format!("events.{k}"),
            c.events.get(k).copied().unwrap_or(0) as f64,
        );
    }
}

fn run(req: &CampaignRequest, progress: &(dyn Fn() + Sync)) -> Result<CampaignOutcome> {
    req.run(progress)
}

fn study(o: &CampaignOutcome) -> Result<&crate::campaign::CampaignSummary> {
    match o {
        CampaignOutcome::Study(s) => Ok(s),
        _ => Err(err("expected a simulation preset".into())),
    }
}

fn trials(o: &CampaignOutcome) -> Result<&crate::trials::TrialSummary> {
    match o {
        CampaignOutcome::Trials(t) => Ok(t),
        _ => Err(err("expected a robot preset".into())),
    }
}

/// A Fig. 8/9-style section: one row per cell with accuracy and compute per sweep.
fn study_section(
    id: &str,
    title: &str,
    intro: &str,
    req: CampaignRequest,
    progress: &(dyn Fn() + Sync),
) -> Result<Section> {
    let o = run(&req, progress)?;
    let s = study(&o)?;
    let mut header: Vec<String> = ["table", "particles", "mode"]
        .iter()
        .map(|h| h.to_string())
        .collect();
    header.extend(ACCURACY_HEADER.iter().map(|h| h.to_string()));
    header.push("S2 ms/sweep median".into());
    header.push("S1 ms/sweep median".into());
    let mut table = Table {
        header,
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    for c in &s.cells {
        let mut row = vec![
            format!("{} m", c.table_m),
            c.particles.to_string(),
            c.mode.clone(),
        ];
        row.extend(accuracy_cells(c));
        row.push(format!("{:.2}", c.sweep_compute_ms.median));
        row.push(format!("{:.3}", c.s1_sweep_compute_ms.median));
        table.rows.push(row);
        record_cell(
            &mut figures,
            &format!("{}m.{}.{}", c.table_m, c.particles, c.mode),
            c,
        );
    }
    Ok(Section::new(
        id,
        title,
        intro,
        vec![req.command_line()],
        table,
        figures,
    ))
}

fn ablation_section(
    id: &str,
    title: &str,
    intro: &str,
    req: CampaignRequest,
    progress: &(dyn Fn() + Sync),
) -> Result<Section> {
    let base = ddafs_core::TaskSpec::paper_rectangle(2000, false)?;
    let settings: BTreeMap<String, String> = ablations(&base)?
        .into_iter()
        .map(|a| (a.name.to_string(), a.setting.to_string()))
        .collect();
    let o = run(&req, progress)?;
    let s = study(&o)?;
    let mut header: Vec<String> = ["particles", "row", "what is switched off (task file)"]
        .iter()
        .map(|h| h.to_string())
        .collect();
    header.extend(ACCURACY_HEADER.iter().map(|h| h.to_string()));
    header.push("S2 ms/sweep median".into());
    let mut table = Table {
        header,
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    for c in &s.cells {
        let mut row = vec![
            c.particles.to_string(),
            c.mode.clone(),
            settings.get(&c.mode).cloned().unwrap_or_default(),
        ];
        row.extend(accuracy_cells(c));
        row.push(format!("{:.2}", c.sweep_compute_ms.median));
        table.rows.push(row);
        record_cell(&mut figures, &format!("{}.{}", c.particles, c.mode), c);
    }
    Ok(Section::new(
        id,
        title,
        intro,
        vec![req.command_line()],
        table,
        figures,
    ))
}

/// A configuration of the robot trials: a label and how the request differs.
struct RobotConfig {
    label: &'static str,
    sensor: Option<&'static str>,
    arm: &'static [&'static str],
    mode: &'static str,
    faults: &'static [&'static str],
}

const ROBOT_CONFIGS: &[RobotConfig] = &[
    RobotConfig {
        label: "arm at its defaults",
        sensor: None,
        arm: &[],
        mode: "ddafs",
        faults: &[],
    },
    RobotConfig {
        label: "arm at its defaults, the paper's filter",
        sensor: None,
        arm: &[],
        mode: "paper",
        faults: &[],
    },
    RobotConfig {
        label: "arm, friction μ = 0.5",
        sensor: None,
        arm: &["friction=0.5"],
        mode: "ddafs",
        faults: &[],
    },
    RobotConfig {
        label: "arm, kinematic error 3 mm",
        sensor: None,
        arm: &["kinematic_sigma=0.003"],
        mode: "ddafs",
        faults: &[],
    },
    RobotConfig {
        label: "arm, harsh faults",
        sensor: None,
        arm: &[],
        mode: "ddafs",
        faults: &["harsh"],
    },
    RobotConfig {
        label: "ideal sensor (noisy stop)",
        sensor: Some("ideal"),
        arm: &[],
        mode: "ddafs",
        faults: &[],
    },
];

fn robot_section(progress: &(dyn Fn() + Sync)) -> Result<Section> {
    let mut table = Table {
        header: [
            "sensor",
            "mode",
            "S2 policy",
            "successes of 27, seeds 1–10",
            "min / mean / max",
            "total",
            "mean S2 sweeps",
            "converged wrong",
        ]
        .iter()
        .map(|h| h.to_string())
        .collect(),
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    let mut commands = Vec::new();
    for cfg in ROBOT_CONFIGS {
        for policy in ["open-loop", "info"] {
            let mut per_seed = Vec::new();
            let mut sweeps = Vec::new();
            let mut wrong = 0;
            let mut template = None;
            for seed in ROBOT_SEEDS {
                let mut req = CampaignRequest::new("paper-robot");
                req.seed = seed;
                req.policy = Some(policy.into());
                req.sensor = cfg.sensor.map(|s| s.to_string());
                req.arm = cfg.arm.iter().map(|s| s.to_string()).collect();
                req.faults = cfg.faults.iter().map(|s| s.to_string()).collect();
                req.mode = Some(cfg.mode.into());
                let o = run(&req, progress)?;
                let t = trials(&o)?;
                let c = t
                    .cells
                    .first()
                    .ok_or_else(|| err("paper-robot ran no cell".into()))?;
                per_seed.push(c.summary.successes);
                sweeps.push(c.summary.s2_sweeps.mean);
                wrong += c.summary.converged_wrong;
                figures.insert(
                    format!("{}.{}.{}.seed{seed}.successes", cfg.label, cfg.mode, policy),
                    c.summary.successes as f64,
                );
                figures.insert(
                    format!(
                        "{}.{}.{}.seed{seed}.converged_wrong",
                        cfg.label, cfg.mode, policy
                    ),
                    c.summary.converged_wrong as f64,
                );
                if template.is_none() {
                    let mut r = req.clone();
                    r.seed = 0;
                    template = Some(r.command_line().replace(" --seed 0", " --seed S"));
                }
            }
            let n = per_seed.len() as f64;
            let min = per_seed.iter().min().copied().unwrap_or(0);
            let max = per_seed.iter().max().copied().unwrap_or(0);
            let total: usize = per_seed.iter().sum();
            table.rows.push(vec![
                cfg.label.into(),
                cfg.mode.into(),
                policy.into(),
                per_seed
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                format!("{min} / {:.1} / {max}", total as f64 / n),
                format!("{total}/{}", 27 * per_seed.len()),
                format!("{:.2}", sweeps.iter().sum::<f64>() / n),
                wrong.to_string(),
            ]);
            commands.push(format!("{}   (S = 1 … 10)", template.unwrap_or_default()));
        }
    }
    Ok(Section::new("robot", "The paper's robot trials over ten seeds", "`paper-robot`: 0.5 × 0.8 m table, uncertainty 0.5 m × 0.8 m × 180°, the 0.18 × 0.10 × 0.10 m box, 16 000 particles, 9 poses (3 positions × 3 yaws drawn from the seed) × 3 runs = 27 episodes per seed; success within 5 mm and 5°. The arm: 1 kHz guarded motion, 50 N stop, wrist FT noise 1 N / 0.02 N·m, bias, μ = 0.1, kinematic error 1 mm per axis, the line-of-action contact estimate, unless the row says otherwise; its cells run the arm task (`examples/tasks/rectangle-arm.toml`: contacts re-probed before they are taken, stop_sigma 4 mm, spurious_contact 0.05, covariance inflated 9×, 5 mm and 5° at 1.2 reported σ, up to 10 contacts), the ideal sensor's the paper task. The paper's Staubli RX90 got 23/27 (open-loop) and 25/27 (info-driven) in its single run. 'Converged wrong' counts, over the ten seeds, episodes that ended converged, with the consistency diagnostic silent, and the truth outside the estimate's 3σ ellipsoid.", commands, table, figures))
}

fn trial_rows_section(
    id: &str,
    title: &str,
    intro: &str,
    requests: Vec<CampaignRequest>,
    progress: &(dyn Fn() + Sync),
) -> Result<Section> {
    let mut header: Vec<String> = ["object", "sensor", "faults", "mode", "S2 policy"]
        .iter()
        .map(|h| h.to_string())
        .collect();
    header.extend(ACCURACY_HEADER.iter().map(|h| h.to_string()));
    let mut table = Table {
        header,
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    let mut commands = Vec::new();
    for req in requests {
        let o = run(&req, progress)?;
        let t = trials(&o)?;
        let faults = if req.faults.is_empty() {
            "none".to_string()
        } else {
            req.faults.join(" ")
        };
        for c in &t.cells {
            let f = if c.sensor == "arm" {
                faults.as_str()
            } else {
                "none"
            };
            let mut row = vec![
                c.label.clone(),
                c.sensor.clone(),
                f.to_string(),
                c.summary.mode.clone(),
                c.summary.policy.clone(),
            ];
            row.extend(accuracy_cells(&c.summary));
            table.rows.push(row);
            let key = format!(
                "{}.{}.{}.{}",
                c.label, c.sensor, c.summary.mode, c.summary.policy
            );
            let key = if f == "none" {
                key
            } else {
                format!("{key}.faults {f}")
            };
            record_cell(&mut figures, &key, &c.summary);
        }
        commands.push(req.command_line());
    }
    Ok(Section::new(id, title, intro, commands, table, figures))
}

/// Each fault of the arm alone at its `harsh` level, then the whole profile.
const FAULT_ROWS: &[(&str, &[&str])] = &[
    ("none", &[]),
    ("spikes", &["spike_rate=0.01"]),
    ("dropped samples", &["drop_probability=0.01"]),
    ("stale samples", &["stale_probability=0.01"]),
    (
        "bias drift",
        &[
            "force_drift=0.02",
            "torque_drift=0.0004",
            "force_walk=0.05",
            "torque_walk=0.001",
        ],
    ),
    ("saturation", &["force_range=130", "torque_range=10"]),
    ("noise bursts", &["burst_rate=0.05"]),
    (
        "late stop",
        &["late_stop_samples=10", "late_stop_probability=0.3"],
    ),
    ("kinematic error 3 mm", &["kinematic_sigma=0.003"]),
    ("harsh (all of them)", &["harsh"]),
];

/// Seeds of the faults table (`paper-robot` on each: 81 episodes per cell).
const FAULT_SEEDS: std::ops::RangeInclusive<u64> = 1..=3;

fn faults_section(progress: &(dyn Fn() + Sync)) -> Result<Section> {
    let paper_task = ddafs_core::TaskSpec::from_toml_str(ddafs_core::task::PAPER_RECTANGLE_TOML)?;
    let mut table = Table {
        header: [
            "fault (harsh level)",
            "robust (arm task), successes of 27 per seed",
            "total",
            "converged wrong",
            "without (paper task), successes of 27 per seed",
            "total",
            "converged wrong",
        ]
        .iter()
        .map(|h| h.to_string())
        .collect(),
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    let mut commands = Vec::new();
    for (label, faults) in FAULT_ROWS {
        let mut row = vec![(*label).to_string()];
        for robust in [true, false] {
            let mut per_seed = Vec::new();
            let mut wrong = 0;
            let mut template = String::new();
            for seed in FAULT_SEEDS {
                let mut req = CampaignRequest::new("paper-robot");
                req.seed = seed;
                req.mode = Some("ddafs".into());
                req.faults = faults.iter().map(|s| s.to_string()).collect();
                if !robust {
                    req.task = Some(("examples/tasks/rectangle.toml".into(), paper_task.clone()));
                    // Every stop is a contact, as in the paper.
                    req.arm = vec!["profile_fraction=0".into()];
                }
                let o = run(&req, progress)?;
                let t = trials(&o)?;
                let c = t
                    .cells
                    .first()
                    .ok_or_else(|| err("paper-robot ran no cell".into()))?;
                per_seed.push(c.summary.successes);
                wrong += c.summary.converged_wrong;
                figures.insert(
                    format!(
                        "{label}.{}.seed{seed}.successes",
                        if robust { "robust" } else { "paper-task" }
                    ),
                    c.summary.successes as f64,
                );
                if template.is_empty() {
                    let mut r = req.clone();
                    r.seed = 0;
                    template = r.command_line().replace(" --seed 0", " --seed S");
                }
            }
            let total: usize = per_seed.iter().sum();
            row.push(
                per_seed
                    .iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            );
            row.push(format!("{total}/{}", 27 * per_seed.len()));
            row.push(wrong.to_string());
            commands.push(format!("{template}   (S = 1 … 3)"));
        }
        table.rows.push(row);
    }
    Ok(Section::new("faults", "Force-torque faults, each alone and together, with the robust task and without", "`paper-robot` (27 episodes per seed, seeds 1–3, open-loop S2, ddafs mode) with each simulated fault of the arm alone at its `harsh` level (docs/faults.md), then the whole `harsh` profile; 'robust' is the arm task (`examples/tasks/rectangle-arm.toml`: contacts re-probed before they are taken, stop_sigma 4 mm, the spurious-contact mixture ε = 0.05, covariance inflated 9×, 5 mm and 5° at 1.2 reported σ, up to 10 contacts) on the arm with its stop-profile check (a stop whose force does not last is thrown away), 'without' the paper task (`--task examples/tasks/rectangle.toml`) on the arm without the check (`--arm profile_fraction=0`: every stop is a contact). 'Converged wrong' counts episodes that ended converged, with the consistency diagnostic silent, and the truth outside the estimate's 3σ ellipsoid.", commands, table, figures))
}

/// Arm settings of the sensing-statistics rows.
/// The rows of the sensing table: a label, arm settings and fault settings (`--arm`,
/// `--faults`).
type SensingRow = (
    &'static str,
    &'static [&'static str],
    &'static [&'static str],
);

const SENSING_ROWS: &[SensingRow] = &[
    ("defaults (line of action, μ 0.1)", &[], &[]),
    ("line of action, friction 0", &["friction=0"], &[]),
    ("line of action, friction 0.5", &["friction=0.5"], &[]),
    ("frictionless estimate, μ 0.1", &["line_of_action=0"], &[]),
    (
        "frictionless estimate, friction 0.5",
        &["line_of_action=0", "friction=0.5"],
        &[],
    ),
    (
        "line of action, kinematic error 3 mm",
        &["kinematic_sigma=0.003"],
        &[],
    ),
    ("line of action, harsh faults", &[], &["harsh"]),
];

/// The 6-DOF campaign: the plate task with the exact models and with the distance grid on
/// the ideal sensor (noisy stop), and with the exact stop.
fn plate6_section(progress: &(dyn Fn() + Sync)) -> Result<Section> {
    let mut table = Table {
        header: [
            "task",
            "sensor",
            "success (5 mm, 5°)",
            "converged",
            "converged outside 5 mm / 5°",
            "error median / max (mm)",
            "rotation median / max (°)",
            "sweeps (of S3)",
            "S3 time per sweep, median (ms)",
        ]
        .iter()
        .map(|h| h.to_string())
        .collect(),
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    let mut commands = Vec::new();
    // (task, sensor, arm settings, the row's label for them)
    for (task, sensor, arm, label) in [
        ("plate-6dof", "ideal", &[][..], ""),
        ("plate-6dof-grid", "ideal", &[][..], ""),
        ("plate-6dof", "ideal-exact", &[][..], ""),
        ("plate-6dof-info", "ideal", &[][..], ""),
        ("plate-6dof", "arm", &[][..], ""),
        ("plate-6dof-arm", "arm", &[][..], ""),
        ("plate-6dof-arm", "arm", &["friction=0.5"][..], " μ 0.5"),
        (
            "plate-6dof-arm",
            "arm",
            &["friction_cone=0"][..],
            " raw line of action",
        ),
    ] {
        let mut req = CampaignRequest::new("plate-6dof");
        if task != "plate-6dof" {
            req.task = Some((
                format!("examples/tasks/{task}.toml"),
                ddafs_core::TaskSpec::builtin(task)?,
            ));
        }
        if sensor != "ideal" {
            req.sensor = Some(sensor.into());
        }
        req.arm = arm.iter().map(|a| a.to_string()).collect();
        let sensor = format!("{sensor}{label}");
        commands.push(req.command_line());
        let crate::request::CampaignOutcome::Plate6(p) = req.run(progress)? else {
            return Err(err("plate-6dof gave no 6-DOF summary".into()));
        };
        table.rows.push(vec![
            task.into(),
            sensor.clone(),
            format!("{}/{}", p.successes, p.episodes),
            p.converged.to_string(),
            p.converged_wrong.to_string(),
            format!("{} / {}", mm(p.median_translation), mm(p.max_translation)),
            format!("{} / {}", deg(p.median_rotation), deg(p.max_rotation)),
            format!("{:.1} ({:.1})", p.mean_sweeps, p.mean_s3_sweeps),
            format!("{:.1}", p.median_s3_sweep_s * 1e3),
        ]);
        let key = format!("{task}.{sensor}");
        figures.insert(format!("{key}.successes"), p.successes as f64);
        figures.insert(format!("{key}.converged"), p.converged as f64);
        figures.insert(format!("{key}.converged_wrong"), p.converged_wrong as f64);
        figures.insert(format!("{key}.median_mm"), p.median_translation * 1e3);
        figures.insert(format!("{key}.median_deg"), p.median_rotation.to_degrees());
        figures.insert(format!("{key}.mean_sweeps"), p.mean_sweeps);
    }
    Ok(Section::new(
        "plate6",
        "6-DOF: the plate task on an off-centre V-block",
        "`plate-6dof`: a 0.16 × 0.10 × 0.10 m V-block (a 50 mm wide, 25 mm deep groove 30 mm off centre: non-convex, no rotational symmetry, its footprint a rectangle) on a support plate raised and tilted with it, at 100 random poses: x, y and yaw as `paper-robot-random` (0.5 × 0.8 m table, yaw over 180°), z uniform in ±10 mm, roll and pitch in ±3°. Sensors: the 3-D ideal sensor (σ_P = 5 mm per axis, σ_n = 6°, the arm's stop error in 3-D unless `ideal-exact`), and the arm (1 kHz guarded motion, 50 N stop, its penalty contact against the mesh and the plate, wrist FT noise and bias, kinematic error 1 mm per axis, μ = 0.1 unless stated) with its friction-bounded 3-D contact estimate (bound 0.5) or, 'raw line of action', the planar arm's estimate. `plate-6dof-arm` is `plate-6dof` with σ_n = 12° for the arm's normals; `plate-6dof-info` chooses S3's probes by Eq. 1 (the features' and one per planar face of the mesh, the gain from 256 particles) instead of their order. Success: within 5 mm (3-D distance of the origins) and 5° (geodesic). 'Converged outside' counts episodes that ended converged and missed 5 mm / 5°. S3 time is the estimator's wall time per S3 sweep with two episodes running at once on the two cores.",
        commands,
        table,
        figures,
    ))
}

fn sensing_section() -> Result<Section> {
    let shape = ddafs_core::ConvexPolygon::rectangle(0.18, 0.10)?;
    let mut table = Table {
        header: [
            "arm",
            "contacts",
            "point RMS per axis (mm)",
            "point along the normal, mean ± sd (mm)",
            "normal RMS / p90 (°)",
            "edge contacts: vs nearest face (° RMS)",
            "stop past the first touch (mm, mean)",
        ]
        .iter()
        .map(|h| h.to_string())
        .collect(),
        rows: Vec::new(),
    };
    let mut figures = BTreeMap::new();
    let mut commands = Vec::new();
    for (label, arm, faults) in SENSING_ROWS {
        let mut cfg = ArmConfig::default();
        let arm: Vec<String> = arm.iter().map(|s| s.to_string()).collect();
        let faults: Vec<String> = faults.iter().map(|s| s.to_string()).collect();
        cfg.apply(&arm)?;
        cfg.faults.apply(&faults)?;
        let s = sensing_errors(&cfg, &shape, 0.10, 0.0125, 2000, 1)?;
        table.rows.push(vec![
            (*label).into(),
            s.contacts.to_string(),
            mm(s.point_rms_per_axis),
            format!(
                "{:+.2} ± {:.2}",
                s.point_normal_mean * 1e3,
                s.point_normal_std * 1e3
            ),
            format!("{} / {}", deg(s.normal_rms), deg(s.normal_p90)),
            format!(
                "{} ({} contacts)",
                deg(s.edge_face_deviation_rms),
                s.edge_contacts
            ),
            mm(s.mean_stop_depth),
        ]);
        let mut put = |k: &str, v: f64| {
            figures.insert(format!("{label}.{k}"), v);
        };
        put("contacts", s.contacts as f64);
        put("point_rms_mm", s.point_rms_per_axis * 1e3);
        put("point_normal_mean_mm", s.point_normal_mean * 1e3);
        put("normal_rms_deg", s.normal_rms.to_degrees());
        put("normal_p90_deg", s.normal_p90.to_degrees());
        put("stop_depth_mm", s.mean_stop_depth * 1e3);
        let mut c = "ddafs sensing-stats --contacts 2000".to_string();
        for a in &arm {
            c += &format!(" --arm {a}");
        }
        for f in &faults {
            c += &format!(" --faults {f}");
        }
        commands.push(c);
    }
    Ok(Section::new("sensing", "The arm's contact estimates against the truth", "`ddafs sensing-stats`: 2000 random sweeps at a 0.18 × 0.10 × 0.10 m box (a random point on a random face, approach up to ±60° off the normal), seed 1; truth = the simulator's contact when the stop fired. The ideal sensor's default stop error (`StopError::default`, kinematic 1 mm per axis and 1.4 mm past the touch) is the 'stop past the first touch' of the defaults row and the arm's `kinematic_sigma`.", commands, table, figures))
}

fn duration(ns: f64) -> String {
    if ns >= 1e6 {
        format!("{:.2} ms", ns / 1e6)
    } else if ns >= 1e3 {
        format!("{:.1} µs", ns / 1e3)
    } else {
        format!("{ns:.0} ns")
    }
}

/// The criterion medians found under `dir` (criterion's output, `target/criterion` after
/// `cargo bench -p ddafs-benches`), one row per benchmark, sorted by id. Timings are not
/// figures: `--check` never compares them.
pub fn speed_section(dir: &std::path::Path) -> Result<Section> {
    fn walk(d: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(d) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.file_name().is_some_and(|n| n == "new") {
                    out.push(p);
                } else if p.file_name().is_some_and(|n| n != "base" && n != "report") {
                    walk(&p, out);
                }
            }
        }
    }
    let mut dirs = Vec::new();
    walk(dir, &mut dirs);
    let mut rows = Vec::new();
    for d in dirs {
        let read = |f: &str| -> Option<serde_json::Value> {
            serde_json::from_str(&std::fs::read_to_string(d.join(f)).ok()?).ok()
        };
        let (Some(b), Some(e)) = (read("benchmark.json"), read("estimates.json")) else {
            continue;
        };
        let id = b["full_id"].as_str().unwrap_or("?").to_string();
        let (Some(med), Some(lo), Some(hi)) = (
            e["median"]["point_estimate"].as_f64(),
            e["median"]["confidence_interval"]["lower_bound"].as_f64(),
            e["median"]["confidence_interval"]["upper_bound"].as_f64(),
        ) else {
            continue;
        };
        rows.push(vec![
            id,
            duration(med),
            format!("{} – {}", duration(lo), duration(hi)),
        ]);
    }
    if rows.is_empty() {
        return Err(err(format!(
            "no criterion results under {}; run `cargo bench -p ddafs-benches` first",
            dir.display()
        )));
    }
    rows.sort();
    Ok(Section::new("speed", "Speed: criterion medians per sweep", "Criterion (release profile; this table: 0.5 s warm-up and 2 s of measurement per benchmark, the command below; plain `cargo bench -p ddafs-benches` uses each bench's own longer settings and also runs the `record` group); the median and its 95% confidence interval of each benchmark, read from criterion's output. Group names: `pf-update` (S2's particle update, Eq. 10–15, per sweep), `grid-update` (S1's grid, Eq. 5–9), `area-kernel` (Eq. 10 on 16 000 poses), `info-gain` (Eq. 2), `arm-sweep` (the simulated 1 kHz arm), `record` (MCAP), `s2-sweep` (S2's sweeps of simulated episodes replayed through the Localizer, plan and update, resample-move included, per sweep; modes `ddafs` (the default task: the KLD-adaptive count, at least 4000), `ddafs-fixed` (the fixed count, above 4000 only) and `paper`, docs/speed.md), `s3-update` (the 6-DOF particle belief on a 996-triangle mesh, 16 000 particles: contact, no-contact and one resample-move step; docs/mesh.md). Repeated runs on this shared 2-core VM vary by about ±20%, and by up to 3× when other work shares the cores (the load average is printed with the table's run in docs/speed.md).", vec![
            "cargo bench -p ddafs-benches --bench pf_update --bench grid_update --bench area_kernel --bench info_gain --bench arm_sweep --bench localizer --bench s2_sweep --bench s3_update -- --warm-up-time 0.5 --measurement-time 2".into(),
            "ddafs report --only speed".into(),
        ], Table {
            header: vec!["benchmark".into(), "median".into(), "95% interval".into()],
            rows,
        }, BTreeMap::new()))
}

/// Runs one section by name. `progress` is called once per finished episode. The `speed`
/// section reads criterion's output from `target/criterion` ([`speed_section`]).
pub fn run_section(id: &str, progress: &(dyn Fn() + Sync)) -> Result<Section> {
    let t0 = std::time::Instant::now();
    let mut s = match id {
        "speed" => speed_section(std::path::Path::new("target/criterion"))?,
        "regression" => {
            let mut req = CampaignRequest::new("ablation");
            req.particles = vec![2000];
            req.episodes = 30;
            ablation_section(
                id,
                "Regression check: the ablation at 2000 particles, 30 episodes",
                "The small campaign CI re-runs (`ddafs report --check`): each departure from the paper switched off alone, ideal sensor with its default (noisy) stop, 1 m table, σ_P = 5 mm, σ_n = 6°, open-loop S2.",
                req,
                progress,
            )?
        }
        "sensing" => sensing_section()?,
        "fig9" => study_section(
            id,
            "The paper's Fig. 8 / Fig. 9 study (ideal sensor, noisy stop)",
            "0.25 × 0.15 m rectangle, 180° orientation uncertainty, the ideal sensor (σ_P = 5 mm per axis, σ_n = 6°) whose stop carries the arm's stop error (kinematic 1 mm per axis, 1.4 mm past the first touch: the default sensor `ideal`), open-loop S2, 100 episodes per cell, success within 5 mm and 5°. Compute is the estimator's wall time per sweep with two episodes running at once on the machine's two cores.",
            CampaignRequest::new("paper-fig9"),
            progress,
        )?,
        "fig9-exact" => {
            let mut req = CampaignRequest::new("paper-fig9");
            req.sensor = Some("ideal-exact".into());
            study_section(
                id,
                "The same study with the paper's exact stop (ideal-exact)",
                "As `fig9`, but the ideal sensor reports the exact first-touch position of every stop (`--sensor ideal-exact`), as the paper's Matlab study does. ddafs mode's stop-position evidence then reads a noise-free channel; these rows are labelled as such wherever they are cited.",
                req,
                progress,
            )?
        }
        "fig8-info" => {
            let mut req = CampaignRequest::new("paper-fig8");
            req.policy = Some("info".into());
            req.mode = Some("ddafs".into());
            study_section(
                id,
                "Fig. 8 with the information-driven S2 policy",
                "As `fig9` on the 1 m table (ideal sensor, noisy stop), ddafs mode, S2 choosing its sweeps by Eq. 1 (planning included in the compute).",
                req,
                progress,
            )?
        }
        "ablation" => ablation_section(
            id,
            "Ablation: each departure from the paper switched off alone",
            "`paper-fig8`'s scenes (1 m table, ideal sensor with its default noisy stop, open-loop S2, 100 episodes), ddafs's task with one departure switched off through its task-file field, then all of them (the paper's filter).",
            CampaignRequest::new("ablation"),
            progress,
        )?,
        "robot" => robot_section(progress)?,
        "faults" => faults_section(progress)?,
        "plate6" => plate6_section(progress)?,
        "robot-random" => {
            let mut reqs = Vec::new();
            for faults in [false, true] {
                for p in ["open-loop", "info"] {
                    let mut r = CampaignRequest::new("paper-robot-random");
                    r.episodes = 200;
                    r.policy = Some(p.into());
                    if faults {
                        r.faults = vec!["harsh".into()];
                    }
                    reqs.push(r);
                }
            }
            trial_rows_section(
                id,
                "The robot box at 200 random poses",
                "`paper-robot-random`: the paper-robot box and table at 200 random poses, the arm at its defaults (then with the `harsh` faults: the rows are in the order of the commands), the arm task, 16 000 particles, ddafs mode.",
                reqs,
                progress,
            )?
        }
        "heldout" => {
            let reqs = ["open-loop", "info"]
                .iter()
                .map(|p| {
                    let mut r = CampaignRequest::new("robot-heldout");
                    r.policy = Some((*p).into());
                    r
                })
                .collect();
            trial_rows_section(
                id,
                "Held-out prisms",
                "`robot-heldout`: three boxes and a hexagonal prism the task was not tuned on, the robot table, 100 random poses per object (the same poses for both sensors), ddafs mode, the ideal sensor (noisy stop) and the arm at its defaults.",
                reqs,
                progress,
            )?
        }
        other => {
            return Err(err(format!(
                "unknown section {other:?}; known: {}",
                SECTIONS.join(", ")
            )))
        }
    };
    s.elapsed_s = t0.elapsed().as_secs_f64();
    Ok(s)
}

/// A figure that `--check` found different from the committed one.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// The figure's name.
    pub figure: String,
    /// The committed value (`None`: not committed).
    pub committed: Option<f64>,
    /// The value now (`None`: no longer produced).
    pub now: Option<f64>,
}

/// Compares a section's figures with the committed ones, within
/// [`CHECK_RELATIVE_TOLERANCE`]; every figure on either side must be on the other.
pub fn compare(committed: &Section, now: &Section) -> Vec<Mismatch> {
    let mut out = Vec::new();
    for (k, &a) in &committed.figures {
        match now.figures.get(k) {
            Some(&b)
                if (a - b).abs() <= CHECK_RELATIVE_TOLERANCE * a.abs().max(b.abs()).max(1e-9) => {}
            b => out.push(Mismatch {
                figure: k.clone(),
                committed: Some(a),
                now: b.copied(),
            }),
        }
    }
    for (k, &b) in &now.figures {
        if !committed.figures.contains_key(k) {
            out.push(Mismatch {
                figure: k.clone(),
                committed: None,
                now: Some(b),
            });
        }
    }
    out
}

/// The section as a Markdown page: heading, what it measures, the commands, the table, and
/// where and when it ran.
pub fn markdown(s: &Section) -> String {
    let mut m = format!("## {}\n\n{}\n\n", s.title, s.intro);
    m += "Produced by:\n\n```sh\n";
    for c in &s.commands {
        m += c;
        m += "\n";
    }
    m += "```\n\n";
    m += &s.table.markdown();
    m += &format!(
        "\nGenerated by `ddafs report --only {}` on {}, commit {}, in {:.0} s. Accuracy figures are reproducible from the seeds on any thread count (`ddafs report --check --only {}` compares them with `{}.json`); compute times vary by about ±20% between runs on this machine.\n",
        s.id, s.machine, s.commit, s.elapsed_s, s.id, s.id
    );
    m
}

/// The machine, read from `/proc` where it exists: CPU model, cores, memory.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let mem = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| format!(", {:.0} GiB", kb / 1024.0 / 1024.0))
        .unwrap_or_default();
    format!("{cores} × {cpu}{mem}")
}

/// The markers between which `ddafs report` rewrites the README's headline table.
pub const HEADLINE_BEGIN: &str =
    "<!-- ddafs report: headline (generated; edit crates/ddafs-sim/src/report.rs) -->";
/// The end marker of the headline block.
pub const HEADLINE_END: &str = "<!-- /ddafs report -->";

fn fig(sections: &BTreeMap<String, Section>, id: &str, key: &str) -> Option<f64> {
    sections.get(id).and_then(|s| s.figures.get(key)).copied()
}

/// The README's headline table, from whichever of the `fig9`, `fig9-exact`, `robot` and
/// `robot-random` sections are given (rows whose section is missing are left out), then
/// the `faults` section's table, if given.
pub fn headline(sections: &BTreeMap<String, Section>) -> String {
    let mut t = Table {
        header: [
            "study (details: docs/results/)",
            "ddafs",
            "the paper's filter",
            "the paper reports",
        ]
        .iter()
        .map(|h| h.to_string())
        .collect(),
        rows: Vec::new(),
    };
    let pct = |v: Option<f64>, n: Option<f64>| match (v, n) {
        (Some(v), Some(n)) => format!("{v:.0}/{n:.0}"),
        _ => "—".into(),
    };
    for (id, label) in [
        (
            "fig9",
            "Fig. 8/9, 16 000 particles, ideal sensor (noisy stop), 1 m / 2 m table",
        ),
        (
            "fig9-exact",
            "the same, exact stop (`ideal-exact`, the paper's sensor)",
        ),
    ] {
        if !sections.contains_key(id) {
            continue;
        }
        let cell = |t: &str, mode: &str| {
            let k = format!("{t}m.16000.{mode}");
            pct(
                fig(sections, id, &format!("{k}.successes")),
                fig(sections, id, &format!("{k}.episodes")),
            )
        };
        t.rows.push(vec![
            format!("[{label}]({id}.md)"),
            format!("{} / {}", cell("1", "ddafs"), cell("2", "ddafs")),
            format!("{} / {}", cell("1", "paper"), cell("2", "paper")),
            "errors \"within σ_P\"".into(),
        ]);
    }
    if let Some(s) = sections.get("robot") {
        for (label, policy, paper) in [
            ("arm at its defaults", "open-loop", "23/27"),
            ("arm at its defaults", "info", "25/27"),
            ("arm, friction μ = 0.5", "open-loop", "—"),
            ("arm, friction μ = 0.5", "info", "—"),
            ("arm, kinematic error 3 mm", "open-loop", "—"),
            ("arm, harsh faults", "open-loop", "—"),
            ("arm, harsh faults", "info", "—"),
        ] {
            let range = |mode: &str| {
                let v: Vec<f64> = ROBOT_SEEDS
                    .filter_map(|seed| {
                        s.figures
                            .get(&format!("{label}.{mode}.{policy}.seed{seed}.successes"))
                            .copied()
                    })
                    .collect();
                if v.is_empty() {
                    return "—".to_string();
                }
                let min = v.iter().copied().fold(f64::INFINITY, f64::min);
                let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                format!("{min:.0}–{max:.0} of 27 (mean {mean:.1})")
            };
            let paper_mode = if label == "arm at its defaults" {
                let base = "arm at its defaults, the paper's filter";
                let v: Vec<f64> = ROBOT_SEEDS
                    .filter_map(|seed| {
                        s.figures
                            .get(&format!("{base}.paper.{policy}.seed{seed}.successes"))
                            .copied()
                    })
                    .collect();
                if v.is_empty() {
                    "—".to_string()
                } else {
                    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
                    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    format!("{min:.0}–{max:.0} of 27")
                }
            } else {
                "—".to_string()
            };
            t.rows.push(vec![
                format!("[robot trials, {label}, {policy}, seeds 1–10](robot.md)"),
                range("ddafs"),
                paper_mode,
                paper.into(),
            ]);
        }
    }
    if sections.contains_key("plate6") {
        for (key, label) in [
            (
                "plate-6dof.ideal",
                "6-DOF plate task, off-centre V-block, z ±10 mm, roll/pitch ±3°, ideal sensor (noisy stop)",
            ),
            (
                "plate-6dof-grid.ideal",
                "the same with the 2 mm distance grid (`plate-6dof-grid`)",
            ),
            (
                "plate-6dof-arm.arm",
                "the same with the arm (`plate-6dof-arm`, μ 0.1)",
            ),
            (
                "plate-6dof-arm.arm μ 0.5",
                "the same with the arm at μ 0.5",
            ),
        ] {
            t.rows.push(vec![
                format!("[{label}](plate6.md)"),
                format!(
                    "{} of 100",
                    fig(sections, "plate6", &format!("{key}.successes"))
                        .map_or("—".into(), |v| format!("{v:.0}"))
                ),
                "—".into(),
                "— (beyond the paper)".into(),
            ]);
        }
    }
    if let Some(s) = sections.get("robot-random") {
        for (policy, faults) in [
            ("open-loop", ""),
            ("info", ""),
            ("open-loop", ".faults harsh"),
            ("info", ".faults harsh"),
        ] {
            let k = format!("box 0.18x0.10x0.10.arm.ddafs.{policy}{faults}");
            t.rows.push(vec![
                format!(
                    "[robot box, 200 random poses, arm{}, {policy}](robot-random.md)",
                    if faults.is_empty() {
                        ""
                    } else {
                        " with the harsh faults"
                    }
                ),
                pct(
                    s.figures.get(&format!("{k}.successes")).copied(),
                    s.figures.get(&format!("{k}.episodes")).copied(),
                ),
                "—".into(),
                "—".into(),
            ]);
        }
    }
    let mut m = t.markdown();
    m = m.replace("](", "](docs/results/");
    if let Some(f) = sections.get("faults") {
        // Each fault alone and the harsh profile, with the robust (arm) task and without.
        m += "\n[Each force-torque fault alone and the `harsh` profile](docs/results/faults.md) \
              (`paper-robot`, seeds 1–3, open-loop): 'robust' is the arm task, 'without' the \
              paper task; 'converged wrong' is the truth outside the 3σ ellipsoid of a \
              \"converged\" estimate.\n\n";
        m += &f.table.markdown();
    }
    m
}

/// Replaces the block between [`HEADLINE_BEGIN`] and [`HEADLINE_END`] in `readme` with
/// `block`. Errors if the markers are missing.
pub fn splice_headline(readme: &str, block: &str) -> Result<String> {
    splice_block(readme, HEADLINE_BEGIN, block)
}

/// What every begin marker of a generated README block starts with.
const REPORT_MARKER: &str = "<!-- ddafs report:";

/// The marker of the README's copy of the `plate6` section's table (ended by
/// [`HEADLINE_END`]), which `ddafs report` rewrites when the README has it.
pub const PLATE6_BEGIN: &str =
    "<!-- ddafs report: plate6 (generated from docs/results/plate6.json) -->";

/// Replaces the block between `begin` and the next [`HEADLINE_END`] in `readme` with
/// `block`. Errors if the markers are missing.
pub fn splice_block(readme: &str, begin: &str, block: &str) -> Result<String> {
    let a = readme
        .find(begin)
        .ok_or_else(|| err(format!("README has no line {begin:?}")))?;
    let b = readme[a..]
        .find(HEADLINE_END)
        .map(|b| a + b)
        .ok_or_else(|| {
            err(format!(
                "README has no line {HEADLINE_END:?} after {begin:?}"
            ))
        })?;
    // Another block's begin marker before this one's end: this one lost its end marker,
    // and splicing would swallow the other block.
    if readme[a + begin.len()..b].contains(REPORT_MARKER) {
        return Err(err(format!(
            "README's block {begin:?} has no {HEADLINE_END:?} before the next block"
        )));
    }
    Ok(format!("{}{begin}\n{block}{}", &readme[..a], &readme[b..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(figures: &[(&str, f64)]) -> Section {
        Section {
            id: "x".into(),
            title: "t".into(),
            intro: "i".into(),
            commands: vec!["ddafs campaign --preset paper-fig8".into()],
            table: Table {
                header: vec!["a".into(), "b".into()],
                rows: vec![vec!["1".into(), "2".into()]],
            },
            figures: figures.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            elapsed_s: 1.0,
            machine: "m".into(),
            commit: "c".into(),
        }
    }

    #[test]
    fn compare_finds_changed_missing_and_new_figures() {
        let a = section(&[("s", 27.0), ("e", 1.25), ("gone", 1.0)]);
        let mut b = section(&[("s", 26.0), ("e", 1.25 * (1.0 + 1e-9)), ("new", 2.0)]);
        let m = compare(&a, &b);
        let names: Vec<&str> = m.iter().map(|x| x.figure.as_str()).collect();
        assert_eq!(names, ["gone", "s", "new"]);
        assert_eq!(m[1].committed, Some(27.0));
        assert_eq!(m[1].now, Some(26.0));
        b.figures = a.figures.clone();
        assert!(compare(&a, &b).is_empty());
    }

    #[test]
    fn sections_round_trip_through_json_and_render() {
        let s = section(&[("s", 27.0)]);
        let j = serde_json::to_string(&s).unwrap();
        let back: Section = serde_json::from_str(&j).unwrap();
        assert_eq!(back, s);
        let md = markdown(&s);
        assert!(md.contains("| a | b |\n|---|---|\n| 1 | 2 |"), "{md}");
        assert!(md.contains("ddafs campaign --preset paper-fig8"));
        assert!(md.contains("commit c"));
    }

    #[test]
    fn the_headline_block_is_spliced_between_its_markers() {
        let readme = format!("intro\n{HEADLINE_BEGIN}\nold table\n{HEADLINE_END}\nrest\n");
        let out = splice_headline(&readme, "new table\n").unwrap();
        assert_eq!(
            out,
            format!("intro\n{HEADLINE_BEGIN}\nnew table\n{HEADLINE_END}\nrest\n")
        );
        assert!(splice_headline("no markers", "x").is_err());
        // Two blocks: each ends at its own end marker.
        let two = format!(
            "a\n{PLATE6_BEGIN}\nold 6\n{HEADLINE_END}\nb\n{HEADLINE_BEGIN}\nold h\n{HEADLINE_END}\nc\n"
        );
        let out = splice_block(&two, PLATE6_BEGIN, "new 6\n").unwrap();
        assert_eq!(
            out,
            format!("a\n{PLATE6_BEGIN}\nnew 6\n{HEADLINE_END}\nb\n{HEADLINE_BEGIN}\nold h\n{HEADLINE_END}\nc\n")
        );
        let out = splice_headline(&out, "new h\n").unwrap();
        assert!(out.contains("new 6") && out.contains("new h") && !out.contains("old"));
        assert!(splice_block("a\n<!-- /ddafs report -->\n", PLATE6_BEGIN, "x").is_err());
        // A block that lost its end marker does not swallow the next one.
        let lost =
            format!("a\n{PLATE6_BEGIN}\nold 6\nb\n{HEADLINE_BEGIN}\nold h\n{HEADLINE_END}\n");
        assert!(splice_block(&lost, PLATE6_BEGIN, "x").is_err());
        let mut sections = BTreeMap::new();
        let mut f = section(&[
            ("1m.16000.ddafs.successes", 95.0),
            ("1m.16000.ddafs.episodes", 100.0),
            ("2m.16000.ddafs.successes", 96.0),
            ("2m.16000.ddafs.episodes", 100.0),
        ]);
        f.id = "fig9".into();
        sections.insert("fig9".to_string(), f);
        let h = headline(&sections);
        assert!(h.contains("95/100 / 96/100"), "{h}");
        assert!(h.contains("(docs/results/fig9.md)"), "{h}");
        assert!(!h.contains("faults.md"), "{h}");
        // The faults table follows the headline when its section is given.
        let mut faults = section(&[]);
        faults.id = "faults".into();
        faults.table = Table {
            header: vec!["fault".into(), "robust".into()],
            rows: vec![vec!["spikes".into(), "80/81".into()]],
        };
        sections.insert("faults".to_string(), faults);
        let h = headline(&sections);
        assert!(
            h.contains("| spikes | 80/81 |") && h.contains("(docs/results/faults.md)"),
            "{h}"
        );
    }

    #[test]
    fn unknown_sections_are_refused_by_name() {
        let e = run_section("fig10", &|| {}).unwrap_err().to_string();
        assert!(e.contains("\"fig10\"") && e.contains("ablation"), "{e}");
    }
}

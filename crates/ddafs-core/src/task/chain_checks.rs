//! The checks of a task's chain of subtasks that [`TaskSpec::validate`] applies beyond
//! each subtask's own fields: the table's subtasks (`table-edges`, `support-plane`) and
//! their `[table]` prior, which DOFs each estimator can hold, and triggers that could never
//! fire. Errors name the field.

use super::spec::{
    spec_error, Dof, EstimatorSpec, GeometricModel, MotionSpec, PolicySpec, StopRule, SubtaskSpec,
    TableChoice, TableEdge, TaskSpec, Trigger,
};
use crate::error::Result;
use crate::math::Real;

/// The most touches per side and probes of the top a table subtask plans.
pub const MAX_TABLE_TOUCHES: usize = 16;

/// Checks the task's table subtasks (its first `tables`) and its `[table]` prior.
pub(crate) fn validate_table_part(spec: &TaskSpec, tables: usize) -> Result<()> {
    if let Some(i) = (tables..spec.subtasks.len()).find(|&i| spec.subtasks[i].model.is_table()) {
        return Err(spec_error(
            &format!("subtasks[{i}].model"),
            format!(
                "{:?}: the table's subtasks come first, before the object's ({:?} precedes it)",
                spec.subtasks[i].model,
                spec.subtasks[i - 1].name
            ),
        ));
    }
    // A joint `table` subtask estimates the table's pose and top together: it is the
    // table's one subtask, first.
    if let Some(i) = (0..tables).find(|&i| spec.subtasks[i].model == GeometricModel::Table) {
        if i > 0 {
            return Err(spec_error(
                &format!("subtasks[{i}].model"),
                format!(
                    "Table: a joint table subtask comes first, and alone: it estimates the table's pose and top together ({:?} precedes it)",
                    spec.subtasks[i - 1].name
                ),
            ));
        }
        if tables > 1 {
            return Err(spec_error(
                "subtasks[1].model",
                format!(
                    "{:?}: the joint table subtask before it already estimates the table's pose and top; it is the table's one subtask",
                    spec.subtasks[1].model
                ),
            ));
        }
    }
    let table_dofs = spec.dofs.iter().any(|d| d.is_table());
    match (&spec.table, table_dofs) {
        (Some(t), true) => t.validate("table")?,
        (None, true) => {
            return Err(spec_error(
                "table",
                "the task's dofs hold the table's pose (table_x, table_y, table_yaw): give its prior range, [table] x, y and yaw_deg".into(),
            ))
        }
        (Some(_), false) => {
            return Err(spec_error(
                "table",
                "applies when the task's dofs hold table_x, table_y or table_yaw".into(),
            ))
        }
        (None, false) => {}
    }
    if tables == 0 {
        return Ok(());
    }
    if !spec.is_spatial() {
        return Err(spec_error(
            "subtasks[0].model",
            "the table's subtasks sweep and probe in 3-D: they need a 6-DOF task (a mesh subtask last), which Localizer3 runs".into(),
        ));
    }
    for (i, s) in spec.subtasks[..tables].iter().enumerate() {
        let f = |name: &str| format!("subtasks[{i}].{name}");
        validate_table_subtask(spec, s, &f, i + 1 < spec.subtasks.len())?;
    }
    Ok(())
}

fn validate_table_subtask(
    spec: &TaskSpec,
    s: &SubtaskSpec,
    f: &dyn Fn(&str) -> String,
    not_last: bool,
) -> Result<()> {
    let pos = positive;
    if s.target_dofs.is_empty() {
        return Err(spec_error(
            &f("target_dofs"),
            "must name at least one DOF".into(),
        ));
    }
    if let Some(d) = s.target_dofs.iter().find(|d| !spec.dofs.contains(d)) {
        return Err(spec_error(
            &f("target_dofs"),
            format!("{d:?} is not one of the task's dofs {:?}", spec.dofs),
        ));
    }
    if let Some(d) = s
        .target_dofs
        .iter()
        .find(|d| !s.model.observes().contains(d))
    {
        return Err(spec_error(
            &f("target_dofs"),
            format!(
                "{d:?} cannot be observed by the {:?} model: it observes {:?}",
                s.model,
                s.model.observes()
            ),
        ));
    }
    match &s.estimator {
        EstimatorSpec::LinearGaussian {
            stop_sigma,
            iterations,
        } => {
            if let Some(v) = stop_sigma {
                pos(&f("estimator.stop_sigma"), *v)?;
            }
            if !(1..=50).contains(iterations) {
                return Err(spec_error(
                    &f("estimator.iterations"),
                    format!("must be from 1 to 50, got {iterations}"),
                ));
            }
        }
        e => {
            return Err(spec_error(
                &f("estimator"),
                format!(
                "the {:?} model takes a linear-gaussian estimator; {} holds the object's DOFs only",
                s.model,
                estimator_name(e)
            ),
            ))
        }
    }
    let probe = matches!(s.motion, MotionSpec::Probe { .. });
    match (s.model, probe) {
        (GeometricModel::TableEdges, true) => {
            return Err(spec_error(
                &f("motion"),
                "the table's sides are touched by horizontal guarded sweeps (kind = \"guarded\")"
                    .into(),
            ))
        }
        (GeometricModel::Table, true) => {
            return Err(spec_error(
                &f("motion"),
                "a joint table subtask's motion is its side touches' guarded sweeps (kind = \"guarded\"); its probes' speed is policy.probe_speed"
                    .into(),
            ))
        }
        (GeometricModel::SupportPlane, false) => {
            return Err(spec_error(
                &f("motion"),
                "the table top is touched by vertical probes (kind = \"probe\")".into(),
            ))
        }
        _ => {}
    }
    pos(&f("motion.speed"), s.motion.speed())?;
    match (&s.policy, s.model) {
        (
            PolicySpec::EdgeTouches {
                edges,
                touches,
                standoff,
                below_top,
                margin,
                ..
            },
            GeometricModel::TableEdges,
        ) => {
            check_edges(edges, f)?;
            if !(1..=MAX_TABLE_TOUCHES).contains(touches) {
                return Err(spec_error(
                    &f("policy.touches"),
                    format!("must be from 1 to {MAX_TABLE_TOUCHES}, got {touches}"),
                ));
            }
            pos(&f("policy.standoff"), *standoff)?;
            check_below_top(spec, *below_top, f)?;
            check_margin(*margin, "policy.margin", f)?;
            for d in &s.target_dofs {
                check_side_observes(*d, edges, *touches, f)?;
            }
        }
        (
            PolicySpec::TopProbes {
                probes,
                margin,
                standoff,
                ..
            },
            GeometricModel::SupportPlane,
        ) => {
            if !(3..=9).contains(probes) {
                return Err(spec_error(
                    &f("policy.probes"),
                    format!("must be from 3 to 9 (the height and two tilts), got {probes}"),
                ));
            }
            pos(&f("policy.standoff"), *standoff)?;
            check_margin(*margin, "policy.margin", f)?;
        }
        (
            PolicySpec::TableTouches {
                edges,
                touches,
                probes,
                standoff,
                below_top,
                margin,
                top_margin,
                probe_speed,
                weights,
            },
            GeometricModel::Table,
        ) => {
            check_edges(edges, f)?;
            if !(1..=MAX_TABLE_TOUCHES).contains(touches) {
                return Err(spec_error(
                    &f("policy.touches"),
                    format!("must be from 1 to {MAX_TABLE_TOUCHES}, got {touches}"),
                ));
            }
            if !(3..=9).contains(probes) {
                return Err(spec_error(
                    &f("policy.probes"),
                    format!("must be from 3 to 9 (the height and two tilts), got {probes}"),
                ));
            }
            pos(&f("policy.standoff"), *standoff)?;
            check_below_top(spec, *below_top, f)?;
            check_margin(*margin, "policy.margin", f)?;
            if let Some(m) = top_margin {
                check_margin(*m, "policy.top_margin", f)?;
            }
            pos(&f("policy.probe_speed"), *probe_speed)?;
            if let Some(w) = weights {
                w.validate()
                    .map_err(|e| spec_error(&f("policy.weights"), e.to_string()))?;
            }
            for d in s.target_dofs.iter().filter(|d| d.is_table()) {
                check_side_observes(*d, edges, *touches, f)?;
            }
            // A stop rule bounds lengths or angles: one over a kind of DOF the subtask
            // does not target bounds nothing it estimates.
            let linear = s.target_dofs.iter().any(|d| !d.is_angular());
            let angular = s.target_dofs.iter().any(|d| d.is_angular());
            for (name, bound, targeted, kind) in [
                ("stop.max_linear", s.stop.max_linear, linear, "a length"),
                ("stop.max_angular", s.stop.max_angular, angular, "an angle"),
            ] {
                if bound.is_some() && !targeted {
                    return Err(spec_error(
                        &f(name),
                        format!(
                            "bounds {kind}, but the subtask targets none: its target DOFs are {:?}",
                            s.target_dofs
                        ),
                    ));
                }
            }
        }
        (p, m) => {
            return Err(spec_error(
                &f("policy"),
                format!(
                    "{} does not fit the {m:?} model (table-edges: edge-touches, support-plane: top-probes, table: table-touches)",
                    p.name()
                ),
            ))
        }
    }
    check_table_choice(s, f)?;
    match (&s.prior, s.model) {
        (Some(p), GeometricModel::SupportPlane | GeometricModel::Table) => {
            p.validate(&f("prior"))?
        }
        (None, GeometricModel::SupportPlane | GeometricModel::Table) => {
            return Err(spec_error(
                &f("prior"),
                format!("a {:?} subtask needs the prior range of the top's height and tilt (z, roll_deg, pitch_deg)", s.model),
            ))
        }
        (Some(_), m) => {
            return Err(spec_error(
                &f("prior"),
                format!("a {m:?} subtask takes no prior; the [table] section gives the table's"),
            ))
        }
        (None, _) => {}
    }
    check_stop_bounds(&s.stop, f)?;
    if s.trigger == Trigger::FirstContact {
        return Err(spec_error(
            &f("trigger"),
            "a table subtask hands on when its stop rule is met: use \"converged\"".into(),
        ));
    }
    check_trigger_can_fire(s, not_last, f)
}

/// A table policy's `edges`: at least one, none named twice.
fn check_edges(edges: &[TableEdge], f: &dyn Fn(&str) -> String) -> Result<()> {
    if edges.is_empty() {
        return Err(spec_error(
            &f("policy.edges"),
            "must name at least one side".into(),
        ));
    }
    if let Some(k) = (1..edges.len()).find(|&k| edges[..k].contains(&edges[k])) {
        return Err(spec_error(
            &f(&format!("policy.edges[{k}]")),
            format!("{:?} is named twice", edges[k]),
        ));
    }
    Ok(())
}

/// A side touch's depth under the top: positive and more than the tip's radius.
fn check_below_top(spec: &TaskSpec, below_top: Real, f: &dyn Fn(&str) -> String) -> Result<()> {
    positive(&f("policy.below_top"), below_top)?;
    if below_top <= spec.tip_radius {
        return Err(spec_error(
            &f("policy.below_top"),
            format!(
                "{below_top} m: the tip (radius {} m) would sweep over the top, not against the side; more than the radius expected",
                spec.tip_radius
            ),
        ));
    }
    Ok(())
}

/// A table policy's margin (field `name`): finite and non-negative.
fn check_margin(margin: Real, name: &str, f: &dyn Fn(&str) -> String) -> Result<()> {
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(spec_error(
            &f(name),
            format!("must be non-negative, got {margin}"),
        ));
    }
    Ok(())
}

/// That the touches of `edges` (`touches` of them, per side or in all) can observe the
/// table's DOF `d`: `table_x` needs an `x-min` or `x-max` side, `table_y` a `y-min` or
/// `y-max` one, `table_yaw` two touches or more.
fn check_side_observes(
    d: Dof,
    edges: &[TableEdge],
    touches: usize,
    f: &dyn Fn(&str) -> String,
) -> Result<()> {
    let seen = match d {
        Dof::TableX => edges.iter().any(|e| !e.along_x()),
        Dof::TableY => edges.iter().any(|e| e.along_x()),
        _ => touches >= 2,
    };
    if seen {
        return Ok(());
    }
    let why = match d {
        Dof::TableX => "no touched side observes it (x-min or x-max)",
        Dof::TableY => "no touched side observes it (y-min or y-max)",
        _ => "it needs two or more touches of one side (touches >= 2)",
    };
    Err(spec_error(
        &f("policy"),
        format!("{d:?} is targeted but {why}"),
    ))
}

/// `Ok` for a finite positive `v`; else an error naming `field`.
fn positive(field: &str, v: Real) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(spec_error(field, format!("must be positive, got {v}")))
    }
}

/// Checks a stop rule's own fields, for any subtask: positive bounds and `sigmas`, and
/// sweep and contact budgets of at least 1.
pub(crate) fn check_stop_bounds(stop: &StopRule, f: &dyn Fn(&str) -> String) -> Result<()> {
    if let Some(v) = stop.max_linear {
        positive(&f("stop.max_linear"), v)?;
    }
    if let Some(v) = stop.max_angular {
        positive(&f("stop.max_angular"), v)?;
    }
    positive(&f("stop.sigmas"), stop.sigmas)?;
    for (name, budget) in [
        ("stop.max_sweeps", stop.max_sweeps),
        ("stop.max_contacts", stop.max_contacts),
    ] {
        if budget == Some(0) {
            return Err(spec_error(&f(name), "must be at least 1".into()));
        }
    }
    Ok(())
}

/// A table policy's `choice` and `weights`: a known choice, and weights (valid ones) with
/// `choice = "info"` only.
fn check_table_choice(s: &SubtaskSpec, f: &dyn Fn(&str) -> String) -> Result<()> {
    let choice = s.policy.table_choice(&f("policy"))?;
    let weights = match &s.policy {
        PolicySpec::EdgeTouches { weights, .. } | PolicySpec::TopProbes { weights, .. } => weights,
        _ => &None,
    };
    match (weights, choice) {
        (Some(w), TableChoice::Info) => w
            .validate()
            .map_err(|e| spec_error(&f("policy.weights"), e.to_string())),
        (Some(_), TableChoice::Pattern) => Err(spec_error(
            &f("policy.weights"),
            "apply to choice = \"info\" only; the pattern weighs nothing".into(),
        )),
        (None, _) => Ok(()),
    }
}

fn estimator_name(e: &EstimatorSpec) -> &'static str {
    match e {
        EstimatorSpec::Grid { .. } => "a grid",
        EstimatorSpec::Particles { .. } => "particles",
        EstimatorSpec::Particles6 { .. } => "particles-6dof",
        EstimatorSpec::LinearGaussian { .. } => "linear-gaussian",
    }
}

/// Checks that a subtask's estimator can hold its target DOFs: a grid holds the object's x
/// and y (S1), particles its x, y and yaw (S2), 6-DOF particles all six.
pub(crate) fn check_estimator_holds(s: &SubtaskSpec, f: &dyn Fn(&str) -> String) -> Result<()> {
    let holds: &[Dof] = match s.estimator {
        EstimatorSpec::Grid { .. } => &[Dof::X, Dof::Y],
        EstimatorSpec::Particles { .. } => &[Dof::X, Dof::Y, Dof::Yaw],
        EstimatorSpec::Particles6 { .. } => GeometricModel::Mesh.observes(),
        EstimatorSpec::LinearGaussian { .. } => return Ok(()),
    };
    if let Some(d) = s.target_dofs.iter().find(|d| !holds.contains(d)) {
        return Err(spec_error(
            &f("target_dofs"),
            format!(
                "{d:?}: {} holds {:?} only",
                estimator_name(&s.estimator),
                holds
            ),
        ));
    }
    Ok(())
}

/// Checks that a subtask's trigger can fire (`not_last`: the trigger of the last subtask
/// is never used): `converged` needs a bound on a DOF it targets, and no more contacts
/// than its budget allows.
pub(crate) fn check_trigger_can_fire(
    s: &SubtaskSpec,
    not_last: bool,
    f: &dyn Fn(&str) -> String,
) -> Result<()> {
    if !not_last || s.trigger != Trigger::Converged {
        return Ok(());
    }
    let linear = s.target_dofs.iter().any(|d| !d.is_angular());
    let angular = s.target_dofs.iter().any(|d| d.is_angular());
    let bounded =
        (s.stop.max_linear.is_some() && linear) || (s.stop.max_angular.is_some() && angular);
    if !bounded {
        return Err(spec_error(
            &f("trigger"),
            format!(
                "'converged' can never fire: the stop rule bounds {} but the subtask targets {:?}",
                match (s.stop.max_linear.is_some(), s.stop.max_angular.is_some()) {
                    (true, true) => "lengths and angles",
                    (true, false) => "lengths only (max_linear)",
                    (false, true) => "angles only (max_angular)",
                    (false, false) => "nothing",
                },
                s.target_dofs
            ),
        ));
    }
    for (name, cap) in [
        ("stop.max_contacts", s.stop.max_contacts),
        ("stop.max_sweeps", s.stop.max_sweeps),
    ] {
        if let Some(c) = cap {
            if s.stop.min_contacts > c {
                return Err(spec_error(
                    &f("trigger"),
                    format!(
                        "'converged' can never fire: stop.min_contacts = {} exceeds {name} = {c}",
                        s.stop.min_contacts
                    ),
                ));
            }
        }
    }
    Ok(())
}

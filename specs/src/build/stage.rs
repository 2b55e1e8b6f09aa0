//! A stage from its spec: variables, tasks as constraints with their rule,
//! objectives, damping, velocity and acceleration limits.

use super::collision::damper;
use super::objective::objective;
use super::positive;
use super::task::task;
use crate::load::{LoadedSpec, SpecError};
use crate::registry::Registry;
use crate::resolve::Resolver;
use crate::spec::*;
use nalgebra::DVector;
use qpstack_core::constraint::{ConstraintRule, Relation};
use qpstack_core::stage::check_name;
use qpstack_core::{Constraint, Stage, World};

pub(super) fn stage(
    res: &Resolver,
    s: &StageSpec,
    registry: &Registry,
) -> Result<Stage, SpecError> {
    let loaded = res.loaded;
    let world = res.world;
    let here = loaded.name_needle(&s.name);
    let named = |name: &str, what: &str| {
        check_name(name).map_err(|reason| {
            // Located at the name's start: the source may spell what follows
            // a control character as an escape.
            let start: String = name
                .chars()
                .take_while(|c| !c.is_control() && !matches!(c, '\\' | '"'))
                .collect();
            loaded.error(
                &format!("name: \"{start}"),
                format!("{what} name `{}`: {reason}", name.escape_debug()),
                None,
            )
        })
    };
    named(&s.name, "stage")?;
    for t in &s.tasks {
        named(&t.name, "task")?;
    }
    let variables = s
        .variables
        .iter()
        .map(|v| res.variables(v))
        .collect::<Result<Vec<_>, _>>()?;
    let mut stage = Stage::new(&s.name, world, &variables)
        .map_err(|e| loaded.error(&here, e.to_string(), None))?;
    if let Some(scale) = s.velocity_limits {
        positive(loaded, "velocity_limits", scale)?;
        stage.limit_velocities(world, scale);
    }
    if let Some(l) = s.objective_level {
        stage.set_objective_level(l);
    }
    if let Some(d) = s.damping {
        stage.set_damping(d).map_err(|e| {
            loaded.error(
                "damping",
                e.to_string(),
                Some("write a small number such as 1e-4, or 0 for exact levels".into()),
            )
        })?;
    }
    let columns = stage.columns().to_vec();
    if let Some(limits) = &s.acceleration_limits {
        let (max, period) = accelerations(loaded, world, &columns, limits)?;
        stage
            .limit_accelerations(&max, period)
            .map_err(|e| loaded.error("acceleration_limits", e.to_string(), None))?;
    }
    if s.tasks.is_empty() && s.objectives.is_empty() {
        return Err(loaded.error(
            &here,
            format!("stage `{}` has neither a task nor an objective", s.name),
            Some("give it a task or an objective, or remove it".into()),
        ));
    }
    for (i, t) in s.tasks.iter().enumerate() {
        if s.tasks[..i].iter().any(|o| o.name == t.name) {
            // Located where it is given the second time.
            let before = s.tasks[..i].iter().filter(|o| o.name == t.name).count();
            return Err(loaded.error_at(
                &format!("name: \"{}\"", t.name),
                before,
                format!("two tasks of stage `{}` are called `{}`", s.name, t.name),
                Some("give each task its own name".into()),
            ));
        }
        let c = constraint(res, t, &columns, registry)?;
        stage
            .add_constraint(c)
            .map_err(|e| loaded.error(&here, e.to_string(), None))?;
    }
    for o in &s.objectives {
        stage.add_objective(objective(res, o, &columns)?);
    }
    Ok(stage)
}

/// A stage's acceleration limits, one per column (`∞` for none), and the
/// control period: `max` for every variable, `joints` by name over it; the
/// period given, else the scenario's.
pub(super) fn accelerations(
    loaded: &LoadedSpec,
    world: &World,
    columns: &[usize],
    limits: &AccelerationLimits,
) -> Result<(Vec<f64>, f64), SpecError> {
    let check = |what: &str, a: f64| {
        if a.is_finite() && a > 0.0 {
            Ok(a)
        } else {
            Err(loaded.error(
                what,
                format!("an acceleration limit must be a finite number > 0, got {a}"),
                Some("write it in rad/s² (m/s² for a prismatic joint)".into()),
            ))
        }
    };
    let all = limits.max.map(|a| check("max:", a)).transpose()?;
    let mut max = vec![all.unwrap_or(f64::INFINITY); columns.len()];
    let names: Vec<String> = columns.iter().map(|&c| world.column_name(c)).collect();
    for (name, &a) in &limits.joints {
        let Some(j) = names.iter().position(|n| n == name) else {
            return Err(loaded.unknown(
                "joint of this stage",
                name,
                names.iter().map(String::as_str),
            ));
        };
        max[j] = check(&format!("\"{name}\""), a)?;
    }
    if all.is_none() && limits.joints.is_empty() {
        return Err(loaded.error(
            "acceleration_limits",
            "acceleration limits need `max` (every variable) or `joints` (by name)".into(),
            Some("write `acceleration_limits: (max: 5.0)`".into()),
        ));
    }
    let rate = loaded.spec.scenario.as_ref().map(|s| s.rate);
    let period = match (limits.period, rate) {
        (Some(p), _) if !(p.is_finite() && p > 0.0) => {
            return Err(loaded.error(
                "period:",
                format!("the control period must be a finite number > 0 s, got {p}"),
                None,
            ))
        }
        (Some(p), Some(r)) if (p * r - 1.0).abs() > 1e-9 => {
            return Err(loaded.error(
                "period:",
                format!("the acceleration limits' period {p} s is not the scenario's 1/{r} s"),
                Some("leave `period` out: it defaults to the scenario's".into()),
            ))
        }
        (Some(p), _) => p,
        (None, Some(r)) => 1.0 / r,
        (None, None) => {
            return Err(loaded.error(
                "acceleration_limits",
                "acceleration limits need the control period, and the spec has no scenario".into(),
                Some("add `period: 0.002` (s) to `acceleration_limits`".into()),
            ))
        }
    };
    Ok((max, period))
}

pub(super) fn constraint(
    res: &Resolver,
    t: &TaskSpec,
    columns: &[usize],
    registry: &Registry,
) -> Result<Constraint, SpecError> {
    let loaded = res.loaded;
    let here = loaded.name_needle(&t.name);
    let task = task(res, t, columns, registry)?;
    let relation = match t.relation {
        None => task.relation(),
        Some(RelationSpec::Equal) => Relation::Equal,
        Some(RelationSpec::AtMost) => Relation::AtMost,
        Some(RelationSpec::AtLeast) => Relation::AtLeast,
    };
    let gain = match (damper(loaded, &here, &t.kind)?, t.gain) {
        (Some(_), Some(_)) => {
            return Err(loaded.error(
                &here,
                format!(
                    "task `{}`: a collision task's gain is its damper's, ξ/(d_i − d_s)",
                    t.name
                ),
                Some("remove `gain`; set `approach_speed` instead".into()),
            ))
        }
        (Some(d), None) => {
            if t.margin >= d.influence_distance() - d.min_distance() {
                return Err(loaded.error(
                    &here,
                    format!("task `{}`: the margin must be below d_i − d_s", t.name),
                    None,
                ));
            }
            d.gain()
        }
        (None, g) => g.unwrap_or(1.0),
    };
    let rule = ConstraintRule::new(relation, gain, t.margin, t.weight)
        .map_err(|e| loaded.error(&here, format!("task `{}`: {e}", t.name), None))?;
    let rule = if t.feed_forward {
        rule
    } else {
        rule.without_feed_forward()
    };
    let dim = task.dim();
    let c = Constraint::new(&t.name, task, rule).at_level(t.level);
    match &t.desired {
        None => Ok(c),
        Some(d) => c
            .with_desired(DVector::from_column_slice(d))
            .map_err(|e| loaded.error(&here, format!("{e} (the task has {dim} rows)"), None)),
    }
}

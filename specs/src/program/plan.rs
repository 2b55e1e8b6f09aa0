//! A spec's `phases` checked and resolved into a [`Program`]: every name
//! found (with the closest valid one when not), every number in range,
//! every phase reachable from the first. Each mistake is a located error.

use super::{At, Condition, Phase, PhaseTarget, Program, Quantity, Rule, Setting, Tuned};
use crate::load::{LoadedSpec, SpecError};
use crate::resolve::Resolver;
use crate::spec::{ConditionSpec, PhaseSpec, QuantitySpec, TaskKind};
use nalgebra::Vector3;
use qpstack_core::{Pose, Stage};
use std::collections::BTreeMap;

/// The program of the spec `res` resolves, its stages built (`None`
/// without `phases`).
pub(crate) fn plan(res: &Resolver, stages: &[Stage]) -> Result<Option<Program>, SpecError> {
    let loaded = res.loaded;
    let phases = &loaded.spec.phases;
    if phases.is_empty() {
        return Ok(None);
    }
    loaded.each_once("phase", phases.iter().map(|p| &p.name))?;
    let names: Vec<&str> = phases.iter().map(|p| p.name.as_str()).collect();
    let tasks = Tasks { loaded, stages };
    // Every task a phase switches, weighs or tunes; only soft tasks switch or weigh.
    let mut tuned: Vec<Tuned> = Vec::new();
    for p in phases {
        let soft = p.tasks.iter().chain(p.weights.keys());
        for (name, needs_weight) in soft
            .map(|n| (n, true))
            .chain(p.gains.keys().map(|n| (n, false)))
        {
            let at = tasks.find(name)?;
            let rule = &stages[at.0].constraints()[at.1].rule;
            if needs_weight && rule.slack_weight().is_none() {
                return Err(loaded.error(
                    &format!("\"{name}\""),
                    format!("phase `{}` switches or weighs `{name}`, a hard task", p.name),
                    Some("give the task a `weight` (only soft tasks switch), or list it in no phase's `tasks` and `weights`".into()),
                ));
            }
            if tuned.iter().all(|t| t.at != at) {
                tuned.push(Tuned {
                    at,
                    weight: rule.slack_weight(),
                    gain: rule.gain(),
                });
            }
        }
    }
    let switched: Vec<At> = phases
        .iter()
        .flat_map(|p| p.tasks.iter())
        .filter_map(|n| tasks.find(n).ok())
        .collect();
    let mut out = Vec::new();
    for p in phases {
        out.push(phase(res, &tasks, p, &tuned, &switched, &names)?);
    }
    reachable(loaded, &out)?;
    Ok(Some(Program::new(out, tuned)))
}

/// The stages' tasks, found by `stage/task` or a unique task name.
struct Tasks<'a> {
    loaded: &'a LoadedSpec,
    stages: &'a [Stage],
}

impl Tasks<'_> {
    fn find(&self, name: &str) -> Result<At, SpecError> {
        let (stage, task) = match name.split_once('/') {
            Some((s, t)) => (Some(s), t),
            None => (None, name),
        };
        let found: Vec<At> = self
            .stages
            .iter()
            .enumerate()
            .filter(|(_, s)| stage.is_none_or(|n| s.name() == n))
            .filter_map(|(i, s)| Some((i, s.constraint_index(task).ok()?)))
            .collect();
        match found[..] {
            [one] => Ok(one),
            [] => {
                // Bare names where the name is given bare, else `stage/task`.
                let all: Vec<String> = self
                    .stages
                    .iter()
                    .flat_map(|s| {
                        s.constraints().iter().map(move |c| match stage {
                            None => c.name.clone(),
                            Some(_) => format!("{}/{}", s.name(), c.name),
                        })
                    })
                    .collect();
                Err(self
                    .loaded
                    .unknown("task", name, all.iter().map(String::as_str)))
            }
            _ => Err(self.loaded.error(
                &format!("\"{name}\""),
                format!("several stages have a task `{name}`"),
                Some(format!("write `\"stage/{name}\"`")),
            )),
        }
    }
}

fn phase(
    res: &Resolver,
    tasks: &Tasks,
    p: &PhaseSpec,
    tuned: &[Tuned],
    switched: &[At],
    names: &[&str],
) -> Result<Phase, SpecError> {
    let loaded = res.loaded;
    let here = loaded.name_needle(&p.name);
    let number = |what: &str, v: f64, least: f64, strict: bool| {
        let ok = v.is_finite() && if strict { v > least } else { v >= least };
        if ok {
            Ok(v)
        } else {
            let bound = if strict { ">" } else { "≥" };
            Err(loaded.error(
                &here,
                format!(
                    "phase `{}`: {what} must be a finite number {bound} {least}, got {v}",
                    p.name
                ),
                None,
            ))
        }
    };
    number("`blend`", p.blend, 0.0, false)?;
    let on: Vec<At> = p
        .tasks
        .iter()
        .map(|n| tasks.find(n))
        .collect::<Result<_, _>>()?;
    let mut settings = Vec::new();
    // The value a phase's map gives the task at `at` (under either of its names).
    let given = |map: &BTreeMap<String, f64>, at: At| {
        map.iter()
            .find(|(n, _)| tasks.find(n).ok() == Some(at))
            .map(|(_, v)| *v)
    };
    for t in tuned {
        let weight = given(&p.weights, t.at)
            .map(|w| number("a weight", w, 0.0, true))
            .transpose()?;
        let gain = given(&p.gains, t.at)
            .map(|k| number("a gain", k, 0.0, false))
            .transpose()?;
        let is_on = !switched.contains(&t.at) || on.contains(&t.at);
        settings.push(Setting {
            on: if is_on { 1.0 } else { 0.0 },
            weight: t.weight.map(|own| weight.unwrap_or(own)),
            gain: gain.unwrap_or(t.gain),
        });
    }
    let mut targets = Vec::new();
    for (name, target) in &p.targets {
        let at = tasks.find(name)?;
        let spec = &loaded.spec.stages[at.0].tasks[at.1];
        let TaskKind::Track {
            frame, reference, ..
        } = &spec.kind
        else {
            return Err(loaded.error(
                &format!("\"{name}\""),
                format!(
                    "phase `{}` sets a target of `{name}`, which is no `Track` task",
                    p.name
                ),
                Some("targets are the poses `Track` tasks follow".into()),
            ));
        };
        let duration = match target.duration {
            Some(d) => number("a target's `duration`", d, 0.0, true)?,
            None if p.blend > 0.0 => p.blend,
            None => {
                return Err(loaded.error(
                    &here,
                    format!(
                        "phase `{}` moves `{name}` in no time (its `blend` is 0)",
                        p.name
                    ),
                    Some("give the target a `duration`".into()),
                ))
            }
        };
        let root = res.world.state.tree().root();
        let rpy = target
            .rpy
            .map(|r| Pose::from_xyz_rpy([0.0; 3], r.0).rotation);
        let targeted = PhaseTarget {
            at,
            frame: res.frame(frame)?,
            reference: reference.as_ref().map_or(Ok(root), |r| res.link(r))?,
            position: target.position.map(|p| Vector3::from(p.0)),
            rotation: rpy,
            relative_to: target
                .relative_to
                .as_ref()
                .map(|f| res.anchor(f))
                .transpose()?,
            duration,
        };
        let given = target.position.iter().chain(&target.rpy);
        if given.flat_map(|x| x.0).any(|v| !v.is_finite()) {
            return Err(loaded.error(
                &here,
                format!("phase `{}`: the target of `{name}` is not finite", p.name),
                None,
            ));
        }
        targets.push(targeted);
    }
    let phase_index = |to: &str| {
        names
            .iter()
            .position(|n| *n == to)
            .ok_or_else(|| loaded.unknown("phase", to, names.iter().copied()))
    };
    let mut rules = Vec::new();
    for t in &p.transitions {
        let to = phase_index(&t.to)?;
        let when = match &t.when {
            ConditionSpec::Converged {
                tasks: named,
                tolerance,
                hold,
            } => {
                if named.is_empty() {
                    return Err(loaded.error(
                        &here,
                        format!("phase `{}`: `Converged` names no task", p.name),
                        Some("list the tasks whose residuals must settle".into()),
                    ));
                }
                Condition::Converged {
                    tasks: named
                        .iter()
                        .map(|n| Ok((tasks.find(n)?, n.clone())))
                        .collect::<Result<_, SpecError>>()?,
                    tolerance: number("`tolerance`", *tolerance, 0.0, true)?,
                    hold: number("`hold`", *hold, 0.0, false)?,
                }
            }
            ConditionSpec::After(d) => Condition::After(number("`After`", *d, 0.0, false)?),
            ConditionSpec::Below { quantity, value } | ConditionSpec::Above { quantity, value } => {
                Condition::Crosses {
                    quantity: self::quantity(res, tasks, quantity)?,
                    value: number("a condition's `value`", *value, f64::NEG_INFINITY, true)?,
                    below: matches!(t.when, ConditionSpec::Below { .. }),
                }
            }
        };
        rules.push(Rule { to, when });
    }
    let timeout = match &p.timeout {
        None => None,
        Some(t) => Some((
            number("`timeout`'s `after`", t.after, 0.0, true)?,
            t.to.as_deref().map(phase_index).transpose()?,
        )),
    };
    Ok(Phase {
        name: p.name.clone(),
        settings,
        targets,
        blend: p.blend,
        rules,
        timeout,
    })
}

fn quantity(res: &Resolver, tasks: &Tasks, q: &QuantitySpec) -> Result<Quantity, SpecError> {
    Ok(match q {
        QuantitySpec::Distance(a, b) => Quantity::Distance(
            Box::new([res.anchor(a)?, res.anchor(b)?]),
            format!("distance({a}, {b})"),
        ),
        QuantitySpec::Residual(name) => Quantity::Residual(tasks.find(name)?, name.clone()),
        QuantitySpec::Force => Quantity::Force,
        QuantitySpec::Torque => Quantity::Torque,
        QuantitySpec::Elapsed => Quantity::Elapsed,
    })
}

/// Every phase can be entered: from the first, through transitions and timeouts.
fn reachable(loaded: &LoadedSpec, phases: &[Phase]) -> Result<(), SpecError> {
    let mut seen = vec![false; phases.len()];
    let mut todo = vec![0];
    while let Some(i) = todo.pop() {
        if std::mem::replace(&mut seen[i], true) {
            continue;
        }
        let p = &phases[i];
        todo.extend(p.rules.iter().map(|r| r.to));
        todo.extend(p.timeout.and_then(|t| t.1));
    }
    match seen.iter().position(|s| !s) {
        None => Ok(()),
        Some(i) => Err(loaded.error(
            &loaded.name_needle(&phases[i].name),
            format!(
                "phase `{}` can never be entered: no transition or timeout from the first phase, `{}`, leads to it",
                phases[i].name, phases[0].name
            ),
            Some("add a transition to it, or remove it".into()),
        )),
    }
}

//! Acceleration limits and the braking-consistent position damper.
//!
//! With a control period `Δt` and the command `q̇⁻` sent at the previous
//! tick, an acceleration limit `a` makes the hard bound
//!
//! ```text
//! q̇⁻ − a Δt  ≤  q̇  ≤  q̇⁻ + a Δt                                       (A1)
//! ```
//!
//! intersected with the velocity bounds. A position limit's velocity damper
//! (Faverjon & Tournassoud 1987; Kanoun et al. 2011), `q̇ ≤ k(q_max − m − q)`,
//! is then capped by the speed from which `a` still stops the joint within
//! the distance left, `D = q_max − m − q`. In continuous time that is the
//! braking distance `v²/(2a) ≤ D`, `v ≤ √(2aD)` (elementary kinematics). A
//! command is held for a whole period, so the tick moves `v Δt` before
//! braking starts; asking `v Δt + v²/(2a) ≤ D` (the discrete-time reading,
//! as in Del Prete, "Joint position and velocity bounds in discrete-time
//! acceleration/torque control", RA-L 2018) gives
//!
//! ```text
//! q̇ ≤ min(k D, √(a²Δt² + 2aD) − aΔt)                                     (A2)
//! ```
//!
//! (and symmetrically at the lower limit), which tends to `√(2aD)` as
//! `Δt → 0`. It is recursively feasible: after a tick at `v` the distance
//! left is at least `v²/(2a)`, where (A2) allows `√(a²Δt² + v²) − aΔt ≥
//! v − aΔt`, which (A1) reaches; so a joint that starts inside never passes
//! `q_max − m` (the continuous bound would overshoot by about `v Δt / 2`).
//!
//! Where (A2) lies below what (A1)
//! and the velocity bounds can reach this tick — a joint outside its limit,
//! or moving too fast towards it — the damper is relaxed to the reachable
//! edge, so position, velocity and acceleration limits together never make
//! a stage infeasible: the joint brakes (or returns) as hard as `a` allows.

use super::linearise::Linearised;
use super::Constraint;
use crate::constraint::Relation;

/// Per decision variable: the acceleration limit (`∞`: none), the command
/// of the previous tick, and the control period.
#[derive(Debug, Clone, PartialEq, Default)]
pub(super) struct Acceleration {
    max: Vec<f64>,
    previous: Vec<f64>,
    period: f64,
}

impl Acceleration {
    /// Limits `max` (per decision variable, `∞` for none) at period `period`.
    pub(super) fn new(max: &[f64], period: f64) -> Self {
        Self {
            max: max.to_vec(),
            previous: vec![0.0; max.len()],
            period,
        }
    }

    /// Whether any variable is limited.
    pub(super) fn any(&self) -> bool {
        self.max.iter().any(|a| a.is_finite())
    }

    /// The limits, in decision order, and the period.
    pub(super) fn limits(&self) -> (&[f64], f64) {
        (&self.max, self.period)
    }

    /// The previous command, per decision variable, to be written.
    pub(super) fn previous_mut(&mut self) -> &mut [f64] {
        &mut self.previous
    }

    /// (A1) for variable `j` intersected with its velocity bounds `v`. If
    /// they do not meet (the previous command outside the velocity bounds
    /// by more than `a Δt`), the velocity bound nearest it, as one point.
    pub(super) fn reachable(&self, j: usize, v: (f64, f64)) -> (f64, f64) {
        let Some(&a) = self.max.get(j).filter(|a| a.is_finite()) else {
            return v;
        };
        let (p, step) = (self.previous[j], a * self.period);
        let (lo, hi) = (v.0.max(p - step), v.1.min(p + step));
        if lo <= hi {
            (lo, hi)
        } else {
            let edge = p.clamp(v.0, v.1);
            (edge, edge)
        }
    }
}

/// Makes the position-limit rows of `c` (those its task names with
/// [`Task::limit_row`](crate::task::Task::limit_row)) braking-consistent,
/// (A2), and relaxes them to the reachable edge of `bounds` (the stage's
/// bounds this tick, (A1) included). Rows of variables outside the stage or
/// without an acceleration limit are left as the rule made them.
pub(super) fn brake(
    c: &Constraint,
    columns: &[usize],
    accel: &Acceleration,
    bounds: &[(f64, f64)],
    lin: &mut Linearised,
) {
    if c.rule.relation() != Relation::AtMost {
        return;
    }
    for r in 0..lin.upper.len() {
        let Some((col, sign)) = c.task.limit_row(r) else {
            continue;
        };
        let Some(j) = columns.iter().position(|&k| k == col) else {
            continue;
        };
        let a = accel.max[j];
        if !a.is_finite() {
            continue;
        }
        // The row is `sign · ẋ_j ≤ u` with `u = k D` and `D = −(γ − γ_d + m)`.
        let distance = -(lin.value[r] - lin.desired[r] + c.rule.margin());
        let step = a * accel.period;
        let braking = (step * step + 2.0 * a * distance.max(0.0)).sqrt() - step;
        let (lo, hi) = bounds[j];
        let lowest = if sign > 0.0 { lo } else { -hi };
        lin.upper[r] = lin.upper[r].min(braking).max(lowest);
    }
}

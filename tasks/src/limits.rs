//! Joint position limits as velocity dampers (Sec. IV-D.1): per limited
//! variable two rows, `γ = q − q_max ≤ 0` and `γ = q_min − q ≤ 0`. With the
//! rule's gain `k` and margin `m` they give
//! `k(q_min + m − q) ≤ q̇ ≤ k(q_max − m − q)`: the joint slows down as it
//! nears a limit and stops `m` inside it. Velocity limits are hard bounds on
//! a stage's variables instead ([`qpstack_core::Stage::limit_velocities`]).
//! Each row names its variable ([`Task::limit_row`]), so a stage with
//! acceleration limits caps it at the braking speed `√(2aD)` and keeps it
//! reachable ([`qpstack_core::stage::acceleration`]).

use nalgebra::{DMatrix, DVector};
use qpstack_core::constraint::Relation;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::World;

/// Position limits of some world columns (joints or virtual joints).
#[derive(Debug, Clone, PartialEq)]
pub struct PositionLimits {
    columns: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl PositionLimits {
    /// The limits of `columns` taken from `world` — the soft (safety
    /// controller) limits if `soft`, else the hard ones. Unlimited
    /// (continuous) variables are left out.
    pub fn new(world: &World, columns: &[usize], soft: bool) -> Self {
        let (mut cols, mut lower, mut upper) = (Vec::new(), Vec::new(), Vec::new());
        for &c in columns {
            let l = world.limits(c);
            let (lo, hi) = if soft {
                (l.soft_lower, l.soft_upper)
            } else {
                (l.lower, l.upper)
            };
            if lo.is_finite() && hi.is_finite() {
                cols.push(c);
                lower.push(lo);
                upper.push(hi);
            }
        }
        Self {
            columns: cols,
            lower,
            upper,
        }
    }

    /// The limited columns, in row-pair order.
    pub fn columns(&self) -> &[usize] {
        &self.columns
    }
}

impl Task for PositionLimits {
    fn relation(&self) -> Relation {
        Relation::AtMost
    }

    fn dim(&self) -> usize {
        2 * self.columns.len()
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        for (i, &c) in self.columns.iter().enumerate() {
            out[2 * i] = ctx.world.position(c) - self.upper[i];
            out[2 * i + 1] = self.lower[i] - ctx.world.position(c);
        }
        Ok(())
    }

    fn limit_row(&self, row: usize) -> Option<(usize, f64)> {
        let c = *self.columns.get(row / 2)?;
        Some((c, if row.is_multiple_of(2) { 1.0 } else { -1.0 }))
    }

    fn gradient(&self, _ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        for (i, &c) in self.columns.iter().enumerate() {
            out[(2 * i, c)] = 1.0;
            out[(2 * i + 1, c)] = -1.0;
        }
        Ok(())
    }
}

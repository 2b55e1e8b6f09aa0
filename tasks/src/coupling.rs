//! Joint coupling: `γ = q_a − r q_b − c`, held `= 0` to make joint `a`
//! follow joint `b` as a gear or a linkage would (`r` the ratio, `c` the
//! offset), with `∂γ/∂x = e_aᵀ − r e_bᵀ`.

use nalgebra::{DMatrix, DVector};
use qpstack_core::task::{Context, Task, TaskError};

/// `γ = x_a − r x_b − c` over two world columns.
#[derive(Debug, Clone, PartialEq)]
pub struct JointCoupling {
    follower: usize,
    leader: usize,
    ratio: f64,
    offset: f64,
}

impl JointCoupling {
    /// Column `follower` follows column `leader` at `ratio` and `offset`
    /// (finite; two different columns).
    pub fn new(follower: usize, leader: usize, ratio: f64, offset: f64) -> Result<Self, TaskError> {
        if follower == leader {
            return Err(TaskError::Invalid(
                "a joint cannot be coupled to itself: name two joints".into(),
            ));
        }
        if !(ratio.is_finite() && offset.is_finite()) {
            return Err(TaskError::Invalid(format!(
                "`ratio` and `offset` must be finite numbers, got {ratio} and {offset}"
            )));
        }
        Ok(Self {
            follower,
            leader,
            ratio,
            offset,
        })
    }
}

impl Task for JointCoupling {
    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let w = ctx.world;
        out[0] = w.position(self.follower) - self.ratio * w.position(self.leader) - self.offset;
        Ok(())
    }

    fn gradient(&self, _ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        out[(0, self.follower)] = 1.0;
        out[(0, self.leader)] = -self.ratio;
        Ok(())
    }
}

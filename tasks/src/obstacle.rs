//! Base obstacle avoidance (10), as the keep-out it is meant to be (the
//! paper differentiates the squared distance and writes `γ_o ≤ γ_do`, which
//! would pull the base towards the obstacle): `γ_o = ‖t_wb − t_wo‖² ≥ r²`, with
//! `∂γ_o/∂x = 2(t_wb − t_wo)ᵀ J_wb`: the task is held `≥` its desired
//! value `r²`.

use crate::buffer::JacobianBuffer;
use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::constraint::Relation;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::Frame;

/// `γ_o` for one frame and one point obstacle, in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleKeepOut {
    frame: Frame,
    obstacle: Vector3<f64>,
    radius: f64,
    planar: bool,
    jacobian: JacobianBuffer,
}

impl ObstacleKeepOut {
    /// Keeps `frame` (the base) at least `radius` (m, finite, > 0) from
    /// `obstacle` (finite); `planar` measures the distance in the floor
    /// plane only (x, y), as for a base and a vertical pole.
    pub fn new(
        frame: Frame,
        obstacle: Vector3<f64>,
        radius: f64,
        planar: bool,
    ) -> Result<Self, TaskError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(TaskError::Invalid(format!(
                "`radius` must be a finite number > 0, got {radius}"
            )));
        }
        if obstacle.iter().any(|v| !v.is_finite()) {
            return Err(TaskError::Invalid(format!(
                "the obstacle's `position` must be 3 finite numbers, got {:?}",
                obstacle.as_slice()
            )));
        }
        Ok(Self {
            frame,
            obstacle,
            radius,
            planar,
            jacobian: JacobianBuffer::default(),
        })
    }

    fn offset(&self, ctx: &Context) -> Result<Vector3<f64>, TaskError> {
        let root = ctx.world.state.tree().root();
        let mut d = ctx.world.pose(&self.frame, root)?.translation - self.obstacle;
        if self.planar {
            d.z = 0.0;
        }
        Ok(d)
    }
}

impl Task for ObstacleKeepOut {
    fn relation(&self) -> Relation {
        Relation::AtLeast
    }

    fn desired(&self, out: &mut DVector<f64>) {
        out[0] = self.radius * self.radius;
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = self.offset(ctx)?.norm_squared();
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let d = self.offset(ctx)?;
        let root = ctx.world.state.tree().root();
        self.jacobian.with(ctx, &self.frame, root, |j| {
            let d2 = d * 2.0;
            for c in 0..j.ncols() {
                out[(0, c)] = d2.dot(&j.fixed_view::<3, 1>(0, c));
            }
        })
    }
}

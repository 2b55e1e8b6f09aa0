//! Base obstacle avoidance (10), as the keep-out it is meant to be
//! (`reproduction-notes.md` point 4): `γ_o = ‖t_wb − t_wo‖² ≥ r²`, with
//! `∂γ_o/∂x = 2(t_wb − t_wo)ᵀ J_wb`. Use it with `Relation::AtLeast` and
//! desired value `r²`.

use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::Frame;

/// `γ_o` for one frame and one point obstacle, in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleKeepOut {
    name: String,
    frame: Frame,
    obstacle: Vector3<f64>,
    planar: bool,
}

impl ObstacleKeepOut {
    /// Distance of `frame` (the base) from `obstacle`; `planar` measures it
    /// in the floor plane only (x, y), as for a base and a vertical pole.
    pub fn new(name: &str, frame: Frame, obstacle: Vector3<f64>, planar: bool) -> Self {
        Self {
            name: name.to_string(),
            frame,
            obstacle,
            planar,
        }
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
    fn name(&self) -> &str {
        &self.name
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
        let j = ctx.world.jacobian(&self.frame, root)?;
        let g = (d * 2.0).transpose() * j.fixed_rows::<3>(0);
        out.row_mut(0).copy_from(&g);
        Ok(())
    }
}

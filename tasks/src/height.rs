//! End-effector height (11), as the limit it is meant to be
//! (`reproduction-notes.md` point 5): `γ_h = z_e ≤ z_max`, the height of a
//! frame in a reference frame, with `∂γ_h/∂x` the z row of its Jacobian.
//! Use it with `Relation::AtMost` and desired value `z_max`.

use nalgebra::{DMatrix, DVector};
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::tree::LinkId;
use qpstack_core::world::Frame;

/// `γ_h`: the z coordinate of `frame` in `reference`.
#[derive(Debug, Clone, PartialEq)]
pub struct Height {
    name: String,
    frame: Frame,
    reference: LinkId,
}

impl Height {
    /// The height of `frame` in `reference`.
    pub fn new(name: &str, frame: Frame, reference: LinkId) -> Self {
        Self {
            name: name.to_string(),
            frame,
            reference,
        }
    }
}

impl Task for Height {
    fn name(&self) -> &str {
        &self.name
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = ctx.world.pose(&self.frame, self.reference)?.translation.z;
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let j = ctx.world.jacobian(&self.frame, self.reference)?;
        out.row_mut(0).copy_from(&j.row(2));
        Ok(())
    }
}

//! End-effector height (11), as the limit it is meant to be (the paper
//! writes it in a squared-distance form): `γ_h = z_e ≤ z_max`, the height of a
//! frame in a reference frame, with `∂γ_h/∂x` the z row of its Jacobian;
//! the task is held `≤` its desired value `z_max`.

use crate::buffer::JacobianBuffer;
use nalgebra::{DMatrix, DVector};
use qpstack_core::constraint::Relation;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::tree::LinkId;
use qpstack_core::world::Frame;

/// `γ_h`: the z coordinate of `frame` in `reference`.
#[derive(Debug, Clone, PartialEq)]
pub struct Height {
    frame: Frame,
    reference: LinkId,
    max: f64,
    jacobian: JacobianBuffer,
}

impl Height {
    /// The height of `frame` in `reference`, at most `max` (m, finite).
    pub fn new(frame: Frame, reference: LinkId, max: f64) -> Result<Self, TaskError> {
        if !max.is_finite() {
            return Err(TaskError::Invalid(format!(
                "`max` must be a finite number, got {max}"
            )));
        }
        Ok(Self {
            frame,
            reference,
            max,
            jacobian: JacobianBuffer::default(),
        })
    }
}

impl Task for Height {
    fn relation(&self) -> Relation {
        Relation::AtMost
    }

    fn desired(&self, out: &mut DVector<f64>) {
        out[0] = self.max;
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = ctx.world.pose(&self.frame, self.reference)?.translation.z;
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        self.jacobian.with(ctx, &self.frame, self.reference, |j| {
            out.row_mut(0).copy_from(&j.row(2))
        })
    }
}

//! Distance between two frames' origins: `γ = ‖p_a − p_b‖` in the world,
//! with `∂γ/∂x = nᵀ(J_a − J_b)`, `n = (p_a − p_b)/‖p_a − p_b‖` and `J` the
//! linear rows of the world-aligned Jacobians; held `≥ min`, `≤ max`, in
//! `[min, max]`, or `= d` (`min = max`).

use crate::buffer::JacobianBuffer;
use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::constraint::Relation;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::Frame;

/// `γ = ‖p_a − p_b‖`.
#[derive(Debug, Clone, PartialEq)]
pub struct Distance {
    a: Frame,
    b: Frame,
    relation: Relation,
    desired: f64,
    jacobian: JacobianBuffer,
}

impl Distance {
    /// The distance between `a`'s and `b`'s origins, at least `min`, at
    /// most `max`, or both (finite, ≥ 0, `min ≤ max`; equal for `= d`).
    pub fn new(a: Frame, b: Frame, min: Option<f64>, max: Option<f64>) -> Result<Self, TaskError> {
        let invalid = |m: String| Err(TaskError::Invalid(m));
        for v in [min, max].into_iter().flatten() {
            if !(v.is_finite() && v >= 0.0) {
                return invalid(format!(
                    "a distance bound must be a finite number ≥ 0, got {v}"
                ));
            }
        }
        let (relation, desired) = match (min, max) {
            (None, None) => return invalid("give `min`, `max` or both".into()),
            (Some(lo), None) => (Relation::AtLeast, lo),
            (None, Some(hi)) => (Relation::AtMost, hi),
            (Some(lo), Some(hi)) if lo == hi => (Relation::Equal, lo),
            (Some(lo), Some(hi)) if lo < hi => (
                Relation::Band {
                    lower: lo,
                    upper: hi,
                },
                0.0,
            ),
            (Some(lo), Some(hi)) => {
                return invalid(format!("`min` {lo} is above `max` {hi}"));
            }
        };
        Ok(Self {
            a,
            b,
            relation,
            desired,
            jacobian: JacobianBuffer::default(),
        })
    }

    /// `p_a − p_b` in the world.
    fn offset(&self, ctx: &Context) -> Result<Vector3<f64>, TaskError> {
        let root = ctx.world.state.tree().root();
        let (a, b) = (
            ctx.world.pose(&self.a, root)?,
            ctx.world.pose(&self.b, root)?,
        );
        Ok(a.translation - b.translation)
    }
}

impl Task for Distance {
    fn relation(&self) -> Relation {
        self.relation
    }

    fn desired(&self, out: &mut DVector<f64>) {
        out[0] = self.desired;
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = self.offset(ctx)?.norm();
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let d = self.offset(ctx)?;
        let length = d.norm();
        if length == 0.0 {
            return Err(TaskError::Invalid(
                "the two frames coincide: their distance has no direction to grow in".into(),
            ));
        }
        let n = d / length;
        let root = ctx.world.state.tree().root();
        // nᵀ J_a, then minus nᵀ J_b, into the one row.
        for (frame, sign) in [(&self.a, 1.0), (&self.b, -1.0)] {
            self.jacobian.with(ctx, frame, root, |j| {
                for c in 0..j.ncols() {
                    out[(0, c)] += sign * n.dot(&j.fixed_view::<3, 1>(0, c));
                }
            })?;
        }
        Ok(())
    }
}

//! Pointing a frame's axis: [`AxisAlign`] along a world direction `d`,
//! [`LookAt`] at a point (fixed in the world or another frame's origin).
//! Both are 2-D errors in the frame's two other axes `v₁`, `v₂`, zero when
//! the axis `a` is parallel to the target direction:
//! - `AxisAlign`: `γᵢ = vᵢᵀ d`, with `∂γᵢ/∂x = (vᵢ × d)ᵀ J_ω`;
//! - `LookAt`: `γᵢ = vᵢᵀ r`, `r = p − o` (the point from the frame's
//!   origin, so `γ` is how far the axis line passes from the point, in m),
//!   with `∂γᵢ/∂x = (vᵢ × r)ᵀ J_ω − vᵢᵀ J_o + vᵢᵀ J_p`.
//!
//! `J` are the world-aligned Jacobians (`ω` the angular rows, `o` and `p`
//! the origins' linear rows). Like any 2-D pointing error, `γ = 0` holds
//! for `a = ±d`: the axis turns to the nearer of the two, so start it
//! within 90° of the direction wanted.

use crate::buffer::JacobianBuffer;
use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::spatial::unit_vector;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::Frame;

/// The frame's axis (x, y or z) that points, and the two others.
fn axes(axis: usize, ctx: &Context, frame: &Frame) -> Result<[Vector3<f64>; 2], TaskError> {
    let root = ctx.world.state.tree().root();
    let r = ctx.world.pose(frame, root)?.rotation;
    let m = r.matrix();
    Ok([
        m.column((axis + 1) % 3).into(),
        m.column((axis + 2) % 3).into(),
    ])
}

fn axis_index(axis: char) -> Result<usize, TaskError> {
    match axis {
        'x' => Ok(0),
        'y' => Ok(1),
        'z' => Ok(2),
        other => Err(TaskError::Invalid(format!(
            "the pointing axis is `x`, `y` or `z`, got `{other}`"
        ))),
    }
}

/// `frame`'s `axis` along the unit world direction `d`.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisAlign {
    frame: Frame,
    axis: usize,
    direction: Vector3<f64>,
    jacobian: JacobianBuffer,
}

impl AxisAlign {
    /// `frame`'s `axis` (`'x'`, `'y'` or `'z'`) along `direction` (finite,
    /// non-zero; normalised here).
    pub fn new(frame: Frame, axis: char, direction: Vector3<f64>) -> Result<Self, TaskError> {
        let direction = unit_vector(&direction).ok_or_else(|| {
            TaskError::Invalid(format!(
                "the direction must be 3 finite numbers, not all 0, got {:?}",
                direction.as_slice()
            ))
        })?;
        Ok(Self {
            frame,
            axis: axis_index(axis)?,
            direction,
            jacobian: JacobianBuffer::default(),
        })
    }
}

impl Task for AxisAlign {
    fn dim(&self) -> usize {
        2
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        for (i, v) in axes(self.axis, ctx, &self.frame)?.iter().enumerate() {
            out[i] = v.dot(&self.direction);
        }
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let v = axes(self.axis, ctx, &self.frame)?;
        let root = ctx.world.state.tree().root();
        self.jacobian.with(ctx, &self.frame, root, |j| {
            for (i, vi) in v.iter().enumerate() {
                let w = vi.cross(&self.direction);
                for c in 0..j.ncols() {
                    out[(i, c)] = w.dot(&j.fixed_view::<3, 1>(3, c));
                }
            }
        })
    }
}

/// `frame`'s `axis` pointing at `target`'s origin.
#[derive(Debug, Clone, PartialEq)]
pub struct LookAt {
    frame: Frame,
    axis: usize,
    target: Frame,
    jacobian: JacobianBuffer,
}

impl LookAt {
    /// `frame`'s `axis` (`'x'`, `'y'` or `'z'`) at `target`'s origin (a
    /// point fixed in the world: a [`Frame::Link`] on the root, offset).
    pub fn new(frame: Frame, axis: char, target: Frame) -> Result<Self, TaskError> {
        Ok(Self {
            frame,
            axis: axis_index(axis)?,
            target,
            jacobian: JacobianBuffer::default(),
        })
    }

    /// `r = p − o` in the world.
    fn offset(&self, ctx: &Context) -> Result<Vector3<f64>, TaskError> {
        let root = ctx.world.state.tree().root();
        let o = ctx.world.pose(&self.frame, root)?.translation;
        let p = ctx.world.pose(&self.target, root)?.translation;
        Ok(p - o)
    }
}

impl Task for LookAt {
    fn dim(&self) -> usize {
        2
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let r = self.offset(ctx)?;
        for (i, v) in axes(self.axis, ctx, &self.frame)?.iter().enumerate() {
            out[i] = v.dot(&r);
        }
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let (v, r) = (axes(self.axis, ctx, &self.frame)?, self.offset(ctx)?);
        let root = ctx.world.state.tree().root();
        // The frame: its turning (vᵢ × r)ᵀ J_ω and its origin −vᵢᵀ J_o.
        self.jacobian.with(ctx, &self.frame, root, |j| {
            for (i, vi) in v.iter().enumerate() {
                let w = vi.cross(&r);
                for c in 0..j.ncols() {
                    out[(i, c)] =
                        w.dot(&j.fixed_view::<3, 1>(3, c)) - vi.dot(&j.fixed_view::<3, 1>(0, c));
                }
            }
        })?;
        // The target's origin: +vᵢᵀ J_p.
        self.jacobian.with(ctx, &self.target, root, |j| {
            for (i, vi) in v.iter().enumerate() {
                for c in 0..j.ncols() {
                    out[(i, c)] += vi.dot(&j.fixed_view::<3, 1>(0, c));
                }
            }
        })
    }
}

//! Region constraints on a frame's origin `p` (world coordinates, `J` the
//! linear rows of its world-aligned Jacobian):
//! - [`HalfSpace`]: `γ = nᵀp ≥ d`, `∂γ/∂x = nᵀJ`;
//! - [`InBox`]: `γᵢ = (pᵢ − cᵢ)/hᵢ ∈ [−1, 1]`, the box of centre `c` and
//!   half extents `h` (axis-aligned), `∂γᵢ/∂x = Jᵢ/hᵢ`;
//! - [`InCone`]: `γ = uᵀr − cos θ ‖r‖ ≥ 0`, `r = p − a`, inside the cone of
//!   apex `a`, unit axis `u` and half-angle `θ`, with
//!   `∂γ/∂x = (u − cos θ r/‖r‖)ᵀJ`.

use crate::buffer::JacobianBuffer;
use nalgebra::{DMatrix, DVector, Vector3};
use qpstack_core::constraint::Relation;
use qpstack_core::spatial::unit_vector;
use qpstack_core::task::{Context, Task, TaskError};
use qpstack_core::world::Frame;

/// `v` as a unit vector ([`unit_vector`]), or why not; `what` names it.
fn unit(v: Vector3<f64>, what: &str) -> Result<Vector3<f64>, TaskError> {
    unit_vector(&v).ok_or_else(|| {
        TaskError::Invalid(format!(
            "{what} must be 3 finite numbers, not all 0, got {:?}",
            v.as_slice()
        ))
    })
}

fn finite(v: &[f64], what: &str) -> Result<(), TaskError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(TaskError::Invalid(format!(
            "{what} must be finite numbers, got {v:?}"
        )))
    }
}

/// The origin of `frame` in the world.
fn origin(ctx: &Context, frame: &Frame) -> Result<Vector3<f64>, TaskError> {
    let root = ctx.world.state.tree().root();
    Ok(ctx.world.pose(frame, root)?.translation)
}

/// `nᵀp ≥ d`: the frame's origin on the side of the plane `n` points to.
#[derive(Debug, Clone, PartialEq)]
pub struct HalfSpace {
    frame: Frame,
    normal: Vector3<f64>,
    offset: f64,
    jacobian: JacobianBuffer,
}

impl HalfSpace {
    /// `frame`'s origin where `normal · p ≥ offset` (`normal` normalised
    /// here, so `offset` is the plane's signed distance from the origin).
    pub fn new(frame: Frame, normal: Vector3<f64>, offset: f64) -> Result<Self, TaskError> {
        finite(&[offset], "the plane's offset")?;
        Ok(Self {
            frame,
            normal: unit(normal, "the plane's normal")?,
            offset,
            jacobian: JacobianBuffer::default(),
        })
    }
}

impl Task for HalfSpace {
    fn relation(&self) -> Relation {
        Relation::AtLeast
    }

    fn desired(&self, out: &mut DVector<f64>) {
        out[0] = self.offset;
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        out[0] = self.normal.dot(&origin(ctx, &self.frame)?);
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let root = ctx.world.state.tree().root();
        self.jacobian.with(ctx, &self.frame, root, |j| {
            for c in 0..j.ncols() {
                out[(0, c)] = self.normal.dot(&j.fixed_view::<3, 1>(0, c));
            }
        })
    }
}

/// The frame's origin inside an axis-aligned box.
#[derive(Debug, Clone, PartialEq)]
pub struct InBox {
    frame: Frame,
    centre: Vector3<f64>,
    half_extents: Vector3<f64>,
    jacobian: JacobianBuffer,
}

impl InBox {
    /// `frame`'s origin within `centre ± half_extents` (finite, each > 0).
    pub fn new(
        frame: Frame,
        centre: Vector3<f64>,
        half_extents: Vector3<f64>,
    ) -> Result<Self, TaskError> {
        finite(centre.as_slice(), "the box's centre")?;
        finite(half_extents.as_slice(), "the box's half extents")?;
        if half_extents.iter().any(|h| *h <= 0.0) {
            return Err(TaskError::Invalid(format!(
                "the box's half extents must be > 0, got {:?}",
                half_extents.as_slice()
            )));
        }
        Ok(Self {
            frame,
            centre,
            half_extents,
            jacobian: JacobianBuffer::default(),
        })
    }
}

impl Task for InBox {
    fn relation(&self) -> Relation {
        Relation::Band {
            lower: -1.0,
            upper: 1.0,
        }
    }

    fn dim(&self) -> usize {
        3
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let p = origin(ctx, &self.frame)?;
        for i in 0..3 {
            out[i] = (p[i] - self.centre[i]) / self.half_extents[i];
        }
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let root = ctx.world.state.tree().root();
        self.jacobian.with(ctx, &self.frame, root, |j| {
            for i in 0..3 {
                for c in 0..j.ncols() {
                    out[(i, c)] = j[(i, c)] / self.half_extents[i];
                }
            }
        })
    }
}

/// The frame's origin inside a cone.
#[derive(Debug, Clone, PartialEq)]
pub struct InCone {
    frame: Frame,
    apex: Vector3<f64>,
    axis: Vector3<f64>,
    cos_half_angle: f64,
    jacobian: JacobianBuffer,
}

impl InCone {
    /// `frame`'s origin inside the cone of `apex`, `axis` (normalised here)
    /// and `half_angle` (rad, in (0, π/2]).
    pub fn new(
        frame: Frame,
        apex: Vector3<f64>,
        axis: Vector3<f64>,
        half_angle: f64,
    ) -> Result<Self, TaskError> {
        finite(apex.as_slice(), "the cone's apex")?;
        if !(half_angle > 0.0 && half_angle <= std::f64::consts::FRAC_PI_2) {
            return Err(TaskError::Invalid(format!(
                "the cone's half angle must be in (0, π/2] rad, got {half_angle}"
            )));
        }
        Ok(Self {
            frame,
            apex,
            axis: unit(axis, "the cone's axis")?,
            cos_half_angle: half_angle.cos(),
            jacobian: JacobianBuffer::default(),
        })
    }
}

impl Task for InCone {
    fn relation(&self) -> Relation {
        Relation::AtLeast
    }

    fn dim(&self) -> usize {
        1
    }

    fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
        let r = origin(ctx, &self.frame)? - self.apex;
        out[0] = self.axis.dot(&r) - self.cos_half_angle * r.norm();
        Ok(())
    }

    fn gradient(&self, ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
        let r = origin(ctx, &self.frame)? - self.apex;
        let length = r.norm();
        if length == 0.0 {
            return Err(TaskError::Invalid(
                "the frame is at the cone's apex: the constraint has no direction there".into(),
            ));
        }
        let g = self.axis - r * (self.cos_half_angle / length);
        let root = ctx.world.state.tree().root();
        self.jacobian.with(ctx, &self.frame, root, |j| {
            for c in 0..j.ncols() {
                out[(0, c)] = g.dot(&j.fixed_view::<3, 1>(0, c));
            }
        })
    }
}

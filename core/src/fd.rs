//! A finite-difference checker for Jacobians, gradients and time derivatives.
//!
//! Public so users can check their own tasks the way qpstack checks its own:
//! compute the analytic matrix, compute the numerical one with a central
//! difference, and [`compare`] them.

use crate::error::KinematicsError;
use crate::jacobian::{JacobianKind, JointGroup};
use crate::numeric::nan_max;
use crate::spatial::{rotation_log, stack, Pose};
use crate::state::KinematicState;
use crate::task::{Context, Inputs, Task, TaskError};
use crate::tree::{KinematicTree, LinkId};
use crate::world::World;
use nalgebra::{DMatrix, DVector, Matrix6xX};
use std::sync::Arc;
use thiserror::Error;

/// Settings of a finite-difference check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FdSettings {
    /// Central-difference step `h` (default `1e-6`).
    pub step: f64,
    /// Allowed error per entry, relative: `|a − n| ≤ tolerance · (1 + |n|)` (default `1e-6`).
    pub tolerance: f64,
}

impl Default for FdSettings {
    fn default() -> Self {
        Self {
            step: 1e-6,
            tolerance: 1e-6,
        }
    }
}

/// Why an analytic matrix failed the check.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FdError {
    /// The two matrices have different shapes.
    #[error("analytic matrix is {analytic:?}, finite-difference matrix is {numeric:?}")]
    Shape {
        /// (rows, columns) of the analytic matrix.
        analytic: (usize, usize),
        /// (rows, columns) of the numerical matrix.
        numeric: (usize, usize),
    },
    /// An entry differs by more than the tolerance.
    #[error(transparent)]
    Mismatch(#[from] FdMismatch),
    /// The function could not be evaluated at the given point.
    #[error("cannot evaluate: {0}")]
    Evaluation(String),
    /// A task's [`Task::evaluate`] wrote other numbers than its `value`,
    /// `gradient` and `time_derivative`.
    #[error(
        "evaluate() differs from value(), gradient() and time_derivative() in the {what}: {source}"
    )]
    Inconsistent {
        /// Which of the three differs.
        what: &'static str,
        /// Where and by how much.
        source: Box<FdError>,
    },
}

/// An entry where the analytic and numerical matrices disagree.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("entry ({row}, {col}): analytic {analytic:.9e}, finite difference {numeric:.9e} (error {error:.3e} > tolerance {tolerance:.1e})")]
pub struct FdMismatch {
    /// Row of the worst entry.
    pub row: usize,
    /// Column of the worst entry.
    pub col: usize,
    /// Analytic value there.
    pub analytic: f64,
    /// Numerical value there.
    pub numeric: f64,
    /// Its scaled error.
    pub error: f64,
    /// The tolerance it broke.
    pub tolerance: f64,
}

/// The central-difference Jacobian `∂f/∂x` of a vector function at `x`.
pub fn numerical_jacobian(
    mut f: impl FnMut(&[f64]) -> DVector<f64>,
    x: &[f64],
    step: f64,
) -> DMatrix<f64> {
    let mut xp = x.to_vec();
    let mut cols = Vec::with_capacity(x.len());
    for i in 0..x.len() {
        xp[i] = x[i] + step;
        let plus = f(&xp);
        xp[i] = x[i] - step;
        let minus = f(&xp);
        xp[i] = x[i];
        cols.push((plus - minus) / (2.0 * step));
    }
    if cols.is_empty() {
        return DMatrix::zeros(f(x).len(), 0);
    }
    DMatrix::from_columns(&cols)
}

/// The central-difference derivative of a scalar or vector function of time.
pub fn numerical_time_derivative(
    mut f: impl FnMut(f64) -> DVector<f64>,
    t: f64,
    step: f64,
) -> DVector<f64> {
    (f(t + step) - f(t - step)) / (2.0 * step)
}

/// The central-difference velocity Jacobian of a pose-valued function, of
/// the given kind (see [`JacobianKind`]), as a 6 × len(x) matrix.
pub fn numerical_twist_jacobian(
    mut f: impl FnMut(&[f64]) -> Pose,
    x: &[f64],
    step: f64,
    kind: JacobianKind,
) -> DMatrix<f64> {
    let g0 = f(x);
    let mut xp = x.to_vec();
    let mut out = DMatrix::zeros(6, x.len());
    for i in 0..x.len() {
        xp[i] = x[i] + step;
        let gp = f(&xp);
        xp[i] = x[i] - step;
        let gm = f(&xp);
        xp[i] = x[i];
        let col = match kind {
            JacobianKind::Spatial => {
                (((gp * g0.inverse()).log()) - ((gm * g0.inverse()).log())) / (2.0 * step)
            }
            JacobianKind::Body => {
                ((g0.inverse() * gp).log() - (g0.inverse() * gm).log()) / (2.0 * step)
            }
            JacobianKind::OriginAligned => {
                let v = (gp.translation - gm.translation) / (2.0 * step);
                let w = (rotation_log(&(gp.rotation * g0.rotation.inverse()))
                    - rotation_log(&(gm.rotation * g0.rotation.inverse())))
                    / (2.0 * step);
                stack(&v, &w)
            }
        };
        out.set_column(i, &col);
    }
    out
}

/// Compares an analytic matrix with a numerical one entry by entry; returns
/// the largest scaled error, or the worst entry if it exceeds the tolerance.
pub fn compare(
    analytic: &DMatrix<f64>,
    numeric: &DMatrix<f64>,
    tolerance: f64,
) -> Result<f64, FdError> {
    if analytic.shape() != numeric.shape() {
        return Err(FdError::Shape {
            analytic: analytic.shape(),
            numeric: numeric.shape(),
        });
    }
    let mut worst = (0.0, 0, 0);
    for r in 0..analytic.nrows() {
        for c in 0..analytic.ncols() {
            let (a, n) = (analytic[(r, c)], numeric[(r, c)]);
            let e = (a - n).abs() / (1.0 + n.abs());
            // NaN counts as the worst possible error.
            if e.is_nan() || e > worst.0 {
                worst = (if e.is_nan() { f64::INFINITY } else { e }, r, c);
            }
        }
    }
    let (error, row, col) = worst;
    if error <= tolerance {
        Ok(error)
    } else {
        Err(FdError::Mismatch(FdMismatch {
            row,
            col,
            analytic: analytic[(row, col)],
            numeric: numeric[(row, col)],
            error,
            tolerance,
        }))
    }
}

/// Checks, at configuration `q`, every Jacobian kind of `frame` relative to
/// `reference` over `group`, and their closed-form derivatives `∂J/∂q_k`,
/// against central differences. Returns the largest scaled error.
pub fn check_frame_jacobians(
    tree: &Arc<KinematicTree>,
    q: &[f64],
    frame: LinkId,
    reference: LinkId,
    group: &JointGroup,
    settings: FdSettings,
) -> Result<f64, FdError> {
    let invalid = |e: KinematicsError| FdError::Evaluation(e.to_string());
    let state = KinematicState::new(tree.clone(), q).map_err(invalid)?;
    // Moves only the group's variables, starting from `q`.
    let at = |x: &[f64]| -> Result<KinematicState, KinematicsError> {
        let mut full = q.to_vec();
        for (col, &v) in group.variables().iter().enumerate() {
            full[v] = x[col];
        }
        KinematicState::new(tree.clone(), &full)
    };
    let x0: Vec<f64> = group.gather(q).iter().copied().collect();
    let mut worst: f64 = 0.0;
    for kind in [
        JacobianKind::OriginAligned,
        JacobianKind::Spatial,
        JacobianKind::Body,
    ] {
        let analytic = state.jacobian(frame, reference, kind, group);
        let numeric = numerical_twist_jacobian(
            |x| {
                at(x)
                    .map(|s| s.relative_pose(reference, frame))
                    .unwrap_or(Pose::identity())
            },
            &x0,
            settings.step,
            kind,
        );
        worst = nan_max(
            worst,
            compare(&to_dmatrix(&analytic), &numeric, settings.tolerance)?,
        );
        let derivatives = state.jacobian_derivatives(frame, reference, kind, group);
        let numeric = numerical_jacobian(
            |x| {
                let j = at(x).map(|s| s.jacobian(frame, reference, kind, group));
                DVector::from_column_slice(j.as_ref().map(|j| j.as_slice()).unwrap_or(&[]))
            },
            &x0,
            settings.step,
        );
        for (k, dk) in derivatives.iter().enumerate() {
            // Column k of the numerical Jacobian of vec(J) is vec(∂J/∂x_k).
            let col = numeric.column(k);
            let numeric_dk = DMatrix::from_column_slice(6, group.len(), col.as_slice());
            worst = nan_max(
                worst,
                compare(&to_dmatrix(dk), &numeric_dk, settings.tolerance)?,
            );
        }
    }
    Ok(worst)
}

/// Checks a task at `world` and `inputs`: its gradient against central
/// differences of its value over every position `[q; χ…]`, its time
/// derivative against a central difference in time, and that
/// [`Task::evaluate`] (what a stage calls) writes what the three write. The
/// task is updated once at the nominal point, as a stage would. Returns the
/// largest scaled error.
pub fn check_task(
    task: &mut dyn Task,
    world: &World,
    inputs: &Inputs,
    settings: FdSettings,
) -> Result<f64, FdError> {
    let invalid = |e: TaskError| FdError::Evaluation(e.to_string());
    let ctx = Context { world, inputs };
    task.update(&ctx).map_err(invalid)?;
    let (dim, width) = (task.dim(), world.width());
    let mut gradient = DMatrix::zeros(dim, width);
    task.gradient(&ctx, &mut gradient).map_err(invalid)?;
    let mut dt = DVector::zeros(dim);
    task.time_derivative(&ctx, &mut dt).map_err(invalid)?;
    let mut value = DVector::zeros(dim);
    task.value(&ctx, &mut value).map_err(invalid)?;
    // What a stage gets from the task, against the three above.
    let (mut value_e, mut gradient_e, mut dt_e) = (
        DVector::zeros(dim),
        DMatrix::zeros(dim, width),
        DVector::zeros(dim),
    );
    task.evaluate(&ctx, &mut value_e, &mut gradient_e, &mut dt_e)
        .map_err(invalid)?;
    let column = |v: &DVector<f64>| DMatrix::from_column_slice(dim, 1, v.as_slice());
    for (what, a, b) in [
        ("value", column(&value_e), column(&value)),
        ("gradient", gradient_e, gradient.clone()),
        ("time derivative", column(&dt_e), column(&dt)),
    ] {
        compare(&a, &b, settings.tolerance).map_err(|e| FdError::Inconsistent {
            what,
            source: Box::new(e),
        })?;
    }
    let value_at = |w: &World, i: &Inputs| -> Result<DVector<f64>, FdError> {
        let mut out = DVector::zeros(dim);
        task.value(
            &Context {
                world: w,
                inputs: i,
            },
            &mut out,
        )
        .map_err(invalid)?;
        Ok(out)
    };
    let x0 = world.positions();
    let mut moved = world.clone();
    let mut failure = None;
    let numeric = numerical_jacobian(
        |x| {
            let v = moved
                .set_positions(x)
                .map_err(|e| FdError::Evaluation(e.to_string()))
                .and_then(|()| value_at(&moved, inputs));
            v.unwrap_or_else(|e| {
                failure = Some(e);
                DVector::zeros(dim)
            })
        },
        x0.as_slice(),
        settings.step,
    );
    if let Some(e) = failure {
        return Err(e);
    }
    let worst = compare(&gradient, &numeric, settings.tolerance)?;
    let shifted = |t: f64| Inputs { time: t, ..*inputs };
    let plus = value_at(world, &shifted(inputs.time + settings.step))?;
    let minus = value_at(world, &shifted(inputs.time - settings.step))?;
    let numeric_dt = (plus - minus) / (2.0 * settings.step);
    let worst_dt = compare(
        &DMatrix::from_column_slice(dim, 1, dt.as_slice()),
        &DMatrix::from_column_slice(dim, 1, numeric_dt.as_slice()),
        settings.tolerance,
    )?;
    Ok(worst.max(worst_dt))
}

/// A 6×n matrix as a dynamic one.
pub fn to_dmatrix(m: &Matrix6xX<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(6, m.ncols(), m.as_slice())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checker_accepts_a_right_gradient_and_rejects_a_wrong_one() {
        let f = |x: &[f64]| DVector::from_vec(vec![x[0].sin() * x[1], x[1] * x[1]]);
        let x = [0.4_f64, -1.3];
        let right =
            DMatrix::from_row_slice(2, 2, &[x[0].cos() * x[1], x[0].sin(), 0.0, 2.0 * x[1]]);
        let numeric = numerical_jacobian(f, &x, 1e-6);
        assert!(compare(&right, &numeric, 1e-8).is_ok());
        let mut wrong = right.clone();
        wrong[(1, 1)] *= 1.001;
        match compare(&wrong, &numeric, 1e-6) {
            Err(FdError::Mismatch(m)) => assert_eq!((m.row, m.col), (1, 1)),
            other => panic!("expected a mismatch, got {other:?}"),
        }
        assert!(matches!(
            compare(&right, &DMatrix::zeros(2, 3), 1.0),
            Err(FdError::Shape { .. })
        ));
    }

    /// `γ = q₀` whose `evaluate` writes `2 q₀` (as a wrong override would)
    /// when `wrong`.
    struct Joint {
        wrong: bool,
    }

    impl Task for Joint {
        fn dim(&self) -> usize {
            1
        }
        fn value(&self, ctx: &Context, out: &mut DVector<f64>) -> Result<(), TaskError> {
            out[0] = ctx.world.state.q()[0];
            Ok(())
        }
        fn gradient(&self, _ctx: &Context, out: &mut DMatrix<f64>) -> Result<(), TaskError> {
            out[(0, 0)] = 1.0;
            Ok(())
        }
        fn evaluate(
            &self,
            ctx: &Context,
            value: &mut DVector<f64>,
            gradient: &mut DMatrix<f64>,
            _time_derivative: &mut DVector<f64>,
        ) -> Result<(), TaskError> {
            self.value(ctx, value)?;
            if self.wrong {
                value[0] *= 2.0;
            }
            self.gradient(ctx, gradient)
        }
    }

    #[test]
    fn an_evaluate_that_differs_from_the_three_methods_is_caught(
    ) -> Result<(), Box<dyn std::error::Error>> {
        use crate::tree::{JointKind, JointSpec};
        let links = ["base".to_string(), "tip".to_string()];
        let joint = JointSpec::new(
            "j",
            JointKind::Revolute,
            "base",
            "tip",
            Pose::identity(),
            nalgebra::Vector3::z(),
        );
        let tree = Arc::new(KinematicTree::new(&links, vec![joint])?);
        let world = World::new(KinematicState::new(tree, &[0.3])?, vec![])?;
        let inputs = Inputs::at(0.0);
        let settings = FdSettings::default();
        let right = check_task(&mut Joint { wrong: false }, &world, &inputs, settings)?;
        assert!(right < 1e-9, "the right override scores {right:e}");
        match check_task(&mut Joint { wrong: true }, &world, &inputs, settings) {
            Err(FdError::Inconsistent { what, .. }) => assert_eq!(what, "value"),
            other => panic!("expected the override to be caught, got {other:?}"),
        }
        Ok(())
    }

    #[test]
    fn nan_is_never_within_tolerance() {
        let a = DMatrix::from_element(1, 1, f64::NAN);
        let n = DMatrix::from_element(1, 1, 0.0);
        assert!(compare(&a, &n, 1.0).is_err());
    }
}

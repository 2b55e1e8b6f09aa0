//! Linearising a constraint (Sec. IV-D): a task's value, gradient over the
//! world's velocities and time derivative become the rows
//! `lower ≤ G x ≤ upper` over a stage's decision vector `x`, with the
//! velocities of columns outside the stage (solved by earlier stages) moved
//! to the bounds.

use super::{Constraint, StageError, LARGEST_ENTRY};
use crate::constraint::Relation;
use crate::numeric::all_within;
use crate::task::Context;
use nalgebra::{DMatrix, DVector};

/// One constraint linearised at the current state: `lower ≤ G x ≤ upper`
/// over the stage's decision vector, known velocities already moved right.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearised {
    /// The task's name.
    pub name: String,
    /// `γ` at the current state.
    pub value: DVector<f64>,
    /// `γ_d`.
    pub desired: DVector<f64>,
    /// `G = ∂γ/∂x` restricted to the decision columns.
    pub gradient: DMatrix<f64>,
    /// Row lower bounds (`−∞` for none).
    pub lower: DVector<f64>,
    /// Row upper bounds (`+∞` for none).
    pub upper: DVector<f64>,
    /// The relation.
    pub relation: Relation,
    /// Slack weight (`None`: hard), as given.
    pub weight: Option<f64>,
    /// How far it is switched on, in `[0, 1]` (0: off).
    pub activation: f64,
    /// Priority level.
    pub level: usize,
}

impl Linearised {
    /// A zero constraint of `dim` rows over `n` decision variables.
    pub(super) fn sized(dim: usize, n: usize) -> Self {
        Self {
            name: String::new(),
            value: DVector::zeros(dim),
            desired: DVector::zeros(dim),
            gradient: DMatrix::zeros(dim, n),
            lower: DVector::zeros(dim),
            upper: DVector::zeros(dim),
            relation: Relation::Equal,
            weight: None,
            activation: 1.0,
            level: 0,
        }
    }

    /// Keeps the storage when the shape is unchanged (every tick but the first).
    fn resize(&mut self, dim: usize, n: usize) {
        if self.gradient.shape() != (dim, n) {
            *self = Self::sized(dim, n);
        }
    }

    /// Whether the relation is `=`.
    pub fn is_equality(&self) -> bool {
        self.relation == Relation::Equal
    }

    /// The least slack `ν` with `lower ≤ G x + ν ≤ upper`.
    pub fn slack(&self, x: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(self.value.len());
        self.slack_into(x, &mut out);
        out
    }

    /// [`slack`](Self::slack) into `out`, reusing its storage.
    pub fn slack_into(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
        ensure_len(out, self.gradient.nrows());
        self.gradient.mul_to(x, out);
        for (i, v) in out.iter_mut().enumerate() {
            let gx = *v;
            *v = if gx < self.lower[i] {
                self.lower[i] - gx
            } else if gx > self.upper[i] {
                self.upper[i] - gx
            } else {
                0.0
            };
        }
    }
}

/// Makes `v` of length `n`, reallocating only when the length changes.
pub(super) fn ensure_len(v: &mut DVector<f64>, n: usize) {
    if v.len() != n {
        *v = DVector::zeros(n);
    }
}

/// World-width buffers kept from tick to tick.
#[derive(Default)]
pub(super) struct Buffers {
    /// Per constraint, its full `dim × width` gradient.
    full: Vec<DMatrix<f64>>,
    /// Per constraint, its `∂γ/∂t`.
    dt: Vec<DVector<f64>>,
    /// Known velocities, zero on the stage's own columns.
    outside: DVector<f64>,
    /// Whether any of them is nonzero (else no row's bounds move).
    moving: bool,
}

impl Buffers {
    /// Takes `known` (world width) as the velocities outside `columns`.
    pub(super) fn known(&mut self, known: &DVector<f64>, columns: &[usize]) {
        ensure_len(&mut self.outside, known.len());
        self.outside.copy_from(known);
        for &c in columns {
            self.outside[c] = 0.0;
        }
        self.moving = self.outside.iter().any(|&k| k != 0.0);
    }

    /// The known velocities, zero on the stage's own columns.
    pub(super) fn outside(&self) -> &DVector<f64> {
        &self.outside
    }
}

/// Updates constraint `c` (number `index` of stage `stage`) at `ctx` and
/// writes its rows over `columns` into `lin`: `G` the gradient's columns,
/// the rule's bounds less the known velocities' share `G_k k`.
pub(super) fn linearise(
    c: &mut Constraint,
    ctx: &Context,
    columns: &[usize],
    bufs: &mut Buffers,
    index: usize,
    lin: &mut Linearised,
    stage: &str,
) -> Result<(), StageError> {
    let width = ctx.world.width();
    let name = c.name.as_str();
    let err = |source| StageError::Task {
        stage: stage.to_string(),
        task: name.to_string(),
        source,
    };
    c.task.update(ctx).map_err(err)?;
    let dim = c.task.dim();
    lin.resize(dim, columns.len());
    if lin.name != name {
        lin.name = name.to_string();
    }
    if bufs.full.len() <= index {
        bufs.full.resize_with(index + 1, || DMatrix::zeros(0, 0));
    }
    let full = &mut bufs.full[index];
    if full.shape() != (dim, width) {
        *full = DMatrix::zeros(dim, width);
    } else {
        // Slices here and below: nalgebra's element iterators and 2-D
        // indexing cost several instructions per entry on this hot path.
        full.as_mut_slice().fill(0.0);
    }
    lin.value.as_mut_slice().fill(0.0);
    if bufs.dt.len() <= index {
        bufs.dt.resize_with(index + 1, || DVector::zeros(0));
    }
    let dt = &mut bufs.dt[index];
    ensure_len(dt, dim);
    dt.as_mut_slice().fill(0.0);
    let task = &c.task;
    task.evaluate(ctx, &mut lin.value, full, dt).map_err(err)?;
    let (entries, outside) = (full.as_slice(), bufs.outside.as_slice());
    // Every number the task gave within ±LARGEST_ENTRY (NaN fails too).
    let refuse = |what: &'static str, value: f64| {
        if value.is_finite() {
            StageError::TooLarge {
                stage: stage.to_string(),
                task: name.to_string(),
                what,
                value,
            }
        } else {
            StageError::NonFinite {
                stage: stage.to_string(),
                task: name.to_string(),
                what,
            }
        }
    };
    let within = |v: &f64| v.abs() <= LARGEST_ENTRY;
    if !all_within(entries, LARGEST_ENTRY) {
        if let Some(&g) = entries.iter().find(|g| !within(g)) {
            return Err(refuse("gradient", g));
        }
    }
    for r in 0..dim {
        // Known velocities of columns outside the stage move right (none
        // move in a stage that solves all of them: no shift, as the sum of
        // zero products would give). Row r of the column-major gradient:
        // every dim-th entry from r.
        let shift: f64 = if bufs.moving {
            let row = entries.iter().skip(r).step_by(dim);
            row.zip(outside).map(|(g, k)| g * k).sum()
        } else {
            0.0
        };
        for (what, v) in [("value", lin.value[r]), ("time derivative", dt[r])] {
            if !within(&v) {
                return Err(refuse(what, v));
            }
        }
        let (lo, hi) = c.rule.bounds(lin.value[r], c.desired[r], dt[r]);
        lin.lower[r] = lo - shift;
        lin.upper[r] = hi - shift;
    }
    for (j, &col) in columns.iter().enumerate() {
        lin.gradient.column_mut(j).copy_from(&full.column(col));
    }
    lin.desired.copy_from(&c.desired);
    lin.relation = c.rule.relation();
    lin.weight = c.rule.slack_weight();
    lin.activation = c.activation;
    lin.level = c.level;
    Ok(())
}

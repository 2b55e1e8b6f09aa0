//! Jacobian kinds, joint groups, closed-form Jacobian derivatives (Appendix II)
//! and the manipulability measure (9) with its gradient.

use crate::error::KinematicsError;
use crate::linalg::cholesky_in_place;
use crate::spatial::{ad, bracket, skew, Pose, Twist};
use crate::tree::KinematicTree;
use nalgebra::storage::StorageMut;
use nalgebra::{DMatrix, DMatrixView, DVector, Dyn, Matrix, Matrix3, Matrix6xX, U6};

/// Which velocity a Jacobian maps joint velocities to. All are expressed in
/// the reference frame's axes; they differ in the point whose velocity is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JacobianKind {
    /// `[ṗ; ω]`: the frame origin's linear velocity and the angular velocity,
    /// in reference axes (Pinocchio's LOCAL_WORLD_ALIGNED). The default.
    #[default]
    OriginAligned,
    /// Murray's spatial velocity `(ġ g⁻¹)^∨`: the velocity of the body point
    /// at the reference origin. Rigid-body consistent: equal for all frames of one body.
    Spatial,
    /// Murray's body velocity `(g⁻¹ ġ)^∨`, in the frame's own axes.
    Body,
}

impl JacobianKind {
    /// Converts in place a Jacobian holding world-axes origin velocities
    /// (relative to `reference`) into this kind.
    pub(crate) fn convert_world_origin_aligned<S: StorageMut<f64, U6, Dyn>>(
        self,
        jac: &mut Matrix<f64, U6, Dyn, S>,
        world_from_ref: &Pose,
        ref_from_frame: &Pose,
    ) {
        let is_world = world_from_ref.rotation == nalgebra::Rotation3::identity();
        if is_world && self == JacobianKind::OriginAligned {
            return;
        }
        let rt = world_from_ref.rotation.inverse().into_inner();
        let p = ref_from_frame.translation;
        let rf_t = ref_from_frame.rotation.inverse().into_inner();
        for mut c in jac.column_iter_mut() {
            let v = rt * c.fixed_rows::<3>(0);
            let w = rt * c.fixed_rows::<3>(3);
            let (v, w) = match self {
                JacobianKind::OriginAligned => (v, w),
                JacobianKind::Spatial => (v + p.cross(&w), w),
                JacobianKind::Body => (rf_t * v, rf_t * w),
            };
            c.fixed_rows_mut::<3>(0).copy_from(&v);
            c.fixed_rows_mut::<3>(3).copy_from(&w);
        }
    }
}

/// Converts in place a spatial Jacobian (reference coordinates) of a frame at
/// `ref_from_frame` into `kind`.
pub fn convert_spatial(kind: JacobianKind, jac: &mut Matrix6xX<f64>, ref_from_frame: &Pose) {
    let p = ref_from_frame.translation;
    let rf_t = ref_from_frame.rotation.inverse().into_inner();
    for mut c in jac.column_iter_mut() {
        let v = c.fixed_rows::<3>(0).into_owned();
        let w = c.fixed_rows::<3>(3).into_owned();
        let (v, w) = match kind {
            JacobianKind::Spatial => (v, w),
            JacobianKind::OriginAligned => (v - p.cross(&w), w),
            JacobianKind::Body => (rf_t * (v - p.cross(&w)), rf_t * w),
        };
        c.fixed_rows_mut::<3>(0).copy_from(&v);
        c.fixed_rows_mut::<3>(3).copy_from(&w);
    }
}

/// A named, ordered subset of a tree's variables: the columns of a Jacobian.
#[derive(Debug, Clone, PartialEq)]
pub struct JointGroup {
    name: String,
    variables: Vec<usize>,
    column_of: Vec<Option<usize>>,
}

impl JointGroup {
    /// The group of the joints `joint_names`, columns in that order.
    pub fn new(
        tree: &KinematicTree,
        name: &str,
        joint_names: &[&str],
    ) -> Result<Self, KinematicsError> {
        let variables = joint_names
            .iter()
            .map(|n| tree.variable(n))
            .collect::<Result<Vec<_>, _>>()?;
        Self::from_variables(tree, name, variables)
    }

    /// Every variable of the tree, in `q` order.
    pub fn all(tree: &KinematicTree) -> Self {
        let variables = (0..tree.dof()).collect();
        // Indices 0..dof are valid and distinct, so this cannot fail.
        match Self::from_variables(tree, "all", variables) {
            Ok(g) => g,
            Err(e) => unreachable!("{e}"),
        }
    }

    /// The group of variable indices `variables` (columns in that order).
    pub fn from_variables(
        tree: &KinematicTree,
        name: &str,
        variables: Vec<usize>,
    ) -> Result<Self, KinematicsError> {
        let mut column_of = vec![None; tree.dof()];
        for (col, &v) in variables.iter().enumerate() {
            if v >= tree.dof() {
                return Err(KinematicsError::DimensionMismatch {
                    what: format!("variable index in group `{name}`"),
                    expected: tree.dof(),
                    found: v,
                });
            }
            if column_of[v].replace(col).is_some() {
                return Err(KinematicsError::DuplicateName(
                    tree.variable_names()[v].to_string(),
                ));
            }
        }
        Ok(Self {
            name: name.to_string(),
            variables,
            column_of,
        })
    }

    /// The group's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of columns.
    pub fn len(&self) -> usize {
        self.variables.len()
    }

    /// Whether the group has no joints.
    pub fn is_empty(&self) -> bool {
        self.variables.is_empty()
    }

    /// The variable indices, in column order.
    pub fn variables(&self) -> &[usize] {
        &self.variables
    }

    /// The column of variable `variable`, if it belongs to the group.
    pub fn column(&self, variable: usize) -> Option<usize> {
        self.column_of.get(variable).copied().flatten()
    }

    /// Gathers this group's entries of a full `q`-ordered vector.
    pub fn gather(&self, full: &[f64]) -> DVector<f64> {
        DVector::from_iterator(self.len(), self.variables.iter().map(|&v| full[v]))
    }

    pub(crate) fn check_width(&self, width: usize) -> Result<(), KinematicsError> {
        if width == self.len() {
            Ok(())
        } else {
            Err(KinematicsError::DimensionMismatch {
                what: format!("Jacobian columns for group `{}`", self.name),
                expected: self.len(),
                found: width,
            })
        }
    }
}

/// One moving joint on the path between two frames.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PathJoint {
    pub joint: usize,
    pub variable: usize,
    /// ±1 (side of the common ancestor) times a mimic multiplier.
    pub scale: f64,
}

/// The closed-form Jacobian derivatives of Appendix II (Lemma 1) and the
/// buffers they are computed in, kept from tick to tick: a steady-state
/// evaluation ([`KinematicState::jacobian_derivatives_into`](crate::KinematicState::jacobian_derivatives_into),
/// [`VirtualChain::jacobian_derivatives_into`](crate::vkc::VirtualChain::jacobian_derivatives_into))
/// allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct Derivatives {
    /// The spatial columns `ξ'_i` along the path, each with its column.
    pub(crate) columns: Vec<(Twist, Option<usize>)>,
    /// The spatial Jacobian `J_s` of the path.
    js: Option<Matrix6xX<f64>>,
    /// `J_s` shifted to the frame's origin (origin-aligned).
    jo: Option<Matrix6xX<f64>>,
    /// `∂J/∂q_k`, one per column.
    d: Vec<Matrix6xX<f64>>,
}

impl Derivatives {
    /// `∂J/∂q_k`, one `6 × width` matrix per column `k`, as last computed.
    pub fn get(&self) -> &[Matrix6xX<f64>] {
        &self.d
    }

    /// The derivatives as owned matrices.
    pub fn into_vec(self) -> Vec<Matrix6xX<f64>> {
        self.d
    }
}

/// Makes `m` a zero `6 × width` matrix, allocating only when the width changes.
fn zeroed(m: &mut Option<Matrix6xX<f64>>, width: usize) -> &mut Matrix6xX<f64> {
    if m.as_ref().is_none_or(|j| j.ncols() != width) {
        *m = None;
    }
    let j = m.get_or_insert_with(|| Matrix6xX::zeros(width));
    j.as_mut_slice().fill(0.0);
    j
}

/// `∂J/∂q_k` for each of `width` columns, from the spatial columns `ξ'_i` of a
/// serial path in `work.columns` (reference coordinates, ordered from the
/// reference outward, each with its column or `None` outside the group), by
/// Lemma 1 of Appendix II, then converted to `kind` for the pose
/// `ref_from_frame`; written into `work` without allocating once sized.
pub(crate) fn derivatives_from_spatial_columns(
    work: &mut Derivatives,
    width: usize,
    kind: JacobianKind,
    ref_from_frame: &Pose,
) {
    let Derivatives { columns, js, jo, d } = work;
    let js = zeroed(js, width);
    for (xi, col) in columns.iter() {
        if let Some(c) = col {
            let mut column = js.column_mut(*c);
            column += xi;
        }
    }
    d.truncate(width);
    for m in d.iter_mut() {
        if m.ncols() == width {
            m.as_mut_slice().fill(0.0);
        } else {
            *m = Matrix6xX::zeros(width);
        }
    }
    while d.len() < width {
        d.push(Matrix6xX::zeros(width));
    }
    for (i, (xi_i, col_i)) in columns.iter().enumerate() {
        let Some(ci) = col_i else { continue };
        for (xi_j, col_j) in &columns[..i] {
            if let Some(cj) = col_j {
                let mut column = d[*cj].column_mut(*ci);
                column += bracket(xi_j, xi_i);
            }
        }
    }
    match kind {
        JacobianKind::Spatial => {}
        JacobianKind::OriginAligned => {
            // J_o = T(p) J_s with T(p) = [[I, −S(p)], [0, I]] and ∂p/∂q_k = J_o[0..3, k].
            let p = ref_from_frame.translation;
            let shift = |m: &mut Matrix6xX<f64>| {
                for mut c in m.column_iter_mut() {
                    let w = c.fixed_rows::<3>(3).into_owned();
                    let mut v = c.fixed_rows_mut::<3>(0);
                    v -= p.cross(&w);
                }
            };
            let jo = zeroed(jo, width);
            jo.copy_from(js);
            shift(jo);
            for (k, dk) in d.iter_mut().enumerate() {
                shift(dk);
                let dp = jo.fixed_view::<3, 1>(0, k).into_owned();
                let s_dp: Matrix3<f64> = skew(&dp);
                for c in 0..width {
                    let corr = s_dp * js.fixed_view::<3, 1>(3, c);
                    let mut top = dk.fixed_view_mut::<3, 1>(0, c);
                    top -= corr;
                }
            }
        }
        JacobianKind::Body => {
            let adi = ref_from_frame.adjoint_inverse();
            for (k, dk) in d.iter_mut().enumerate() {
                let xk: Twist = js.column(k).into_owned();
                let adx = ad(&xk);
                for c in 0..width {
                    let col: Twist = adi * (dk.column(c) - adx * js.column(c));
                    dk.set_column(c, &col);
                }
            }
        }
    }
}

/// The manipulability `γ_m = √det(JJᵀ)` (9) and its gradient
/// `∂γ_m/∂q_k = γ_m · tr(μ⁻¹ ∂J/∂q_k Jᵀ)`, `μ = JJᵀ` (Sec. IV-C.1).
#[derive(Debug, Clone, PartialEq)]
pub struct Manipulability {
    /// `γ_m`.
    pub value: f64,
    /// `∂γ_m/∂q`, one entry per derivative passed (normally one per column).
    pub gradient: DVector<f64>,
}

impl Manipulability {
    /// Evaluates (9) from a Jacobian (any number of rows, e.g. only the
    /// translational ones) and its derivatives `∂J/∂q_k`, `k` over columns.
    /// At a singular configuration (`μ` not positive definite) the value is 0
    /// and the gradient is zero: the measure has no useful direction there.
    pub fn new(jac: &DMatrix<f64>, derivatives: &[DMatrix<f64>]) -> Self {
        let mut gradient = DVector::zeros(derivatives.len());
        let value = Self::evaluate(
            jac.as_view(),
            gradient.as_mut_slice(),
            &mut ManipulabilityWork::default(),
            |k, r, c| derivatives[k][(r, c)],
        );
        Self { value, gradient }
    }

    /// (9) over selected rows of a 6-row Jacobian and its derivatives
    /// (e.g. rows `0..3` for the translational manipulability).
    pub fn of_rows(
        jac: &Matrix6xX<f64>,
        derivatives: &[Matrix6xX<f64>],
        rows: std::ops::Range<usize>,
    ) -> Self {
        let mut gradient = DVector::zeros(derivatives.len());
        let value = Self::of_rows_into(
            jac,
            derivatives,
            rows,
            gradient.as_mut_slice(),
            &mut ManipulabilityWork::default(),
        );
        Self { value, gradient }
    }

    /// [`of_rows`](Self::of_rows) without allocating once `work` is sized:
    /// returns `γ_m` and writes `∂γ_m/∂q_k` into `gradient` (one entry per
    /// derivative).
    pub fn of_rows_into(
        jac: &Matrix6xX<f64>,
        derivatives: &[Matrix6xX<f64>],
        rows: std::ops::Range<usize>,
        gradient: &mut [f64],
        work: &mut ManipulabilityWork,
    ) -> f64 {
        let j = jac.rows(rows.start, rows.len());
        Self::evaluate(j.as_view(), gradient, work, |k, r, c| {
            derivatives[k][(rows.start + r, c)]
        })
    }

    /// (9) of `jac`, with entry `(r, c)` of `∂J/∂q_k` given by `dk(k, r, c)`:
    /// `μ = JJᵀ` factored by Cholesky in `work`, `W = μ⁻¹ J`, and
    /// `∂γ_m/∂q_k = γ_m Σ (W ∘ ∂J/∂q_k)` into `gradient`; returns `γ_m`.
    fn evaluate(
        jac: DMatrixView<f64>,
        gradient: &mut [f64],
        work: &mut ManipulabilityWork,
        dk: impl Fn(usize, usize, usize) -> f64,
    ) -> f64 {
        gradient.fill(0.0);
        let (r, n) = jac.shape();
        let ManipulabilityWork { mu, w } = work;
        if mu.shape() != (r, r) {
            *mu = DMatrix::zeros(r, r);
        }
        // μ is symmetric to the bit (the same products, summed in the same
        // order): each pair once.
        for a in 0..r {
            for b in 0..=a {
                let v = (0..n).fold(0.0, |s, c| s + jac[(a, c)] * jac[(b, c)]);
                mu[(a, b)] = v;
                mu[(b, a)] = v;
            }
        }
        if !cholesky_in_place(mu) {
            return 0.0;
        }
        // det μ = (Π Lᵢᵢ)², as nalgebra's `Cholesky::determinant`.
        let diag: f64 = (0..r).map(|i| mu[(i, i)]).product();
        let det = diag * diag;
        if !(det.is_finite() && det > 0.0) {
            return 0.0;
        }
        let value = det.sqrt();
        // W = μ⁻¹ J, so tr(μ⁻¹ dJ Jᵀ) = Σ (W ∘ dJ).
        if w.shape() != (r, n) {
            *w = DMatrix::zeros(r, n);
        }
        w.copy_from(&jac);
        mu.solve_lower_triangular_unchecked_mut(w);
        mu.ad_solve_lower_triangular_unchecked_mut(w);
        for (k, g) in gradient.iter_mut().enumerate() {
            let mut sum = 0.0;
            for c in 0..w.ncols() {
                for row in 0..w.nrows() {
                    sum += w[(row, c)] * dk(k, row, c);
                }
            }
            *g = value * sum;
        }
        value
    }
}

/// The buffers of (9), kept from tick to tick ([`Manipulability::of_rows_into`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ManipulabilityWork {
    /// `μ = JJᵀ`, then its Cholesky factor (lower triangle).
    mu: DMatrix<f64>,
    /// `μ⁻¹ J`.
    w: DMatrix<f64>,
}

impl Default for ManipulabilityWork {
    fn default() -> Self {
        Self {
            mu: DMatrix::zeros(0, 0),
            w: DMatrix::zeros(0, 0),
        }
    }
}

//! SE(3) spatial algebra: poses, twists, wrenches, adjoints, exp/log, and the
//! paper's half rotation `R_½` (Sec. II-B) and quaternion error (2).
//!
//! Conventions (written once here, used everywhere):
//! - a twist is `V = [v; ω]`, linear part first; a wrench is `h = [f; τ]`;
//! - `Ad_g = [[R, S(t)R], [0, R]]` for `g = (t, R)` (paper, Sec. II-A);
//! - a pose is named after the frames it maps: `world_from_tool` maps tool
//!   coordinates to world coordinates.

use nalgebra::{Matrix3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use std::ops::Mul;

/// A twist `[v; ω]` (m/s, rad/s) or any 6-vector in the same layout.
pub type Twist = Vector6<f64>;
/// A wrench `[f; τ]` (N, N·m).
pub type Wrench = Vector6<f64>;

/// Rotations closer than this to π are treated as half turns, where the
/// axis of `log` is recovered from `R + I` instead of `R - Rᵀ`.
const HALF_TURN_TOLERANCE: f64 = 1e-6;

/// A rigid transformation `g = (t, R) ∈ SE(3)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Rotation `R`.
    pub rotation: Rotation3<f64>,
    /// Translation `t` (m).
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The identity transformation.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// A pose from its rotation and translation.
    pub fn new(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation.
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Self::new(Rotation3::identity(), translation)
    }

    /// A pure rotation.
    pub fn from_rotation(rotation: Rotation3<f64>) -> Self {
        Self::new(rotation, Vector3::zeros())
    }

    /// A pose from URDF-style `xyz` and fixed-axis `rpy`: `R = Rz(y)·Ry(p)·Rx(r)`.
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        Self::new(
            Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            Vector3::from(xyz),
        )
    }

    /// The inverse `g⁻¹ = (−Rᵀt, Rᵀ)`.
    pub fn inverse(&self) -> Self {
        let rt = self.rotation.inverse();
        Self::new(rt, -(rt * self.translation))
    }

    /// Maps a point: `R p + t`.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// Maps a free vector: `R v`.
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }

    /// The adjoint `Ad_g = [[R, S(t)R], [0, R]]`, mapping body twists to spatial twists.
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation.matrix();
        let str_ = skew(&self.translation) * r;
        let mut ad = Matrix6::zeros();
        ad.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
        ad.fixed_view_mut::<3, 3>(0, 3).copy_from(&str_);
        ad.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
        ad
    }

    /// The inverse adjoint `Ad_g⁻¹ = [[Rᵀ, −RᵀS(t)], [0, Rᵀ]]` (Sec. II-A).
    pub fn adjoint_inverse(&self) -> Matrix6<f64> {
        self.inverse().adjoint()
    }

    /// Applies `Ad_g` to a twist without forming the matrix.
    pub fn transform_twist(&self, twist: &Twist) -> Twist {
        let omega = self.rotation * twist.fixed_rows::<3>(3);
        let v = self.rotation * twist.fixed_rows::<3>(0) + self.translation.cross(&omega);
        stack(&v, &omega)
    }

    /// Transforms a wrench given in the child frame into the parent frame:
    /// `Ad_g⁻ᵀ h = [R f; S(t) R f + R τ]`, so that power `hᵀV` is preserved.
    pub fn transform_wrench(&self, wrench: &Wrench) -> Wrench {
        let f = self.rotation * wrench.fixed_rows::<3>(0);
        let tau = self.rotation * wrench.fixed_rows::<3>(3) + self.translation.cross(&f);
        stack(&f, &tau)
    }

    /// The 4×4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> nalgebra::Matrix4<f64> {
        let mut m = nalgebra::Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// The exponential map `exp(ξ̂)` of a twist `ξ = [v; ω]` (Murray, Prop. 2.9).
    pub fn exp(twist: &Twist) -> Self {
        let v = twist.fixed_rows::<3>(0).into_owned();
        let w = twist.fixed_rows::<3>(3).into_owned();
        let theta = w.norm();
        let rotation = Rotation3::from_scaled_axis(w);
        let translation = left_jacobian_so3(&w, theta) * v;
        Self::new(rotation, translation)
    }

    /// The logarithm: the twist `ξ` with `exp(ξ̂) = g`, rotation angle in `[0, π]`.
    pub fn log(&self) -> Twist {
        let w = rotation_log(&self.rotation);
        let theta = w.norm();
        let v = left_jacobian_so3_inverse(&w, theta) * self.translation;
        stack(&v, &w)
    }
}

impl Mul for Pose {
    type Output = Pose;
    /// Composition `g₁g₂ = (R₁t₂ + t₁, R₁R₂)`.
    fn mul(self, rhs: Pose) -> Pose {
        Pose::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation + self.translation,
        )
    }
}

/// `v` as a unit vector, computed without overflow or underflow (scaled by
/// its largest entry first, so `[0, 0, 1e200]` is `z`); `None` when `v` is
/// zero or not finite.
pub fn unit_vector(v: &Vector3<f64>) -> Option<Vector3<f64>> {
    // (amax skips a NaN; every entry is checked first)
    let largest = v.amax();
    (v.iter().all(|x| x.is_finite()) && largest > 0.0).then(|| {
        let scaled = v / largest;
        scaled / scaled.norm()
    })
}

/// Stacks two 3-vectors into a 6-vector `[a; b]`.
pub fn stack(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// The skew-symmetric matrix `S(t)` with `S(t) x = t × x`.
pub fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

/// The 4×4 matrix `ξ̂ = [[S(ω), v], [0, 0]]` of a twist.
pub fn hat(twist: &Twist) -> nalgebra::Matrix4<f64> {
    let mut m = nalgebra::Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&skew(&twist.fixed_rows::<3>(3).into_owned()));
    m.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&twist.fixed_rows::<3>(0));
    m
}

/// The inverse of [`hat`]: reads `[v; ω]` back from a 4×4 twist matrix.
pub fn vee(m: &nalgebra::Matrix4<f64>) -> Twist {
    Vector6::new(
        m[(0, 3)],
        m[(1, 3)],
        m[(2, 3)],
        m[(2, 1)],
        m[(0, 2)],
        m[(1, 0)],
    )
}

/// The Lie bracket of twists `[ξ₁, ξ₂] = (ξ̂₁ξ̂₂ − ξ̂₂ξ̂₁)^∨ = [ω₁×v₂ − ω₂×v₁; ω₁×ω₂]`
/// (Appendix II, Lemma 1, with the sign of the commutator).
pub fn bracket(a: &Twist, b: &Twist) -> Twist {
    let (va, wa) = (a.fixed_rows::<3>(0), a.fixed_rows::<3>(3));
    let (vb, wb) = (b.fixed_rows::<3>(0), b.fixed_rows::<3>(3));
    let v = wa.cross(&vb) - wb.cross(&va);
    let w = wa.cross(&wb);
    stack(&v, &w)
}

/// The matrix `ad_ξ` with `ad_ξ η = [ξ, η]`.
pub fn ad(twist: &Twist) -> Matrix6<f64> {
    let sv = skew(&twist.fixed_rows::<3>(0).into_owned());
    let sw = skew(&twist.fixed_rows::<3>(3).into_owned());
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&sw);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&sv);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&sw);
    m
}

/// The rotation vector `θk` of `R` with `θ ∈ [0, π]`, accurate near 0 and near π.
pub fn rotation_log(r: &Rotation3<f64>) -> Vector3<f64> {
    let m = r.matrix();
    let asym = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    // asym = 2 sin θ · k and trace = 1 + 2 cos θ: atan2 is accurate at every angle.
    let sin = asym.norm() / 2.0;
    let cos = (m.trace() - 1.0) / 2.0;
    let theta = sin.atan2(cos);
    if cos >= 0.0 || sin > HALF_TURN_TOLERANCE {
        let scale = if sin < 1e-12 {
            0.5
        } else {
            theta / (2.0 * sin)
        };
        return asym * scale;
    }
    // Near π: sym(R) − cos θ·I = (1 − cos θ) k kᵀ; take its largest column.
    let b = (m + m.transpose()) * 0.5 - Matrix3::identity() * cos;
    let col = (0..3)
        .max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)]))
        .unwrap_or(0);
    let mut k = b.column(col).into_owned();
    let norm = k.norm();
    if norm > 0.0 {
        k /= norm;
    }
    // The sign comes from the (small) antisymmetric part where it has one.
    if k.dot(&asym) < 0.0 {
        k = -k;
    }
    k * theta
}

/// `J_l(ω) = I + (1−cos θ)/θ² S(ω) + (θ − sin θ)/θ³ S(ω)²`, with series near 0.
fn left_jacobian_so3(w: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let s = skew(w);
    let (a, b) = if theta < 1e-5 {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        let t2 = theta * theta;
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    };
    Matrix3::identity() + s * a + s * s * b
}

/// `J_l(ω)⁻¹ = I − ½S(ω) + (1/θ² − (1+cos θ)/(2θ sin θ)) S(ω)²`.
fn left_jacobian_so3_inverse(w: &Vector3<f64>, theta: f64) -> Matrix3<f64> {
    let s = skew(w);
    let c = if theta < 1e-5 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        // (1 + cos θ)/sin θ = 1/tan(θ/2), finite up to θ = π.
        1.0 / (theta * theta) - 1.0 / (2.0 * theta * (theta / 2.0).tan())
    };
    Matrix3::identity() - s * 0.5 + s * s * c
}

/// The half rotation `R_½` of `R` (Sec. II-B, footnote 1): the rotation about
/// the same axis `k` by `θ/2`, for the principal `θ ∈ [0, π]`.
pub fn half_rotation(r: &Rotation3<f64>) -> Rotation3<f64> {
    Rotation3::from_scaled_axis(rotation_log(r) * 0.5)
}

/// The square root of `R` closest to `previous`: `R_½` or `R_½·Rot(k, π)`.
///
/// Both square to `R`; picking the one nearest the last tick's keeps `F_v`
/// continuous when the relative rotation passes through π, where the axis
/// of [`half_rotation`] flips (reproduction note 7).
pub fn half_rotation_near(r: &Rotation3<f64>, previous: &Rotation3<f64>) -> Rotation3<f64> {
    let w = rotation_log(r);
    let theta = w.norm();
    let axis = if theta > 1e-12 {
        w / theta
    } else {
        // R ≈ I: the two roots are I and a half turn about any axis; I is continuous.
        return Rotation3::identity();
    };
    let principal = Rotation3::from_scaled_axis(axis * (theta / 2.0));
    let other = Rotation3::from_scaled_axis(axis * (theta / 2.0 - std::f64::consts::PI));
    if rotation_log(&(previous.inverse() * principal)).norm()
        <= rotation_log(&(previous.inverse() * other)).norm()
    {
        principal
    } else {
        other
    }
}

/// Unit quaternion of a rotation, on the hemisphere `η ≥ 0`.
fn quaternion(r: &Rotation3<f64>) -> UnitQuaternion<f64> {
    let q = UnitQuaternion::from_rotation_matrix(r);
    if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

/// The quaternion orientation error of (2): the vector part `Δε` of
/// `Q(actual) − Q(desired)`, with `Q(actual)` taken on the hemisphere of
/// `Q(desired)` so the error is small for nearby rotations.
pub fn quaternion_error(actual: &Rotation3<f64>, desired: &Rotation3<f64>) -> Vector3<f64> {
    let qd = quaternion(desired);
    let mut qa = UnitQuaternion::from_rotation_matrix(actual).into_inner();
    if qa.coords.dot(&qd.coords) < 0.0 {
        qa = -qa;
    }
    qa.imag() - qd.imag()
}

#[cfg(test)]
mod tests {

    #[test]
    fn unit_vector_scales_first_and_refuses_zero_and_non_finite() {
        assert_eq!(
            unit_vector(&Vector3::new(0.0, 0.0, 1e200)),
            Some(Vector3::z())
        );
        let u = unit_vector(&Vector3::new(1e-310, 1e-310, 0.0)).unwrap();
        assert!((u.norm() - 1.0).abs() < 1e-15 && (u.x - u.y).abs() < 1e-15);
        assert_eq!(unit_vector(&Vector3::zeros()), None);
        // amax skips a NaN anywhere but last: each entry is checked.
        assert_eq!(unit_vector(&Vector3::new(f64::NAN, 1.0, 0.0)), None);
        assert_eq!(unit_vector(&Vector3::new(0.0, f64::INFINITY, 0.0)), None);
    }
    use super::*;
    use crate::numeric::NanAmax;
    use proptest::prelude::*;

    fn arb_twist(scale: f64) -> impl Strategy<Value = Twist> {
        prop::array::uniform6(-scale..scale).prop_map(|a| Twist::from_row_slice(&a))
    }

    fn arb_pose() -> impl Strategy<Value = Pose> {
        arb_twist(3.0).prop_map(|t| Pose::exp(&t))
    }

    fn close(a: &Pose, b: &Pose, tol: f64) -> bool {
        (a.rotation.matrix() - b.rotation.matrix()).nan_amax() < tol
            && (a.translation - b.translation).nan_amax() < tol
    }

    proptest! {
        #[test]
        fn group_axioms(a in arb_pose(), b in arb_pose(), c in arb_pose()) {
            prop_assert!(close(&((a * b) * c), &(a * (b * c)), 1e-12));
            prop_assert!(close(&(a * a.inverse()), &Pose::identity(), 1e-12));
            prop_assert!(close(&(a * Pose::identity()), &a, 1e-15));
            // The rotation stays orthonormal under composition.
            let r = (a * b).rotation.into_inner();
            prop_assert!((r.transpose() * r - Matrix3::identity()).nan_amax() < 1e-12);
        }

        #[test]
        fn adjoint_is_a_homomorphism(a in arb_pose(), b in arb_pose(), x in arb_twist(2.0)) {
            prop_assert!(((a * b).adjoint() - a.adjoint() * b.adjoint()).nan_amax() < 1e-11);
            prop_assert!((a.adjoint_inverse() * a.adjoint() - Matrix6::identity()).nan_amax() < 1e-11);
            prop_assert!((a.transform_twist(&x) - a.adjoint() * x).nan_amax() < 1e-12);
            // Ad_g ξ = (g ξ̂ g⁻¹)^∨.
            let conj = a.to_homogeneous() * hat(&x) * a.inverse().to_homogeneous();
            prop_assert!((vee(&conj) - a.adjoint() * x).nan_amax() < 1e-11);
        }

        #[test]
        fn wrench_transform_preserves_power(a in arb_pose(), x in arb_twist(2.0), h in arb_twist(5.0)) {
            let body_power = h.dot(&x);
            let spatial_power = a.transform_wrench(&h).dot(&a.transform_twist(&x));
            prop_assert!((body_power - spatial_power).abs() < 1e-10);
            let inv_t = a.adjoint_inverse().transpose();
            prop_assert!((a.transform_wrench(&h) - inv_t * h).nan_amax() < 1e-11);
        }

        #[test]
        fn exp_log_roundtrip(a in arb_pose(), x in arb_twist(3.0)) {
            prop_assert!(close(&Pose::exp(&a.log()), &a, 1e-10));
            let g = Pose::exp(&x);
            prop_assert!(close(&Pose::exp(&g.log()), &g, 1e-10));
        }

        #[test]
        fn bracket_is_the_commutator(a in arb_twist(2.0), b in arb_twist(2.0), c in arb_twist(2.0), g in arb_pose()) {
            let comm = hat(&a) * hat(&b) - hat(&b) * hat(&a);
            prop_assert!((vee(&comm) - bracket(&a, &b)).nan_amax() < 1e-12);
            prop_assert!((bracket(&a, &b) + bracket(&b, &a)).nan_amax() < 1e-12);
            prop_assert!((ad(&a) * b - bracket(&a, &b)).nan_amax() < 1e-12);
            // Jacobi identity.
            let jacobi = bracket(&a, &bracket(&b, &c)) + bracket(&b, &bracket(&c, &a)) + bracket(&c, &bracket(&a, &b));
            prop_assert!(jacobi.nan_amax() < 1e-11);
            // Ad is a Lie-algebra automorphism.
            let lhs = g.transform_twist(&bracket(&a, &b));
            let rhs = bracket(&g.transform_twist(&a), &g.transform_twist(&b));
            prop_assert!((lhs - rhs).nan_amax() < 1e-10);
        }

        #[test]
        fn half_rotation_squares_back(a in arb_pose()) {
            let h = half_rotation(&a.rotation);
            prop_assert!(((h * h).matrix() - a.rotation.matrix()).nan_amax() < 1e-9);
            let near = half_rotation_near(&a.rotation, &h);
            prop_assert!(((near * near).matrix() - a.rotation.matrix()).nan_amax() < 1e-9);
        }
    }

    #[test]
    fn log_is_accurate_at_a_half_turn() {
        let k = Vector3::new(1.0, 2.0, -2.0).normalize();
        for theta in [std::f64::consts::PI, std::f64::consts::PI - 1e-7, 1e-9, 0.0] {
            let r = Rotation3::from_scaled_axis(k * theta);
            let w = rotation_log(&r);
            let back = Rotation3::from_scaled_axis(w);
            assert!(
                (back.matrix() - r.matrix()).nan_amax() < 1e-12,
                "θ = {theta}"
            );
        }
    }

    #[test]
    fn half_rotation_stays_continuous_through_a_half_turn() {
        // A relative rotation sweeping through π about z: the principal half
        // rotation jumps from ~π/2 to ~−π/2, the continuous one does not.
        let z = Vector3::z();
        let mut previous = half_rotation(&Rotation3::from_scaled_axis(z * 3.0));
        let mut max_step: f64 = 0.0;
        for i in 0..200 {
            let theta = 3.0 + 0.0015 * f64::from(i); // crosses π near i = 94
            let r = Rotation3::from_scaled_axis(z * theta);
            let h = half_rotation_near(&r, &previous);
            max_step = max_step.max(rotation_log(&(previous.inverse() * h)).norm());
            previous = h;
        }
        assert!(max_step < 0.001, "F_v orientation jumped by {max_step} rad");
    }

    #[test]
    fn quaternion_error_is_zero_at_the_target_and_small_nearby() {
        let d = Rotation3::from_euler_angles(0.3, -0.2, 2.0);
        assert!(quaternion_error(&d, &d).norm() < 1e-15);
        let a = d * Rotation3::from_scaled_axis(Vector3::new(1e-3, 0.0, 0.0));
        let e = quaternion_error(&a, &d);
        assert!(e.norm() < 1e-3 && e.norm() > 4e-4);
    }

    #[test]
    fn adjoint_matches_the_paper_blocks() {
        let g = Pose::from_xyz_rpy([0.1, -0.4, 0.7], [0.3, 0.2, -1.1]);
        let r = g.rotation.matrix();
        let inv = g.adjoint_inverse();
        let expected_top_right = -(r.transpose() * skew(&g.translation));
        assert!((inv.fixed_view::<3, 3>(0, 3) - expected_top_right).nan_amax() < 1e-14);
        assert!((inv.fixed_view::<3, 3>(0, 0) - r.transpose()).nan_amax() < 1e-15);
    }
}

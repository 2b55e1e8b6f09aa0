//! What a run records per tick: the paper's measures (9), (12) and Fig. 3's
//! `‖J_i q̇_i‖`, the closed-loop error, limits and timings.
//!
//! # Dual-arm manipulability (12)
//! Arm `i`'s velocity-manipulability ellipsoid in `F_v` is
//! `E_i = {J_v,i q̇ : ‖q̇‖ ≤ 1} = {x : xᵀ M_i⁻¹ x ≤ 1}`, `M_i = J_v,i J_v,iᵀ`,
//! where `J_v,i` maps arm `i`'s joint velocities to the twist of `F_v`
//! carried by gripper `i`, in `F_v`'s axes (rigid-body consistent, so both
//! ellipsoids live in one space). (12) is the volume of `E₁ ∩ E₂`, which has
//! no closed form; it is estimated with a fixed set of points uniform in the
//! unit ball, mapped into the smaller-volume ellipsoid, and counted inside
//! the other: `vol(E₁ ∩ E₂)/vol(B) = √det M_s · (fraction inside)`. It is in
//! the units of (9), and equals (9) when the two ellipsoids coincide. The 6-D
//! version mixes m/s and rad/s; the 3-D one uses the translational rows.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
use qpstack_core::jacobian::{JacobianKind, JointGroup, Manipulability};
use qpstack_core::spatial::{rotation_log, Pose};
use qpstack_core::{Frame, Grasp, KinematicTree, LinkId, World};
use qpstack_tasks::carried_midpoints;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Points uniform in the `dim`-dimensional unit ball (seeded, so every run
/// and every method uses the same ones).
pub fn ball_samples(dim: usize, count: usize) -> Vec<DVector<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    (0..count)
        .map(|_| {
            // Box–Muller normals give a uniform direction; r = u^(1/d) a uniform radius.
            let g = DVector::from_fn(dim, |_, _| {
                let (u1, u2): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.gen());
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            });
            let r = rng.gen::<f64>().powf(1.0 / dim as f64);
            g.normalize() * r
        })
        .collect()
}

/// Volumes this close (as a ratio) blend the two estimates (see
/// [`ellipsoid_intersection`]).
const BLEND: f64 = 1.1;

/// `vol(E₁ ∩ E₂) / vol(unit ball)` for `E_i = {x : xᵀM_i⁻¹x ≤ 1}`, estimated
/// with `samples` (see the module docs): mapped into the smaller ellipsoid,
/// exact when it lies inside the other. Within 10 % of equal volumes the
/// estimates from both sides are blended linearly in `ln(v₁/v₂)`, so the
/// measure does not jump when the two arms' volumes cross (the samples of
/// one side against the other's differ by their sampling error). 0 if either
/// ellipsoid is flat.
pub fn ellipsoid_intersection(
    m1: &DMatrix<f64>,
    m2: &DMatrix<f64>,
    samples: &[DVector<f64>],
) -> f64 {
    let (Some(c1), Some(c2)) = (m1.clone().cholesky(), m2.clone().cholesky()) else {
        return 0.0;
    };
    let (v1, v2) = (c1.determinant().sqrt(), c2.determinant().sqrt());
    // The weight of the estimate from E₁: 1 when E₁ is the smaller by 10 % or more.
    let w1 = (0.5 - 0.5 * ((v1 / v2).ln() / BLEND.ln())).clamp(0.0, 1.0);
    let from = |small: &Cholesky<f64, Dyn>, large: &Cholesky<f64, Dyn>, volume: f64| {
        let l = small.l();
        let inside = samples
            .iter()
            .filter(|u| {
                let x = &l * *u;
                // xᵀ M⁻¹ x = ‖L⁻¹x‖² with M = LLᵀ.
                large
                    .l()
                    .solve_lower_triangular(&x)
                    .is_some_and(|y| y.norm_squared() <= 1.0)
            })
            .count();
        volume * inside as f64 / samples.len() as f64
    };
    let mut v = 0.0;
    if w1 > 0.0 {
        v += w1 * from(&c1, &c2, v1);
    }
    if w1 < 1.0 {
        v += (1.0 - w1) * from(&c2, &c1, v2);
    }
    v
}

/// The robot variables between `reference` and `tip` (the arm), in root-to-tip order.
pub fn arm_columns(tree: &KinematicTree, reference: LinkId, tip: LinkId) -> Vec<usize> {
    let above = tree.moving(reference);
    tree.moving(tip)
        .into_iter()
        .filter(|v| !above.contains(v))
        .collect()
}

/// One tick's dual-arm measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMeasures {
    /// (9) of arm 1 in the reference frame.
    pub left: f64,
    /// (9) of arm 2.
    pub right: f64,
    /// (12), 6-D.
    pub dual: f64,
    /// (12), translational rows.
    pub dual_translational: f64,
    /// `‖J₁q̇₁‖` with Murray's spatial twist in the reference frame.
    pub left_speed_spatial: f64,
    /// `‖J₂q̇₂‖`, spatial.
    pub right_speed_spatial: f64,
    /// `‖J₁q̇₁‖` with the gripper origin's own velocity.
    pub left_speed_origin: f64,
    /// `‖J₂q̇₂‖`, origin.
    pub right_speed_origin: f64,
    /// Closed-loop translation error from the start (m).
    pub closed_loop_translation: f64,
    /// Closed-loop rotation error from the start (rad).
    pub closed_loop_rotation: f64,
}

/// The dual-arm measures of a grasp, set up once per run.
pub struct DualArm {
    grasp: Grasp,
    arms: [JointGroup; 2],
    carried: [Frame; 2],
    /// The grippers' relative pose when the grasp closed (none while open).
    start: Option<Pose>,
    samples6: Vec<DVector<f64>>,
    samples3: Vec<DVector<f64>>,
}

impl DualArm {
    /// Measures of `grasp` on `world` (its start is the closed loop's reference).
    pub fn new(world: &World, grasp: Grasp) -> Self {
        let tree = world.state.tree();
        let group = |e: LinkId, name: &str| {
            // Variables of the tree form a valid group.
            JointGroup::from_variables(tree, name, arm_columns(tree, grasp.reference, e))
                .unwrap_or_else(|e| unreachable!("{e}"))
        };
        Self {
            grasp,
            arms: [group(grasp.e1, "arm 1"), group(grasp.e2, "arm 2")],
            carried: carried_midpoints(world, grasp.e1, grasp.e2),
            start: Some(world.state.relative_pose(grasp.e1, grasp.e2)),
            samples6: ball_samples(6, 4096),
            samples3: ball_samples(3, 4096),
        }
    }

    /// Whether the grasp is closed (its closed-loop error applies).
    pub fn is_closed(&self) -> bool {
        self.start.is_some()
    }

    /// Closes the grasp as it is at `world`: the closed-loop error counts from here.
    pub fn close(&mut self, world: &World) {
        self.start = Some(world.state.relative_pose(self.grasp.e1, self.grasp.e2));
    }

    /// Opens the grasp: no closed-loop error until it closes again.
    pub fn open(&mut self) {
        self.start = None;
    }

    /// The measures at `world` with velocities `v` (world width); the
    /// closed-loop errors are NaN while the grasp is open.
    pub fn measure(&self, world: &World, v: &DVector<f64>) -> ArmMeasures {
        let s = &world.state;
        let g = &self.grasp;
        let tips = [g.e1, g.e2];
        let mut manip = [0.0; 2];
        let mut spatial = [0.0; 2];
        let mut origin = [0.0; 2];
        let mut ellipsoids6 = Vec::new();
        let mut ellipsoids3 = Vec::new();
        for i in 0..2 {
            let arm = &self.arms[i];
            let qd = arm.gather(v.as_slice());
            let js = s.jacobian(tips[i], g.reference, JacobianKind::Spatial, arm);
            manip[i] = Manipulability::of_rows(&js, &[], 0..6).value;
            spatial[i] = (&js * &qd).norm();
            let jo = s.jacobian(tips[i], g.reference, JacobianKind::OriginAligned, arm);
            origin[i] = (jo * &qd).norm();
            // The carried F_v point, in F_v's axes.
            let jv = world
                .jacobian(&self.carried[i], g.reference)
                .map(|j| j.select_columns(arm.variables()))
                .unwrap_or_else(|_| nalgebra::Matrix6xX::zeros(arm.len()));
            let r = world
                .pose(&self.carried[i], g.reference)
                .map(|p| p.rotation.inverse())
                .unwrap_or_default();
            let mut local = DMatrix::from_column_slice(6, jv.ncols(), jv.as_slice());
            for c in 0..jv.ncols() {
                local
                    .fixed_view_mut::<3, 1>(0, c)
                    .copy_from(&(r * jv.fixed_view::<3, 1>(0, c)));
                local
                    .fixed_view_mut::<3, 1>(3, c)
                    .copy_from(&(r * jv.fixed_view::<3, 1>(3, c)));
            }
            ellipsoids6.push(&local * local.transpose());
            let t = local.rows(0, 3).into_owned();
            ellipsoids3.push(&t * t.transpose());
        }
        let now = s.relative_pose(g.e1, g.e2);
        ArmMeasures {
            left: manip[0],
            right: manip[1],
            dual: ellipsoid_intersection(&ellipsoids6[0], &ellipsoids6[1], &self.samples6),
            dual_translational: ellipsoid_intersection(
                &ellipsoids3[0],
                &ellipsoids3[1],
                &self.samples3,
            ),
            left_speed_spatial: spatial[0],
            right_speed_spatial: spatial[1],
            left_speed_origin: origin[0],
            right_speed_origin: origin[1],
            closed_loop_translation: self
                .start
                .map_or(f64::NAN, |p| (now.translation - p.translation).norm()),
            closed_loop_rotation: self.start.map_or(f64::NAN, |p| {
                rotation_log(&(p.rotation.inverse() * now.rotation)).norm()
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(v: &[f64]) -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_column_slice(v))
    }

    /// A random-looking rotation of `m` (so the tests are not axis-aligned only).
    fn rotated(m: &DMatrix<f64>) -> DMatrix<f64> {
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let r = DMatrix::from_column_slice(3, 3, r.matrix().as_slice());
        &r * m * r.transpose()
    }

    #[test]
    fn equal_ellipsoids_intersect_in_themselves() {
        // vol(E ∩ E)/vol(B) = √det M exactly, whatever the samples.
        let samples = ball_samples(3, 2000);
        let m = rotated(&diag(&[4.0, 0.25, 1.5]));
        let v = ellipsoid_intersection(&m, &m, &samples);
        assert!((v - m.determinant().sqrt()).abs() < 1e-12, "{v}");
        let s6 = ball_samples(6, 2000);
        let m6 = diag(&[2.0, 1.0, 0.5, 3.0, 0.2, 1.0]);
        assert!((ellipsoid_intersection(&m6, &m6, &s6) - m6.determinant().sqrt()).abs() < 1e-12);
    }

    #[test]
    fn the_measure_does_not_jump_where_the_volumes_cross() {
        // Two crossing ellipsoids of equal volume, one scaled by 1 ± 1e-12:
        // which is the smaller flips, the estimate must not.
        let samples = ball_samples(6, 4096);
        let a = diag(&[2.0, 0.5, 1.0, 0.3, 1.5, 0.8]);
        let b = diag(&[0.5, 2.0, 1.0, 1.5, 0.3, 0.8]);
        let at = |s: f64| ellipsoid_intersection(&a, &(&b * s), &samples);
        let (below, above) = (at(1.0 - 1e-12), at(1.0 + 1e-12));
        assert!(
            (below - above).abs() <= 1e-9 * below,
            "{below} below, {above} above"
        );
    }

    #[test]
    fn an_ellipsoid_inside_another_is_their_intersection() {
        let samples = ball_samples(3, 2000);
        let inner = rotated(&diag(&[0.5, 0.2, 0.3]));
        let outer = rotated(&diag(&[2.0, 1.0, 1.5]));
        let expected = inner.determinant().sqrt();
        for (a, b) in [(&inner, &outer), (&outer, &inner)] {
            let v = ellipsoid_intersection(a, b, &samples);
            assert!((v - expected).abs() < 1e-12, "{v} vs {expected}");
        }
    }

    #[test]
    fn crossing_axis_aligned_ellipsoids_match_a_fine_grid() {
        // Semi-axes (2, 0.5, 1) and (0.5, 2, 1): a fine grid over the box
        // [−2, 2]³ counts the points inside both.
        let (a, b) = ([2.0, 0.5, 1.0], [0.5, 2.0, 1.0]);
        let m1 = diag(&a.map(|x: f64| x * x));
        let m2 = diag(&b.map(|x: f64| x * x));
        let k = 200;
        let h = 4.0 / k as f64;
        let mut inside = 0usize;
        for i in 0..k {
            for j in 0..k {
                for l in 0..k {
                    let p = [
                        -2.0 + (i as f64 + 0.5) * h,
                        -2.0 + (j as f64 + 0.5) * h,
                        -2.0 + (l as f64 + 0.5) * h,
                    ];
                    let e = |s: [f64; 3]| (0..3).map(|d| (p[d] / s[d]).powi(2)).sum::<f64>() <= 1.0;
                    if e(a) && e(b) {
                        inside += 1;
                    }
                }
            }
        }
        let grid = inside as f64 * h * h * h / (4.0 / 3.0 * std::f64::consts::PI);
        let estimate = ellipsoid_intersection(&m1, &m2, &ball_samples(3, 4096));
        assert!(
            (estimate - grid).abs() < 0.03 * grid,
            "Monte Carlo {estimate} vs grid {grid}"
        );
    }

    #[test]
    fn a_flat_ellipsoid_has_no_volume() {
        let samples = ball_samples(3, 100);
        assert_eq!(
            ellipsoid_intersection(&diag(&[1.0, 1.0, 0.0]), &diag(&[1.0; 3]), &samples),
            0.0
        );
    }
}

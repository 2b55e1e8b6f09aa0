//! The kinematic state: joint positions and every frame's pose, always in step.

use crate::error::KinematicsError;
use crate::jacobian::{Derivatives, JacobianKind, JointGroup, PathJoint};
use crate::spatial::{stack, Pose, Twist};
use crate::tree::{JointKind, KinematicTree, LinkId, Motion};
use nalgebra::storage::StorageMut;
use nalgebra::{DVector, Dyn, Matrix, Matrix6xX, Vector3, U6};
use std::sync::Arc;

/// Joint positions `q` of a tree and the world pose of every link.
///
/// Poses are computed when the state is created and on every [`update`](Self::update):
/// there is no cache to refresh and no accessor returns `Option`.
#[derive(Debug, Clone)]
pub struct KinematicState {
    tree: Arc<KinematicTree>,
    q: DVector<f64>,
    world_from_link: Vec<Pose>,
    /// Per joint: its motion axis in world axes.
    axis_world: Vec<Vector3<f64>>,
}

impl KinematicState {
    /// The state of `tree` at `q` (one value per variable, in `q` order).
    pub fn new(tree: Arc<KinematicTree>, q: &[f64]) -> Result<Self, KinematicsError> {
        let mut state = Self {
            world_from_link: vec![Pose::identity(); tree.links().len()],
            axis_world: vec![Vector3::zeros(); tree.joints().len()],
            q: DVector::zeros(tree.dof()),
            tree,
        };
        state.update(q)?;
        Ok(state)
    }

    /// The state at `q = 0`.
    pub fn zero(tree: Arc<KinematicTree>) -> Self {
        let q = vec![0.0; tree.dof()];
        // `q` has the tree's length and finite entries, so `new` cannot fail.
        match Self::new(tree, &q) {
            Ok(s) => s,
            Err(e) => unreachable!("zero configuration rejected: {e}"),
        }
    }

    /// Sets `q` and recomputes every pose (no allocation). Rejects a wrong
    /// length or a non-finite value and leaves the state unchanged then.
    pub fn update(&mut self, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() != self.tree.dof() {
            return Err(KinematicsError::DimensionMismatch {
                what: "joint positions".into(),
                expected: self.tree.dof(),
                found: q.len(),
            });
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite(format!(
                "position of joint `{}`",
                self.tree.variable_joint(i).spec.name
            )));
        }
        self.q.copy_from_slice(q);
        self.world_from_link[0] = Pose::identity();
        for (ji, joint) in self.tree.joints().iter().enumerate() {
            let value = match joint.motion {
                Motion::Fixed => 0.0,
                Motion::Variable {
                    index,
                    scale,
                    offset,
                } => scale * q[index] + offset,
            };
            let parent = self.world_from_link[joint.parent.0];
            let pose = if joint.spec.kind == JointKind::Fixed
                && joint.spec.origin.rotation == nalgebra::Rotation3::identity()
            {
                // Most fixed joints are pure offsets: skip the rotation product.
                Pose::new(
                    parent.rotation,
                    parent.transform_point(&joint.spec.origin.translation),
                )
            } else {
                parent * joint.parent_from_child(value)
            };
            self.axis_world[ji] = pose.rotation * joint.spec.axis;
            self.world_from_link[joint.child.0] = pose;
        }
        Ok(())
    }

    /// The tree.
    pub fn tree(&self) -> &Arc<KinematicTree> {
        &self.tree
    }

    /// The joint positions.
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }

    /// The pose of `link` in the world (root) frame.
    pub fn world_from(&self, link: LinkId) -> Pose {
        self.world_from_link[link.0]
    }

    /// The pose of `frame` in `reference`: `reference_from_frame`.
    pub fn relative_pose(&self, reference: LinkId, frame: LinkId) -> Pose {
        self.world_from_link[reference.0].inverse() * self.world_from_link[frame.0]
    }

    /// The moving joints between `reference` and `frame`, with the sign of
    /// their motion: first those from the reference up to the common
    /// ancestor (−1, reference outward), then those from the frame up to it
    /// (+1, frame first: the path's far end reversed). Allocation-free.
    pub(crate) fn path(
        &self,
        reference: LinkId,
        frame: LinkId,
    ) -> (
        impl Iterator<Item = PathJoint> + '_,
        impl Iterator<Item = PathJoint> + '_,
    ) {
        let common = self.tree.last_common_moving(reference, frame);
        let side = move |from: LinkId, sign: f64| {
            self.tree
                .support(from)
                .take_while(move |&j| Some(j) != common)
                .filter_map(move |ji| match self.tree.joints()[ji].motion {
                    Motion::Variable { index, scale, .. } => Some(PathJoint {
                        joint: ji,
                        variable: index,
                        scale: sign * scale,
                    }),
                    Motion::Fixed => None,
                })
        };
        (side(reference, -1.0), side(frame, 1.0))
    }

    /// The velocity, in world axes, of the body point at `point` under unit
    /// motion of joint `ji`: `[ω × (point − p_j); ω]` for a rotation, `[a; 0]`
    /// for a translation.
    pub(crate) fn joint_motion_at(&self, ji: usize, point: &Vector3<f64>) -> Twist {
        let joint = &self.tree.joints()[ji];
        let a = self.axis_world[ji];
        match joint.spec.kind {
            JointKind::Prismatic => stack(&a, &Vector3::zeros()),
            _ => {
                let p = self.world_from_link[joint.child.0].translation;
                stack(&a.cross(&(point - p)), &a)
            }
        }
    }

    /// The Jacobian of `frame` relative to `reference` over `group`'s variables
    /// (columns in the group's order), of the given kind, written into `out`
    /// (6 × group size). No allocation.
    pub fn jacobian_into(
        &self,
        frame: LinkId,
        reference: LinkId,
        kind: JacobianKind,
        group: &JointGroup,
        out: &mut Matrix6xX<f64>,
    ) -> Result<(), KinematicsError> {
        group.check_width(out.ncols())?;
        self.jacobian_columns(frame, reference, kind, group, out);
        Ok(())
    }

    /// [`jacobian_into`](Self::jacobian_into) into any `6 × group size`
    /// block (e.g. the robot columns of a world-wide Jacobian); the width is
    /// the caller's to check.
    pub(crate) fn jacobian_columns<S: StorageMut<f64, U6, Dyn>>(
        &self,
        frame: LinkId,
        reference: LinkId,
        kind: JacobianKind,
        group: &JointGroup,
        out: &mut Matrix<f64, U6, Dyn, S>,
    ) {
        // Indexed: a view's `fill` walks nalgebra's strided iterator.
        for j in 0..out.ncols() {
            for i in 0..6 {
                out[(i, j)] = 0.0;
            }
        }
        let p_f = self.world_from_link[frame.0].translation;
        let (up, down) = self.path(reference, frame);
        for pj in up.chain(down) {
            if let Some(col) = group.column(pj.variable) {
                let twist = self.joint_motion_at(pj.joint, &p_f) * pj.scale;
                let mut c = out.column_mut(col);
                c += twist;
            }
        }
        let world_from_ref = self.world_from_link[reference.0];
        let ref_from_frame = self.relative_pose(reference, frame);
        kind.convert_world_origin_aligned(out, &world_from_ref, &ref_from_frame);
    }

    /// The Jacobian of `frame` relative to `reference` over `group`, of `kind`.
    pub fn jacobian(
        &self,
        frame: LinkId,
        reference: LinkId,
        kind: JacobianKind,
        group: &JointGroup,
    ) -> Matrix6xX<f64> {
        let mut out = Matrix6xX::zeros(group.len());
        // `out` is sized from `group`, so the width check cannot fail.
        if let Err(e) = self.jacobian_into(frame, reference, kind, group, &mut out) {
            unreachable!("jacobian width mismatch: {e}");
        }
        out
    }

    /// The closed-form derivatives `∂J/∂q_k` for every variable `k` of `group`
    /// (Appendix II, Lemma 1: `∂ξ'_i/∂q_j = [ξ'_j, ξ'_i]` for `j` before `i`
    /// on the path from `reference` to `frame`, else 0), of the given kind.
    pub fn jacobian_derivatives(
        &self,
        frame: LinkId,
        reference: LinkId,
        kind: JacobianKind,
        group: &JointGroup,
    ) -> Vec<Matrix6xX<f64>> {
        let mut work = Derivatives::default();
        self.jacobian_derivatives_into(frame, reference, kind, group, &mut work);
        work.into_vec()
    }

    /// [`jacobian_derivatives`](Self::jacobian_derivatives) into `work`,
    /// read back with [`Derivatives::get`]; no allocation once `work` is sized.
    pub fn jacobian_derivatives_into(
        &self,
        frame: LinkId,
        reference: LinkId,
        kind: JacobianKind,
        group: &JointGroup,
        work: &mut Derivatives,
    ) {
        let world_from_ref = self.world_from_link[reference.0];
        let ref_inv = world_from_ref.inverse();
        // Spatial columns in reference coordinates, ordered along the path.
        let spatial = |pj: PathJoint| {
            let world = self.joint_motion_at(pj.joint, &world_from_ref.translation) * pj.scale;
            // A twist taken at the reference origin, rotated into its axes, is
            // the spatial twist in the reference frame.
            let r = ref_inv.rotation;
            let v = r * world.fixed_rows::<3>(0);
            let w = r * world.fixed_rows::<3>(3);
            (stack(&v, &w), group.column(pj.variable))
        };
        let (up, down) = self.path(reference, frame);
        work.columns.clear();
        work.columns.extend(up.map(spatial));
        let far = work.columns.len();
        work.columns.extend(down.map(spatial));
        work.columns[far..].reverse();
        let ref_from_frame = self.relative_pose(reference, frame);
        crate::jacobian::derivatives_from_spatial_columns(work, group.len(), kind, &ref_from_frame);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::NanAmax;
    use crate::tree::JointSpec;
    use nalgebra::Rotation3;

    /// Two revolute joints about z, 1 m apart along x: a planar 2R arm.
    fn planar_2r() -> Arc<KinematicTree> {
        let links: Vec<String> = ["base", "l1", "tip"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let j1 = JointSpec::new(
            "j1",
            JointKind::Revolute,
            "base",
            "l1",
            Pose::identity(),
            Vector3::z(),
        );
        let j2 = JointSpec::new(
            "j2",
            JointKind::Revolute,
            "l1",
            "tip",
            Pose::from_translation(Vector3::x()),
            Vector3::z(),
        );
        Arc::new(KinematicTree::new(&links, vec![j1, j2]).unwrap())
    }

    #[test]
    fn planar_arm_matches_its_closed_form() {
        let tree = planar_2r();
        let (a, b) = (0.3, -0.7);
        let s = KinematicState::new(tree.clone(), &[a, b]).unwrap();
        let tip = tree.link("tip").unwrap();
        let p = s.world_from(tip).translation;
        assert!((p - Vector3::new(a.cos(), a.sin(), 0.0)).norm() < 1e-15);
        let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), a + b);
        assert!((s.world_from(tip).rotation.matrix() - rot.matrix()).nan_amax() < 1e-15);
        let all = JointGroup::all(&tree);
        let j = s.jacobian(tip, tree.root(), JacobianKind::OriginAligned, &all);
        // d/dq of (cos a, sin a): only joint 1 moves the tip origin (joint 2 sits at the tip).
        assert!((j[(0, 0)] + a.sin()).abs() < 1e-15 && (j[(1, 0)] - a.cos()).abs() < 1e-15);
        assert!(j[(0, 1)].abs() < 1e-15 && j[(5, 1)] == 1.0);
    }

    #[test]
    fn update_rejects_nan_and_wrong_length_without_changing_the_state() {
        let tree = planar_2r();
        let mut s = KinematicState::new(tree, &[0.1, 0.2]).unwrap();
        assert!(matches!(
            s.update(&[f64::NAN, 0.0]),
            Err(KinematicsError::NonFinite(_))
        ));
        assert!(matches!(
            s.update(&[0.0]),
            Err(KinematicsError::DimensionMismatch { .. })
        ));
        assert_eq!(s.q().as_slice(), &[0.1, 0.2]);
    }
}

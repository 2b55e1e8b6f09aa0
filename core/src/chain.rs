//! Serial chains (the path between two frames) and the concatenation of
//! Jacobians along a chain, which gives the branch Jacobians `B_i` and the
//! base-VKC Jacobian `C` (Sec. II-D).

use crate::error::KinematicsError;
use crate::jacobian::{JacobianKind, JointGroup};
use crate::spatial::Pose;
use crate::state::KinematicState;
use crate::tree::{KinematicTree, LinkId, Motion};
use nalgebra::Matrix6xX;

/// The path from a `base` frame to a `tip` frame, with the variables on it
/// (from the base outward) as its joint group.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    base: LinkId,
    tip: LinkId,
    group: JointGroup,
}

impl SerialChain {
    /// The chain from frame `base` to frame `tip`.
    pub fn new(tree: &KinematicTree, base: &str, tip: &str) -> Result<Self, KinematicsError> {
        let (b, t) = (tree.link(base)?, tree.link(tip)?);
        let common = tree.last_common_moving(b, t);
        let side = |from: LinkId| -> Vec<usize> {
            tree.support(from)
                .take_while(|&j| Some(j) != common)
                .collect()
        };
        let mut far = side(t);
        far.reverse();
        let mut seen = std::collections::HashSet::new();
        let mut variables = Vec::new();
        for ji in side(b).into_iter().chain(far) {
            if let Motion::Variable { index, .. } = tree.joints()[ji].motion {
                if seen.insert(index) {
                    variables.push(index);
                }
            }
        }
        let group = JointGroup::from_variables(tree, &format!("{base}->{tip}"), variables)?;
        Ok(Self {
            base: b,
            tip: t,
            group,
        })
    }

    /// The base frame.
    pub fn base(&self) -> LinkId {
        self.base
    }

    /// The tip frame.
    pub fn tip(&self) -> LinkId {
        self.tip
    }

    /// The chain's variables, base outward.
    pub fn group(&self) -> &JointGroup {
        &self.group
    }

    /// `base_from_tip`.
    pub fn pose(&self, state: &KinematicState) -> Pose {
        state.relative_pose(self.base, self.tip)
    }

    /// The chain's Jacobian of the given kind, in the base frame.
    pub fn jacobian(&self, state: &KinematicState, kind: JacobianKind) -> Matrix6xX<f64> {
        state.jacobian(self.tip, self.base, kind, &self.group)
    }
}

/// `[J_a, Ad_g J_b]`: concatenates the spatial Jacobian `J_a` of a proximal
/// chain (ending at frame `m`) with the spatial Jacobian `J_b` of a distal
/// chain expressed in `m`, where `g = base_from_m`. This is (1) applied to
/// Jacobians: `B_i = [J_bt, Ad_{g_bt} J_te_i]` and `C = [J_bt, Ad_{g_bt} J_tv]`.
pub fn concatenate(
    proximal: &Matrix6xX<f64>,
    base_from_m: &Pose,
    distal: &Matrix6xX<f64>,
) -> Matrix6xX<f64> {
    let mut out = Matrix6xX::zeros(proximal.ncols() + distal.ncols());
    out.columns_mut(0, proximal.ncols()).copy_from(proximal);
    let ad = base_from_m.adjoint();
    out.columns_mut(proximal.ncols(), distal.ncols())
        .copy_from(&(ad * distal));
    out
}

//! A tree's joints: their kind and limits, as given ([`JointSpec`], a
//! mimic's [`MimicSpec`]) and as built ([`Joint`], its [`Motion`] once mimic
//! and locked joints are resolved).

use super::LinkId;
use crate::error::KinematicsError;
use crate::spatial::Pose;
use nalgebra::{Rotation3, Vector3};

/// The type of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, with position limits.
    Revolute,
    /// Rotation about the axis, without position limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
    /// No motion.
    Fixed,
}

impl JointKind {
    /// Whether the joint moves (revolute, continuous or prismatic).
    pub fn is_movable(self) -> bool {
        !matches!(self, JointKind::Fixed)
    }
}

/// Position and velocity limits of a joint (rad or m, rad/s or m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Hard lower position limit (`-∞` for continuous joints).
    pub lower: f64,
    /// Hard upper position limit (`+∞` for continuous joints).
    pub upper: f64,
    /// Velocity limit (`+∞` where none is given).
    pub velocity: f64,
    /// Soft lower limit (a safety controller's), inside the hard one.
    pub soft_lower: f64,
    /// Soft upper limit, inside the hard one.
    pub soft_upper: f64,
}

impl JointLimits {
    /// No limits at all.
    pub fn unlimited() -> Self {
        Self {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
            soft_lower: f64::NEG_INFINITY,
            soft_upper: f64::INFINITY,
        }
    }

    /// Hard position limits and a velocity limit; soft limits equal the hard ones.
    pub fn new(lower: f64, upper: f64, velocity: f64) -> Self {
        Self {
            lower,
            upper,
            velocity,
            soft_lower: lower,
            soft_upper: upper,
        }
    }

    pub(super) fn validate(&self, joint: &str) -> Result<(), KinematicsError> {
        let bad = |reason: String| KinematicsError::InvalidLimits {
            joint: joint.to_string(),
            reason,
        };
        let values = [
            self.lower,
            self.upper,
            self.soft_lower,
            self.soft_upper,
            self.velocity,
        ];
        if values.iter().any(|v| v.is_nan()) {
            return Err(bad("a limit is NaN".into()));
        }
        if self.lower > self.upper {
            return Err(bad(format!("lower {} > upper {}", self.lower, self.upper)));
        }
        if self.soft_lower > self.soft_upper {
            return Err(bad(format!(
                "soft lower {} > soft upper {}",
                self.soft_lower, self.soft_upper
            )));
        }
        if self.velocity < 0.0 {
            return Err(bad(format!("negative velocity limit {}", self.velocity)));
        }
        Ok(())
    }
}

/// A joint that follows another: `q = multiplier · q_target + offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct MimicSpec {
    /// The joint followed.
    pub joint: String,
    /// Multiplier (1 by default in URDF).
    pub multiplier: f64,
    /// Offset (0 by default in URDF).
    pub offset: f64,
}

/// Plain-data description of one joint, as given to [`KinematicTree::new`](super::KinematicTree::new).
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    /// Unique joint name.
    pub name: String,
    /// Joint type.
    pub kind: JointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// Pose of the joint frame (= child frame at q = 0) in the parent frame.
    pub origin: Pose,
    /// Motion axis in the joint frame (normalised when the tree is built).
    pub axis: Vector3<f64>,
    /// Limits.
    pub limits: JointLimits,
    /// Mimic relation, if any.
    pub mimic: Option<MimicSpec>,
}

impl JointSpec {
    /// A joint with no limits and no mimic.
    pub fn new(
        name: &str,
        kind: JointKind,
        parent: &str,
        child: &str,
        origin: Pose,
        axis: Vector3<f64>,
    ) -> Self {
        Self {
            name: name.to_string(),
            kind,
            parent: parent.to_string(),
            child: child.to_string(),
            origin,
            axis,
            limits: JointLimits::unlimited(),
            mimic: None,
        }
    }

    /// The same joint with these limits.
    pub fn with_limits(mut self, limits: JointLimits) -> Self {
        self.limits = limits;
        self
    }
}

/// How a joint's value is obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// No motion (fixed or locked joint).
    Fixed,
    /// Driven by variable `index` of `q`, scaled: `value = scale · q[index] + offset`
    /// (`scale = 1, offset = 0` for an independent joint; a mimic otherwise).
    Variable {
        /// Index in `q`.
        index: usize,
        /// Multiplier.
        scale: f64,
        /// Offset.
        offset: f64,
    },
}

/// A joint of a built tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's description (axis normalised).
    pub spec: JointSpec,
    /// Parent link.
    pub parent: LinkId,
    /// Child link.
    pub child: LinkId,
    /// How its value is obtained.
    pub motion: Motion,
}

impl Joint {
    /// The pose of the child in the parent for joint value `value`.
    pub fn parent_from_child(&self, value: f64) -> Pose {
        let s = &self.spec;
        match s.kind {
            JointKind::Fixed => s.origin,
            JointKind::Revolute | JointKind::Continuous => {
                // The axis is unit length once the tree is built.
                let motion =
                    Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(s.axis), value);
                Pose::new(s.origin.rotation * motion, s.origin.translation)
            }
            JointKind::Prismatic => Pose::new(
                s.origin.rotation,
                s.origin.translation + s.origin.rotation * (s.axis * value),
            ),
        }
    }
}

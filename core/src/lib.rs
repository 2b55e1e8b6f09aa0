//! # qpstack-core
//!
//! The mathematical core of qpstack: SE(3) spatial algebra ([`spatial`]),
//! kinematic trees built from plain data ([`tree`]), a state whose poses are
//! always current ([`state`]), Jacobians of every kind with closed-form
//! derivatives and manipulability ([`jacobian`]), serial chains ([`chain`]),
//! virtual kinematic chains ([`vkc`]), a finite-difference checker ([`fd`]),
//! the constraint rule of Sec. IV-D ([`constraint`]), the QP form with its
//! backend trait ([`qp`]), the world a task sees ([`world`]), the task and
//! objective traits ([`task`]), and stages and stacks of QPs ([`stage`]).
//!
//! Conventions: twists are `[v; ω]` (linear first), wrenches `[f; τ]`,
//! SI units, `f64` only. Equation numbers refer to Wang et al.,
//! "Cooperative control of a serial-to-parallel structure using a virtual
//! kinematic chain" (the paper whose PR2 controller the project ships).
#![deny(missing_docs)]

pub mod chain;
pub mod collision;
pub mod constraint;
pub mod error;
pub mod fd;
pub mod jacobian;
pub mod linalg;
pub mod numeric;
pub mod qp;
pub mod spatial;
pub mod stage;
pub mod state;
pub mod task;
pub mod tree;
pub mod vkc;
pub mod world;

pub use chain::{concatenate, SerialChain};
pub use collision::{
    body_distance, distance, distance_gradient, Body, CollisionError, Proximity, Shape,
};
pub use constraint::{ConstraintRule, Relation, RuleError};
pub use error::KinematicsError;
pub use jacobian::{Derivatives, JacobianKind, JointGroup, Manipulability, ManipulabilityWork};
pub use qp::{QpData, QpError, QpProblem, QpSolution, QpSolver, QpStatus, SolveError};
pub use spatial::{Pose, Twist, Wrench};
pub use stage::{
    Constraint, LevelQp, Linearised, Stack, StackResult, Stage, StageError, StageQp, StageResult,
    TaskReport, DEFAULT_DAMPING, LARGEST_ENTRY,
};
pub use state::KinematicState;
pub use task::{Context, Inputs, Objective, Task, TaskError};
pub use tree::{JointKind, JointLimits, JointSpec, KinematicTree, LinkId, MimicSpec};
pub use vkc::{
    virtual_end_effector, ExtendedChain, Grasp, VirtualChain, VirtualJoint, VirtualJointKind,
};
pub use world::{AttachedChain, ChainId, Frame, Place, PlaceId, Variables, World};

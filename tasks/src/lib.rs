//! # qpstack-tasks
//!
//! The task library: one file per task family, each implementing
//! [`qpstack_core::Task`] or [`qpstack_core::Objective`] and naming the
//! equation of the paper it implements. Every gradient and time derivative
//! is checked against finite differences (`tests/tasks.rs`).
//!
//! | family | file | equation |
//! |---|---|---|
//! | frame pose / position / orientation tracking | [`frame`] | Sec. IV-D.2 (feed-forward) |
//! | moving targets: constant twist, waypoints, circle | [`trajectory`] | Sec. IV-D.2 (`∂γ/∂t` source) |
//! | admittance law, master chain, naive formulation | [`admittance`] | (4), (7), (6), (5) |
//! | closed-loop orientation and translation | [`closed_loop`] | (2), (3) |
//! | coordination with a virtual chain | [`mod@coordination`] | (8) |
//! | manipulability (objective) | [`manipulability`] | (9) |
//! | base obstacle keep-out | [`obstacle`] | (10) |
//! | self-collision and world-collision avoidance (velocity dampers) | [`collision`] | Faverjon & Tournassoud 1987 |
//! | end-effector height | [`height`] | (11) |
//! | joint position limits (velocity dampers) | [`limits`] | Sec. IV-D.1 |
//! | posture | [`posture`] | — |
//! | joint coupling `q_a = r q_b + c` (gear, linkage) | [`coupling`] | — |
//! | distance between two frames (`≥`, `≤`, band, `=`) | [`distance`] | — |
//! | a frame's axis along a direction or at a point (look-at) | [`pointing`] | — |
//! | a frame's origin in a half-space, a box or a cone | [`region`] | — |
//! | joint-velocity regularisation (objective) | [`regularisation`] | Tables I–III |
//!
//! Joint velocity limits are hard bounds on a stage's variables
//! ([`qpstack_core::Stage::limit_velocities`]), not rows.
#![deny(missing_docs)]

pub mod admittance;
pub mod closed_loop;
pub mod collision;
pub mod coordination;
pub mod coupling;
pub mod distance;
pub mod frame;
pub mod height;
pub mod limits;
pub mod manipulability;
pub mod obstacle;
pub mod pointing;
pub mod posture;
pub mod region;
pub mod regularisation;
pub mod trajectory;

mod buffer;

pub use admittance::Admittance;
pub use closed_loop::{closed_loop_orientation, ClosedLoopTranslation};
pub use collision::{Collision, Damper, SelfCollision};
pub use coordination::{carried_midpoints, coordination};
pub use coupling::JointCoupling;
pub use distance::Distance;
pub use frame::{FrameTracking, Part, Target};
pub use height::Height;
pub use limits::PositionLimits;
pub use manipulability::{ManipulabilityObjective, Measured};
pub use obstacle::ObstacleKeepOut;
pub use pointing::{AxisAlign, LookAt};
pub use posture::Posture;
pub use region::{HalfSpace, InBox, InCone};
pub use regularisation::Regularisation;
pub use trajectory::{Circle, Interpolation, Trajectory, TrajectoryError, Waypoint, Waypoints};

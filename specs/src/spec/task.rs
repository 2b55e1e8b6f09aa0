//! A stage's tasks and objectives: the task library by name, tracking
//! targets (velocity, waypoints, circle, CSV), relations and objectives.

use super::{fixed, half, unit, unit_ratio, x_axis, yes, z_axis, z_name, zeros6, Xyz};
use serde::{Deserialize, Serialize};

/// A task held to the constraint rule of Sec. IV-D.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Its name (unique in the stage).
    pub name: String,
    /// The task function.
    pub kind: TaskKind,
    /// Gain `k` (default 1; a collision damper's is its own, `ξ/(d_i − d_s)`).
    #[serde(default)]
    pub gain: Option<f64>,
    /// Margin `m` of an inequality (default 0).
    #[serde(default)]
    pub margin: f64,
    /// Slack weight `w`; `None` for a hard constraint (default).
    #[serde(default)]
    pub weight: Option<f64>,
    /// Feed `−∂γ/∂t` forward (default true).
    #[serde(default = "yes")]
    pub feed_forward: bool,
    /// Priority level, 0 highest (default 0).
    #[serde(default)]
    pub level: usize,
    /// Override the relation (only custom tasks need it).
    #[serde(default)]
    pub relation: Option<RelationSpec>,
    /// Override the desired value (only custom tasks need it).
    #[serde(default)]
    pub desired: Option<Vec<f64>>,
}

/// `⋈`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum RelationSpec {
    /// `=`.
    Equal,
    /// `≤`.
    AtMost,
    /// `≥`.
    AtLeast,
}

/// A frame a task refers to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FrameSpec {
    /// A named frame or link.
    Link(String),
    /// The end frame of a virtual chain.
    VirtualTip(String),
    /// `F_v` as carried by this gripper of the grasp.
    Carried(String),
}

/// Which rows of a pose error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum PartSpec {
    /// 6 rows.
    #[default]
    Pose,
    /// 3 rows.
    Position,
    /// 3 rows.
    Orientation,
}

/// What a tracked frame follows: a pose moving with a constant velocity
/// (the default: the frame's initial pose, at rest), or one of
/// `waypoints`, `circle` and `csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// Start position in the reference frame; default: the frame's initial pose.
    #[serde(default)]
    pub position: Option<Xyz>,
    /// Start orientation (roll, pitch, yaw, as URDF's rpy); default: the
    /// frame's initial one. A circle keeps this orientation.
    #[serde(default)]
    pub rpy: Option<Xyz>,
    /// Constant velocity `[v; ω]` in the reference frame (default 0).
    #[serde(default = "zeros6", with = "fixed")]
    pub velocity: [f64; 6],
    /// Timed waypoints, visited in order.
    #[serde(default)]
    pub waypoints: Option<Vec<WaypointSpec>>,
    /// A circle.
    #[serde(default)]
    pub circle: Option<CircleSpec>,
    /// Timed poses from a CSV file with header `t,x,y,z,roll,pitch,yaw`
    /// (relative to the spec's folder).
    #[serde(default)]
    pub csv: Option<String>,
    /// How waypoints and CSV poses are joined (default `Linear`).
    #[serde(default)]
    pub interpolation: InterpolationSpec,
}

/// A timed waypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// When the target is there (s).
    pub time: f64,
    /// Where (in the reference frame); default: the frame's initial position.
    #[serde(default)]
    pub position: Option<Xyz>,
    /// Orientation (roll, pitch, yaw); default: the frame's initial one.
    #[serde(default)]
    pub rpy: Option<Xyz>,
}

/// Position between waypoints (orientation is always slerp).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum InterpolationSpec {
    /// Constant velocity from one waypoint to the next.
    #[default]
    Linear,
    /// Rest to rest: the cubic time scaling `3u² − 2u³`, at rest at every waypoint.
    Cubic,
}

/// A circle the target runs round.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircleSpec {
    /// Centre (in the reference frame).
    pub centre: Xyz,
    /// Radius (m).
    pub radius: f64,
    /// One turn takes this long (s).
    pub period: f64,
    /// The plane's normal; the target turns anticlockwise about it (default `[0, 0, 1]`).
    #[serde(default = "z_axis")]
    pub normal: Xyz,
    /// Direction from the centre at t = 0 (default `[1, 0, 0]`).
    #[serde(default = "x_axis")]
    pub start: Xyz,
}

/// The task library, by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TaskKind {
    /// A frame follows a fixed or moving target.
    Track {
        /// The frame.
        frame: FrameSpec,
        /// The target.
        target: Box<TargetSpec>,
        /// Rows.
        #[serde(default)]
        part: PartSpec,
        /// The frame it is expressed in (default: the world).
        #[serde(default)]
        reference: Option<String>,
    },
    /// (4)/(5)/(6)/(7): `frame` moves with `D⁻¹ h` in the world.
    Admittance {
        /// The frame (`VirtualTip` for (7), `Carried` for (5), (6)).
        frame: FrameSpec,
        /// `diag(D)`.
        #[serde(with = "fixed")]
        damping: [f64; 6],
    },
    /// (2) on the grasp.
    ClosedLoopOrientation,
    /// (3) on the grasp.
    ClosedLoopTranslation,
    /// (8): the gripper follows the virtual chain.
    Coordination {
        /// The gripper (a frame of the grasp).
        gripper: String,
        /// The chain.
        chain: String,
    },
    /// (10): `‖p − p_o‖² ≥ r²`.
    Obstacle {
        /// The frame kept out (the base).
        frame: String,
        /// Obstacle position in the world.
        #[serde(with = "fixed")]
        position: [f64; 3],
        /// Keep-out radius.
        radius: f64,
        /// Measure in the floor plane (default true).
        #[serde(default = "yes")]
        planar: bool,
    },
    /// (11): `z ≤ max`.
    Height {
        /// The frame.
        frame: FrameSpec,
        /// The limit.
        max: f64,
        /// The frame z is measured in (default: the world).
        #[serde(default)]
        reference: Option<String>,
    },
    /// The robot's bodies kept apart: `ḋ ≥ −ξ (d − d_s)/(d_i − d_s)` per pair
    /// closer than `influence_distance`.
    SelfCollision {
        /// Pairs of links whose bodies are kept apart (default: every
        /// non-adjacent pair of bodies).
        #[serde(default)]
        pairs: Option<Vec<(String, String)>>,
        /// `d_s` (m).
        min_distance: f64,
        /// `d_i` (m).
        influence_distance: f64,
        /// `ξ` (m/s, default 0.5).
        #[serde(default = "half")]
        approach_speed: f64,
    },
    /// The robot's bodies kept from the world's, the same damper.
    Collision {
        /// Links whose bodies are kept out (default: every robot body).
        #[serde(default)]
        links: Option<Vec<String>>,
        /// The named world bodies they are kept out of (default: every world body).
        #[serde(default)]
        bodies: Option<Vec<String>>,
        /// `d_s` (m).
        min_distance: f64,
        /// `d_i` (m).
        influence_distance: f64,
        /// `ξ` (m/s, default 0.5).
        #[serde(default = "half")]
        approach_speed: f64,
    },
    /// Position limits of the stage's variables as velocity dampers.
    JointLimits {
        /// Use the soft (safety controller) limits (default true).
        #[serde(default = "yes")]
        soft: bool,
    },
    /// The stage's robot joints towards a rest pose (default: the initial one).
    Posture {
        /// Rest values in variable order (default: the initial configuration).
        #[serde(default)]
        reference: Option<Vec<f64>>,
    },
    /// `frame`'s `axis` (`"x"`, `"y"` or `"z"`) along the world `direction`.
    AxisAlign {
        /// The frame.
        frame: FrameSpec,
        /// Its pointing axis (default `"z"`).
        #[serde(default = "z_name")]
        axis: String,
        /// The direction in the world.
        direction: Xyz,
    },
    /// `frame`'s `axis` pointing at a world `point` or at `target`'s origin
    /// (one of the two).
    LookAt {
        /// The frame.
        frame: FrameSpec,
        /// Its pointing axis (default `"z"`).
        #[serde(default = "z_name")]
        axis: String,
        /// A point fixed in the world.
        #[serde(default)]
        point: Option<Xyz>,
        /// Or another frame.
        #[serde(default)]
        target: Option<FrameSpec>,
    },
    /// The frame's origin where `normal · p ≥ offset` (world).
    HalfSpace {
        /// The frame.
        frame: FrameSpec,
        /// The plane's normal, towards the allowed side.
        normal: Xyz,
        /// The plane's signed distance from the origin along `normal` (m).
        #[serde(default)]
        offset: f64,
    },
    /// The frame's origin inside the axis-aligned box `centre ± half_extents`.
    InBox {
        /// The frame.
        frame: FrameSpec,
        /// The box's centre (world).
        centre: Xyz,
        /// Its half extents (m, each > 0).
        half_extents: Xyz,
    },
    /// The frame's origin inside the cone of `apex`, `axis`, `half_angle`.
    InCone {
        /// The frame.
        frame: FrameSpec,
        /// The apex (world).
        apex: Xyz,
        /// The axis, from the apex into the cone.
        axis: Xyz,
        /// The half angle (rad, in (0, π/2]).
        half_angle: f64,
    },
    /// The distance between two frames' origins: `≥ min`, `≤ max`, both
    /// (a band), or `=` (`min = max`).
    Distance {
        /// One frame.
        a: FrameSpec,
        /// The other.
        b: FrameSpec,
        /// At least this (m).
        #[serde(default)]
        min: Option<f64>,
        /// At most this (m).
        #[serde(default)]
        max: Option<f64>,
    },
    /// `joint` follows `follows`: `q_joint = ratio · q_follows + offset`.
    Coupling {
        /// The following joint.
        joint: String,
        /// The joint it follows.
        follows: String,
        /// The ratio `r` (default 1).
        #[serde(default = "unit_ratio")]
        ratio: f64,
        /// The offset `c` (default 0).
        #[serde(default)]
        offset: f64,
    },
    /// A task registered in code under `name`, with its own parameters.
    Custom {
        /// The registered name.
        name: String,
        /// Its parameters, given to the registered constructor.
        #[serde(default = "unit")]
        params: ron::Value,
    },
}

/// An objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ObjectiveSpec {
    /// `½ w ‖ẋ‖²` over the given variables (default: all of the stage's).
    Regularisation {
        /// `w`.
        weight: f64,
        /// Groups or chains (default: the stage's variables).
        #[serde(default)]
        variables: Option<Vec<String>>,
    },
    /// Maximise (9).
    Manipulability {
        /// Whose Jacobian.
        of: ManipulabilitySpec,
        /// `w`.
        weight: f64,
        /// Only the translational rows (default false).
        #[serde(default)]
        translational: bool,
    },
}

/// Whose manipulability.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ManipulabilitySpec {
    /// An arm: gripper frame and joint group, in the grasp's reference frame.
    Arm {
        /// The gripper.
        gripper: String,
        /// The arm's joint group.
        group: String,
    },
    /// A virtual chain's `J_tv`.
    VirtualChain(String),
}

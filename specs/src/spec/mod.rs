//! The RON spec format: plain serde data, every struct closed to unknown
//! fields. `specs/README.md` documents each field with `pr2_vkc.ron` as the
//! worked example; [`crate::build`] maps a spec onto core and tasks.

use qpstack_solvers::Backend;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod phase;
pub use phase::{
    ConditionSpec, PhaseSpec, PhaseTargetSpec, QuantitySpec, TimeoutSpec, TransitionSpec,
};

/// A whole spec file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// A short name for reports.
    pub name: String,
    /// What the spec is for.
    #[serde(default)]
    pub description: String,
    /// The robot.
    pub robot: RobotSpec,
    /// Named frames: alias → link name.
    #[serde(default, deserialize_with = "unique::map")]
    pub frames: BTreeMap<String, String>,
    /// Named joint groups: name → joint names.
    #[serde(default, deserialize_with = "unique::map")]
    pub groups: BTreeMap<String, Vec<String>>,
    /// The two grippers holding one object (for `F_v`, carried frames, closed loops).
    #[serde(default)]
    pub grasp: Option<GraspSpec>,
    /// Virtual kinematic chains.
    #[serde(default)]
    pub virtual_chains: Vec<VirtualChainSpec>,
    /// Collision bodies: the robot's and the world's.
    #[serde(default)]
    pub collision: CollisionSpec,
    /// The stages, solved in this order.
    pub stages: Vec<StageSpec>,
    /// The QP backend.
    #[serde(default)]
    pub solver: SolverSpec,
    /// What to simulate (only `run`, `compare` and `bench` need it).
    #[serde(default)]
    pub scenario: Option<ScenarioSpec>,
    /// A program: phases, run one after another as their transitions fire
    /// (default none: every task on throughout).
    #[serde(default)]
    pub phases: Vec<PhaseSpec>,
}

/// The robot model and its start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// A shipped robot (`"pr2"`) …
    #[serde(default)]
    pub model: Option<String>,
    /// … or a URDF file (relative to the spec's folder).
    #[serde(default)]
    pub urdf: Option<String>,
    /// Add `base_x`, `base_y`, `base_yaw` above the root (default: the
    /// shipped model's own — the PR2 has one, the UR5e not —, none for a URDF).
    #[serde(default)]
    pub mobile_base: Option<bool>,
    /// Joints held fixed: name → value.
    #[serde(default, deserialize_with = "unique::map")]
    pub locked: BTreeMap<String, f64>,
    /// Initial joint values: name → value (others 0).
    #[serde(default, deserialize_with = "unique::map")]
    pub initial: BTreeMap<String, f64>,
}

/// The grasp: two gripper frames and the frame closed loops are written in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspSpec {
    /// Gripper 1 (`e₁`, the master in master-slave).
    pub left: String,
    /// Gripper 2 (`e₂`).
    pub right: String,
    /// The frame of (2), (3) and (8) (the torso).
    pub reference: String,
}

/// The collision bodies `SelfCollision` and `Collision` tasks use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CollisionSpec {
    /// The shipped model's conservative capsule set (`pr2`, `ur5e`; default false).
    #[serde(default)]
    pub shipped: bool,
    /// The `urdf:` robot's own `<collision>` primitives (spheres, cylinders
    /// as capsules, boxes; meshes skipped), default false. A link given
    /// `bodies` here keeps only those.
    #[serde(default)]
    pub from_urdf: bool,
    /// More bodies, each on a robot link.
    #[serde(default)]
    pub bodies: Vec<BodySpec>,
    /// Bodies fixed in the world.
    #[serde(default)]
    pub world: Vec<BodySpec>,
}

/// A convex body: one of `sphere`, `capsule`, `box`, placed at
/// `position`/`rpy` in its link's frame (or the world's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySpec {
    /// A name, by which a phase's target (`relative_to`) or a condition's
    /// `Distance` refers to the body's frame (default none).
    #[serde(default)]
    pub name: Option<String>,
    /// The link it is on (robot bodies only).
    #[serde(default)]
    pub link: Option<String>,
    /// The shape's frame: position (default the origin).
    #[serde(default)]
    pub position: Option<Xyz>,
    /// The shape's frame: roll, pitch, yaw (default none).
    #[serde(default)]
    pub rpy: Option<Xyz>,
    /// A sphere.
    #[serde(default)]
    pub sphere: Option<SphereSpec>,
    /// A capsule: the segment `a`–`b` swept by a ball.
    #[serde(default)]
    pub capsule: Option<CapsuleSpec>,
    /// A box centred on the shape's frame.
    #[serde(default, rename = "box")]
    pub cuboid: Option<BoxSpec>,
    /// How a named world body moves: a target's forms (a constant
    /// `velocity`, `waypoints`, a `circle`, a `csv`), from its
    /// `position`/`rpy` (default: fixed, unless moved through the controller).
    #[serde(default)]
    pub motion: Option<Box<TargetSpec>>,
}

/// A sphere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSpec {
    /// Centre (default the shape frame's origin).
    #[serde(default)]
    pub centre: Option<Xyz>,
    /// Radius (m, > 0).
    pub radius: f64,
}

/// A capsule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CapsuleSpec {
    /// One end of the core segment.
    pub a: Xyz,
    /// The other end.
    pub b: Xyz,
    /// Radius (m, > 0).
    pub radius: f64,
}

/// A box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    /// Half its size along x, y, z (m, > 0).
    pub half_extents: Xyz,
}

/// A virtual chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VirtualChainSpec {
    /// Its name (a stage variable).
    pub name: String,
    /// The frame it starts from.
    pub attach: String,
    /// Follow the grasp's `F_v`: start there and re-synchronise `χ` by the
    /// closed-form inverse kinematics every tick (default true).
    #[serde(default = "yes")]
    pub follow_grasp: bool,
    /// Velocity limit of every virtual joint (default none).
    #[serde(default)]
    pub velocity_limit: Option<f64>,
}

/// One stage (one QP).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageSpec {
    /// Its name.
    pub name: String,
    /// Joint groups and virtual chains solved here.
    pub variables: Vec<String>,
    /// Constraints.
    #[serde(default)]
    pub tasks: Vec<TaskSpec>,
    /// Objectives.
    #[serde(default)]
    pub objectives: Vec<ObjectiveSpec>,
    /// Optimise the objectives from this priority level on (default: with the
    /// lowest-priority tasks).
    #[serde(default)]
    pub objective_level: Option<usize>,
    /// Damping `λ²` of every priority level (default 1e-4, `λ = 0.01`; 0 for
    /// exact levels): see `Stage::set_damping`.
    #[serde(default)]
    pub damping: Option<f64>,
    /// Hard velocity bounds at this fraction of the joint limits (default 1; `None` for none).
    #[serde(default = "one")]
    pub velocity_limits: Option<f64>,
    /// Hard acceleration limits around the previous command (default none).
    #[serde(default)]
    pub acceleration_limits: Option<AccelerationLimits>,
}

/// Acceleration limits of a stage's variables, `|q̇ − q̇⁻| ≤ a Δt` (URDF has
/// no acceleration attribute, so the spec is their source).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerationLimits {
    /// One limit for every variable of the stage (rad/s², m/s²).
    #[serde(default)]
    pub max: Option<f64>,
    /// Limits of named variables, over `max`.
    #[serde(default, deserialize_with = "unique::map")]
    pub joints: BTreeMap<String, f64>,
    /// The control period `Δt` (s); default `1 / scenario.rate`.
    #[serde(default)]
    pub period: Option<f64>,
}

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

/// Three numbers, written `[x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Xyz(#[serde(with = "fixed")] pub [f64; 3]);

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

/// The backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// `"dense"` (default), `"clarabel"` or `"osqp"` (a build with the `osqp` feature).
    #[serde(default)]
    pub backend: Backend,
}

/// What to simulate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Tick rate in Hz (default 200, as the paper).
    #[serde(default = "rate")]
    pub rate: f64,
    /// Duration in seconds.
    pub duration: f64,
    /// The external wrench `h^v`, in `F_v` (default none).
    #[serde(default)]
    pub wrench: Vec<WrenchSpec>,
}

/// A wrench input; several add up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum WrenchSpec {
    /// `a_i sin(2π t / T_i + φ_i)` per axis (a period of 0 leaves the axis at 0).
    Sinusoid {
        /// Amplitudes (N, N·m).
        #[serde(with = "fixed")]
        amplitude: [f64; 6],
        /// Periods (s).
        #[serde(with = "fixed")]
        period: [f64; 6],
        /// Phases (rad, default 0).
        #[serde(default = "zeros6", with = "fixed")]
        phase: [f64; 6],
    },
    /// `value` from time `at` on.
    Step {
        /// Start time.
        at: f64,
        /// The wrench.
        #[serde(with = "fixed")]
        value: [f64; 6],
    },
    /// From 0 at `start` linearly to `value` at `end`, then held.
    Ramp {
        /// Start time.
        start: f64,
        /// End time.
        end: f64,
        /// The final wrench.
        #[serde(with = "fixed")]
        value: [f64; 6],
    },
    /// Measured wrenches: CSV with header `t,fx,fy,fz,tx,ty,tz` (relative to
    /// the spec's folder), linearly interpolated, held after the last row.
    Csv(String),
}

/// Reads a map whose keys must be unique: a key given twice is an error
/// (serde's own map keeps the last silently). Used for the spec's maps and
/// the `kinematics` command's JSON configuration.
pub mod unique {
    use serde::de::{Deserialize, Deserializer, Error, MapAccess, Visitor};
    use std::collections::BTreeMap;
    use std::fmt;
    use std::marker::PhantomData;

    /// What the error of a repeated key says after the key.
    const TWICE: &str = " is given twice: keep one";

    /// The key an error message of [`map`] names, if it is one.
    pub fn repeated_key(message: &str) -> Option<&str> {
        let rest = message.strip_prefix('`')?;
        let (key, tail) = rest.split_once('`')?;
        (tail == TWICE).then_some(key)
    }

    /// A map with unique keys.
    pub fn map<'de, D, V>(d: D) -> Result<BTreeMap<String, V>, D::Error>
    where
        D: Deserializer<'de>,
        V: Deserialize<'de>,
    {
        struct Unique<V>(PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Unique<V> {
            type Value = BTreeMap<String, V>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map with each key once")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut access: A) -> Result<Self::Value, A::Error> {
                let mut out = BTreeMap::new();
                while let Some((key, value)) = access.next_entry::<String, V>()? {
                    if out.contains_key(&key) {
                        return Err(A::Error::custom(format!("`{key}`{TWICE}")));
                    }
                    out.insert(key, value);
                }
                Ok(out)
            }
        }
        d.deserialize_map(Unique(PhantomData))
    }
}

/// Reads `[a, b, …]` (a RON list) into a fixed-size array, with a clear
/// error for the wrong count.
/// `[f64; N]` read and written as a list `[..]` (serde's own form is a
/// tuple, which RON writes as `(..)`), so a spec written back loads again.
mod fixed {
    use serde::{de::Error, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| D::Error::custom(format!("expected a list of {N} numbers, got {n}")))
    }
}

fn zeros6() -> [f64; 6] {
    [0.0; 6]
}

fn yes() -> bool {
    true
}
fn one() -> Option<f64> {
    Some(1.0)
}
fn z_name() -> String {
    "z".into()
}
fn unit_ratio() -> f64 {
    1.0
}
fn half() -> f64 {
    0.5
}
fn rate() -> f64 {
    200.0
}
fn z_axis() -> Xyz {
    Xyz([0.0, 0.0, 1.0])
}
fn x_axis() -> Xyz {
    Xyz([1.0, 0.0, 0.0])
}
fn unit() -> ron::Value {
    ron::Value::Unit
}

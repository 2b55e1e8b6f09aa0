//! The RON spec format: plain serde data, every struct closed to unknown
//! fields. `specs/README.md` documents each field with `pr2_vkc.ron` as the
//! worked example; [`crate::build`] maps a spec onto core and tasks.

use qpstack_solvers::Backend;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod phase;
mod task;
pub use phase::{
    ConditionSpec, PhaseSpec, PhaseTargetSpec, QuantitySpec, TimeoutSpec, TransitionSpec,
};
pub use task::{
    CircleSpec, FrameSpec, InterpolationSpec, ManipulabilitySpec, ObjectiveSpec, PartSpec,
    RelationSpec, TargetSpec, TaskKind, TaskSpec, WaypointSpec,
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

/// Three numbers, written `[x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Xyz(#[serde(with = "fixed")] pub [f64; 3]);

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

//! The ROS 2 messages the node speaks, laid out field for field as their
//! `.msg` definitions so that CDR (de)serialisation through serde matches
//! every ROS 2 middleware. Each type's DDS name is `pkg::msg::dds_::Type_`.

use ros2_client::{Message, MessageTypeName};
use serde::{Deserialize, Serialize};

/// A message type and its ROS 2 name.
pub trait Named: Message + std::fmt::Debug {
    /// The ROS 2 package and type, e.g. `sensor_msgs/JointState`.
    const NAME: (&'static str, &'static str);

    /// The type name for a topic of this type.
    fn type_name() -> MessageTypeName {
        MessageTypeName::new(Self::NAME.0, Self::NAME.1)
    }
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0 to 10⁹ − 1.
    pub nanosec: u32,
}

impl Time {
    /// The time in seconds.
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + 1e-9 * f64::from(self.nanosec)
    }

    /// The system clock now (seconds since the Unix epoch).
    pub fn now() -> Self {
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        Self {
            sec: i32::try_from(since.as_secs()).unwrap_or(i32::MAX),
            nanosec: since.subsec_nanos(),
        }
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// The frame the data is expressed in.
    pub frame_id: String,
}

/// `sensor_msgs/JointState`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad, m), one per name.
    pub position: Vec<f64>,
    /// Velocities, one per name or none.
    pub velocity: Vec<f64>,
    /// Efforts, one per name or none.
    pub effort: Vec<f64>,
}
impl Message for JointState {}
impl Named for JointState {
    const NAME: (&'static str, &'static str) = ("sensor_msgs", "JointState");
}

/// `std_msgs/MultiArrayDimension`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayDimension {
    /// The dimension's label.
    pub label: String,
    /// Its size.
    pub size: u32,
    /// Its stride.
    pub stride: u32,
}

/// `std_msgs/MultiArrayLayout`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MultiArrayLayout {
    /// The dimensions.
    pub dim: Vec<MultiArrayDimension>,
    /// Padding before the data.
    pub data_offset: u32,
}

/// `std_msgs/Float64MultiArray`: what ros2_control's forward command
/// controllers take.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Float64MultiArray {
    /// The layout (ros2_control reads only `data`).
    pub layout: MultiArrayLayout,
    /// The values.
    pub data: Vec<f64>,
}
impl Message for Float64MultiArray {}
impl Named for Float64MultiArray {
    const NAME: (&'static str, &'static str) = ("std_msgs", "Float64MultiArray");
}

/// `std_msgs/String`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StringMessage {
    /// The text.
    pub data: String,
}
impl Message for StringMessage {}
impl Named for StringMessage {
    const NAME: (&'static str, &'static str) = ("std_msgs", "String");
}

/// `geometry_msgs/Vector3` and `geometry_msgs/Point` (the same layout).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseMessage {
    /// The origin (a `geometry_msgs/Point`).
    pub position: Vector3,
    /// The orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and the frame the pose is expressed in.
    pub header: Header,
    /// The pose.
    pub pose: PoseMessage,
}
impl Message for PoseStamped {}
impl Named for PoseStamped {
    const NAME: (&'static str, &'static str) = ("geometry_msgs", "PoseStamped");
}

/// `geometry_msgs/Wrench`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchMessage {
    /// Force (N).
    pub force: Vector3,
    /// Torque (N·m).
    pub torque: Vector3,
}

/// `geometry_msgs/WrenchStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Stamp and the frame the wrench is expressed in.
    pub header: Header,
    /// The wrench.
    pub wrench: WrenchMessage,
}
impl Message for WrenchStamped {}
impl Named for WrenchStamped {
    const NAME: (&'static str, &'static str) = ("geometry_msgs", "WrenchStamped");
}

/// `diagnostic_msgs/KeyValue`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct KeyValue {
    /// The key.
    pub key: String,
    /// The value, as text.
    pub value: String,
}

/// `diagnostic_msgs/DiagnosticStatus`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// [`OK`](Self::OK), [`WARN`](Self::WARN), [`ERROR`](Self::ERROR) or [`STALE`](Self::STALE).
    pub level: u8,
    /// What is reported on.
    pub name: String,
    /// A short description of the status.
    pub message: String,
    /// The hardware it concerns.
    pub hardware_id: String,
    /// Named values.
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    /// Running as it should.
    pub const OK: u8 = 0;
    /// Running, with a warning.
    pub const WARN: u8 = 1;
    /// Failing.
    pub const ERROR: u8 = 2;
    /// No fresh data.
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/DiagnosticArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp.
    pub header: Header,
    /// One status per stage and one for the node.
    pub status: Vec<DiagnosticStatus>,
}
impl Message for DiagnosticArray {}
impl Named for DiagnosticArray {
    const NAME: (&'static str, &'static str) = ("diagnostic_msgs", "DiagnosticArray");
}

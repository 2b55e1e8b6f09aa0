//! URDF loading into a [`KinematicTree`].
//!
//! # What is read, and what is not
//! - Links (names only) and joints: type, parent, child, origin (`xyz`, `rpy`),
//!   axis, `<limit>` (lower, upper, velocity), `<safety_controller>` soft
//!   limits, and `<mimic>` (followed: a mimic joint is not a variable).
//! - Ignored here: inertias, visuals, meshes, materials, transmissions,
//!   Gazebo and sensor extensions; `<collision>` primitives are read
//!   separately ([`crate::urdf_collision`]).
//! - URDF's `<limit>` has no acceleration attribute: acceleration limits
//!   come from a spec (`acceleration_limits`).
//! - `floating` and `planar` joints are not supported (an error names them).
//! - A joint without a `<limit>` element is unlimited; a safety controller
//!   without soft limits (both 0) leaves the soft limits at the hard ones.

use nalgebra::Vector3;
use qpstack_core::{
    JointKind, JointLimits, JointSpec, KinematicTree, KinematicsError, MimicSpec, Pose,
};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Options of [`load_urdf`] and [`parse_urdf`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UrdfOptions {
    /// Add the planar base `base_x`, `base_y`, `base_yaw` above the URDF root.
    pub mobile_base: bool,
    /// Joints held at a value: they become fixed and stop being variables.
    pub locked: Vec<(String, f64)>,
}

/// Why a URDF could not be loaded.
#[derive(Debug, Error)]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read URDF `{path}`: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The XML is malformed or is not a URDF robot.
    #[error("{origin}: not a valid URDF: {message}")]
    Parse {
        /// File name or description of the text.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// A joint type qpstack does not model.
    #[error("{origin}: joint `{joint}` has type `{kind}`, which is not supported (use revolute, continuous, prismatic or fixed)")]
    UnsupportedJoint {
        /// File name or description of the text.
        origin: String,
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// No shipped robot has this name.
    #[error("no shipped robot named `{name}` (shipped: {shipped})")]
    UnknownRobot {
        /// The name asked for.
        name: String,
        /// The shipped names.
        shipped: String,
    },
    /// The links and joints do not form a valid tree, or a name is wrong.
    #[error("{origin}: {source}")]
    Kinematics {
        /// File name or description of the text.
        origin: String,
        /// What is wrong.
        source: KinematicsError,
    },
}

/// Loads the URDF file at `path`.
pub fn load_urdf(path: &Path, options: &UrdfOptions) -> Result<KinematicTree, UrdfError> {
    let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_urdf(&text, &path.display().to_string(), options)
}

/// Parses URDF text; `origin` names it in error messages.
pub fn parse_urdf(
    text: &str,
    origin: &str,
    options: &UrdfOptions,
) -> Result<KinematicTree, UrdfError> {
    let robot = read_urdf(text, origin)?;
    let kin = |source| UrdfError::Kinematics {
        origin: origin.to_string(),
        source,
    };
    let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
    let joints = robot
        .joints
        .iter()
        .map(|j| joint_spec(j, origin))
        .collect::<Result<Vec<_>, _>>()?;
    let mut tree = KinematicTree::new(&links, joints).map_err(kin)?;
    if options.mobile_base {
        tree = tree.with_mobile_base().map_err(kin)?;
    }
    for (name, value) in &options.locked {
        tree = tree.lock_joint(name, *value).map_err(kin)?;
    }
    Ok(tree)
}

/// Elements nested deeper than this are refused before parsing: the XML
/// reader recurses once per level, and 2·10⁵ levels overflowed the stack. A
/// URDF nests a few levels (robot, link, visual, geometry, mesh).
pub const MAX_XML_DEPTH: usize = 64;

/// `text` read by urdf-rs, after checking its nesting depth.
pub(crate) fn read_urdf(text: &str, origin: &str) -> Result<urdf_rs::Robot, UrdfError> {
    let parse = |message: String| UrdfError::Parse {
        origin: origin.to_string(),
        message,
    };
    if let Some(line) = too_deep(text, MAX_XML_DEPTH) {
        return Err(parse(format!(
            "elements are nested more than {MAX_XML_DEPTH} deep (line {line})"
        )));
    }
    urdf_rs::read_from_string(text).map_err(|e| parse(e.to_string()))
}

/// The line where elements first nest deeper than `limit`, if they do: a
/// scan of the tags (`<x>` opens, `</x>` closes, `<x/>`, comments, `<?…?>`,
/// `<!…>` and CDATA do neither), without recursion.
fn too_deep(text: &str, limit: usize) -> Option<usize> {
    let bytes = text.as_bytes();
    let (mut depth, mut i) = (0usize, 0usize);
    let skip_to = |from: usize, end: &str| {
        text[from..]
            .find(end)
            .map_or(bytes.len(), |k| from + k + end.len())
    };
    while let Some(k) = text[i..].find('<') {
        let at = i + k;
        let rest = &text[at..];
        i = if rest.starts_with("<!--") {
            skip_to(at, "-->")
        } else if rest.starts_with("<![CDATA[") {
            skip_to(at, "]]>")
        } else if rest.starts_with("<?") || rest.starts_with("<!") {
            skip_to(at, ">")
        } else if rest.starts_with("</") {
            depth = depth.saturating_sub(1);
            skip_to(at, ">")
        } else {
            let end = skip_to(at, ">");
            if !text[..end].ends_with("/>") {
                depth += 1;
                if depth > limit {
                    return Some(text[..at].matches('\n').count() + 1);
                }
            }
            end
        };
    }
    None
}

fn joint_spec(j: &urdf_rs::Joint, origin: &str) -> Result<JointSpec, UrdfError> {
    use urdf_rs::JointType;
    let kind = match j.joint_type {
        JointType::Revolute => JointKind::Revolute,
        JointType::Continuous => JointKind::Continuous,
        JointType::Prismatic => JointKind::Prismatic,
        JointType::Fixed => JointKind::Fixed,
        ref other => {
            return Err(UrdfError::UnsupportedJoint {
                origin: origin.to_string(),
                joint: j.name.clone(),
                kind: format!("{other:?}").to_lowercase(),
            })
        }
    };
    let pose = Pose::from_xyz_rpy(*j.origin.xyz, *j.origin.rpy);
    let axis = Vector3::from(*j.axis.xyz);
    let mut spec = JointSpec::new(&j.name, kind, &j.parent.link, &j.child.link, pose, axis);
    spec.limits = limits(j);
    spec.mimic = j.mimic.as_ref().map(|m| MimicSpec {
        joint: m.joint.clone(),
        multiplier: m.multiplier.unwrap_or(1.0),
        offset: m.offset.unwrap_or(0.0),
    });
    Ok(spec)
}

fn limits(j: &urdf_rs::Joint) -> JointLimits {
    let l = &j.limit;
    let given = !(l.lower == 0.0 && l.upper == 0.0 && l.velocity == 0.0);
    if !given {
        return JointLimits::unlimited();
    }
    let mut limits = JointLimits::new(l.lower, l.upper, l.velocity);
    if let Some(sc) = &j.safety_controller {
        if !(sc.soft_lower_limit == 0.0 && sc.soft_upper_limit == 0.0) {
            limits.soft_lower = sc.soft_lower_limit.max(l.lower);
            limits.soft_upper = sc.soft_upper_limit.min(l.upper);
        }
    }
    limits
}

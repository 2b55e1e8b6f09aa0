//! Errors of the kinematics layer.

use thiserror::Error;

/// What went wrong when building a tree, looking up a name, or evaluating kinematics.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum KinematicsError {
    /// A frame (link) name that the tree does not have.
    #[error("no frame named `{name}`{}", suggest(.closest))]
    FrameNotFound {
        /// The name asked for.
        name: String,
        /// The closest valid names, best first.
        closest: Vec<String>,
    },
    /// A joint name that the tree does not have (or that is not a variable).
    #[error("no joint named `{name}`{}", suggest(.closest))]
    JointNotFound {
        /// The name asked for.
        name: String,
        /// The closest valid names, best first.
        closest: Vec<String>,
    },
    /// Two links or two joints share a name.
    #[error("the name `{0}` is used twice")]
    DuplicateName(String),
    /// A joint names a link that does not exist.
    #[error("joint `{joint}` names {role} link `{link}`, which does not exist")]
    MissingLink {
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A link is the child of two joints.
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}`")]
    MultipleParents {
        /// The link.
        link: String,
        /// One parent joint.
        first: String,
        /// The other parent joint.
        second: String,
    },
    /// The joints do not form one tree: no root, several roots, or a cycle.
    #[error("the links do not form one tree: {0}")]
    NotATree(String),
    /// A moving joint with a zero axis (a non-finite one is
    /// [`NonFinite`](Self::NonFinite)).
    #[error("joint `{0}` has a zero axis: give the direction it moves along")]
    ZeroAxis(String),
    /// Joint limits that are not ordered or not numbers.
    #[error("joint `{joint}` has invalid limits: {reason}")]
    InvalidLimits {
        /// The joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A mimic joint that follows a joint which is missing, fixed or a
    /// mimic itself.
    #[error("joint `{joint}` mimics `{target}`, {reason}")]
    InvalidMimic {
        /// The mimic joint.
        joint: String,
        /// The joint it names.
        target: String,
        /// What `target` is instead of a movable joint.
        reason: &'static str,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{0} is not a finite number")]
    NonFinite(String),
    /// A vector of the wrong length.
    #[error("{what}: expected {expected} values, got {found}")]
    DimensionMismatch {
        /// What was passed.
        what: String,
        /// The length needed.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A virtual chain layout whose inverse kinematics has no closed form here.
    #[error("virtual chain `{0}` has no closed-form inverse kinematics (only the prismatic x,y,z then revolute z,y,x layout has)")]
    NoClosedFormInverse(String),
}

fn suggest(closest: &[String]) -> String {
    if closest.is_empty() {
        String::new()
    } else {
        format!(
            "; did you mean {}?",
            closest
                .iter()
                .map(|c| format!("`{c}`"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

/// The names among `candidates` closest to `name`, best first (at most three).
pub fn closest_names<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Vec<String> {
    let mut scored: Vec<(f64, &str)> = candidates
        .into_iter()
        .map(|c| (strsim::jaro_winkler(name, c), c))
        .filter(|(s, _)| *s > 0.7)
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    scored
        .into_iter()
        .take(3)
        .map(|(_, c)| c.to_string())
        .collect()
}

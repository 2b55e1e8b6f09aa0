//! Kinematic trees of links and joints, built from plain data.
//!
//! A [`KinematicTree`] is immutable once built (`Clone + Send`, plain `Vec`s
//! and index ids). Joints are stored in topological order, so forward
//! kinematics is one pass. Every revolute, continuous or prismatic joint that
//! is neither locked nor a mimic is a *variable*: a column of the Jacobians
//! and an entry of `q`, in depth-first order from the root.

use crate::error::{closest_names, KinematicsError};
use crate::spatial::Pose;
use nalgebra::Vector3;
use std::collections::HashMap;

mod joint;

pub use joint::{Joint, JointKind, JointLimits, JointSpec, MimicSpec, Motion};

/// Index of a link (frame) in a [`KinematicTree`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct LinkId(pub usize);

/// A link (frame) of a built tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Unique link name.
    pub name: String,
    /// The joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// The last moving joint on the path from the root to this link (`None`
    /// if nothing moves it); with [`KinematicTree::support`] the whole path.
    pub last_moving: Option<usize>,
    /// How many moving joints lie between the root and this link.
    pub depth: usize,
}

/// The moving joints from a link up to the root, nearest first
/// ([`KinematicTree::support`]).
#[derive(Debug, Clone)]
pub struct Support<'a> {
    previous: &'a [Option<usize>],
    at: Option<usize>,
}

impl Iterator for Support<'_> {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        let j = self.at?;
        self.at = self.previous[j];
        Some(j)
    }
}

/// `axis` of joint `joint` as a unit vector ([`crate::spatial::unit_vector`]),
/// or which of the two errors it is.
pub(crate) fn unit_axis(axis: &Vector3<f64>, joint: &str) -> Result<Vector3<f64>, KinematicsError> {
    if axis.iter().any(|v| !v.is_finite()) {
        return Err(KinematicsError::NonFinite(format!(
            "the axis of joint `{joint}`"
        )));
    }
    crate::spatial::unit_vector(axis).ok_or_else(|| KinematicsError::ZeroAxis(joint.to_string()))
}

/// A tree of links and joints; see the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicTree {
    links: Vec<Link>,
    /// Joints in topological order (a parent link's joint before its children's).
    joints: Vec<Joint>,
    /// For each variable, the index of its joint.
    variables: Vec<usize>,
    /// Variable and link indices by name: lookups by name stay O(1), so
    /// that naming every joint of a large model is linear, not quadratic.
    variable_index: HashMap<String, usize>,
    link_index: HashMap<String, usize>,
    /// For each joint, the last moving joint before it on the path from the
    /// root: the moving joints as a parent-pointer tree, so that storing
    /// every link's path costs one index, not the path's length.
    previous_moving: Vec<Option<usize>>,
}

impl KinematicTree {
    /// Builds and validates a tree from link names and joint descriptions.
    ///
    /// Fails on duplicate names, joints naming missing links, links with two
    /// parents, anything but exactly one root, cycles, zero axes, unordered or
    /// NaN limits, non-finite origins and mimics of non-movable joints.
    pub fn new(links: &[String], joints: Vec<JointSpec>) -> Result<Self, KinematicsError> {
        let mut link_index = HashMap::new();
        for (i, name) in links.iter().enumerate() {
            if link_index.insert(name.as_str(), i).is_some() {
                return Err(KinematicsError::DuplicateName(name.clone()));
            }
        }
        let mut seen_joints = std::collections::HashSet::new();
        let mut parent_of: Vec<Option<usize>> = vec![None; links.len()];
        let mut resolved: Vec<(JointSpec, usize, usize)> = Vec::with_capacity(joints.len());
        for (ji, mut spec) in joints.into_iter().enumerate() {
            if !seen_joints.insert(spec.name.clone()) {
                return Err(KinematicsError::DuplicateName(spec.name));
            }
            let find = |name: &str, role| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| KinematicsError::MissingLink {
                        joint: spec.name.clone(),
                        role,
                        link: name.to_string(),
                    })
            };
            let parent = find(&spec.parent, "parent")?;
            let child = find(&spec.child, "child")?;
            if let Some(first) = parent_of[child] {
                let first: &JointSpec = &resolved[first].0;
                return Err(KinematicsError::MultipleParents {
                    link: spec.child.clone(),
                    first: first.name.clone(),
                    second: spec.name.clone(),
                });
            }
            parent_of[child] = Some(ji);
            let o = &spec.origin;
            if o.translation.iter().any(|v| !v.is_finite())
                || o.rotation.matrix().iter().any(|v| !v.is_finite())
            {
                return Err(KinematicsError::NonFinite(format!(
                    "origin of joint `{}`",
                    spec.name
                )));
            }
            if spec.kind.is_movable() {
                spec.axis = unit_axis(&spec.axis, &spec.name)?;
            }
            if let Some(m) = &spec.mimic {
                if !(m.multiplier.is_finite() && m.offset.is_finite()) {
                    return Err(KinematicsError::NonFinite(format!(
                        "the mimic multiplier or offset of joint `{}`",
                        spec.name
                    )));
                }
            }
            if spec.kind == JointKind::Continuous {
                spec.limits.lower = f64::NEG_INFINITY;
                spec.limits.upper = f64::INFINITY;
                spec.limits.soft_lower = f64::NEG_INFINITY;
                spec.limits.soft_upper = f64::INFINITY;
            }
            spec.limits.validate(&spec.name)?;
            resolved.push((spec, parent, child));
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|&l| parent_of[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] if links.is_empty() => {
                return Err(KinematicsError::NotATree("the robot has no link".into()))
            }
            [] => {
                return Err(KinematicsError::NotATree(
                    "there is no root link (a cycle)".into(),
                ))
            }
            many => {
                let names: Vec<&str> = many.iter().take(5).map(|&l| links[l].as_str()).collect();
                return Err(KinematicsError::NotATree(format!(
                    "{} links have no parent ({}{}): a tree has one root",
                    many.len(),
                    names.join(", "),
                    if many.len() > 5 { ", ..." } else { "" }
                )));
            }
        };
        // Depth-first order from the root, children in declaration order.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for (ji, (_, parent, _)) in resolved.iter().enumerate() {
            children[*parent].push(ji);
        }
        let mut order = Vec::with_capacity(resolved.len());
        let mut stack: Vec<usize> = children[root].iter().rev().copied().collect();
        while let Some(ji) = stack.pop() {
            order.push(ji);
            let child = resolved[ji].2;
            stack.extend(children[child].iter().rev().copied());
        }
        if order.len() != resolved.len() {
            let mut reached = vec![false; links.len()];
            reached[root] = true;
            for &ji in &order {
                reached[resolved[ji].2] = true;
            }
            let unreached = (0..links.len())
                .find(|&l| !reached[l])
                .map(|l| links[l].clone())
                .unwrap_or_default();
            return Err(KinematicsError::NotATree(format!(
                "link `{unreached}` is on a cycle, not reachable from root `{}`",
                links[root]
            )));
        }
        Self::assemble(links, root, resolved, order)
    }

    fn assemble(
        link_names: &[String],
        root: usize,
        resolved: Vec<(JointSpec, usize, usize)>,
        order: Vec<usize>,
    ) -> Result<Self, KinematicsError> {
        // Reindex links: root first, then in joint order.
        let mut new_link = vec![usize::MAX; link_names.len()];
        new_link[root] = 0;
        let mut link_order = vec![root];
        for &ji in &order {
            new_link[resolved[ji].2] = link_order.len();
            link_order.push(resolved[ji].2);
        }
        let mut specs: Vec<Option<(JointSpec, usize, usize)>> =
            resolved.into_iter().map(Some).collect();
        let mut joints = Vec::with_capacity(order.len());
        for &ji in &order {
            if let Some((spec, parent, child)) = specs[ji].take() {
                joints.push(Joint {
                    spec,
                    parent: LinkId(new_link[parent]),
                    child: LinkId(new_link[child]),
                    motion: Motion::Fixed,
                });
            }
        }
        let links = link_order
            .iter()
            .enumerate()
            .map(|(i, &old)| Link {
                name: link_names[old].clone(),
                parent_joint: if i == 0 { None } else { Some(i - 1) },
                last_moving: None,
                depth: 0,
            })
            .collect();
        let link_index = link_order
            .iter()
            .enumerate()
            .map(|(i, &old)| (link_names[old].clone(), i))
            .collect();
        let mut tree = Self {
            links,
            joints,
            variables: Vec::new(),
            variable_index: HashMap::new(),
            link_index,
            previous_moving: Vec::new(),
        };
        tree.resolve_motions()?;
        Ok(tree)
    }

    /// Numbers the variables (depth-first), resolves mimics, and links every
    /// link to the last moving joint above it.
    fn resolve_motions(&mut self) -> Result<(), KinematicsError> {
        self.variables.clear();
        for ji in 0..self.joints.len() {
            let j = &self.joints[ji];
            let independent = j.spec.kind.is_movable() && j.spec.mimic.is_none();
            self.joints[ji].motion = if independent {
                self.variables.push(ji);
                Motion::Variable {
                    index: self.variables.len() - 1,
                    scale: 1.0,
                    offset: 0.0,
                }
            } else {
                Motion::Fixed
            };
        }
        self.variable_index = self
            .variables
            .iter()
            .enumerate()
            .map(|(v, &j)| (self.joints[j].spec.name.clone(), v))
            .collect();
        let joint_index: HashMap<&str, usize> = self
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.spec.name.as_str(), i))
            .collect();
        let mut mimics = Vec::new();
        for (ji, j) in self.joints.iter().enumerate() {
            let Some(m) = &j.spec.mimic else { continue };
            if !j.spec.kind.is_movable() {
                continue;
            }
            match joint_index
                .get(m.joint.as_str())
                .map(|&t| self.joints[t].motion)
            {
                Some(Motion::Variable { index, .. }) => mimics.push((
                    ji,
                    Motion::Variable {
                        index,
                        scale: m.multiplier,
                        offset: m.offset,
                    },
                )),
                target => {
                    let reason = match target.and(joint_index.get(m.joint.as_str())) {
                        None => "which does not exist",
                        Some(&t) if self.joints[t].spec.mimic.is_some() => {
                            "which is a mimic itself: mimic the joint it follows"
                        }
                        Some(_) => "which is not a movable joint",
                    };
                    return Err(KinematicsError::InvalidMimic {
                        joint: j.spec.name.clone(),
                        target: m.joint.clone(),
                        reason,
                    });
                }
            }
        }
        for (ji, motion) in mimics {
            self.joints[ji].motion = motion;
        }
        // Joints are in topological order and link `i + 1` is joint `i`'s
        // child, so a parent link is always filled before its children.
        self.previous_moving = vec![None; self.joints.len()];
        for li in 1..self.links.len() {
            let ji = li - 1;
            let parent = &self.links[self.joints[ji].parent.0];
            let (last, depth) = (parent.last_moving, parent.depth);
            self.previous_moving[ji] = last;
            let link = &mut self.links[li];
            if matches!(self.joints[ji].motion, Motion::Variable { .. }) {
                link.last_moving = Some(ji);
                link.depth = depth + 1;
            } else {
                link.last_moving = last;
                link.depth = depth;
            }
        }
        Ok(())
    }

    /// The links, root first.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// The joints, in topological order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The root link.
    pub fn root(&self) -> LinkId {
        LinkId(0)
    }

    /// Number of variables (length of `q`).
    pub fn dof(&self) -> usize {
        self.variables.len()
    }

    /// The joint of variable `index`.
    pub fn variable_joint(&self, index: usize) -> &Joint {
        &self.joints[self.variables[index]]
    }

    /// The variables that move `link`: those of the joints from the root to
    /// it, root first (a mimic joint counts as its leader).
    pub fn moving(&self, link: LinkId) -> Vec<usize> {
        let mut seen = std::collections::HashSet::new();
        let mut out: Vec<usize> = self
            .support(link)
            .filter_map(|j| match self.joints[j].motion {
                Motion::Variable { index, .. } => Some(index),
                Motion::Fixed => None,
            })
            .collect();
        out.reverse();
        out.retain(|&index| seen.insert(index));
        out
    }

    /// The moving joints from `link` up to the root, nearest first (its
    /// support path, reversed). No allocation.
    pub fn support(&self, link: LinkId) -> Support<'_> {
        Support {
            previous: &self.previous_moving,
            at: self.links[link.0].last_moving,
        }
    }

    /// The last moving joint that the paths from the root to `a` and to `b`
    /// share (`None` if they share none). No allocation.
    pub fn last_common_moving(&self, a: LinkId, b: LinkId) -> Option<usize> {
        let (a, b) = (&self.links[a.0], &self.links[b.0]);
        let (mut ja, mut jb) = (a.last_moving, b.last_moving);
        let (mut da, mut db) = (a.depth, b.depth);
        while da > db {
            ja = ja.and_then(|j| self.previous_moving[j]);
            da -= 1;
        }
        while db > da {
            jb = jb.and_then(|j| self.previous_moving[j]);
            db -= 1;
        }
        while ja != jb {
            ja = ja.and_then(|j| self.previous_moving[j]);
            jb = jb.and_then(|j| self.previous_moving[j]);
        }
        ja
    }

    /// Variable names, in `q` (and Jacobian column) order.
    pub fn variable_names(&self) -> Vec<&str> {
        self.variables
            .iter()
            .map(|&j| self.joints[j].spec.name.as_str())
            .collect()
    }

    /// The link named `name`; the error lists the closest names on a typo.
    pub fn link(&self, name: &str) -> Result<LinkId, KinematicsError> {
        self.link_index
            .get(name)
            .map(|&i| LinkId(i))
            .ok_or_else(|| KinematicsError::FrameNotFound {
                name: name.to_string(),
                closest: closest_names(name, self.links.iter().map(|l| l.name.as_str())),
            })
    }

    /// The name of a link.
    pub fn link_name(&self, id: LinkId) -> &str {
        &self.links[id.0].name
    }

    /// The index in `q` of the variable joint named `name`.
    pub fn variable(&self, name: &str) -> Result<usize, KinematicsError> {
        self.variable_index
            .get(name)
            .copied()
            .ok_or_else(|| KinematicsError::JointNotFound {
                name: name.to_string(),
                closest: closest_names(name, self.variable_names()),
            })
    }

    /// The tree with `name` held at `value`: the joint becomes fixed (its
    /// origin absorbs the motion) and stops being a variable; joints that
    /// mimic it are locked at `multiplier · value + offset`.
    pub fn lock_joint(mut self, name: &str, value: f64) -> Result<Self, KinematicsError> {
        if !value.is_finite() {
            return Err(KinematicsError::NonFinite(format!(
                "lock value of `{name}`"
            )));
        }
        let ji = self.variable(name).map(|v| self.variables[v])?;
        let mut locks = vec![(ji, value)];
        for (k, j) in self.joints.iter().enumerate() {
            if let Some(m) = &j.spec.mimic {
                if m.joint == name {
                    locks.push((k, m.multiplier * value + m.offset));
                }
            }
        }
        for (k, v) in locks {
            let j = &mut self.joints[k];
            j.spec.origin = j.parent_from_child(v);
            j.spec.kind = JointKind::Fixed;
            j.spec.mimic = None;
        }
        self.resolve_motions()?;
        Ok(self)
    }

    /// The tree with a planar mobile base above its root: links `world`,
    /// `base_x_link`, `base_y_link` and joints `base_x`, `base_y` (prismatic
    /// along world x and y) then `base_yaw` (revolute about z), so the old
    /// root's pose in the world is `Trans(x, y, 0)·Rz(yaw)`.
    pub fn with_mobile_base(self) -> Result<Self, KinematicsError> {
        let root = self.links[0].name.clone();
        let mut links = vec![
            "world".to_string(),
            "base_x_link".into(),
            "base_y_link".into(),
        ];
        links.extend(self.links.iter().map(|l| l.name.clone()));
        let base = [
            (
                "base_x",
                JointKind::Prismatic,
                "world",
                "base_x_link",
                Vector3::x(),
            ),
            (
                "base_y",
                JointKind::Prismatic,
                "base_x_link",
                "base_y_link",
                Vector3::y(),
            ),
            (
                "base_yaw",
                JointKind::Continuous,
                "base_y_link",
                root.as_str(),
                Vector3::z(),
            ),
        ];
        let mut joints: Vec<JointSpec> = base
            .into_iter()
            .map(|(n, k, p, c, a)| JointSpec::new(n, k, p, c, Pose::identity(), a))
            .collect();
        joints.extend(self.joints.into_iter().map(|j| j.spec));
        Self::new(&links, joints)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    fn rev(name: &str, parent: &str, child: &str) -> JointSpec {
        JointSpec::new(
            name,
            JointKind::Revolute,
            parent,
            child,
            Pose::identity(),
            Vector3::z(),
        )
    }

    #[test]
    fn variables_are_numbered_depth_first() {
        let t = KinematicTree::new(
            &names(&["a", "b", "c", "d"]),
            vec![
                rev("j2", "a", "c"),
                rev("j1", "a", "b"),
                rev("j3", "b", "d"),
            ],
        )
        .unwrap();
        assert_eq!(t.variable_names(), vec!["j2", "j1", "j3"]);
        assert_eq!(t.link_name(t.root()), "a");
    }

    #[test]
    fn structural_errors_name_the_element() {
        let err = |links: &[&str], joints| KinematicTree::new(&names(links), joints).unwrap_err();
        assert!(matches!(
            err(&["a", "b"], vec![rev("j", "a", "x")]),
            KinematicsError::MissingLink { .. }
        ));
        assert!(matches!(
            err(
                &["a", "b", "c"],
                vec![rev("j1", "a", "b"), rev("j2", "c", "b")]
            ),
            KinematicsError::MultipleParents { .. }
        ));
        assert!(matches!(
            err(
                &["a", "b", "c"],
                vec![
                    rev("j1", "a", "b"),
                    rev("j2", "b", "c"),
                    rev("j3", "c", "b")
                ]
            ),
            KinematicsError::MultipleParents { .. }
        ));
        assert!(matches!(
            err(&["a", "b"], vec![rev("j1", "a", "b"), rev("j2", "b", "a")]),
            KinematicsError::NotATree(_)
        ));
        assert!(matches!(
            err(&["a", "b", "c"], vec![rev("j1", "a", "b")]),
            KinematicsError::NotATree(_)
        ));
        let mut zero = rev("j", "a", "b");
        zero.axis = Vector3::zeros();
        assert_eq!(
            err(&["a", "b"], vec![zero]),
            KinematicsError::ZeroAxis("j".into())
        );
        let bad = rev("j", "a", "b").with_limits(JointLimits::new(1.0, -1.0, 1.0));
        assert!(matches!(
            err(&["a", "b"], vec![bad]),
            KinematicsError::InvalidLimits { .. }
        ));
        assert!(matches!(
            err(&["a", "a"], vec![]),
            KinematicsError::DuplicateName(_)
        ));
    }

    #[test]
    fn each_wrong_tree_gets_its_own_words() {
        let err = |links: &[&str], joints| KinematicTree::new(&names(links), joints).unwrap_err();
        assert_eq!(
            err(&[], vec![]).to_string(),
            "the links do not form one tree: the robot has no link"
        );
        // A huge but finite axis is a direction; an infinite one is not a number.
        let mut huge = rev("j", "a", "b");
        huge.axis = Vector3::new(0.0, 0.0, 1e200);
        let t = KinematicTree::new(&names(&["a", "b"]), vec![huge.clone()]).unwrap();
        assert_eq!(t.joints()[0].spec.axis, Vector3::z());
        huge.axis = Vector3::new(0.0, f64::INFINITY, 0.0);
        assert!(matches!(
            err(&["a", "b"], vec![huge]),
            KinematicsError::NonFinite(_)
        ));
        // Mimics: of a missing joint, of a mimic, with a NaN multiplier.
        let mimic = |name: &str, parent: &str, child: &str, of: &str, multiplier: f64| {
            let mut j = rev(name, parent, child);
            j.mimic = Some(MimicSpec {
                joint: of.into(),
                multiplier,
                offset: 0.0,
            });
            j
        };
        let words = |joints| err(&["a", "b", "c", "d"], joints).to_string();
        let missing = words(vec![
            rev("j", "a", "b"),
            mimic("m", "b", "c", "ghost", 1.0),
            rev("k", "c", "d"),
        ]);
        assert!(
            missing.contains("mimics `ghost`, which does not exist"),
            "{missing}"
        );
        let chained = words(vec![
            rev("j", "a", "b"),
            mimic("m", "b", "c", "j", 1.0),
            mimic("n", "c", "d", "m", 1.0),
        ]);
        assert!(chained.contains("which is a mimic itself"), "{chained}");
        let cycle = words(vec![
            mimic("m", "a", "b", "n", 1.0),
            mimic("n", "b", "c", "m", 1.0),
            rev("k", "c", "d"),
        ]);
        assert!(cycle.contains("which is a mimic itself"), "{cycle}");
        let nan = words(vec![
            rev("j", "a", "b"),
            mimic("m", "b", "c", "j", f64::NAN),
            rev("k", "c", "d"),
        ]);
        assert!(
            nan.contains("mimic multiplier or offset of joint `m`"),
            "{nan}"
        );
    }

    #[test]
    fn a_typo_suggests_the_closest_frame() {
        let t = KinematicTree::new(
            &names(&["base", "l_gripper_tool_frame"]),
            vec![rev("j", "base", "l_gripper_tool_frame")],
        )
        .unwrap();
        match t.link("l_griper_tool_frame") {
            Err(KinematicsError::FrameNotFound { closest, .. }) => {
                assert_eq!(closest[0], "l_gripper_tool_frame")
            }
            other => panic!("expected FrameNotFound, got {other:?}"),
        }
    }

    #[test]
    fn locking_removes_the_variable_and_its_mimics() {
        let mut m = rev("m", "a", "c");
        m.mimic = Some(MimicSpec {
            joint: "j".into(),
            multiplier: 2.0,
            offset: 0.1,
        });
        let t = KinematicTree::new(&names(&["a", "b", "c"]), vec![rev("j", "a", "b"), m]).unwrap();
        assert_eq!(t.dof(), 1);
        assert!(
            matches!(t.joints()[1].motion, Motion::Variable { index: 0, scale, .. } if scale == 2.0)
        );
        let locked = t.lock_joint("j", 0.5).unwrap();
        assert_eq!(locked.dof(), 0);
        let angle = crate::spatial::rotation_log(&locked.joints()[1].spec.origin.rotation).z;
        assert!((angle - 1.1).abs() < 1e-12);
        assert!(locked.variable("j").is_err());
    }

    #[test]
    fn names_find_their_variables_and_links_after_a_lock() {
        let t = KinematicTree::new(
            &names(&["a", "b", "c", "d"]),
            vec![rev("x", "a", "b"), rev("y", "b", "c"), rev("z", "c", "d")],
        )
        .unwrap();
        assert_eq!(
            [t.variable("x"), t.variable("z")].map(Result::unwrap),
            [0, 2]
        );
        let locked = t.lock_joint("y", 0.3).unwrap();
        assert_eq!(locked.variable("z").unwrap(), 1, "renumbered");
        assert!(matches!(
            locked.variable("y"),
            Err(KinematicsError::JointNotFound { .. })
        ));
        assert_eq!(locked.link("d").unwrap(), LinkId(3));
        assert!(locked.link("e").is_err());
    }
}

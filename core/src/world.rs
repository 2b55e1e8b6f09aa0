//! The robot's state together with its virtual chains' states: everything a
//! task can depend on. Its velocity vector is `[q̇; χ̇₁; χ̇₂; …]` — the tree's
//! variables first, then each virtual chain's joints — and every task's
//! gradient is taken over that whole vector; a stage then picks its columns.
//!
//! The world is the one owner of that layout: [`World::columns`] gives the
//! columns of a joint group or a virtual chain ([`Variables`]), a chain is
//! named by its [`ChainId`], and [`World::column_name`] and
//! [`World::limits`] describe any column.

use crate::error::KinematicsError;
use crate::jacobian::{JacobianKind, JointGroup};
use crate::spatial::{skew, Pose, Twist};
use crate::state::KinematicState;
use crate::tree::{JointLimits, LinkId};
use crate::vkc::VirtualChain;
use nalgebra::{DVector, Matrix6xX};
use std::ops::Range;

/// A virtual chain of a [`World`], as [`LinkId`] is a link of a tree: got
/// from [`World::chain_id`] or [`World::chain_ids`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChainId(usize);

impl ChainId {
    /// The chain's position among the world's chains.
    pub fn index(self) -> usize {
        self.0
    }
}

/// A block of the velocity vector: what a stage solves, or an objective weighs.
#[derive(Debug, Clone, PartialEq)]
pub enum Variables {
    /// A group of the robot's joints.
    Joints(JointGroup),
    /// All joints of a virtual chain.
    Chain(ChainId),
}

/// A virtual chain attached to a robot frame, with its state `χ`.
#[derive(Debug, Clone, PartialEq)]
pub struct AttachedChain {
    /// The chain.
    pub chain: VirtualChain,
    /// The robot frame it starts from (the torso for the PR2).
    pub attach: LinkId,
    /// Its joint values `χ`.
    pub chi: DVector<f64>,
}

/// A frame a task can follow: a robot link carrying a fixed offset, or the
/// end frame of a virtual chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Frame {
    /// `g_link · offset`: a point rigidly carried by `link`.
    Link {
        /// The link.
        link: LinkId,
        /// The frame in the link's coordinates.
        offset: Pose,
    },
    /// The end frame `g_attach · g_tv(χ)` of a virtual chain.
    VirtualTip {
        /// The chain.
        chain: ChainId,
    },
}

impl Frame {
    /// A link's own frame.
    pub fn link(link: LinkId) -> Self {
        Frame::Link {
            link,
            offset: Pose::identity(),
        }
    }
}

/// The robot's kinematic state and its attached virtual chains.
#[derive(Debug, Clone)]
pub struct World {
    /// The robot.
    pub state: KinematicState,
    chains: Vec<AttachedChain>,
    all: JointGroup,
    /// Per chain, `g_tv(χ)` and its origin-aligned `J_tv` in the attach
    /// frame, recomputed whenever `χ` changes (every task reads them).
    tips: Vec<(Pose, Matrix6xX<f64>)>,
    places: Vec<Place>,
}

/// A place of the world a program moves between ticks (a part, an
/// obstacle): its pose in the world and its twist `[v; ω]` (world axes,
/// `v` the velocity of its origin), fed forward by the tasks that use it.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    /// Its name.
    pub name: String,
    /// Its pose in the world.
    pub pose: Pose,
    /// Its twist `[v; ω]` in world axes.
    pub twist: Twist,
}

/// Refuses a place's pose beyond 10⁶ m, a NaN in it or a twist that is not finite.
pub fn check_place(name: &str, pose: &Pose, twist: &Twist) -> Result<(), KinematicsError> {
    let finite = pose.translation.iter().all(|v| v.abs() <= 1e6)
        && pose.rotation.matrix().iter().all(|v| v.is_finite())
        && twist.iter().all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(KinematicsError::NonFinite(format!(
            "place `{name}`'s pose or twist"
        )))
    }
}

/// A place of a [`World`], by index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PlaceId(pub usize);

impl World {
    /// A world of `state` and virtual chains `chains`.
    pub fn new(state: KinematicState, chains: Vec<AttachedChain>) -> Result<Self, KinematicsError> {
        let tips = chains
            .iter()
            .map(|c| tip(&c.chain, c.chi.as_slice()))
            .collect::<Result<_, _>>()?;
        let all = JointGroup::all(state.tree());
        Ok(Self {
            state,
            chains,
            all,
            tips,
            places: Vec::new(),
        })
    }

    /// Adds a place called `name` (unique) at `pose`, at rest.
    pub fn add_place(&mut self, name: &str, pose: Pose) -> Result<PlaceId, KinematicsError> {
        if self.places.iter().any(|p| p.name == name) {
            return Err(KinematicsError::DuplicateName(name.to_string()));
        }
        self.places.push(Place {
            name: name.to_string(),
            pose: Pose::identity(),
            twist: Twist::zeros(),
        });
        let id = PlaceId(self.places.len() - 1);
        self.set_place(id, &pose, &Twist::zeros())
            .inspect_err(|_| {
                self.places.pop();
            })?;
        Ok(id)
    }

    /// The places, in the order added.
    pub fn places(&self) -> &[Place] {
        &self.places
    }

    /// The place called `name`.
    pub fn place_id(&self, name: &str) -> Option<PlaceId> {
        self.places.iter().position(|p| p.name == name).map(PlaceId)
    }

    /// Moves place `id` to `pose`, moving on with `twist` (world axes). A
    /// NaN, a pose beyond 10⁶ m or a twist that is not finite is refused
    /// and changes nothing.
    pub fn set_place(
        &mut self,
        id: PlaceId,
        pose: &Pose,
        twist: &Twist,
    ) -> Result<(), KinematicsError> {
        let place = self
            .places
            .get_mut(id.0)
            .ok_or_else(|| KinematicsError::FrameNotFound {
                name: format!("place #{}", id.0),
                closest: Vec::new(),
            })?;
        check_place(&place.name, pose, twist)?;
        place.pose = *pose;
        place.twist = *twist;
        Ok(())
    }

    /// The virtual chains.
    pub fn chains(&self) -> &[AttachedChain] {
        &self.chains
    }

    /// The chain called `name` (a typo lists the closest names).
    pub fn chain_id(&self, name: &str) -> Result<ChainId, KinematicsError> {
        self.chains
            .iter()
            .position(|c| c.chain.name() == name)
            .map(ChainId)
            .ok_or_else(|| KinematicsError::FrameNotFound {
                name: name.to_string(),
                closest: crate::error::closest_names(
                    name,
                    self.chains.iter().map(|c| c.chain.name()),
                ),
            })
    }

    /// Every chain, in order.
    pub fn chain_ids(&self) -> impl Iterator<Item = ChainId> {
        (0..self.chains.len()).map(ChainId)
    }

    /// The chain `id`.
    pub fn chain(&self, id: ChainId) -> Result<&AttachedChain, KinematicsError> {
        self.chains
            .get(id.0)
            .ok_or_else(|| KinematicsError::DimensionMismatch {
                what: "virtual chain index".into(),
                expected: self.chains.len(),
                found: id.0,
            })
    }

    /// Length of the velocity vector `[q̇; χ̇…]`.
    pub fn width(&self) -> usize {
        self.state.tree().dof() + self.chains.iter().map(|c| c.chain.dof()).sum::<usize>()
    }

    /// The columns of the robot's `q̇` in the velocity vector (the tree's
    /// variables, in their order).
    pub fn robot_columns(&self) -> Range<usize> {
        0..self.state.tree().dof()
    }

    /// The columns of every virtual chain's `χ̇`, one after another.
    pub fn virtual_columns(&self) -> Range<usize> {
        self.state.tree().dof()..self.width()
    }

    /// The columns of chain `id`'s `χ̇` in the velocity vector.
    pub fn chain_columns(&self, id: ChainId) -> Result<Range<usize>, KinematicsError> {
        let dof = self.chain(id)?.chain.dof();
        let at = self.state.tree().dof()
            + self.chains[..id.0]
                .iter()
                .map(|c| c.chain.dof())
                .sum::<usize>();
        Ok(at..at + dof)
    }

    /// The columns of `variables` in the velocity vector, in their order
    /// (a group's in its own column order).
    pub fn columns(&self, variables: &Variables) -> Result<Vec<usize>, KinematicsError> {
        match variables {
            Variables::Joints(g) => Ok(g.variables().to_vec()),
            Variables::Chain(id) => Ok(self.chain_columns(*id)?.collect()),
        }
    }

    /// The name of column `col` of the velocity vector (`chain/joint` for virtual joints).
    pub fn column_name(&self, col: usize) -> String {
        let dof = self.state.tree().dof();
        if col < dof {
            return self.state.tree().variable_names()[col].to_string();
        }
        let mut rest = col - dof;
        for c in &self.chains {
            if rest < c.chain.dof() {
                return format!("{}/{}", c.chain.name(), c.chain.joints()[rest].name);
            }
            rest -= c.chain.dof();
        }
        format!("column {col}")
    }

    /// The limits of column `col`.
    pub fn limits(&self, col: usize) -> JointLimits {
        let dof = self.state.tree().dof();
        if col < dof {
            return self.state.tree().variable_joint(col).spec.limits;
        }
        let mut rest = col - dof;
        for c in &self.chains {
            if rest < c.chain.dof() {
                return c.chain.joints()[rest].limits;
            }
            rest -= c.chain.dof();
        }
        JointLimits::unlimited()
    }

    /// The positions `[q; χ…]`.
    pub fn positions(&self) -> DVector<f64> {
        let mut x = DVector::zeros(self.width());
        self.positions_into(&mut x);
        x
    }

    /// Writes `[q; χ…]` into `out` (of length [`width`](Self::width)).
    pub fn positions_into(&self, out: &mut DVector<f64>) {
        let dof = self.state.tree().dof();
        out.rows_mut(0, dof).copy_from(self.state.q());
        let mut at = dof;
        for c in &self.chains {
            out.rows_mut(at, c.chi.len()).copy_from(&c.chi);
            at += c.chi.len();
        }
    }

    /// Sets `[q; χ…]`; NaN or a wrong length leaves the world unchanged.
    pub fn set_positions(&mut self, x: &[f64]) -> Result<(), KinematicsError> {
        if x.len() != self.width() {
            return Err(KinematicsError::DimensionMismatch {
                what: "positions [q; χ]".into(),
                expected: self.width(),
                found: x.len(),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite("positions [q; χ]".into()));
        }
        let dof = self.state.tree().dof();
        self.state.update(&x[..dof])?;
        let mut at = dof;
        for (c, t) in self.chains.iter_mut().zip(&mut self.tips) {
            let n = c.chi.len();
            c.chi.copy_from_slice(&x[at..at + n]);
            tip_into(&c.chain, c.chi.as_slice(), t)?;
            at += n;
        }
        Ok(())
    }

    /// Sets the state of chain `id` (e.g. re-synchronised by its inverse
    /// kinematics); NaN or a wrong length leaves it unchanged.
    pub fn set_chi(&mut self, id: ChainId, chi: &[f64]) -> Result<(), KinematicsError> {
        self.chain(id)?;
        let c = &mut self.chains[id.0];
        if chi.len() != c.chi.len() {
            return Err(KinematicsError::DimensionMismatch {
                what: format!("χ of virtual chain `{}`", c.chain.name()),
                expected: c.chi.len(),
                found: chi.len(),
            });
        }
        tip_into(&c.chain, chi, &mut self.tips[id.0])?;
        c.chi.copy_from_slice(chi);
        Ok(())
    }

    /// Explicit Euler step `x ← x + dt · v` of positions by velocities `v`.
    pub fn integrate(&mut self, velocities: &[f64], dt: f64) -> Result<(), KinematicsError> {
        let mut x = self.positions();
        if velocities.len() != x.len() {
            return Err(KinematicsError::DimensionMismatch {
                what: "velocities [q̇; χ̇]".into(),
                expected: x.len(),
                found: velocities.len(),
            });
        }
        for (xi, vi) in x.iter_mut().zip(velocities) {
            *xi += dt * vi;
        }
        self.set_positions(x.as_slice())
    }

    /// The pose of `frame` in `reference`.
    pub fn pose(&self, frame: &Frame, reference: LinkId) -> Result<Pose, KinematicsError> {
        match *frame {
            Frame::Link { link, offset } => Ok(self.state.relative_pose(reference, link) * offset),
            Frame::VirtualTip { chain } => {
                let c = self.chain(chain)?;
                Ok(self.state.relative_pose(reference, c.attach) * self.tips[chain.0].0)
            }
        }
    }

    /// The velocity Jacobian of `frame` relative to `reference` over the whole
    /// velocity vector: rows are the linear velocity of the frame's origin and
    /// the angular velocity, both in `reference`'s axes (origin-aligned).
    pub fn jacobian(
        &self,
        frame: &Frame,
        reference: LinkId,
    ) -> Result<Matrix6xX<f64>, KinematicsError> {
        let mut out = Matrix6xX::zeros(self.width());
        self.jacobian_into(frame, reference, &mut out)?;
        Ok(out)
    }

    /// [`jacobian`](Self::jacobian) into `out`, resized to the world's width
    /// only when it has another (no allocation in a steady-state tick).
    pub fn jacobian_into(
        &self,
        frame: &Frame,
        reference: LinkId,
        out: &mut Matrix6xX<f64>,
    ) -> Result<(), KinematicsError> {
        let dof = self.state.tree().dof();
        if out.ncols() != self.width() {
            *out = Matrix6xX::zeros(self.width());
        } else {
            // The columns past the robot's (`jacobian_columns` below zeroes
            // the robot's own), as a slice: nalgebra's `fill` walks a strided
            // iterator.
            out.as_mut_slice()[6 * dof..].fill(0.0);
        }
        let (link, point) = match *frame {
            Frame::Link { link, .. } => (link, self.pose(frame, reference)?.translation),
            Frame::VirtualTip { chain } => {
                let c = self.chain(chain)?;
                let ref_from_attach = self.state.relative_pose(reference, c.attach);
                let j_tv = &self.tips[chain.0].1;
                let r = ref_from_attach.rotation.matrix();
                let off = self.chain_columns(chain)?.start;
                for k in 0..c.chain.dof() {
                    let col = j_tv.column(k);
                    out.fixed_view_mut::<3, 1>(0, off + k)
                        .copy_from(&(r * col.fixed_rows::<3>(0)));
                    out.fixed_view_mut::<3, 1>(3, off + k)
                        .copy_from(&(r * col.fixed_rows::<3>(3)));
                }
                (c.attach, self.pose(frame, reference)?.translation)
            }
        };
        // Robot columns: the link's own Jacobian, moved to the frame's origin:
        // v_p = v_link + ω × (p − p_link).
        let mut robot = out.columns_range_mut(0..dof);
        self.state.jacobian_columns(
            link,
            reference,
            JacobianKind::OriginAligned,
            &self.all,
            &mut robot,
        );
        let r = skew(&(point - self.state.relative_pose(reference, link).translation));
        for k in 0..dof {
            let w = robot.fixed_view::<3, 1>(3, k).into_owned();
            let v = robot.fixed_view::<3, 1>(0, k) - r * w;
            robot.fixed_view_mut::<3, 1>(0, k).copy_from(&v);
        }
        Ok(())
    }

    /// The position of column `col` of `[q; χ…]` (no allocation; NaN for a
    /// column past [`width`](Self::width)).
    pub fn position(&self, col: usize) -> f64 {
        let dof = self.state.tree().dof();
        if col < dof {
            return self.state.q()[col];
        }
        let mut rest = col - dof;
        for c in &self.chains {
            if rest < c.chi.len() {
                return c.chi[rest];
            }
            rest -= c.chi.len();
        }
        f64::NAN
    }
}

/// A chain's end pose and origin-aligned Jacobian at `chi` (checked).
fn tip(chain: &VirtualChain, chi: &[f64]) -> Result<(Pose, Matrix6xX<f64>), KinematicsError> {
    let mut t = (Pose::identity(), Matrix6xX::zeros(chain.dof()));
    tip_into(chain, chi, &mut t)?;
    Ok(t)
}

/// [`tip`] into `out`, without allocating; `out` is unchanged on an error.
fn tip_into(
    chain: &VirtualChain,
    chi: &[f64],
    out: &mut (Pose, Matrix6xX<f64>),
) -> Result<(), KinematicsError> {
    out.0 = chain.jacobian_into(chi, JacobianKind::OriginAligned, &mut out.1)?;
    Ok(())
}

//! Virtual kinematic chains (Sec. II-C, IV-A, V-A): serial chains of virtual
//! joints attached to a robot frame, with their own state `χ`, and the
//! extended serial chain base → attach frame → VKC whose Jacobian is `C`.

use crate::chain::{concatenate, SerialChain};
use crate::error::KinematicsError;
use crate::jacobian::{
    convert_spatial, derivatives_from_spatial_columns, Derivatives, JacobianKind,
};
use crate::spatial::{half_rotation, half_rotation_near, stack, Pose, Twist};
use crate::state::KinematicState;
use crate::tree::{JointLimits, LinkId};
use nalgebra::{DVector, Matrix6xX, Rotation3, Vector3};
use std::f64::consts::PI;

/// Whether a virtual joint translates or rotates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VirtualJointKind {
    /// Translation along the axis.
    Prismatic,
    /// Rotation about the axis through the chain's current point.
    Revolute,
}

/// One virtual joint.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualJoint {
    /// Name (unique within the chain).
    pub name: String,
    /// Prismatic or revolute.
    pub kind: VirtualJointKind,
    /// Unit axis in the attach frame at `χ = 0`.
    pub axis: Vector3<f64>,
    /// Position and velocity limits.
    pub limits: JointLimits,
}

/// A virtual kinematic chain: `g_tv(χ) = Π_k exp(ξ̂_k χ_k)` with every joint
/// axis through the attach frame's origin at `χ = 0` (product of exponentials).
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualChain {
    name: String,
    joints: Vec<VirtualJoint>,
}

impl VirtualChain {
    /// A chain of the given joints; axes are normalised, zero axes rejected.
    pub fn new(name: &str, mut joints: Vec<VirtualJoint>) -> Result<Self, KinematicsError> {
        for j in &mut joints {
            j.axis = crate::tree::unit_axis(&j.axis, &format!("{name}/{}", j.name))?;
        }
        Ok(Self {
            name: name.to_string(),
            joints,
        })
    }

    /// The 6-DOF chain of Sec. V-A: prismatic along x, y, z, then a spherical
    /// joint as revolutes about z, y, x, so `g_tv = Trans(χ₁..₃)·Rz(χ₄)Ry(χ₅)Rx(χ₆)`.
    pub fn prismatic_spherical(name: &str) -> Self {
        let axes = [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::z(),
            Vector3::y(),
            Vector3::x(),
        ];
        let names = ["x", "y", "z", "yaw", "pitch", "roll"];
        let joints = axes
            .iter()
            .zip(names)
            .enumerate()
            .map(|(i, (a, n))| VirtualJoint {
                name: n.to_string(),
                kind: if i < 3 {
                    VirtualJointKind::Prismatic
                } else {
                    VirtualJointKind::Revolute
                },
                axis: *a,
                limits: JointLimits::unlimited(),
            })
            .collect();
        Self {
            name: name.to_string(),
            joints,
        }
    }

    /// The chain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The virtual joints.
    pub fn joints(&self) -> &[VirtualJoint] {
        &self.joints
    }

    /// Mutable access to the joints' limits (the layout stays fixed).
    pub fn limits_mut(&mut self) -> impl Iterator<Item = &mut JointLimits> {
        self.joints.iter_mut().map(|j| &mut j.limits)
    }

    /// Number of virtual joints (length of `χ`).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    fn check(&self, chi: &[f64]) -> Result<(), KinematicsError> {
        if chi.len() != self.dof() {
            return Err(KinematicsError::DimensionMismatch {
                what: format!("state of virtual chain `{}`", self.name),
                expected: self.dof(),
                found: chi.len(),
            });
        }
        if chi.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite(format!(
                "state of virtual chain `{}`",
                self.name
            )));
        }
        Ok(())
    }

    fn twist(&self, k: usize) -> Twist {
        let a = self.joints[k].axis;
        match self.joints[k].kind {
            VirtualJointKind::Prismatic => stack(&a, &Vector3::zeros()),
            VirtualJointKind::Revolute => stack(&Vector3::zeros(), &a),
        }
    }

    /// Forward kinematics `g_tv(χ)`: the end frame in the attach frame.
    pub fn forward(&self, chi: &[f64]) -> Result<Pose, KinematicsError> {
        self.check(chi)?;
        let mut g = Pose::identity();
        for (k, &x) in chi.iter().enumerate() {
            g = g * Pose::exp(&(self.twist(k) * x));
        }
        Ok(g)
    }

    /// The Jacobian `J_tv` of the end frame in the attach frame, of `kind`
    /// (the spatial one is the paper's `J_tv^t`).
    pub fn jacobian(
        &self,
        chi: &[f64],
        kind: JacobianKind,
    ) -> Result<Matrix6xX<f64>, KinematicsError> {
        let mut j = Matrix6xX::zeros(self.dof());
        self.jacobian_into(chi, kind, &mut j)?;
        Ok(j)
    }

    /// [`jacobian`](Self::jacobian) into `out` (`6 × dof`), without
    /// allocating; returns the end pose `g_tv(χ)` it was taken at.
    pub fn jacobian_into(
        &self,
        chi: &[f64],
        kind: JacobianKind,
        out: &mut Matrix6xX<f64>,
    ) -> Result<Pose, KinematicsError> {
        self.check(chi)?;
        if out.ncols() != self.dof() {
            return Err(KinematicsError::DimensionMismatch {
                what: format!("Jacobian columns of virtual chain `{}`", self.name),
                expected: self.dof(),
                found: out.ncols(),
            });
        }
        // The spatial columns ξ'_k = Ad_{g_{1..k−1}} ξ_k and the end pose.
        let mut g = Pose::identity();
        for (k, &x) in chi.iter().enumerate() {
            let xi = self.twist(k);
            out.set_column(k, &g.transform_twist(&xi));
            g = g * Pose::exp(&(xi * x));
        }
        convert_spatial(kind, out, &g);
        Ok(g)
    }

    /// The closed-form derivatives `∂J_tv/∂χ_k` (Appendix II) of `kind`.
    pub fn jacobian_derivatives(
        &self,
        chi: &[f64],
        kind: JacobianKind,
    ) -> Result<Vec<Matrix6xX<f64>>, KinematicsError> {
        let mut work = Derivatives::default();
        self.jacobian_derivatives_into(chi, kind, &mut work)?;
        Ok(work.into_vec())
    }

    /// [`jacobian_derivatives`](Self::jacobian_derivatives) into `work`,
    /// read back with [`Derivatives::get`]; no allocation once `work` is sized.
    pub fn jacobian_derivatives_into(
        &self,
        chi: &[f64],
        kind: JacobianKind,
        work: &mut Derivatives,
    ) -> Result<(), KinematicsError> {
        self.check(chi)?;
        // The spatial columns ξ'_k = Ad_{g_{1..k−1}} ξ_k and the end pose.
        work.columns.clear();
        let mut g = Pose::identity();
        for (k, &x) in chi.iter().enumerate() {
            let xi = self.twist(k);
            work.columns.push((g.transform_twist(&xi), Some(k)));
            g = g * Pose::exp(&(xi * x));
        }
        derivatives_from_spatial_columns(work, self.dof(), kind, &g);
        Ok(())
    }

    fn is_prismatic_spherical(&self) -> bool {
        let layout = [
            (VirtualJointKind::Prismatic, Vector3::x()),
            (VirtualJointKind::Prismatic, Vector3::y()),
            (VirtualJointKind::Prismatic, Vector3::z()),
            (VirtualJointKind::Revolute, Vector3::z()),
            (VirtualJointKind::Revolute, Vector3::y()),
            (VirtualJointKind::Revolute, Vector3::x()),
        ];
        self.joints.len() == 6
            && self
                .joints
                .iter()
                .zip(layout)
                .all(|(j, (k, a))| j.kind == k && (j.axis - a).norm() < 1e-12)
    }

    /// Closed-form inverse kinematics of the prismatic-spherical chain: the
    /// `χ` with `g_tv(χ) = target`, angles unwrapped to the nearest of
    /// `previous` (if given) so `χ` stays continuous from tick to tick.
    pub fn inverse(
        &self,
        target: &Pose,
        previous: Option<&[f64]>,
    ) -> Result<DVector<f64>, KinematicsError> {
        let mut chi = DVector::zeros(self.dof());
        self.inverse_into(target, previous, chi.as_mut_slice())?;
        Ok(chi)
    }

    /// [`inverse`](Self::inverse) into `out` (length `dof`), without allocating.
    pub fn inverse_into(
        &self,
        target: &Pose,
        previous: Option<&[f64]>,
        out: &mut [f64],
    ) -> Result<(), KinematicsError> {
        if !self.is_prismatic_spherical() {
            return Err(KinematicsError::NoClosedFormInverse(self.name.clone()));
        }
        if let Some(p) = previous {
            self.check(p)?;
        }
        if out.len() != self.dof() {
            return Err(KinematicsError::DimensionMismatch {
                what: format!("state of virtual chain `{}`", self.name),
                expected: self.dof(),
                found: out.len(),
            });
        }
        let (roll, pitch, yaw) = target.rotation.euler_angles();
        let t = target.translation;
        out.copy_from_slice(&[t.x, t.y, t.z, yaw, pitch, roll]);
        if let Some(p) = previous {
            for k in [3, 5] {
                out[k] += 2.0 * PI * ((p[k] - out[k]) / (2.0 * PI)).round();
            }
        }
        Ok(())
    }
}

/// Two grippers holding one object (the serial-to-parallel structure of
/// Sec. II), and the frame the closed loop (2)–(3) and the coordination (8)
/// are written in. Their `F_v` is [`virtual_end_effector`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grasp {
    /// Gripper 1 (`e₁`, the master in master-slave).
    pub e1: LinkId,
    /// Gripper 2 (`e₂`).
    pub e2: LinkId,
    /// The frame of (2), (3), (8) (the torso).
    pub reference: LinkId,
}

/// The virtual end-effector `F_v` of Sec. II-B: `t_bv = ½(t_be1 + t_be2)`,
/// `R_bv = R_be1 · R_½` with `R_½` the half of `R_be1ᵀ R_be2`. Given the
/// previous tick's `R_½`, the square root nearest it is used, so `F_v` stays
/// continuous through a relative half turn. Returns `F_v` and its `R_½`.
pub fn virtual_end_effector(
    e1: &Pose,
    e2: &Pose,
    previous_half: Option<&Rotation3<f64>>,
) -> (Pose, Rotation3<f64>) {
    let relative = e1.rotation.inverse() * e2.rotation;
    let half = match previous_half {
        Some(p) => half_rotation_near(&relative, p),
        None => half_rotation(&relative),
    };
    let pose = Pose::new(e1.rotation * half, (e1.translation + e2.translation) * 0.5);
    (pose, half)
}

/// The extended serial chain of Sec. II-C(d): a real chain from the base
/// frame to the attach frame, followed by a virtual chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtendedChain {
    real: SerialChain,
    virtual_chain: VirtualChain,
}

impl ExtendedChain {
    /// The real chain `real` (ending at the VKC's attach frame) followed by `virtual_chain`.
    pub fn new(real: SerialChain, virtual_chain: VirtualChain) -> Self {
        Self {
            real,
            virtual_chain,
        }
    }

    /// The real part.
    pub fn real(&self) -> &SerialChain {
        &self.real
    }

    /// The virtual part.
    pub fn virtual_chain(&self) -> &VirtualChain {
        &self.virtual_chain
    }

    /// `g_bv = g_bt · g_tv(χ)`.
    pub fn pose(&self, state: &KinematicState, chi: &[f64]) -> Result<Pose, KinematicsError> {
        Ok(self.real.pose(state) * self.virtual_chain.forward(chi)?)
    }

    /// The base-VKC Jacobian `C = [J_bt, Ad_{g_bt} J_tv^t]` (Sec. II-D), with
    /// columns `[q̇_s; χ̇]`, converted to `kind` in the base frame.
    pub fn jacobian(
        &self,
        state: &KinematicState,
        chi: &[f64],
        kind: JacobianKind,
    ) -> Result<Matrix6xX<f64>, KinematicsError> {
        let j_bt = self.real.jacobian(state, JacobianKind::Spatial);
        let j_tv = self.virtual_chain.jacobian(chi, JacobianKind::Spatial)?;
        let g_bt = self.real.pose(state);
        let mut c = concatenate(&j_bt, &g_bt, &j_tv);
        convert_spatial(kind, &mut c, &(g_bt * self.virtual_chain.forward(chi)?));
        Ok(c)
    }
}

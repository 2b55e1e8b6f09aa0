//! # qpstack-solvers
//!
//! Backends of [`qpstack_core::QpSolver`], one file each behind a cargo
//! feature, chosen by the typed [`Backend`] enum rather than by string.
#![deny(missing_docs)]

#[cfg(feature = "clarabel")]
pub mod clarabel;
pub mod dense;
#[cfg(feature = "osqp")]
pub mod osqp;

use qpstack_core::QpSolver;
use thiserror::Error;

/// The backends qpstack knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The dense dual active-set method (pure Rust, always built).
    Dense,
    /// Clarabel (interior point, pure Rust).
    Clarabel,
    /// OSQP (operator splitting, C; cargo feature `osqp`).
    Osqp,
}

impl Backend {
    /// Every backend, with its name.
    pub const ALL: &'static [(&'static str, Backend)] = &[
        ("dense", Backend::Dense),
        ("clarabel", Backend::Clarabel),
        ("osqp", Backend::Osqp),
    ];

    /// The backends built into this binary.
    pub fn built() -> impl Iterator<Item = (&'static str, Backend)> {
        Self::ALL
            .iter()
            .copied()
            .filter(|(_, b)| b.solver().is_ok())
    }

    /// The backend named `name`.
    pub fn from_name(name: &str) -> Result<Self, BackendError> {
        Self::ALL
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
            .ok_or_else(|| BackendError::Unknown {
                name: name.to_string(),
                known: Self::ALL
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// A solver of this backend with its default (tight) settings.
    pub fn solver(self) -> Result<Box<dyn QpSolver>, BackendError> {
        match self {
            Backend::Dense => Ok(Box::new(dense::Dense::default())),
            #[cfg(feature = "clarabel")]
            Backend::Clarabel => Ok(Box::new(clarabel::Clarabel::default())),
            #[cfg(not(feature = "clarabel"))]
            Backend::Clarabel => Err(BackendError::NotBuilt("clarabel")),
            #[cfg(feature = "osqp")]
            Backend::Osqp => Ok(Box::new(osqp::Osqp::default())),
            #[cfg(not(feature = "osqp"))]
            Backend::Osqp => Err(BackendError::NotBuilt("osqp")),
        }
    }
}

/// A backend that cannot be had.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum BackendError {
    /// No backend has this name.
    #[error("no solver backend named `{name}` (known: {known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The known names.
        known: String,
    },
    /// The backend's cargo feature is off in this build.
    #[error("the `{0}` backend is not built in: enable the cargo feature `{0}`")]
    NotBuilt(&'static str),
}

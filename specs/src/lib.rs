//! # qpstack-specs
//!
//! The `qpstack` command-line program and what it runs: RON specs
//! ([`spec`], read by [`load`], built by [`build`], custom tasks from
//! [`registry`]), the controller they describe ([`controller`]), the
//! simulated scenario ([`scenario`], [`runner`], [`metrics`], [`plots`]),
//! the kinematics report ([`kinematics_report`]) and QP problem files
//! ([`problem_file`]).
#![deny(missing_docs)]

pub mod bench;
pub mod build;
pub mod cli;
pub mod compare;
pub mod controller;
pub mod kinematics_report;
pub mod load;
pub mod metrics;
pub mod plots;
pub mod problem_file;
pub mod registry;
pub mod runner;
pub mod scenario;
pub mod spec;

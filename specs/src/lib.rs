//! # qpstack-specs
//!
//! The `qpstack` command-line program and what it runs: the kinematics
//! report ([`kinematics_report`]), QP problem files ([`problem_file`]); RON specs and the scenario runner follow.
#![deny(missing_docs)]

pub mod cli;
pub mod kinematics_report;
pub mod problem_file;

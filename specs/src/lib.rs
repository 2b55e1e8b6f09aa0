//! # qpstack-specs
//!
//! Specs and the controller they describe, and the `qpstack` program.
//!
//! Always built: the RON schema ([`spec`]), read by [`load`], its names
//! resolved by [`resolve`] and built onto core and tasks by [`build`]
//! (custom tasks from [`registry`], CSV tables by [`table`]); the
//! [`controller`] a robot program drives; the kinematics report
//! ([`kinematics_report`]) and QP problem files ([`problem_file`]); specs for synthetic serial
//! chains ([`synthetic`]); the motion measures of a joint command
//! ([`motion`]: accelerations, reversals, time at a velocity bound).
//!
//! With the default feature `cli`: the simulated scenario ([`scenario`],
//! [`runner`], [`simulation`], [`record`], [`summary`], [`output`], [`metrics`], [`plots`],
//! [`replay`], [`compare`], [`mod@bench`]) and the command line ([`cli`]).
//! A robot program depends on this crate
//! with `default-features = false` and gets the controller without clap,
//! plotters, indicatif or csv.
#![deny(missing_docs)]

#[cfg(feature = "cli")]
pub mod bench;
pub mod build;
#[cfg(feature = "cli")]
pub mod cli;
#[cfg(feature = "cli")]
pub mod compare;
pub mod controller;
pub mod description;
pub mod kinematics_report;
#[cfg(feature = "cli")]
pub mod live;
pub mod load;
#[cfg(feature = "cli")]
pub mod metrics;
pub mod motion;
#[cfg(feature = "cli")]
pub mod output;
#[cfg(feature = "cli")]
pub mod plots;
pub mod problem_file;
pub mod program;
#[cfg(feature = "cli")]
pub mod record;
pub mod registry;
#[cfg(feature = "cli")]
pub mod replay;
pub mod resolve;
#[cfg(feature = "ros2")]
pub mod ros2;
#[cfg(feature = "cli")]
pub mod runner;
#[cfg(feature = "cli")]
pub mod scenario;
pub mod scene;
#[cfg(feature = "cli")]
pub mod simulation;
pub mod spec;
#[cfg(feature = "cli")]
pub mod summary;
pub mod synthetic;
pub mod table;
#[cfg(feature = "viewer")]
pub mod viewer;

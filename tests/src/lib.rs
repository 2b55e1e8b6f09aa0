//! End-to-end tests of qpstack live in `e2e/`; this library only runs the
//! examples of the README and of `docs/` as doctests, so the documentation
//! cannot drift from the code.
#![doc = include_str!("../../README.md")]

#[doc = include_str!("../../docs/rust.md")]
pub mod rust {}

#[doc = include_str!("../../docs/commands.md")]
pub mod commands {}

//! End-to-end tests of qpstack live in `e2e/`; this library only runs the
//! README's examples as doctests, so the README cannot drift from the code.
#![doc = include_str!("../../README.md")]

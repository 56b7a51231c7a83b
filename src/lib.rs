//! pbf-server: Position Based Fluids simulation sessions, honey above all.
//!
//! # Layout
//! - [`sim`]: the solver, pure computation (no I/O, no async).
//! - [`overrides`]: parameters given as a JSON subset over a base set.
//! - [`bench`]: the dam-break benchmark behind `pbf-server bench`.
//!
//! The server (`server`), wire formats (`proto`) and recording (`record`) come next; see
//! ARCHITECTURE.md for the layers and the rules between them.

pub mod bench;
pub mod overrides;
pub mod sim;

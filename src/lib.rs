//! pbf-server: Position Based Fluids simulation sessions, honey above all.
//!
//! # Layout
//! - [`sim`]: the solver, pure computation (no I/O, no async).
//! - [`overrides`]: parameters given as a JSON subset over a base set.
//! - [`bench`]: the dam-break benchmark behind `pbf-server bench`.
//! - [`export`]: a recording's frames as mesh or particle files, behind `pbf-server export`.
//! - [`proto`]: the stream's wire types, binary particle frames and JSON messages (no I/O).
//! - [`record`]: recording to MCAP, reading back, recovery (std threads and files, no async).
//! - [`server`]: the axum app: REST, WebSocket, sessions on their own threads.
//! - [`surface`]: surface meshes from particles (marching cubes) and the mesh and particle
//!   file formats (pure computation and encoding).
//! - [`validation`]: published laws (Huppert's viscous spreading) run on the solver and fitted.
//!
//! See ARCHITECTURE.md for the layers and the rules between them.

pub mod bench;
pub mod export;
pub mod overrides;
pub mod proto;
pub mod record;
pub mod server;
pub mod sim;
pub mod surface;
pub mod validation;

//! The solver: Position Based Fluids (Macklin & Müller 2013) as the report's Algorithm 1.
//!
//! Pure computation: this module uses std, glam, rayon and serde derives only; no I/O, no
//! async, no logging. [`World::step`] cannot fail: bad input is refused by
//! [`SimParams::validate`], [`Scene::validate`] and [`World::new`]; divergence is reported in
//! [`StepStats::status`].
//!
//! # Layout
//! - [`params`]: [`SimParams`], Table 1 as defaults, and their validation.
//! - [`scene`], [`presets`]: scenes as data and the named ones; [`materials`]: named fluids.
//! - [`world`]: [`World`], the step (Algorithm 1) and its statistics.
//! - `grid`, `neighbours`: counting-sort grid and per-step neighbour lists.
//! - `constraint`: the density constraint (eq. 1-11); `post`: velocity, vorticity, XSPH.
//! - `lanes`, [`simd`], `dispatch`: the pair loops' SIMD lanes, the path chosen at run time,
//!   and where a pass enters it; `parallel`: the per-particle pattern on top.
//! - [`conformation`]: viscoelasticity, a conformation tensor per particle (Oldroyd-B with a
//!   yield limit, after Barreiro et al. 2017).
//! - `viscosity`: the implicit viscosity solve (Weiler et al. 2018); `laplacian`: its operator's
//!   constants and lattice sums (a leaf); `wall_shear`: the walls' share of it.
//! - [`kernels`]: poly6, spiky and the wall density; `walls`: the container as the solver sees it.
//! - [`stats`]: per-step statistics and divergence.
//! - [`simulation`]: [`Simulation`], the interface a world offers whatever backend steps it.
//! - [`checkpoint`]: what an interrupted step puts back ([`World::step_unless`]).

// Every public item carries a doc comment (with units and defaults where it has them); the
// compiler checks it, clippy's -D warnings makes it an error.
#![warn(missing_docs)]

pub mod checkpoint;
pub mod conformation;
mod constraint;
mod context;
mod dispatch;
pub mod emitter;
pub mod error;
pub mod grid;
pub mod imposed;
pub mod kernels;
mod lanes;
mod laplacian;
pub mod materials;
pub mod neighbours;
mod parallel;
pub mod params;
mod pipe;
mod post;
pub mod presets;
pub mod scene;
pub mod simd;
pub mod simulation;
pub mod stats;
mod viscosity;
mod wall_shear;
pub mod walls;
pub mod world;

pub use checkpoint::Interrupted;
pub use context::MAX_CORRECTION_PER_SPACING;
pub use error::SimError;
pub use imposed::ImposedFlow;
pub use laplacian::{LAPLACIAN_EPSILON, LAPLACIAN_FACTOR};
pub use materials::{Material, Viscoelasticity};
pub use params::{Rheology, SimParams};
pub use presets::Preset;
pub use scene::{Container, Emitter, FluidBlock, Region, Scene};
pub use simd::{Simd, SimdError};
pub use simulation::Simulation;
pub use stats::{StageTimes, StepStats, WorldStatus};
pub use world::{Limits, World};

//! Surface meshes from particles: marching cubes over an SPH level set (`splashsurf_lib`, the
//! library behind splashsurf), and the mesh and particle file formats that Blender, Houdini and
//! ParaView read.
//!
//! Pure computation and encoding: [`reconstruct`] turns positions into a [`Mesh`], and
//! [`formats`] writes a mesh or a particle cloud into any `io::Write`. Files, recordings and
//! HTTP are the callers' business (the `pbf-server` binary's `export` command, the server).

// Every public item carries a doc comment (with units and defaults where it has them); the
// compiler checks it, clippy's -D warnings makes it an error.
#![warn(missing_docs)]

pub mod error;
pub mod formats;
pub mod mesh;
pub mod params;

pub use error::SurfaceError;
pub use formats::{MeshFormat, ParticleFormat};
pub use mesh::{reconstruct, Mesh};
pub use params::{SurfaceOverrides, SurfaceParams};

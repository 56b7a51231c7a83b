//! The surface module's one error type.

use thiserror::Error;

/// Why a surface could not be reconstructed or written.
#[derive(Debug, Error)]
pub enum SurfaceError {
    /// A reconstruction parameter is out of its documented range or not a finite number.
    #[error("{field} = {value} is out of range: allowed {allowed}")]
    InvalidParam {
        /// The parameter's name (`cube_size`).
        field: &'static str,
        /// The refused value, as text.
        value: String,
        /// The allowed range, as text (`[0.25, 8] x particle_radius = [0.0125, 0.4] m`).
        allowed: String,
    },
    /// A format name that is not one of the formats for that kind of output.
    #[error("unknown {what} format {name:?}: known formats are {known}")]
    UnknownFormat {
        /// `mesh` or `particle`.
        what: &'static str,
        /// The name asked for.
        name: String,
        /// The known names, comma separated.
        known: String,
    },
    /// The marching cubes library refused or failed.
    #[error("the surface reconstruction failed: {0}")]
    Reconstruction(String),
    /// The mesh has more vertices than a 32-bit index (PLY, VTK) can address.
    #[error("the mesh has {0} vertices, more than a 32-bit index addresses")]
    TooLarge(usize),
    /// Writing the encoded bytes failed.
    #[error("cannot write the {format}: {source}")]
    Write {
        /// The format being written.
        format: &'static str,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl SurfaceError {
    /// The name of the offending field, for error bodies that point at it.
    pub fn field(&self) -> Option<&str> {
        match self {
            SurfaceError::InvalidParam { field, .. } => Some(field),
            SurfaceError::UnknownFormat { .. } => Some("format"),
            _ => None,
        }
    }
}

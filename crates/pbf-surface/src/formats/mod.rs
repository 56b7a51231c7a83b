//! The file formats a mesh or a particle cloud is written in: one file per format, each
//! writing into any `io::Write` (a file, an HTTP body).
//!
//! | format | mesh | particles | read by |
//! | --- | --- | --- | --- |
//! | `ply` | binary little-endian, normals | binary little-endian, speed | Blender, Houdini, MeshLab, ParaView |
//! | `obj` | text, normals | - | Blender, Houdini, Maya, anything |
//! | `vtk` | legacy binary POLYDATA, normals | legacy binary POLYDATA, speed | ParaView, VisIt, Houdini |
//! | `bgeo` | - | classic Houdini geometry (V5), speed | Houdini |

mod bgeo;
mod obj;
mod ply;
mod vtk;

use std::io::Write;

use glam::Vec3A;

use super::error::SurfaceError;
use super::mesh::Mesh;

/// A format a mesh can be written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshFormat {
    /// Binary little-endian PLY with vertex normals.
    Ply,
    /// Wavefront OBJ (text) with vertex normals.
    Obj,
    /// Legacy VTK, binary POLYDATA with vertex normals.
    Vtk,
}

/// A format a particle cloud can be written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParticleFormat {
    /// Binary little-endian PLY, vertices only, with a `speed` property when known.
    Ply,
    /// Legacy VTK, binary POLYDATA of vertices, with a `speed` scalar when known.
    Vtk,
    /// Houdini's classic binary geometry (V5), with a `speed` point attribute when known.
    Bgeo,
}

impl MeshFormat {
    /// Every mesh format.
    pub const ALL: [MeshFormat; 3] = [MeshFormat::Ply, MeshFormat::Obj, MeshFormat::Vtk];

    /// The format's name, which is also its file extension.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Ply => "ply",
            MeshFormat::Obj => "obj",
            MeshFormat::Vtk => "vtk",
        }
    }

    /// The format of that name (`ply`, `obj`, `vtk`).
    pub fn from_name(name: &str) -> Result<MeshFormat, SurfaceError> {
        find("mesh", &Self::ALL, Self::name, name)
    }
}

impl ParticleFormat {
    /// Every particle format.
    pub const ALL: [ParticleFormat; 3] = [
        ParticleFormat::Ply,
        ParticleFormat::Vtk,
        ParticleFormat::Bgeo,
    ];

    /// The format's name, which is also its file extension.
    pub fn name(self) -> &'static str {
        match self {
            ParticleFormat::Ply => "ply",
            ParticleFormat::Vtk => "vtk",
            ParticleFormat::Bgeo => "bgeo",
        }
    }

    /// The format of that name (`ply`, `vtk`, `bgeo`).
    pub fn from_name(name: &str) -> Result<ParticleFormat, SurfaceError> {
        find("particle", &Self::ALL, Self::name, name)
    }
}

/// The one of `all` called `name`, or the error that lists their names.
fn find<F: Copy>(
    what: &'static str,
    all: &[F],
    name_of: fn(F) -> &'static str,
    name: &str,
) -> Result<F, SurfaceError> {
    all.iter()
        .copied()
        .find(|&f| name_of(f) == name)
        .ok_or_else(|| SurfaceError::UnknownFormat {
            what,
            name: name.to_string(),
            known: all
                .iter()
                .map(|&f| name_of(f))
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// Writes `mesh` in `format`. `comment` (one line: what, when) goes where the format has room
/// for it (PLY comment, OBJ comment, VTK title); BGEO has none.
pub fn write_mesh(
    out: &mut impl Write,
    mesh: &Mesh,
    format: MeshFormat,
    comment: &str,
) -> Result<(), SurfaceError> {
    let written = match format {
        MeshFormat::Ply => ply::write_mesh(out, mesh, comment),
        MeshFormat::Obj => obj::write_mesh(out, mesh, comment),
        MeshFormat::Vtk => vtk::write_mesh(out, mesh, comment)?,
    };
    written.map_err(|source| SurfaceError::Write {
        format: format.name(),
        source,
    })
}

/// Writes a particle cloud in `format`: positions (m) and, when given, one speed per
/// particle (m/s).
pub fn write_particles(
    out: &mut impl Write,
    positions: &[Vec3A],
    speeds: Option<&[f32]>,
    format: ParticleFormat,
    comment: &str,
) -> Result<(), SurfaceError> {
    let speeds = speeds.filter(|s| s.len() == positions.len());
    let written = match format {
        ParticleFormat::Ply => ply::write_particles(out, positions, speeds, comment),
        ParticleFormat::Vtk => vtk::write_particles(out, positions, speeds, comment)?,
        ParticleFormat::Bgeo => bgeo::write_particles(out, positions, speeds)?,
    };
    written.map_err(|source| SurfaceError::Write {
        format: format.name(),
        source,
    })
}

/// A comment as one line of printable text: line breaks become spaces.
fn one_line(comment: &str) -> String {
    comment
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

//! Legacy VTK (`# vtk DataFile Version 3.0`), binary: big-endian `float` points and `int`
//! connectivity, an UNSTRUCTURED_GRID of triangles (a mesh) or vertices (particles). The
//! unstructured grid rather than POLYDATA: ParaView reads both, but readers such as meshio
//! read only the grid (as splashsurf writes it too).

use std::io::{self, Write};

use glam::Vec3A;

use super::one_line;
use crate::error::SurfaceError;
use crate::mesh::Mesh;

/// VTK's cell type codes.
const VTK_VERTEX: i32 = 1;
const VTK_TRIANGLE: i32 = 5;

/// The legacy format's connectivity is 32-bit signed: every count and index must fit.
fn fits(count: usize) -> Result<i32, SurfaceError> {
    i32::try_from(count).map_err(|_| SurfaceError::TooLarge(count))
}

fn header(out: &mut impl Write, comment: &str, points: &[[f32; 3]]) -> io::Result<()> {
    // The title is one line of at most 256 characters.
    let title: String = one_line(comment).chars().take(255).collect();
    write!(
        out,
        "# vtk DataFile Version 3.0\n{title}\nBINARY\nDATASET UNSTRUCTURED_GRID\nPOINTS {} float\n",
        points.len()
    )?;
    floats(out, points.iter().flatten())
}

fn floats<'a>(out: &mut impl Write, values: impl Iterator<Item = &'a f32>) -> io::Result<()> {
    let bytes: Vec<u8> = values.flat_map(|x| x.to_be_bytes()).collect();
    out.write_all(&bytes)?;
    out.write_all(b"\n")
}

fn ints(out: &mut impl Write, values: impl Iterator<Item = i32>) -> io::Result<()> {
    let bytes: Vec<u8> = values.flat_map(|x| x.to_be_bytes()).collect();
    out.write_all(&bytes)?;
    out.write_all(b"\n")
}

/// The outer result refuses a mesh too large for the format before anything is written.
pub(super) fn write_mesh(
    out: &mut impl Write,
    mesh: &Mesh,
    comment: &str,
) -> Result<io::Result<()>, SurfaceError> {
    fits(mesh.vertices.len())?;
    let triangles = fits(mesh.triangles.len())?;
    let size = fits(mesh.triangles.len().saturating_mul(4))?;
    Ok((|| {
        header(out, comment, &mesh.vertices)?;
        writeln!(out, "CELLS {triangles} {size}")?;
        ints(
            out,
            mesh.triangles
                .iter()
                .flat_map(|t| [3, t[0] as i32, t[1] as i32, t[2] as i32]),
        )?;
        writeln!(out, "CELL_TYPES {triangles}")?;
        ints(out, (0..triangles).map(|_| VTK_TRIANGLE))?;
        writeln!(out, "POINT_DATA {}", mesh.vertices.len())?;
        writeln!(out, "NORMALS normals float")?;
        floats(out, mesh.normals.iter().flatten())
    })())
}

pub(super) fn write_particles(
    out: &mut impl Write,
    positions: &[Vec3A],
    speeds: Option<&[f32]>,
    comment: &str,
) -> Result<io::Result<()>, SurfaceError> {
    let count = fits(positions.len())?;
    let size = fits(positions.len().saturating_mul(2))?;
    let points: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    Ok((|| {
        header(out, comment, &points)?;
        writeln!(out, "CELLS {count} {size}")?;
        ints(out, (0..count).flat_map(|i| [1, i]))?;
        writeln!(out, "CELL_TYPES {count}")?;
        ints(out, (0..count).map(|_| VTK_VERTEX))?;
        if let Some(speeds) = speeds {
            writeln!(out, "POINT_DATA {count}")?;
            writeln!(out, "SCALARS speed float 1\nLOOKUP_TABLE default")?;
            floats(out, speeds.iter())?;
        }
        Ok(())
    })())
}

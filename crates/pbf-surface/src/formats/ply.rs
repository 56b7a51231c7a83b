//! PLY, binary little-endian (Turk 1994; the variant Blender, Houdini and MeshLab read).

use std::io::{self, Write};

use glam::Vec3A;

use super::one_line;
use crate::mesh::Mesh;

/// Vertices with normals, then faces as `uchar` counts of `uint` indices.
pub(super) fn write_mesh(out: &mut impl Write, mesh: &Mesh, comment: &str) -> io::Result<()> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment {}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        one_line(comment),
        mesh.vertices.len(),
        mesh.triangles.len()
    );
    out.write_all(header.as_bytes())?;
    let mut bytes = Vec::with_capacity(mesh.vertices.len() * 24);
    for (v, n) in mesh.vertices.iter().zip(&mesh.normals) {
        for x in v.iter().chain(n) {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    out.write_all(&bytes)?;
    bytes.clear();
    bytes.reserve(mesh.triangles.len() * 13);
    for t in &mesh.triangles {
        bytes.push(3);
        for i in t {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    out.write_all(&bytes)
}

/// Vertices only (a point cloud), with `speed` when given.
pub(super) fn write_particles(
    out: &mut impl Write,
    positions: &[Vec3A],
    speeds: Option<&[f32]>,
    comment: &str,
) -> io::Result<()> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment {}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n{}end_header\n",
        one_line(comment),
        positions.len(),
        if speeds.is_some() {
            "property float speed\n"
        } else {
            ""
        }
    );
    out.write_all(header.as_bytes())?;
    let mut bytes = Vec::with_capacity(positions.len() * 16);
    for (i, p) in positions.iter().enumerate() {
        for x in p.to_array() {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        if let Some(speeds) = speeds {
            bytes.extend_from_slice(&speeds[i].to_le_bytes());
        }
    }
    out.write_all(&bytes)
}

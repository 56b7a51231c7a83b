//! Houdini's classic binary geometry, version 5 (`Bgeo` `V` 5), points only: the layout
//! splashsurf_lib writes and reads for SPlisHSPlasH's particle files. Big-endian: a header of
//! counts, the point attributes' definitions, then per point x, y, z, w (w = 1) and the
//! attributes' values, and the end bytes 0x00 0xff.

use std::io::{self, Write};

use glam::Vec3A;

use crate::error::SurfaceError;

/// Attribute type code of a float attribute.
const FLOAT: i32 = 0;

pub(super) fn write_particles(
    out: &mut impl Write,
    positions: &[Vec3A],
    speeds: Option<&[f32]>,
) -> Result<io::Result<()>, SurfaceError> {
    let points =
        i32::try_from(positions.len()).map_err(|_| SurfaceError::TooLarge(positions.len()))?;
    let mut bytes = Vec::with_capacity(64 + positions.len() * 20);
    bytes.extend_from_slice(b"BgeoV");
    let attributes = i32::from(speeds.is_some());
    // version, points, primitives, point groups, primitive groups, point attributes,
    // vertex attributes, primitive attributes, detail attributes
    for count in [5, points, 0, 0, 0, attributes, 0, 0, 0] {
        bytes.extend_from_slice(&count.to_be_bytes());
    }
    if speeds.is_some() {
        let name = b"speed";
        bytes.extend_from_slice(&(name.len() as u16).to_be_bytes());
        bytes.extend_from_slice(name);
        bytes.extend_from_slice(&1u16.to_be_bytes()); // one component
        bytes.extend_from_slice(&FLOAT.to_be_bytes());
        bytes.extend_from_slice(&0f32.to_be_bytes()); // its default
    }
    for (i, p) in positions.iter().enumerate() {
        for x in [p.x, p.y, p.z, 1.0] {
            bytes.extend_from_slice(&x.to_be_bytes());
        }
        if let Some(speeds) = speeds {
            bytes.extend_from_slice(&speeds[i].to_be_bytes());
        }
    }
    bytes.extend_from_slice(&[0x00, 0xff]);
    Ok(out.write_all(&bytes))
}

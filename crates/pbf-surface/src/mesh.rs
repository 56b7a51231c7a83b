//! A triangle mesh of the fluid's surface, reconstructed from particle positions.

use glam::Vec3A;
use splashsurf_lib::nalgebra::Vector3;

use super::error::SurfaceError;
use super::params::SurfaceParams;

/// A closed triangle mesh with per-vertex normals. Triangles are counter-clockwise seen from
/// outside (the normals point out of the fluid). Units: metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, m.
    pub vertices: Vec<[f32; 3]>,
    /// Unit normals, one per vertex: the area-weighted mean of its triangles' normals.
    pub normals: Vec<[f32; 3]>,
    /// Vertex indices, three per triangle.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// The enclosed volume, m³ (the divergence theorem over the triangles): positive for an
    /// outward-oriented closed mesh.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].map(f64::from));
                // a . (b x c) / 6
                (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0]))
                    / 6.0
            })
            .sum()
    }
}

/// Reconstructs the surface of the fluid the particles at `positions` (m) stand for.
/// Non-finite positions (a diverged world) are left out; no particle gives an empty mesh.
/// Runs on the caller's rayon pool.
pub fn reconstruct(positions: &[Vec3A], params: &SurfaceParams) -> Result<Mesh, SurfaceError> {
    params.validate()?;
    let points: Vec<Vector3<f32>> = positions
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| Vector3::new(p.x, p.y, p.z))
        .collect();
    if points.is_empty() {
        return Ok(Mesh::default());
    }
    let mut parameters = splashsurf_lib::Parameters::new(
        params.particle_radius,
        2.0 * params.smoothing_length,
        params.cube_size,
    );
    parameters.iso_surface_threshold = params.iso_level;
    // The densities are relative to the rest density, so its value does not move the surface.
    parameters.rest_density = 1000.0;
    // A third-party library must not take the process down: a panic inside it (it asserts
    // on internal invariants) becomes this reconstruction's error.
    let outcome = std::panic::catch_unwind(|| {
        splashsurf_lib::reconstruct_surface::<i64, f32>(&points, &parameters)
    });
    let surface = match outcome {
        Ok(Ok(surface)) => surface,
        Ok(Err(e)) => return Err(SurfaceError::Reconstruction(error_chain(&e))),
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "the library panicked".into());
            return Err(SurfaceError::Reconstruction(why));
        }
    };
    let mesh = surface.mesh;
    if mesh.vertices.len() > u32::MAX as usize {
        return Err(SurfaceError::TooLarge(mesh.vertices.len()));
    }
    let vertices: Vec<[f32; 3]> = mesh.vertices.iter().map(|v| [v.x, v.y, v.z]).collect();
    let triangles: Vec<[u32; 3]> = mesh.triangles.iter().map(|t| t.map(|i| i as u32)).collect();
    let normals = vertex_normals(&vertices, &triangles);
    Ok(Mesh {
        vertices,
        normals,
        triangles,
    })
}

/// `source: cause: cause`, the way the binary prints errors.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        source = cause.source();
    }
    text
}

/// Area-weighted vertex normals (the cross product of two edges is twice the area along the
/// normal, so summing it weights by area). A vertex whose triangles have no area gets +y,
/// never NaN.
fn vertex_normals(vertices: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sums = vec![Vec3A::ZERO; vertices.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| Vec3A::from(vertices[i as usize]));
        let n = (b - a).cross(c - a);
        for i in t {
            sums[*i as usize] += n;
        }
    }
    sums.iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3A::Y).to_array())
        .collect()
}

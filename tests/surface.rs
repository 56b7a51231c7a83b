//! Surface meshes: closed, outward, at the fluid's own volume, for a settled block and for a
//! dam-break frame; and every file format read back by an independent reader (Python
//! `plyfile` for PLY, VTK's own reader for VTK, `meshio` for OBJ; `tests/mesh_read.py`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3A;
use pbf_sim::{Limits, Material, Preset, SimParams, World};
use pbf_surface::formats::{write_mesh, write_particles};
use pbf_surface::{reconstruct, Mesh, MeshFormat, ParticleFormat, SurfaceParams};
use pbf_validate::bench;

mod common;

use common::scenes;

/// A 0.5 x 0.3 x 0.5 m block of honey (spacing 0.05 m, h 0.1 m: 1,200 particles) left for
/// 1 s on the floor of a 1 m box: it settles and slumps a little.
fn settled_block() -> (Vec<Vec3A>, SimParams) {
    let params = SimParams {
        time_step: 1.0 / 60.0,
        substeps: 2,
        ..Material::Honey20C.apply(&Preset::DamBreak.params())
    };
    let scene = scenes::scene(
        "block",
        scenes::open_box([1.0; 3]),
        vec![scenes::block([0.25, 0.0, 0.25], [0.75, 0.3, 0.75])],
    );
    let limits = Limits {
        max_particles: 100_000,
    };
    let mut world = World::new(scene, params, &limits).unwrap();
    for _ in 0..60 {
        world.step();
    }
    assert!(
        world.stats().max_speed < 0.5,
        "not settled: {:?}",
        world.stats()
    );
    (world.positions().to_vec(), world.params().clone())
}

/// What the checks found, for the failure messages.
#[derive(Debug)]
struct Soundness {
    triangles: usize,
    /// Undirected edges not shared by exactly two triangles.
    open_or_nonmanifold_edges: usize,
    /// Directed edges met twice (two neighbours disagree on the orientation).
    misoriented_edges: usize,
    /// Triangles with a repeated vertex or no area.
    degenerate: usize,
    /// Smallest triangle area over the cube's face area (shown in the messages: marching
    /// cubes makes slivers, which are fine as long as none is degenerate).
    #[allow(dead_code)]
    min_relative_area: f64,
    volume: f64,
    volume_ratio: f64,
    /// Mean cosine between a vertex normal and its triangles' own normals.
    normal_agreement: f64,
}

/// Checks a mesh with no help from the library: edges, orientation, areas, volume.
fn soundness(mesh: &Mesh, particles: usize, spacing: f32, cube: f32) -> Soundness {
    let v = |i: u32| {
        let [x, y, z] = mesh.vertices[i as usize];
        [f64::from(x), f64::from(y), f64::from(z)]
    };
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let mut undirected: HashMap<(u32, u32), u32> = HashMap::new();
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    let (mut degenerate, mut min_area, mut volume, mut agreement) = (0, f64::INFINITY, 0.0, 0.0);
    for &[a, b, c] in &mesh.triangles {
        for (p, q) in [(a, b), (b, c), (c, a)] {
            *undirected.entry((p.min(q), p.max(q))).or_default() += 1;
            *directed.entry((p, q)).or_default() += 1;
        }
        let n = cross(sub(v(b), v(a)), sub(v(c), v(a)));
        let area = dot(n, n).sqrt() / 2.0;
        if a == b || b == c || c == a || area == 0.0 {
            degenerate += 1;
        }
        min_area = min_area.min(area);
        volume += dot(v(a), cross(v(b), v(c))) / 6.0;
        if area > 0.0 {
            for i in [a, b, c] {
                let [x, y, z] = mesh.normals[i as usize];
                agreement += dot([f64::from(x), f64::from(y), f64::from(z)], n) / (2.0 * area);
            }
        }
    }
    let fluid = particles as f64 * f64::from(spacing).powi(3);
    Soundness {
        triangles: mesh.triangles.len(),
        open_or_nonmanifold_edges: undirected.values().filter(|&&n| n != 2).count(),
        misoriented_edges: directed.values().filter(|&&n| n != 1).count(),
        degenerate,
        min_relative_area: min_area / f64::from(cube).powi(2),
        volume,
        volume_ratio: volume / fluid,
        normal_agreement: agreement / (3 * mesh.triangles.len()) as f64,
    }
}

fn assert_sound(mesh: &Mesh, particles: usize, params: &SimParams, surface: &SurfaceParams) {
    let s = soundness(mesh, particles, params.particle_spacing, surface.cube_size);
    eprintln!("{particles} particles: {s:?}");
    assert!(s.triangles > 100, "{s:?}");
    assert_eq!(s.open_or_nonmanifold_edges, 0, "not closed: {s:?}");
    assert_eq!(s.misoriented_edges, 0, "not consistently oriented: {s:?}");
    assert_eq!(s.degenerate, 0, "degenerate triangles: {s:?}");
    assert!(s.volume > 0.0, "oriented inward: {s:?}");
    assert!(
        (s.volume_ratio - 1.0).abs() < 0.05,
        "volume {:.4} x N spacing³: {s:?}",
        s.volume_ratio
    );
    assert!(
        s.normal_agreement > 0.9,
        "normals disagree with the faces: {s:?}"
    );
    // The library's own volume agrees with the test's.
    assert!((mesh.signed_volume() - s.volume).abs() < 1e-9 * s.volume.abs().max(1.0));
}

#[test]
fn a_settled_block_meshes_closed_outward_and_at_its_volume() {
    let (positions, params) = settled_block();
    let surface = SurfaceParams::for_fluid(&params);
    let mesh = reconstruct(&positions, &surface).unwrap();
    assert_sound(&mesh, positions.len(), &params, &surface);
}

#[test]
fn a_dam_break_frame_meshes_closed_outward_and_at_its_volume() {
    let (positions, params) = bench::dam_break_frame(8000, bench::MESH_FRAME_TIME).unwrap();
    let surface = SurfaceParams::for_fluid(&params);
    let mesh = reconstruct(&positions, &surface).unwrap();
    assert_sound(&mesh, positions.len(), &params, &surface);
}

#[test]
fn no_particles_give_an_empty_mesh_and_non_finite_ones_are_left_out() {
    let params = Preset::DamBreak.params();
    let surface = SurfaceParams::for_fluid(&params);
    assert_eq!(reconstruct(&[], &surface).unwrap(), Mesh::default());
    let (mut positions, _) = settled_block();
    let clean = reconstruct(&positions, &surface).unwrap();
    positions.push(Vec3A::splat(f32::NAN));
    positions.push(Vec3A::new(f32::INFINITY, 0.0, 0.0));
    let with_bad = reconstruct(&positions, &surface).unwrap();
    // The library's parallel marching cubes orders its output differently from run to run
    // (and its f32 sums with it, in the last bits); the surface itself is the same.
    assert_eq!(with_bad.vertices.len(), clean.vertices.len());
    assert_eq!(with_bad.triangles.len(), clean.triangles.len());
    let (a, b) = (with_bad.signed_volume(), clean.signed_volume());
    assert!((a - b).abs() < 1e-6 * b, "{a} against {b}");
}

/// What `tests/mesh_read.py` says of each file.
fn read_independently(files: &[PathBuf]) -> Option<serde_json::Value> {
    let paths: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    common::python_json("mesh_read.py", &paths)
}

#[test]
fn every_mesh_format_is_read_back_with_the_same_counts() {
    let (positions, params) = bench::dam_break_frame(8000, bench::MESH_FRAME_TIME).unwrap();
    let mesh = reconstruct(&positions, &SurfaceParams::for_fluid(&params)).unwrap();
    let dir = common::Scratch::new("surface-mesh");
    let files: Vec<PathBuf> = MeshFormat::ALL
        .iter()
        .map(|&format| {
            let path = dir.join(format!("frame.{}", format.name()));
            let mut file = std::fs::File::create(&path).unwrap();
            write_mesh(&mut file, &mesh, format, "dam break, step 30").unwrap();
            path
        })
        .collect();
    let Some(read) = read_independently(&files) else {
        return;
    };
    for path in &files {
        let r = &read[path.to_str().unwrap()];
        assert_eq!(r["vertices"], mesh.vertices.len(), "{path:?}: {r}");
        assert_eq!(r["faces"], mesh.triangles.len(), "{path:?}: {r}");
    }
    let ply = &read[files[0].to_str().unwrap()];
    assert_eq!(ply["format"], "format binary_little_endian 1.0");
    assert_eq!(ply["face_sizes"], serde_json::json!([3]));
    assert_eq!(ply["max_index"], mesh.vertices.len() - 1);
    for name in ["x", "y", "z", "nx", "ny", "nz"] {
        assert!(
            ply["vertex_properties"]
                .as_array()
                .unwrap()
                .iter()
                .any(|p| p == name),
            "{ply}"
        );
    }
    let lengths = ply["normal_length_range"].as_array().unwrap();
    assert!((lengths[0].as_f64().unwrap() - 1.0).abs() < 1e-3, "{ply}");
    assert!((lengths[1].as_f64().unwrap() - 1.0).abs() < 1e-3, "{ply}");
    let vtk = &read[files[2].to_str().unwrap()];
    assert_eq!(vtk["normals"], true, "{vtk}");
}

#[test]
fn every_particle_format_holds_every_particle_and_its_speed() {
    let (positions, _) = settled_block();
    let speeds: Vec<f32> = (0..positions.len()).map(|i| i as f32 * 1e-3).collect();
    let dir = common::Scratch::new("surface-particles");
    let mut files = Vec::new();
    for format in ParticleFormat::ALL {
        let path = dir.join(format!("frame.{}", format.name()));
        let mut file = std::fs::File::create(&path).unwrap();
        write_particles(&mut file, &positions, Some(&speeds), format, "block").unwrap();
        files.push(path);
    }
    // BGEO (Houdini's): no independent reader here, so its layout is checked by size and by
    // its first point: a 41-byte header, the 17-byte `speed` definition, 20 bytes a point, 2
    // end bytes; big-endian.
    let bgeo = std::fs::read(&files[2]).unwrap();
    assert_eq!(&bgeo[..5], b"BgeoV");
    assert_eq!(bgeo.len(), 41 + 17 + 20 * positions.len() + 2);
    let at = |offset: usize| f32::from_be_bytes(bgeo[offset..offset + 4].try_into().unwrap());
    assert_eq!(
        [at(58), at(62), at(66), at(70)],
        [positions[0].x, positions[0].y, positions[0].z, 1.0]
    );
    let Some(read) = read_independently(&files[..2]) else {
        return;
    };
    let ply = &read[files[0].to_str().unwrap()];
    assert_eq!(ply["vertices"], positions.len(), "{ply}");
    assert_eq!(
        ply["vertex_properties"],
        serde_json::json!(["x", "y", "z", "speed"])
    );
    let vtk = &read[files[1].to_str().unwrap()];
    assert_eq!(vtk["vertices"], positions.len(), "{vtk}");
    assert_eq!(vtk["vertex_cells"], positions.len(), "{vtk}");
    assert_eq!(vtk["point_data"], serde_json::json!(["speed"]), "{vtk}");
}

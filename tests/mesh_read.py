"""Independent readers of the files `pbf-server export` and GET /sessions/{id}/surface write.

Usage: mesh_read.py FILE... ; prints one JSON object: {FILE: {...}} with, per file, the
vertex (point) and face counts and the vertex properties the reader found. PLY files are read
by `plyfile`, VTK files by VTK's own legacy reader (Kitware's `vtk` package), OBJ files by
`meshio`: none shares code with the Rust writers. Installed by scripts/test.sh
(ensure_python_tools).
"""

import json
import sys

import meshio
import numpy as np
from plyfile import PlyData


def read_ply(path):
    ply = PlyData.read(path)
    vertex = ply["vertex"]
    out = {
        "reader": "plyfile",
        "format": ply.header.split("\n")[1],
        "vertices": int(vertex.count),
        "vertex_properties": [p.name for p in vertex.properties],
        "faces": 0,
    }
    if "face" in [e.name for e in ply.elements]:
        faces = ply["face"]["vertex_indices"]
        out["faces"] = int(len(faces))
        out["face_sizes"] = sorted({int(len(f)) for f in faces})
        if len(faces):
            out["max_index"] = int(max(int(np.max(f)) for f in faces))
    if "nx" in out["vertex_properties"]:
        n = np.stack([vertex["nx"], vertex["ny"], vertex["nz"]], axis=1)
        lengths = np.linalg.norm(n, axis=1)
        out["normal_length_range"] = [float(lengths.min()), float(lengths.max())]
    return out


def read_meshio(path):
    mesh = meshio.read(path)
    faces = sum(len(block.data) for block in mesh.cells if block.type == "triangle")
    vertex_cells = sum(len(block.data) for block in mesh.cells if block.type == "vertex")
    return {
        "reader": "meshio",
        "vertices": int(len(mesh.points)),
        "faces": int(faces),
        "vertex_cells": int(vertex_cells),
        "point_data": sorted(mesh.point_data.keys()),
        "bounds": [mesh.points.min(axis=0).tolist(), mesh.points.max(axis=0).tolist()],
    }


def read_vtk(path):
    from vtkmodules.vtkIOLegacy import vtkUnstructuredGridReader

    reader = vtkUnstructuredGridReader()
    reader.SetFileName(path)
    reader.Update()
    if reader.GetErrorCode() != 0:
        raise SystemExit(f"vtk could not read {path}: error code {reader.GetErrorCode()}")
    grid = reader.GetOutput()
    types = {}
    for i in range(grid.GetNumberOfCells()):
        t = grid.GetCellType(i)
        types[t] = types.get(t, 0) + 1
    data = grid.GetPointData()
    return {
        "reader": "vtk",
        "vertices": int(grid.GetNumberOfPoints()),
        # VTK_TRIANGLE is 5, VTK_VERTEX 1.
        "faces": int(types.get(5, 0)),
        "vertex_cells": int(types.get(1, 0)),
        "normals": data.GetNormals() is not None,
        "point_data": sorted(data.GetArrayName(i) for i in range(data.GetNumberOfArrays())),
        "bounds": list(grid.GetBounds()),
    }


def main():
    result = {}
    for path in sys.argv[1:]:
        if path.endswith(".ply"):
            result[path] = read_ply(path)
        elif path.endswith(".vtk"):
            result[path] = read_vtk(path)
        else:
            result[path] = read_meshio(path)
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()

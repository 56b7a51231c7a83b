"""Brings a sequence of meshes from `pbf-server export` into Blender as an animation.

    blender --python scripts/blender_sequence.py -- DIR [--honey]
    blender -b --python scripts/blender_sequence.py -- DIR --save honey.blend

Imports every `frame_*.ply` (or `frame_*.obj`) of DIR in order and shows file k at frame k + 1
only (viewport and render visibility keyed), so the timeline plays the recording one file per
frame. The simulation's y-up is turned into Blender's z-up. `--honey` gives every mesh a honey material (principled BSDF: amber, transmission 1,
IOR 1.49, roughness 0.05). `--save FILE` writes the .blend and, run with `-b`, quits. Works with
Blender 3.x and 4.x (checked
with 3.4, Debian's). Prints one line per file and a summary.
"""

import argparse
import math
import pathlib
import sys

import bpy


def arguments():
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="blender --python blender_sequence.py --")
    parser.add_argument("dir", type=pathlib.Path, help="the directory export wrote")
    parser.add_argument("--honey", action="store_true", help="give the meshes a honey material")
    parser.add_argument("--save", type=pathlib.Path, help="save the .blend here")
    return parser.parse_args(argv)


def import_one(path):
    """Imports one file and returns the new object."""
    before = set(bpy.data.objects)
    # The C++ importers came in 3.6 (PLY) and 3.2 (OBJ); the Python ones left in 4.0.
    # (`hasattr` cannot tell: every name under bpy.ops answers.)
    version = bpy.app.version
    if path.suffix == ".ply":
        if version >= (3, 6, 0):
            bpy.ops.wm.ply_import(filepath=str(path))
        else:
            bpy.ops.import_mesh.ply(filepath=str(path))
    elif version >= (3, 2, 0):
        bpy.ops.wm.obj_import(filepath=str(path))
    else:
        bpy.ops.import_scene.obj(filepath=str(path))
    (new,) = set(bpy.data.objects) - before
    return new


def honey_material():
    material = bpy.data.materials.new("honey")
    material.use_nodes = True
    bsdf = material.node_tree.nodes.get("Principled BSDF")
    bsdf.inputs["Base Color"].default_value = (0.80, 0.40, 0.05, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.05
    bsdf.inputs["IOR"].default_value = 1.49
    # "Transmission" in 3.x, "Transmission Weight" in 4.x.
    for name in ("Transmission Weight", "Transmission"):
        if name in bsdf.inputs:
            bsdf.inputs[name].default_value = 1.0
            break
    return material


def show_only_at(obj, frame):
    """Keys the object visible at `frame` and hidden just before and just after."""
    for f, hidden in ((frame - 1, True), (frame, False), (frame + 1, True)):
        obj.hide_viewport = hidden
        obj.hide_render = hidden
        obj.keyframe_insert("hide_viewport", frame=f)
        obj.keyframe_insert("hide_render", frame=f)


def main():
    args = arguments()
    files = sorted(args.dir.glob("frame_*.ply")) or sorted(args.dir.glob("frame_*.obj"))
    if not files:
        raise SystemExit(f"error: {args.dir} holds no frame_*.ply or frame_*.obj files")
    material = honey_material() if args.honey else None
    triangles = 0
    for k, path in enumerate(files):
        obj = import_one(path)
        obj.name = path.stem
        if path.suffix == ".ply":
            # The simulation is y-up, Blender z-up; the PLY importer does not convert (the OBJ
            # importer does, by default). 90 degrees about x takes y to z.
            obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
        if material is not None:
            obj.data.materials.append(material)
        # Smooth shading uses the files' vertex normals.
        for polygon in obj.data.polygons:
            polygon.use_smooth = True
        show_only_at(obj, k + 1)
        triangles += len(obj.data.polygons)
        print(f"{path.name}: {len(obj.data.vertices)} vertices, {len(obj.data.polygons)} faces")
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, len(files)
    print(f"imported {len(files)} meshes, {triangles} faces, frames 1 to {len(files)}")
    if args.save:
        bpy.ops.wm.save_as_mainfile(filepath=str(args.save.resolve()))
        print(f"saved {args.save}")


main()

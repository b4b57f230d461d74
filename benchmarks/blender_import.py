"""Import a softhand USD recording into Blender (the ``bpy`` module from PyPI, headless) and print what
Blender made of it, as JSON: armatures and their animation, the skin's per-frame deformation, the
objects' motion and the scene's frame range and rate.

    python benchmarks/blender_import.py softhand_demo.usda      # with an interpreter that has bpy

bpy (Blender 5.0 as a Python module, Python 3.11 only) is not a softhand dependency; tests run this
script only where an interpreter with bpy is found (see tests/test_blender.py).
"""

from __future__ import annotations

import json
import sys

import bpy


def bone_heads(armature, frame: int) -> list[list[float]]:
    bpy.context.scene.frame_set(frame)
    return [list(armature.matrix_world @ bone.head) for bone in armature.pose.bones]


def mesh_points(obj, frame: int) -> list[list[float]]:
    bpy.context.scene.frame_set(frame)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return [list(evaluated.matrix_world @ v.co) for v in evaluated.data.vertices]


def main(path: str) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if bpy.ops.wm.usd_import(filepath=path, set_frame_range=True, import_skeletons=True) != {"FINISHED"}:
        raise SystemExit(f"Blender could not import {path}")
    scene = bpy.context.scene
    first, last = scene.frame_start, scene.frame_end
    report = {
        "blender": bpy.app.version_string,
        "frame_range": [first, last],
        "fps": scene.render.fps / scene.render.fps_base,
        "armatures": {},
        "meshes": {},
        "objects": {},
    }
    for obj in bpy.data.objects:
        parent = obj.parent.name if obj.parent else ""
        if obj.type == "ARMATURE":
            report["armatures"][parent] = {
                "bones": [b.name for b in obj.data.bones],
                "animated": bool(obj.animation_data and obj.animation_data.action),
                "heads_first": bone_heads(obj, first),
                "heads_last": bone_heads(obj, last),
            }
        elif obj.type == "MESH":
            report["meshes"][obj.name] = {
                "parent": parent,
                "modifiers": [m.type for m in obj.modifiers],
                "points_first": mesh_points(obj, first)[:50],
                "points_last": mesh_points(obj, last)[:50],
            }
        if any(c.type == "TRANSFORM_CACHE" for c in obj.constraints):
            bpy.context.scene.frame_set(first)
            start = list(obj.matrix_world.translation)
            bpy.context.scene.frame_set(last)
            report["objects"][obj.name] = {"first": start, "last": list(obj.matrix_world.translation)}
    return report


if __name__ == "__main__":
    print("SOFTHAND-REPORT " + json.dumps(main(sys.argv[-1])))

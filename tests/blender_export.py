#!/usr/bin/env python3
"""Makes FBX and glTF files from BVH clips the way a studio makes them: Blender's own BVH importer,
then its FBX and glTF exporters, each clip alone in an empty scene.

    python tests/blender_export.py OUT_DIR CLIP.bvh[.gz] ...

Run with a Python that has `bpy` (Blender as a module, PyPI); the tests run it in a virtual
environment of its own (tests/conftest.py, `blender_python`). For each clip it writes
OUT_DIR/NAME.fbx and OUT_DIR/NAME.glb, where NAME is the clip's file name without `.bvh[.gz]`. The
BVH is read in centimetres (global scale 0.01, so the scene is in metres), at its own frame rate
over its own frames, and both exporters bake every frame without simplifying the curves.
"""

import gzip
import pathlib
import sys
import tempfile

import bpy


def export(bvh: pathlib.Path, out: pathlib.Path):
    name = bvh.name.removesuffix(".gz").removesuffix(".bvh")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with tempfile.TemporaryDirectory() as tmp:
        plain = pathlib.Path(tmp) / f"{name}.bvh"
        opener = gzip.open if bvh.suffix == ".gz" else open
        with opener(bvh, "rb") as src:
            plain.write_bytes(src.read())
        bpy.ops.import_anim.bvh(filepath=str(plain), global_scale=0.01, frame_start=1,
                                use_fps_scale=False, update_scene_fps=True, update_scene_duration=True,
                                rotate_mode="NATIVE", axis_forward="-Z", axis_up="Y")
    # The importer only ever lengthens the scene: make it the clip's frames exactly.
    scene = bpy.context.scene
    first, last = bpy.data.actions[0].frame_range
    scene.frame_start, scene.frame_end = int(first), int(last)
    bpy.ops.export_scene.fbx(filepath=str(out / f"{name}.fbx"), object_types={"ARMATURE"},
                             add_leaf_bones=False, bake_anim=True, bake_anim_use_all_actions=False,
                             bake_anim_use_nla_strips=False, bake_anim_force_startend_keying=True,
                             bake_anim_simplify_factor=0.0, axis_forward="-Z", axis_up="Y")
    bpy.ops.export_scene.gltf(filepath=str(out / f"{name}.glb"), export_format="GLB",
                              export_animations=True, export_force_sampling=True,
                              export_optimize_animation_size=False, export_frame_step=1)


def main():
    out = pathlib.Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for clip in sys.argv[2:]:
        export(pathlib.Path(clip), out)


if __name__ == "__main__":
    main()

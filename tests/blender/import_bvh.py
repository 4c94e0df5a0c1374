# Imports a BVH file into an empty Blender scene with bpy.ops.import_anim.bvh (Blender's
# documented defaults: axis_forward='-Z', axis_up='Y', rotate_mode='NATIVE') and writes what
# Blender made of it as JSON: the scene's frame rate, the action's keyframe count and range,
# and every bone's head in world coordinates at the given file frames (Blender frame 1 + i).
#
#   blender -b --factory-startup --python tests/blender/import_bvh.py -- IN.bvh SCALE OUT.json 0,12
import builtins
import json
import sys

import bpy

# Debian's Blender 3.4.1 runs on Python 3.11, which removed the 'U' open mode that its BVH
# importer still asks for (import_bvh.py line 101: open(file_path, 'rU')): the importer fails
# with "ValueError: invalid mode: 'rU'". Universal newlines are Python 3's default, so 'r' is
# the same mode; map it for the importer's open call only.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", "") if isinstance(mode, str) else mode, *args, **kwargs)


builtins.open = _open_without_u

argv = sys.argv[sys.argv.index("--") + 1:]
path, scale, out, frames = argv[0], float(argv[1]), argv[2], [int(f) for f in argv[3].split(",")]

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(
    filepath=path,
    global_scale=scale,
    frame_start=1,
    update_scene_fps=True,
    update_scene_duration=True,
)
scene = bpy.context.scene
arm = [o for o in scene.objects if o.type == "ARMATURE"][0]
action = arm.animation_data.action
result = {
    "blender": bpy.app.version_string,
    "fps": scene.render.fps / scene.render.fps_base,
    "keyframes": len(action.fcurves[0].keyframe_points),
    "frame_range": list(action.frame_range),
    "frames": {},
}
for f in frames:
    scene.frame_set(1 + f)
    result["frames"][str(f)] = {
        pb.name: list(arm.matrix_world @ pb.head) for pb in arm.pose.bones
    }
with open(out, "w") as fh:
    json.dump(result, fh)

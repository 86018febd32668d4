# Keys an object as an animator would in Blender and exports it with Blender's own glTF exporter, headless:
#   blender -b --factory-startup --python-exit-code 2 --python export_keys.py -- OUT.glb sampled|keys [location|rotation]
# A cube "Mass" gets keyframes on frames 1, 13, 25, 37, 49 (24 fps): location (the default) at heights
# 0, 1, -0.6, 0.3, 0 (Blender's Z, glTF's Y), or rotation about X (the same axis in both) at 0, 60, -30, 10,
# 0 degrees (Blender's Euler keys, which the exporter writes as quaternions). Blender's default Bezier keys
# with auto-clamped handles. "sampled" exports with
# the exporter's defaults, which sample the curve at every frame; "keys" turns that off
# (export_force_sampling=False, "Always Sample Animations" in the UI), so the keyframes go out as
# CUBICSPLINE keys with their handles as tangents.
import math
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
path, mode = argv[0], argv[1]
channel = argv[2] if len(argv) > 2 else "location"
KEYS = {"location": [(1, 0.0), (13, 1.0), (25, -0.6), (37, 0.3), (49, 0.0)],
        "rotation": [(1, 0.0), (13, 60.0), (25, -30.0), (37, 10.0), (49, 0.0)]}[channel]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = 24
scene.frame_start, scene.frame_end = KEYS[0][0], KEYS[-1][0]
bpy.ops.mesh.primitive_cube_add(size=0.2)
cube = bpy.context.active_object
cube.name = "Mass"
for frame, v in KEYS:
    if channel == "location":
        cube.location = (0.0, 0.0, v)
        cube.keyframe_insert("location", frame=frame)
    else:
        cube.rotation_euler = (math.radians(v), 0.0, 0.0)
        cube.keyframe_insert("rotation_euler", frame=frame)
options = {"filepath": path, "export_format": "GLB"}
if mode == "keys":
    options["export_force_sampling"] = False
elif mode != "sampled":
    sys.exit(2)
if "FINISHED" not in bpy.ops.export_scene.gltf(**options):
    sys.exit(2)

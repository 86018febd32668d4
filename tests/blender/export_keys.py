# Keys an object as an animator would in Blender and exports it with Blender's own glTF exporter, headless:
#   blender -b --factory-startup --python-exit-code 2 --python export_keys.py -- OUT.glb sampled|keys
# A cube "Mass" gets location keyframes on frames 1, 13, 25, 37, 49 (24 fps) at heights 0, 1, -0.6, 0.3, 0
# (Blender's Z, glTF's Y; Blender's default Bezier keys with auto-clamped handles). "sampled" exports with
# the exporter's defaults, which sample the curve at every frame; "keys" turns that off
# (export_force_sampling=False, "Always Sample Animations" in the UI), so the keyframes go out as
# CUBICSPLINE keys with their handles as tangents.
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
path, mode = argv[0], argv[1]
KEYS = [(1, 0.0), (13, 1.0), (25, -0.6), (37, 0.3), (49, 0.0)]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = 24
scene.frame_start, scene.frame_end = KEYS[0][0], KEYS[-1][0]
bpy.ops.mesh.primitive_cube_add(size=0.2)
cube = bpy.context.active_object
cube.name = "Mass"
for frame, z in KEYS:
    cube.location = (0.0, 0.0, z)
    cube.keyframe_insert("location", frame=frame)
options = {"filepath": path, "export_format": "GLB"}
if mode == "keys":
    options["export_force_sampling"] = False
elif mode != "sampled":
    sys.exit(2)
if "FINISHED" not in bpy.ops.export_scene.gltf(**options):
    sys.exit(2)

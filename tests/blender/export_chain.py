# Rigs a tail in Blender as an artist would and exports it with Blender's own glTF exporter, headless:
#   blender -b --factory-startup --python-exit-code 2 --python export_chain.py -- OUT.glb
# An armature of four connected bones "Tail0" .. "Tail3" hanging 0.3 m each from 2 m up; the root bone's
# location keyed on frames 1, 13, 25, 37, 49 (24 fps) sideways by 0, 0.1, -0.06, 0.04, 0 (the bone's own
# axes), the rest unkeyed. Exported with its keyframes as keys (export_force_sampling=False).
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = 24
scene.frame_start, scene.frame_end = 1, 49
bpy.ops.object.armature_add()
armature = bpy.context.active_object
bpy.ops.object.mode_set(mode="EDIT")
bones = armature.data.edit_bones
previous = bones[0]
previous.name, previous.head, previous.tail = "Tail0", (0, 0, 2.0), (0, 0, 1.7)
for i in range(1, 4):
    bone = bones.new("Tail%d" % i)
    bone.head, bone.tail = previous.tail, (0, 0, previous.tail[2] - 0.3)
    bone.parent, bone.use_connect = previous, True
    previous = bone
bpy.ops.object.mode_set(mode="POSE")
root = armature.pose.bones["Tail0"]
for frame, x in [(1, 0.0), (13, 0.1), (25, -0.06), (37, 0.04), (49, 0.0)]:
    root.location = (x, 0.0, 0.0)
    root.keyframe_insert("location", frame=frame)
bpy.ops.object.mode_set(mode="OBJECT")
if "FINISHED" not in bpy.ops.export_scene.gltf(filepath=argv[0], export_format="GLB", export_force_sampling=False):
    sys.exit(2)

# Plays a glTF file in Blender (its bundled glTF importer, headless) and prints, for each sample time, every
# imported object's local position, rotation, scale and morph weights in glTF's axes, as JSON on stdout
# after a "PINNBAKE_JSON " prefix (Blender prints its own lines around it):
#   blender -b --factory-startup --python-exit-code 2 --python playback.py -- FILE T0,T1,... [ANIMATION]
#   -> {"fps": 24, "times": [...], "nodes": {"<node index>": {"translation": [[x,y,z], ...],
#       "rotation": [[x,y,z,w], ...], "scale": [[x,y,z], ...], "weights": [[...], ...]}}}
# Blender plays the file's first animation as an artist opens it (the importer makes it the active action
# and stashes the others as muted NLA tracks named after their animation), from frame t * fps. ANIMATION
# (a glTF animation index, default 0) plays another: its NLA track's actions made active, as the importer's
# own restore_animation does. The local transform is read from the evaluated world matrices (the parent's
# inverse times the child's), converted back from Blender's Z-up to glTF's Y-up, so the importer's own axis
# conversions are undone rather than trusted.
import json
import math
import sys

import bpy
import numpy
from mathutils import Matrix

# Debian 12's Blender 3.4 importer still uses numpy.bool, which Debian 12's numpy 1.24 no longer has (it was
# an alias of the builtin bool): without the alias every import of a mesh fails.
if "bool" not in numpy.__dict__:
    numpy.bool = bool

argv = sys.argv[sys.argv.index("--") + 1:]
path = argv[0]
times = [float(s) for s in argv[1].split(",") if s] if len(argv) > 1 else []
animation = int(argv[2]) if len(argv) > 2 else 0

# The importer's own model of the file: which object or bone each glTF node became and the axis correction
# it gave it. It names objects after their node, mesh or index (renaming duplicates) and turns joints into
# bones along their own axes, so neither names nor matrices map back without it.
from io_scene_gltf2.blender.imp.gltf2_blender_animation import BlenderAnimation
from io_scene_gltf2.blender.imp.gltf2_blender_gltf import BlenderGlTF
from io_scene_gltf2.blender.imp.gltf2_blender_vnode import VNode

imported = []
create = BlenderGlTF.create


def recorded(gltf):
    imported.append(gltf)
    return create(gltf)


bpy.ops.wm.read_factory_settings(use_empty=True)
BlenderGlTF.create = staticmethod(recorded)
result = bpy.ops.import_scene.gltf(filepath=path)
if "FINISHED" not in result or not imported:
    sys.exit(2)
gltf = imported[0]
if animation != 0:
    if animation >= len(gltf.data.animations or []):
        sys.exit(2)
    BlenderAnimation.restore_animation(gltf, gltf.data.animations[animation].track_name)
scene = bpy.context.scene
fps = scene.render.fps / scene.render.fps_base

# glTF (Y up) to Blender (Z up): x -> x, y -> z, z -> -y.
to_blender = Matrix(((1, 0, 0, 0), (0, 0, -1, 0), (0, 1, 0, 0), (0, 0, 0, 1)))
to_gltf = to_blender.inverted()

parent_of = {}
for i, node in enumerate(gltf.data.nodes):
    for child in node.children or []:
        parent_of[child] = i
nodes = [i for i in gltf.vnodes if isinstance(i, int) and gltf.vnodes[i].type in (VNode.Object, VNode.Bone)]


def world(i):
    """Node i's evaluated world matrix in glTF's axes: Blender's frame of it, less the importer's correction."""
    v = gltf.vnodes[i]
    if v.type == VNode.Bone:
        arma = gltf.vnodes[v.bone_arma].blender_object
        frame = arma.matrix_world @ arma.pose.bones[v.blender_bone_name].matrix
    else:
        frame = v.blender_object.matrix_world
    return to_gltf @ frame @ v.rotation_before.to_matrix().to_4x4().inverted() @ to_blender


out = {str(i): {"translation": [], "rotation": [], "scale": [], "weights": []} for i in nodes}
for t in times:
    frame = t * fps
    whole = math.floor(frame)
    scene.frame_set(int(whole), subframe=frame - whole)
    worlds = {i: world(i) for i in nodes}
    for i in nodes:
        parent = worlds.get(parent_of.get(i), Matrix.Identity(4))
        loc, rot, scale = (parent.inverted() @ worlds[i]).decompose()
        entry = out[str(i)]
        entry["translation"].append(list(loc))
        entry["rotation"].append([rot.x, rot.y, rot.z, rot.w])
        entry["scale"].append(list(scale))
        v = gltf.vnodes[i]
        obj = v.blender_object if v.type == VNode.Object else None
        keys = obj.data.shape_keys.key_blocks if obj and obj.type == "MESH" and obj.data.shape_keys else []
        entry["weights"].append([k.value for k in list(keys)[1:]])
print("PINNBAKE_JSON " + json.dumps({"fps": fps, "times": times, "nodes": out}))

# Plays a glTF file in Blender (its bundled glTF importer, headless) and prints, for each sample time, every
# imported object's local position, rotation, scale and morph weights in glTF's axes, as JSON on stdout
# after a "PINNBAKE_JSON " prefix (Blender prints its own lines around it):
#   blender -b --factory-startup --python-exit-code 2 --python playback.py -- FILE T0,T1,...
#   -> {"fps": 24, "times": [...], "nodes": {"<node index>": {"translation": [[x,y,z], ...],
#       "rotation": [[x,y,z,w], ...], "scale": [[x,y,z], ...], "weights": [[...], ...]}}}
# Blender plays the file's first animation (the importer makes it the active action and stashes the others
# muted), from frame t * fps, as an artist opens it. The local transform is read from the evaluated world
# matrices (the parent's inverse times the child's), converted back from Blender's Z-up to glTF's Y-up, so the
# importer's own axis conversions are undone rather than trusted.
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

# The glTF node index of each object the importer makes: it names objects after their node, mesh or index,
# renaming duplicates, so names cannot be mapped back. Objects are made in one place (a node's "vnode" id is
# its index; the importer's own extra nodes have string ids).
from io_scene_gltf2.blender.imp.gltf2_blender_node import BlenderNode

node_objects = {}
make_object = BlenderNode.create_object


def recorded(gltf, vnode_id):
    obj = make_object(gltf, vnode_id)
    if isinstance(vnode_id, int):
        node_objects[vnode_id] = obj
    return obj


bpy.ops.wm.read_factory_settings(use_empty=True)
BlenderNode.create_object = staticmethod(recorded)
result = bpy.ops.import_scene.gltf(filepath=path)
if "FINISHED" not in result:
    sys.exit(2)
scene = bpy.context.scene
fps = scene.render.fps / scene.render.fps_base

# glTF (Y up) to Blender (Z up): x -> x, y -> z, z -> -y.
to_blender = Matrix(((1, 0, 0, 0), (0, 0, -1, 0), (0, 1, 0, 0), (0, 0, 0, 1)))
to_gltf = to_blender.inverted()

out = {str(i): {"translation": [], "rotation": [], "scale": [], "weights": []} for i in node_objects}
for t in times:
    frame = t * fps
    whole = math.floor(frame)
    scene.frame_set(int(whole), subframe=frame - whole)
    for i, o in node_objects.items():
        world = to_gltf @ o.matrix_world @ to_blender
        parent = to_gltf @ o.parent.matrix_world @ to_blender if o.parent else Matrix.Identity(4)
        loc, rot, scale = (parent.inverted() @ world).decompose()
        entry = out[str(i)]
        entry["translation"].append(list(loc))
        entry["rotation"].append([rot.x, rot.y, rot.z, rot.w])
        entry["scale"].append(list(scale))
        keys = o.data.shape_keys.key_blocks if o.type == "MESH" and o.data.shape_keys else []
        entry["weights"].append([k.value for k in list(keys)[1:]])
print("PINNBAKE_JSON " + json.dumps({"fps": fps, "times": times, "nodes": out}))

"""Run inside Blender: blender -b --factory-startup --python blender_check.py -- SPEC.json

SPEC (written by test_blender.py from thaw.read_frame) names the add-on's folder, the
run, the frames to check with their expected vertex data, and the PNG to render. Exits
non-zero on the first mismatch."""

import json
import math
import sys

import bpy
import numpy as np


def fail(msg):
    print(f"FAIL: {msg}", flush=True)
    sys.exit(1)


spec = json.load(open(sys.argv[sys.argv.index("--") + 1]))
sys.path.insert(0, spec["addon_parent"])
import thaw_blender  # noqa: E402

thaw_blender.register()
# A factory-startup scene has a cube, a camera and a light: keep only ours.
for o in list(bpy.data.objects):
    bpy.data.objects.remove(o)

scene = bpy.context.scene
res = bpy.ops.import_scene.thaw(directory=spec["run"], source="PARTICLES")
if res != {"FINISHED"}:
    fail(f"import returned {res}")
obj = [o for o in scene.objects if "thaw_dir" in o][0]
if scene.render.fps / scene.render.fps_base != spec["frame_rate"]:
    fail(f"fps {scene.render.fps}/{scene.render.fps_base}, expected {spec['frame_rate']}")
if (scene.frame_start, scene.frame_end) != (1, spec["frames"]):
    fail(f"frame range {scene.frame_start}..{scene.frame_end}, expected 1..{spec['frames']}")
up = obj.matrix_world.to_3x3() @ __import__("mathutils").Vector((0.0, 1.0, 0.0))
if (up - __import__("mathutils").Vector((0.0, 0.0, 1.0))).length > 1e-6:
    fail(f"thaw's +Y maps to {tuple(up)}, not Blender's +Z")


def attr(mesh, name, width=1):
    a = mesh.attributes[name]
    n = len(a.data)
    out = np.empty(n * width, dtype=np.float32)
    a.data.foreach_get("vector" if width == 3 else "value", out)
    return out.reshape(n, width) if width == 3 else out


for check in spec["checks"]:
    scene.frame_set(check["thaw_frame"] + 1)
    mesh = obj.data
    n = len(mesh.vertices)
    if n != check["count"]:
        fail(f"thaw frame {check['thaw_frame']}: {n} vertices, the PLY has {check['count']}")
    co = np.empty(3 * n, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    if not np.array_equal(co.reshape(n, 3), np.array(check["positions"], np.float32)):
        fail(f"thaw frame {check['thaw_frame']}: positions differ from the PLY")
    for name in ["temperature", "phase", "beta"]:
        if not np.array_equal(attr(mesh, name), np.array(check[name], np.float32)):
            fail(f"thaw frame {check['thaw_frame']}: attribute {name} differs from the PLY")
    if not np.array_equal(attr(mesh, "velocity", 3), np.array(check["velocity"], np.float32)):
        fail(f"thaw frame {check['thaw_frame']}: attribute velocity differs from the PLY")
    print(f"ok: thaw frame {check['thaw_frame']} at Blender frame {scene.frame_current}: {n} points", flush=True)

if spec.get("surfaces"):
    res = bpy.ops.import_scene.thaw(directory=spec["run"], source="SURFACES", color_by="TEMPERATURE")
    surf = [o for o in scene.objects if o.get("thaw_source") == "SURFACES"][0]
    for check in spec["surfaces"]:
        scene.frame_set(check["thaw_frame"] + 1)
        nv, nf = len(surf.data.vertices), len(surf.data.polygons)
        if (nv, nf) != (check["vertices"], check["faces"]):
            fail(f"surfaces of thaw frame {check['thaw_frame']}: {nv} vertices, {nf} faces; expected {check['vertices']}, {check['faces']}")
        print(f"ok: surfaces of thaw frame {check['thaw_frame']}: {nv} vertices, {nf} faces", flush=True)
    surf.hide_render = True

# One frame with Cycles, small and quick.
scene.frame_set(spec["render_frame"] + 1)
cam_data = bpy.data.cameras.new("cam")
cam = bpy.data.objects.new("cam", cam_data)
scene.collection.objects.link(cam)
target = spec["look_at"]  # Blender coordinates
cam.location = (target[0] + 0.12, target[1] - 0.16, target[2] + 0.10)
direction = __import__("mathutils").Vector(target) - cam.location
cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
scene.camera = cam
sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
sun.data.energy = 4.0
sun.rotation_euler = (math.radians(40), 0.0, math.radians(30))
scene.collection.objects.link(sun)
world = bpy.data.worlds.new("w")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.02, 0.02, 0.02, 1.0)
scene.world = world
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 8
scene.cycles.use_denoising = False  # Debian's Blender is built without OpenImageDenoise
scene.render.resolution_x, scene.render.resolution_y = 320, 240
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "PNG"
scene.render.filepath = spec["png"]
bpy.ops.render.render(write_still=True)
print(f"ok: rendered {spec['png']}", flush=True)
sys.exit(0)

"""Import a thaw run into Blender: File > Import > thaw run.

One object whose mesh follows the timeline: at Blender frame f it holds thaw frame f - 1,
read from the run's folder when the frame changes (a large run is never loaded whole).
The particle frames become points with `temperature`, `phase`, `beta` and `velocity`
attributes (drawn as spheres by a geometry-nodes modifier); where `thaw surface` wrote
surfaces/, the water and ice meshes can be loaded instead (`phase` 2 on water, 0 on ice).
thaw's Y up becomes Blender's Z up by the object's rotation.
"""

bl_info = {
    "name": "thaw run importer",
    "author": "thaw",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > thaw run",
    "description": "Play a thaw run (particle frames or surface meshes) on the timeline",
    "category": "Import-Export",
}

import json
import math
import os
import re

import bpy
import numpy as np
from bpy.app.handlers import persistent
from bpy.props import EnumProperty, StringProperty

from .ply import read_ply

PHASE_COLORS = [  # ice, snow, water, rigid
    (0.70, 0.88, 1.00, 1.0),
    (0.95, 0.95, 0.97, 1.0),
    (0.05, 0.30, 0.85, 1.0),
    (0.45, 0.45, 0.45, 1.0),
]


def _frames_in(folder, prefix):
    """Sorted frame numbers of `folder/PREFIX_NNNNN.ply`."""
    pat = re.compile(re.escape(prefix) + r"_(\d{5,})\.ply$")
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    return sorted(int(m.group(1)) for m in map(pat.match, names) if m)


def run_frames(directory, source):
    if source == "SURFACES":
        folder = os.path.join(directory, "surfaces")
        return sorted(set(_frames_in(folder, "water")) | set(_frames_in(folder, "ice")))
    return _frames_in(os.path.join(directory, "frames"), "particles")


def _scene_value(directory, key):
    """A number from the run's scene.toml (`key = value` in [simulation]), or None."""
    try:
        with open(os.path.join(directory, "scene.toml"), encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return None
    m = re.search(r"^\s*" + re.escape(key) + r"\s*=\s*([0-9.eE+-]+)", text, re.M)
    return float(m.group(1)) if m else None


def frame_rate(directory):
    """Frames per simulated second: run.json's `frame_rate`, else scene.toml's."""
    try:
        with open(os.path.join(directory, "run.json"), encoding="utf-8") as f:
            rate = json.load(f).get("frame_rate")
        if rate:
            return float(rate)
    except (OSError, ValueError):
        pass
    return _scene_value(directory, "frame_rate") or 10.0


def load_frame(directory, source, n):
    """(positions (N,3), faces or None, attributes dict) of thaw frame n."""
    if source == "SURFACES":
        parts, faces, offset = [], [], 0
        for kind, phase in (("water", 2.0), ("ice", 0.0)):
            path = os.path.join(directory, "surfaces", f"{kind}_{n:05d}.ply")
            if not os.path.exists(path):
                continue
            v, f, _ = read_ply(path)
            pos = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)
            parts.append((pos, v["temperature"].astype(np.float32), np.full(len(pos), phase, np.float32)))
            if f is not None:
                faces.append(f + offset)
            offset += len(pos)
        if not parts:
            return np.zeros((0, 3), np.float32), None, {}
        pos = np.concatenate([p[0] for p in parts])
        attrs = {"temperature": np.concatenate([p[1] for p in parts]), "phase": np.concatenate([p[2] for p in parts])}
        return pos, (np.concatenate(faces) if faces else None), attrs
    v, _, _ = read_ply(os.path.join(directory, "frames", f"particles_{n:05d}.ply"))
    pos = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float32)
    attrs = {
        "temperature": v["temperature"].astype(np.float32),
        "phase": v["phase"].astype(np.float32),
        "beta": v["beta"].astype(np.float32),
        "velocity": np.stack([v["vx"], v["vy"], v["vz"]], axis=1).astype(np.float32),
        "particle_id": v["id"].astype(np.int32),
    }
    return pos, None, attrs


def fill_mesh(mesh, pos, faces, attrs):
    """Replace `mesh`'s geometry and attributes (frames change length: particles leave)."""
    mesh.clear_geometry()
    for name in list(mesh.attributes.keys()):
        if name in attrs:
            mesh.attributes.remove(mesh.attributes[name])
    mesh.vertices.add(len(pos))
    mesh.vertices.foreach_set("co", pos.ravel())
    if faces is not None and len(faces):
        nf = len(faces)
        mesh.loops.add(3 * nf)
        mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
        mesh.polygons.add(nf)
        mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * nf, 3, dtype=np.int32))
        try:  # read-only from Blender 4.0 on, where loop_start alone sets it
            mesh.polygons.foreach_set("loop_total", np.full(nf, 3, dtype=np.int32))
        except (AttributeError, RuntimeError, TypeError):
            pass
    for name, values in attrs.items():
        if values.ndim == 2:
            a = mesh.attributes.new(name, "FLOAT_VECTOR", "POINT")
            a.data.foreach_set("vector", values.ravel())
        elif values.dtype == np.int32:
            a = mesh.attributes.new(name, "INT", "POINT")
            a.data.foreach_set("value", values)
        else:
            a = mesh.attributes.new(name, "FLOAT", "POINT")
            a.data.foreach_set("value", values)
    mesh.update()


def update_object(obj, blender_frame):
    directory, source = obj["thaw_dir"], obj["thaw_source"]
    frames = run_frames(directory, source)
    if not frames:
        return
    n = min(max(blender_frame - 1, frames[0]), frames[-1])
    if n not in frames:  # a surface frame that was not meshed: the one before
        n = max(f for f in frames if f <= n)
    if obj.get("thaw_frame") == n and len(obj.data.vertices):
        return
    pos, faces, attrs = load_frame(directory, source, n)
    fill_mesh(obj.data, pos, faces, attrs)
    obj["thaw_frame"] = n


@persistent
def on_frame_change(scene, *args):
    for obj in scene.objects:
        if "thaw_dir" in obj and obj.type == "MESH":
            update_object(obj, scene.frame_current)


def _socket(group, name, in_out, kind):
    if hasattr(group, "interface"):  # Blender 4.0 and newer
        group.interface.new_socket(name=name, in_out=in_out, socket_type=kind)
    elif in_out == "INPUT":
        group.inputs.new(kind, name)
    else:
        group.outputs.new(kind, name)


def make_material(color_by):
    name = f"thaw {color_by.lower()}"
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    attr = nt.nodes.new("ShaderNodeAttribute")
    ramp = nt.nodes.new("ShaderNodeValToRGB")
    scale = nt.nodes.new("ShaderNodeMapRange")
    els = ramp.color_ramp.elements
    if color_by == "PHASE":
        attr.attribute_name = "phase"
        scale.inputs["From Min"].default_value, scale.inputs["From Max"].default_value = 0.0, 3.0
        ramp.color_ramp.interpolation = "CONSTANT"
        els[0].position, els[0].color = 0.0, PHASE_COLORS[0]
        els[1].position, els[1].color = 0.3, PHASE_COLORS[1]
        for pos, col in ((0.6, PHASE_COLORS[2]), (0.9, PHASE_COLORS[3])):
            e = els.new(pos)
            e.color = col
    else:
        attr.attribute_name = "temperature"
        # -20 °C to 30 °C, blue to red
        scale.inputs["From Min"].default_value, scale.inputs["From Max"].default_value = 253.15, 303.15
        els[0].color, els[1].color = (0.05, 0.2, 1.0, 1.0), (1.0, 0.15, 0.05, 1.0)
        mid = els.new(0.4)
        mid.color = (0.9, 0.9, 0.9, 1.0)
    nt.links.new(attr.outputs["Fac"], scale.inputs["Value"])
    nt.links.new(scale.outputs["Result"], ramp.inputs["Fac"])
    nt.links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.35
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def points_modifier(obj, radius, mat):
    """Geometry nodes: the mesh's vertices as spheres of `radius`, with the material."""
    group = bpy.data.node_groups.new("thaw points", "GeometryNodeTree")
    _socket(group, "Geometry", "INPUT", "NodeSocketGeometry")
    _socket(group, "Geometry", "OUTPUT", "NodeSocketGeometry")
    gin = group.nodes.new("NodeGroupInput")
    gout = group.nodes.new("NodeGroupOutput")
    pts = group.nodes.new("GeometryNodeMeshToPoints")
    pts.inputs["Radius"].default_value = radius
    setm = group.nodes.new("GeometryNodeSetMaterial")
    setm.inputs["Material"].default_value = mat
    group.links.new(gin.outputs[0], pts.inputs["Mesh"])
    group.links.new(pts.outputs["Points"], setm.inputs["Geometry"])
    group.links.new(setm.outputs["Geometry"], gout.inputs[0])
    mod = obj.modifiers.new("thaw points", "NODES")
    mod.node_group = group
    return mod


def import_run(context, directory, source="AUTO", color_by="PHASE"):
    directory = os.path.abspath(bpy.path.abspath(directory))
    if source == "AUTO":
        source = "SURFACES" if run_frames(directory, "SURFACES") else "PARTICLES"
    frames = run_frames(directory, source)
    if not frames:
        raise ValueError(f"{directory} holds no thaw frames (frames/particles_NNNNN.ply or surfaces/)")
    name = os.path.basename(directory.rstrip(os.sep)) or "thaw"
    mesh = bpy.data.meshes.new(f"thaw {name}")
    obj = bpy.data.objects.new(f"thaw {name}", mesh)
    context.collection.objects.link(obj)
    obj["thaw_dir"] = directory
    obj["thaw_source"] = source
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)  # thaw's Y up is Blender's Z up
    mat = make_material(color_by)
    if source == "PARTICLES":
        spacing = _scene_value(directory, "particle_spacing") or 0.01
        points_modifier(obj, 0.5 * spacing, mat)
    else:
        mesh.materials.append(mat)
    scene = context.scene
    rate = frame_rate(directory)
    scene.render.fps = max(1, round(rate))
    scene.render.fps_base = scene.render.fps / rate
    scene.frame_start = 1
    scene.frame_end = frames[-1] + 1
    if on_frame_change not in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.append(on_frame_change)
    update_object(obj, scene.frame_current)
    return obj


class IMPORT_SCENE_OT_thaw(bpy.types.Operator):
    """Import a thaw run folder: its frames play on the timeline"""

    bl_idname = "import_scene.thaw"
    bl_label = "Import thaw run"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Run folder", subtype="DIR_PATH")
    filter_folder: bpy.props.BoolProperty(default=True, options={"HIDDEN"})
    source: EnumProperty(
        name="Load",
        items=[
            ("AUTO", "Automatic", "Surface meshes where thaw surface wrote them, else particles"),
            ("PARTICLES", "Particles", "frames/particles_NNNNN.ply as points"),
            ("SURFACES", "Surfaces", "surfaces/water_NNNNN.ply and ice_NNNNN.ply as meshes"),
        ],
        default="AUTO",
    )
    color_by: EnumProperty(
        name="Colour by",
        items=[("PHASE", "Phase", "ice, snow, water, rigid"), ("TEMPERATURE", "Temperature", "-20 to 30 °C")],
        default="PHASE",
    )

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            obj = import_run(context, self.directory, self.source, self.color_by)
        except (OSError, ValueError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"thaw: {obj.name}, {context.scene.frame_end} frames")
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(IMPORT_SCENE_OT_thaw.bl_idname, text="thaw run")


def register():
    bpy.utils.register_class(IMPORT_SCENE_OT_thaw)
    bpy.types.TOPBAR_MT_file_import.append(menu_import)
    if on_frame_change not in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.append(on_frame_change)


def unregister():
    if on_frame_change in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.remove(on_frame_change)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    bpy.utils.unregister_class(IMPORT_SCENE_OT_thaw)

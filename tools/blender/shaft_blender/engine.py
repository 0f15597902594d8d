"""The `SHAFT` render engine: F12 and `blender -b shot.blend -f N` render the scene's dust
with shaft, in Blender's process through the `shaft` Python module.

A render converts the scene as the render's depsgraph has it at that frame with the
exporter's rules (docs/blender.md "What is exported": camera, lights, meshes as occluders and
receivers, the volume object's .vdb, for a sequence the frame's file), applies the panel's
properties (scene.shaft_model_knobs, scene.shaft_render_knobs: the ones the user set) as `--set`
overrides, renders, and writes the render result's passes:
  Combined  shaft's beauty (RGBA)
  Io, Is    the dust's two terms (RGB)
  Depth     Blender's Z: the distance of the first surface along the camera's viewing axis
            (Cycles' Depth pass), 1e10 where the ray hits nothing (as Cycles writes).
The meshes go to OBJ files in a temporary folder (shaft reads geometry from files); the scene
itself stays a dict. Without the module (not importable, nor under $SHAFT_BUILD_DIR/python or
the add-on's "shaft build folder"), the engine runs `shaft-render` as a subprocess on the
same scene and reads its EXR (needs OpenImageIO); without either it fails with a report.
Any failure is one line in Blender's report and a failed render.
"""

import atexit
import math
import os
import shutil
import subprocess
import sys
import tempfile

import bpy
import numpy as np

from . import exporter
from . import schema_props

NO_HIT_Z = 1.0e10  # Cycles' Depth where a ray hits nothing


# What the module keeps between renders of a Blender scene (by name): the folder of its OBJ
# files, the shaft Scene and its Renderer (grids, Embree geometry, shadow maps). The next
# render applies the changed keys to that Scene, so a model knob or a camera move re-renders
# from the kept grids and geometry (docs/python.md "What a change keeps").
_sessions = {}
last_rebuilt = None  # frame.stats["rebuilt"] of the last module render (tests, the status line)


def clear_sessions():
    for entry in _sessions.values():
        shutil.rmtree(entry["dir"], ignore_errors=True)
    _sessions.clear()


atexit.register(clear_sessions)


class RenderFailure(Exception):
    """A render that cannot be made; the message is the one line of Blender's report."""


class _Stop(Exception):
    """Raised from the progress callback when Blender asks the render to stop."""


def _build_dirs():
    dirs = []
    env = os.environ.get("SHAFT_BUILD_DIR")
    if env:
        dirs.append(env)
    try:
        prefs = bpy.context.preferences.addons[__package__].preferences
        if prefs and prefs.build_dir:
            dirs.append(bpy.path.abspath(prefs.build_dir))
    except (KeyError, AttributeError):
        pass
    return dirs


def find_module():
    """The `shaft` module, or None. SHAFT_BLENDER_NO_MODULE=1 pretends it is missing (tests
    of the subprocess path)."""
    if os.environ.get("SHAFT_BLENDER_NO_MODULE") == "1":
        return None
    try:
        import shaft
        return shaft
    except ImportError:
        pass
    for d in _build_dirs():
        p = os.path.join(d, "python")
        if os.path.isdir(os.path.join(p, "shaft")) and p not in sys.path:
            sys.path.insert(0, p)
            try:
                import shaft
                return shaft
            except ImportError:
                sys.path.remove(p)
    return None


def find_render_tool():
    for d in _build_dirs():
        p = os.path.join(d, "shaft-render")
        if os.access(p, os.X_OK):
            return p
    return shutil.which("shaft-render")


def camera_z(cam, depth):
    """Blender's Z (distance along the viewing axis) from shaft's depth (distance along the
    ray through the pixel centre; docs/blender.md "Depth")."""
    w, h = cam["resolution"]
    t = math.tan(math.radians(cam["fov"]) / 2)
    aspect = w * cam.get("pixel_aspect", 1.0) / h
    xs = (2 * (np.arange(w) + 0.5) / w - 1) * t * aspect
    ys = (1 - 2 * (np.arange(h) + 0.5) / h) * t
    # d . f for the unit ray d through the pixel: f + xs r + ys u (f, r, u the camera's
    # orthonormal frame) has length sqrt(1 + xs² + ys²).
    cosine = 1.0 / np.sqrt(1.0 + xs[None, :] ** 2 + ys[:, None] ** 2)
    z = depth.astype(np.float64) * cosine
    return np.where(np.isfinite(depth), z, NO_HIT_Z).astype(np.float32)


def _read_exr_layers(path):
    try:
        import OpenImageIO as oiio
    except ImportError:
        raise RenderFailure("the shaft module is not importable and OpenImageIO is missing to read shaft-render's "
                            "EXR: build shaft with the module (docs/python.md) or install python3-openimageio")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RenderFailure("cannot read %s: %s" % (path, oiio.geterror()))
    spec = inp.spec()
    data = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float")).reshape(spec.height, spec.width, spec.nchannels)
    inp.close()
    ch = {n: data[:, :, i] for i, n in enumerate(spec.channelnames)}

    def stack(*names):
        return np.stack([ch[n] for n in names], axis=2)
    return {"beauty": stack("R", "G", "B", "A"), "io": stack("Io.R", "Io.G", "Io.B"),
            "is": stack("Is.R", "Is.G", "Is.B"), "depth": ch["depth.Z"]}


class ShaftRenderEngine(bpy.types.RenderEngine):
    bl_idname = "SHAFT"
    bl_label = "shaft"
    bl_use_postprocess = True
    bl_use_preview = False

    def update_render_passes(self, scene=None, renderlayer=None):
        self.register_pass(scene, renderlayer, "Combined", 4, "RGBA", "COLOR")
        self.register_pass(scene, renderlayer, "Io", 3, "RGB", "COLOR")
        self.register_pass(scene, renderlayer, "Is", 3, "RGB", "COLOR")
        self.register_pass(scene, renderlayer, "Depth", 1, "Z", "VALUE")

    def render(self, depsgraph):
        try:
            layers = self.render_layers(depsgraph)
        except _Stop:
            return
        except RenderFailure as e:
            self.fail(str(e))
            return
        except exporter.ExportError as e:
            self.fail(str(e))
            return
        except BaseException as e:  # the module's errors, and anything unforeseen: a report, never a crash
            if type(e).__name__ == "Cancelled":
                return
            self.fail(str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__)
            return
        self.write_result(layers)

    def fail(self, message):
        self.report({"ERROR"}, "shaft: " + message)

    def progress(self, phase, done, total):
        if total:
            self.update_progress(min(1.0, done / total))
        self.update_stats("shaft", "%s %d/%d" % (phase, done, total))
        if self.test_break():
            raise _Stop()

    def render_layers(self, depsgraph):
        """{beauty, io, is, depth} arrays (top row first) of the depsgraph's frame."""
        scene = depsgraph.scene
        shaft = find_module()
        entry = _sessions.get(scene.name) if shaft is not None else None
        if entry is None or not os.path.isdir(entry["dir"]):
            entry = {"dir": tempfile.mkdtemp(prefix="shaft_render_", dir=bpy.app.tempdir or None)}
        tmp = entry["dir"]
        try:
            scene_path = os.path.join(tmp, "scene.json")
            doc = exporter._Exporter(scene, depsgraph, scene_path, False, lambda m: None, animation=False,
                                     absolute_paths=True, refuse_hint="", keep_identical=True).run()
            w, h = doc["camera"]["resolution"]
            if (w, h) != (self.resolution_x, self.resolution_y):
                raise RenderFailure("render size %dx%d differs from the camera's %dx%d (a border or region render: "
                                    "shaft renders whole frames)" % (self.resolution_x, self.resolution_y, w, h))
            sets = []
            for attr in ("shaft_model_knobs", "shaft_render_knobs"):
                group = getattr(scene, attr, None)
                if group is not None and hasattr(group, "shaft_keys"):
                    sets += schema_props.overrides(group)
            threads = scene.render.threads if scene.render.threads_mode == "FIXED" else None
            if shaft is not None:
                layers = self.render_module(shaft, entry, doc, sets, threads)
                _sessions[scene.name] = entry
            else:
                layers = self.render_subprocess(scene_path, sets, threads, tmp)
            layers["depth"] = camera_z(doc["camera"], layers["depth"])
            return layers
        except BaseException:
            _sessions.pop(scene.name, None)
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        finally:
            if shaft is None:
                shutil.rmtree(tmp, ignore_errors=True)

    def render_module(self, shaft, entry, doc, sets, threads):
        global last_rebuilt
        new = shaft.Scene(doc, overrides=sets, base_dir=entry["dir"])
        old, renderer = entry.get("scene"), entry.get("renderer")
        if old is not None and set(old.keys()) == set(new.keys()) and old["render.preset"] == new["render.preset"]:
            changes = {k: new[k] for k in new.keys() if new[k] != old[k]}
            if changes:
                old.update(changes)
        else:
            renderer = shaft.Renderer(new, threads=threads)
            entry["scene"], entry["renderer"] = new, renderer
        renderer.threads = threads
        renderer.progress = self.progress
        try:
            frame = renderer.render()
        finally:
            renderer.progress = None  # this engine object goes away after the render
        last_rebuilt = dict(frame.stats.get("rebuilt", {}))
        self.update_stats("shaft", "rebuilt: %s" % (", ".join(k for k, v in last_rebuilt.items() if v) or "nothing"))
        return {"beauty": np.array(frame.beauty), "io": np.array(frame.io), "is": np.array(frame.is_),
                "depth": np.array(frame.depth)}

    @staticmethod
    def render_subprocess(scene_path, sets, threads, tmp):
        tool = find_render_tool()
        if tool is None:
            raise RenderFailure("neither the shaft Python module nor shaft-render found: set the add-on's "
                                "shaft build folder (or $SHAFT_BUILD_DIR), or put shaft-render on PATH")
        out = os.path.join(tmp, "dust.exr")
        cmd = [tool, scene_path, "-o", out, "--quiet"]
        if threads:
            cmd += ["--threads", str(threads)]
        for s in sets:
            cmd += ["--set", s]
        r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if r.returncode != 0:
            lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
            msg = lines[0] if lines else "exit status %d" % r.returncode
            raise RenderFailure(msg.replace("shaft-render: error: ", ""))
        return _read_exr_layers(out)

    def write_result(self, layers):
        h, w = layers["depth"].shape
        result = self.begin_result(0, 0, w, h)
        passes = result.layers[0].passes

        def put(name, arr):
            rp = next((p for p in passes if p.name == name), None)
            if rp is None:
                return
            a = np.ascontiguousarray(arr[::-1], dtype=np.float32)  # Blender's rows start at the bottom
            rp.rect = a.reshape(h * w, -1)
        put("Combined", layers["beauty"])
        put("Io", layers["io"])
        put("Is", layers["is"])
        put("Depth", layers["depth"])
        self.end_result(result)


class SHAFT_PT_model(bpy.types.Panel):
    """The model's knobs (model.* of the scene schema)."""
    bl_label = "shaft model"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {"SHAFT"}
    group = "shaft_model_knobs"

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        g = getattr(context.scene, self.group, None)
        if g is None or not hasattr(g, "shaft_keys"):
            layout.label(text="the shaft module was not found when the add-on was registered", icon="ERROR")
            return
        for ident in g.shaft_keys:
            layout.prop(g, ident)


class SHAFT_PT_render(SHAFT_PT_model):
    """The render preset and knobs (render.* of the scene schema)."""
    bl_label = "shaft render"
    group = "shaft_render_knobs"


_groups = []


def register():
    bpy.utils.register_class(ShaftRenderEngine)
    shaft = find_module()
    if shaft is not None:
        schema = shaft.scene_schema()
        for name in ("model", "render"):
            cls = schema_props.make_group(bpy, schema, name)
            bpy.utils.register_class(cls)
            setattr(bpy.types.Scene, "shaft_%s_knobs" % name, bpy.props.PointerProperty(type=cls))
            _groups.append((name, cls))
    bpy.utils.register_class(SHAFT_PT_model)
    bpy.utils.register_class(SHAFT_PT_render)
    # Blender's own camera, light and output panels, shown for this engine too.
    for panel in bpy.types.Panel.__subclasses__():
        compat = getattr(panel, "COMPAT_ENGINES", None)
        if isinstance(compat, set) and "BLENDER_RENDER" in compat:
            compat.add("SHAFT")


def unregister():
    for panel in bpy.types.Panel.__subclasses__():
        compat = getattr(panel, "COMPAT_ENGINES", None)
        if isinstance(compat, set) and panel not in (SHAFT_PT_model, SHAFT_PT_render):
            compat.discard("SHAFT")
    bpy.utils.unregister_class(SHAFT_PT_render)
    bpy.utils.unregister_class(SHAFT_PT_model)
    while _groups:
        name, cls = _groups.pop()
        delattr(bpy.types.Scene, "shaft_%s_knobs" % name)
        bpy.utils.unregister_class(cls)
    bpy.utils.unregister_class(ShaftRenderEngine)

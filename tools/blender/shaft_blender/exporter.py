"""Blender scene -> shaft scene (JSON + world-space OBJ files beside it).

What is exported (docs/blender.md has every rule):
  * the scene's active camera (perspective only, no lens shift), its depth of field
    (dof.use_dof: aperture_fstop -> camera.aperture, focus_distance or focus_object ->
    camera.focus_distance) and the scene's motion blur (render.use_motion_blur:
    motion_blur_shutter and Cycles' motion_blur_position -> camera.shutter);
  * lights: SUN -> directional, SPOT -> spot, POINT -> point (AREA lights are refused);
  * visible mesh objects (and curves, text, metaballs: anything that evaluates to a mesh)
    with their modifiers applied, in world space, one OBJ per object and material;
    albedo = the material's base colour; Cycles ray visibility: camera -> `visible`,
    shadow -> `casts_shadow`;
  * one volume: a Volume object (its .vdb, placement) or, failing that, a fluid domain whose
    cache is OpenVDB (the current frame's cache file, placed where the domain is);
  * animation: when the camera, a light or a mesh object is animated (keyframes, drivers,
    constraints or an animated parent), the scene's frame range is sampled at every frame
    (scene.frame_set) and written as linear `keys` (camera.from/to/fov, lights.N.intensity/
    position/direction/color, geometry.N.translate/rotate/scale; runs of identical values
    and linear stretches collapse to their ends). An animated mesh's OBJ is in object space
    and its world matrix becomes the item's transform; its deformation (modifiers, shape
    keys) stays the current frame's. What keys cannot hold (a camera whose roll changes, an
    animated resolution, spot cone or light type, a sheared or mirrored mesh) is refused.
Anything shaft cannot represent is refused with a message naming the object and what to
change, unless `skip_unsupported` is set (then it is skipped with a warning).
"""

import hashlib
import json
import math
import os
import re
import tempfile

import bpy
from mathutils import Euler, Matrix, Vector

from . import convert
from . import keys as shaft_keys
from . import schema_props


class ExportError(Exception):
    """A scene shaft cannot represent; the message names the object and what to do."""


NAME_MAX = 255


def _fit_name(stem, suffix):
    """stem + suffix within NAME_MAX bytes: a long stem is cut and made unique by a hash."""
    if len(os.fsencode(stem + suffix)) <= NAME_MAX:
        return stem + suffix
    digest = hashlib.sha256(os.fsencode(stem)).hexdigest()[:16]
    cut = os.fsencode(stem)[:NAME_MAX - len(os.fsencode(suffix)) - len(digest) - 1].decode("utf-8", "ignore")
    return "%s~%s%s" % (cut, digest, suffix)


def _atomic_write(path, text, keep_identical=False):
    if keep_identical:  # an unchanged file keeps its inode and mtime (the module's renderer then keeps it)
        try:
            with open(path, encoding="utf-8") as f:
                if f.read() == text:
                    return
        except (OSError, UnicodeDecodeError):
            pass
    d = os.path.dirname(os.path.abspath(path))
    # The temporary's name: the file's (cut to leave room for mkstemp's part) so that a
    # leftover is recognisable, never over NAME_MAX.
    prefix = "." + os.fsencode(os.path.basename(path))[:NAME_MAX - 40].decode("utf-8", "ignore") + "."
    try:
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=d)
    except OSError as e:  # the message names the user's file, not the temporary
        raise ExportError("cannot write %s: %s" % (path, e.strerror or e))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise ExportError("cannot write %s: %s" % (path, e.strerror or e))
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _v(x):
    return [float(x[0]), float(x[1]), float(x[2])]


def _safe_name(name):
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._")
    return s or "object"


class _Exporter:
    def __init__(self, scene, depsgraph, out_path, skip_unsupported, log, animation=True, absolute_paths=False,
                 refuse_hint=" (or export with --skip-unsupported)", keep_identical=False):
        self.scene = scene
        self.depsgraph = depsgraph
        self.out_path = os.path.abspath(out_path)
        self.out_dir = os.path.dirname(self.out_path)
        self.stem = os.path.splitext(os.path.basename(self.out_path))[0]
        self.skip = skip_unsupported
        self.log = log
        self.used_names = set()
        self.pending = []  # (path, text) written after everything converted
        self.sample_animation = animation  # False: the depsgraph's frame only (the render engine)
        self.absolute_paths = absolute_paths
        self.refuse_hint = refuse_hint
        self.keep_identical = keep_identical

    def ev(self, ob):
        """`ob` as the depsgraph evaluated it (a render's depsgraph is at the rendered frame)."""
        return ob.evaluated_get(self.depsgraph)

    def refuse(self, what):
        if self.skip:
            self.log("warning: " + what + " (skipped)")
            return
        raise ExportError(what + self.refuse_hint)

    # ---- camera --------------------------------------------------------------------------
    def camera_now(self):
        """The camera at the current frame: (shaft camera dict without up, forward, up)."""
        ob = self.scene.camera
        if ob is None:
            raise ExportError("the scene has no active camera: set one (Scene properties > Camera)")
        cam = self.ev(ob).data
        if cam.type != "PERSP":
            raise ExportError("camera \"%s\": type %s; shaft's camera is a perspective pinhole (set Type to Perspective)"
                              % (ob.name, cam.type))
        if abs(cam.shift_x) > 1e-9 or abs(cam.shift_y) > 1e-9:
            raise ExportError("camera \"%s\": lens shift (%g, %g); shaft's camera has none (set Shift X and Y to 0)"
                              % (ob.name, cam.shift_x, cam.shift_y))
        r = self.scene.render
        w, h = convert.effective_resolution(r.resolution_x, r.resolution_y, r.resolution_percentage)
        fov = convert.blender_vertical_fov(cam.lens, cam.sensor_width, cam.sensor_height, cam.sensor_fit,
                                           w, h, r.pixel_aspect_x, r.pixel_aspect_y)
        m = self.ev(ob).matrix_world
        loc, rot, scale = m.decompose()
        R = rot.to_matrix()
        fwd = R @ Vector((0, 0, -1))
        up = R @ Vector((0, 1, 0))
        out = {"from": _v(loc), "to": _v(loc + fwd), "fov": fov,
               "resolution": [w, h], "pixel_aspect": r.pixel_aspect_x / r.pixel_aspect_y}
        return out, fwd, up

    def camera(self):
        out, fwd, up = self.camera_now()
        out["up"] = _v(up)
        out.update(self.lens_and_shutter(fwd))
        return out

    def lens_and_shutter(self, fwd):
        """Depth of field (camera.aperture, camera.focus_distance) and motion blur
        (camera.shutter) at the current frame, when Blender's are on."""
        ob = self.scene.camera
        cam = self.ev(ob).data
        out = {}
        if cam.dof.use_dof:
            out["aperture"] = convert.fstop_to_aperture(cam.lens, cam.dof.aperture_fstop,
                                                        self.scene.unit_settings.scale_length)
            focus = cam.dof.focus_distance
            if cam.dof.focus_object is not None:  # Cycles: the object's depth along the view
                d = self.ev(cam.dof.focus_object).matrix_world.to_translation() - self.ev(ob).matrix_world.to_translation()
                focus = abs(d.dot(fwd.normalized()))
            out["focus_distance"] = max(float(focus), 1e-6)  # shaft's 0 means "the distance to camera.to"
            if cam.dof.aperture_blades >= 3 or abs(cam.dof.aperture_ratio - 1.0) > 1e-9:
                self.log("warning: camera \"%s\": shaft's aperture is a round disc (aperture blades and ratio "
                         "are not exported)" % ob.name)
        r = self.scene.render
        if r.use_motion_blur:
            shutter = convert.blender_shutter(r.motion_blur_shutter, self.scene.cycles.motion_blur_position)
            if shutter[0] < -1 or shutter[1] > 1:
                raise ExportError("motion blur: shutter %g frames at %s spans [%g, %g]; shaft's camera.shutter lies "
                                  "within [-1, 1] frames (shorten the shutter)"
                                  % (r.motion_blur_shutter, self.scene.cycles.motion_blur_position, *shutter))
            out["shutter"] = shutter
        return out

    # ---- lights --------------------------------------------------------------------------
    def light(self, ob):
        L = self.ev(ob).data
        m = self.ev(ob).matrix_world
        pos = m.to_translation()
        axis = (m.to_3x3() @ Vector((0, 0, -1))).normalized()
        color = _v(L.color)
        if L.type == "POINT":
            out = {"type": "point", "intensity": convert.point_watts_to_intensity(L.energy), "color": color,
                   "position": _v(pos)}
        elif L.type == "SPOT":
            cone, soft = convert.spot_to_shaft(L.spot_size, L.spot_blend)
            if cone > convert.SHAFT_MAX_CONE_DEG:
                raise ExportError("spot light \"%s\": cone of %.1f degrees; shaft takes spots up to %g degrees "
                                  "(Spot Size up to %g degrees), use a point light for wider ones"
                                  % (ob.name, 2 * cone, 2 * convert.SHAFT_MAX_CONE_DEG, 2 * convert.SHAFT_MAX_CONE_DEG))
            out = {"type": "spot", "intensity": convert.point_watts_to_intensity(L.energy), "color": color,
                   "position": _v(pos), "direction": _v(axis), "cone_angle": cone, "soft_edge": min(soft, cone),
                   "axis_cosine": True}  # Cycles 3.4 spots: smoothstep x cos(angle to the axis)
        elif L.type == "SUN":
            out = {"type": "directional", "intensity": convert.sun_strength_to_intensity(L.energy), "color": color,
                   "direction": _v(axis)}
            if "shaft_distance" in ob:
                out["distance"] = float(ob["shaft_distance"])
        else:
            self.refuse("light \"%s\": %s lights have no shaft equivalent (use a point, spot or sun light)"
                        % (ob.name, L.type.lower()))
            return None
        if L.type in ("POINT", "SPOT") and L.shadow_soft_size > 0.05:
            self.log("note: light \"%s\": radius %g is rendered by shaft as a point (sharp shadows)"
                     % (ob.name, L.shadow_soft_size))
        return out

    # ---- meshes --------------------------------------------------------------------------
    @staticmethod
    def albedo(mat):
        if mat is None:
            return [0.8, 0.8, 0.8]  # Blender's default surface
        if mat.use_nodes and mat.node_tree:
            out = next((n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL" and n.is_active_output), None)
            if out is None:
                out = next((n for n in mat.node_tree.nodes if n.type == "OUTPUT_MATERIAL"), None)
            if out and out.inputs["Surface"].is_linked:
                node = out.inputs["Surface"].links[0].from_node
                for key in ("Base Color", "Color"):
                    if key in node.inputs:
                        return [min(1.0, max(0.0, float(c))) for c in node.inputs[key].default_value[:3]]
        return [min(1.0, max(0.0, float(c))) for c in mat.diffuse_color[:3]]

    def obj_path(self, name):
        base = "%s_%s" % (self.stem, _safe_name(name))
        cand, k = _fit_name(base, ".obj"), 1
        while cand in self.used_names:
            k += 1
            cand = _fit_name(base, "_%d.obj" % k)
        self.used_names.add(cand)
        return cand

    def transform(self, ob, prev=None):
        """The item keys translate, rotate (Euler XYZ, degrees) and scale of `ob`'s world
        matrix, as shaft applies them to an OBJ item (scale, rotations about X, Y, Z, then
        translate: Blender's T @ R @ S). `prev`: the previous frame's rotate, kept continuous.
        Shear (a non-uniform scale under a rotated parent) and mirroring are refused."""
        m = self.ev(ob).matrix_world
        loc, rot, scale = m.decompose()
        euler = rot.to_euler("XYZ", Euler([math.radians(a) for a in prev], "XYZ")) if prev else rot.to_euler("XYZ")
        rebuilt = Matrix.LocRotScale(loc, euler, scale)
        size = max(1.0, max(abs(x) for row in m for x in row))
        if m.determinant() <= 0 or max(abs(a - b) for ra, rb in zip(m, rebuilt) for a, b in zip(ra, rb)) > 1e-6 * size:
            raise ExportError("object \"%s\" is animated with a sheared or mirrored transform; shaft keys a mesh's "
                              "translate, rotate and positive scale (apply the parent's scale, or the mirroring)"
                              % ob.name)
        return {"translate": _v(loc), "rotate": [math.degrees(a) for a in euler], "scale": _v(scale)}

    def mesh(self, ob, moving=False):
        """The object's items: its mesh in world space, or (`moving`: its transform is keyed)
        in object space with the current frame's transform on the item."""
        ev = ob.evaluated_get(self.depsgraph)
        me = ev.to_mesh()
        items = []
        try:
            if me is None or len(me.polygons) == 0:
                return items
            mw = Matrix.Identity(4) if moving else ev.matrix_world
            verts = [mw @ v.co for v in me.vertices]
            by_mat = {}
            for p in me.polygons:
                by_mat.setdefault(p.material_index, []).append(p)
            slots = ev.material_slots
            for mi in sorted(by_mat):
                mat = slots[mi].material if mi < len(slots) else None
                polys = by_mat[mi]
                used = sorted({i for p in polys for i in p.vertices})
                remap = {old: new + 1 for new, old in enumerate(used)}
                lines = ["# shaft: exported from Blender object \"%s\"%s, %s space, Z up"
                         % (ob.name, (", material \"%s\"" % mat.name) if mat else "", "object" if moving else "world")]
                lines += ["v %.9g %.9g %.9g" % tuple(verts[i]) for i in used]
                lines += ["f " + " ".join(str(remap[i]) for i in p.vertices) for p in polys]
                name = ob.name if len(by_mat) == 1 else "%s_%s" % (ob.name, mat.name if mat else "default")
                rel = self.obj_path(name)
                self.pending.append((os.path.join(self.out_dir, rel), "\n".join(lines) + "\n"))
                items.append({"type": "obj", "path": rel, "up_axis": "z", "albedo": self.albedo(mat),
                              "casts_shadow": bool(ob.visible_shadow), "visible": bool(ob.visible_camera)})
                if moving:
                    items[-1].update(self.transform(ob))
        finally:
            ev.to_mesh_clear()
        return items

    # ---- volume --------------------------------------------------------------------------
    @staticmethod
    def placement(m, what):
        loc, rot, scale = m.decompose()
        if rot.angle > 1e-6:
            raise ExportError("%s is rotated (%.3g degrees); shaft places a volume by translation and uniform "
                              "scale only (apply the rotation to the grid, or clear it)" % (what, math.degrees(rot.angle)))
        if max(scale) - min(scale) > 1e-6 * max(abs(max(scale)), 1e-30) or min(scale) <= 0:
            raise ExportError("%s has scale (%g, %g, %g); shaft takes a positive uniform scale (make the three equal)"
                              % ((what,) + tuple(scale)))
        return _v(loc), float(scale[0])

    def rel(self, path):
        """A path relative to the scene file where it can be (shaft resolves it from there)."""
        path = os.path.abspath(path)
        if self.absolute_paths:
            return path
        try:
            return os.path.relpath(path, self.out_dir)
        except ValueError:
            return path

    def volume_material(self, ob):
        mat = ob.active_material
        if not (mat and mat.use_nodes and mat.node_tree):
            return {}
        for n in mat.node_tree.nodes:
            if n.type == "PRINCIPLED_VOLUME":
                ds, ab = convert.principled_volume_to_shaft(n.inputs["Density"].default_value,
                                                            n.inputs["Color"].default_value,
                                                            n.inputs["Absorption Color"].default_value)
                return {"density_scale": ds, "absorption": ab, "g": float(n.inputs["Anisotropy"].default_value)}
        return {}

    @staticmethod
    def sequence_file(ob, vol):
        """The file of a volume sequence at the evaluated frame. `grids.frame_filepath` is
        empty until Blender loads the grids (a render's depsgraph has not), so the file is
        made from `grids.frame` (the sequence frame after start, offset and mode) as Blender
        does: the last run of digits of the file name replaced by the frame, zero-padded."""
        if vol.grids.frame_filepath:
            return vol.grids.frame_filepath
        frame = vol.grids.frame
        if frame < 0:
            raise ExportError("volume \"%s\": no file of its sequence at this frame (frames %d-%d; set the "
                              "sequence mode to Extend or Repeat, or change the frame range)"
                              % (ob.name, vol.frame_start, vol.frame_start + vol.frame_duration - 1))
        d, name = os.path.split(vol.filepath)
        m = list(re.finditer(r"\d+", name))
        if not m:
            return vol.filepath
        m = m[-1]
        return os.path.join(d, name[:m.start()] + str(frame).zfill(len(m.group())) + name[m.end():])

    def volume(self, objects):
        vols = [ob for ob in objects if ob.type == "VOLUME"]
        if len(vols) > 1:
            raise ExportError("%d volume objects (%s); a shaft scene has one volume (hide all but one from the render)"
                              % (len(vols), ", ".join('"%s"' % o.name for o in vols)))
        if vols:
            ob = vols[0]
            vol = self.ev(ob).data
            path = vol.filepath
            if vol.is_sequence:
                path = self.sequence_file(ob, vol)
            path = bpy.path.abspath(path)
            if not path:
                raise ExportError("volume \"%s\" has no file (set its OpenVDB file)" % ob.name)
            translate, scale = self.placement(self.ev(ob).matrix_world, "volume \"%s\"" % ob.name)
            out = {"path": self.rel(path), "translate": translate, "scale": scale}
            return out, self.volume_material(ob)
        for ob in objects:
            mod = next((m for m in ob.modifiers if m.type == "FLUID" and m.fluid_type == "DOMAIN"), None)
            if mod is None:
                continue
            ds = mod.domain_settings
            if ds.cache_data_format != "OPENVDB":
                raise ExportError("fluid domain \"%s\": cache format %s; shaft reads OpenVDB caches "
                                  "(Cache > Format Volumes: OpenVDB, then bake again)" % (ob.name, ds.cache_data_format))
            frame = self.scene.frame_current
            path = os.path.join(bpy.path.abspath(ds.cache_directory), "data", "fluid_data_%04d.vdb" % frame)
            # Mantaflow's cache files are in world units with voxel centre i at i * dx: cell i
            # of the domain spans p0 + [i, i + 1] * dx from the domain's world minimum corner p0
            # (Blender applies that offset when it loads its own cache), so the file goes at
            # p0 + dx / 2 with scale 1. dx = the largest world extent / resolution_max.
            self.placement(ob.matrix_world, "fluid domain \"%s\"" % ob.name)  # refuses rotation
            corners = [ob.matrix_world @ Vector(c) for c in ob.bound_box]
            p0 = Vector([min(c[i] for c in corners) for i in range(3)])
            extent = max(max(c[i] for c in corners) - p0[i] for i in range(3))
            dx = extent / ds.resolution_max
            translate, scale = _v(p0 + Vector((dx / 2, dx / 2, dx / 2))), 1.0
            return {"path": self.rel(path), "translate": translate, "scale": scale}, {}
        return None, {}

    # ---- animation -----------------------------------------------------------------------
    @staticmethod
    def animated(ob):
        """True when `ob` may change over the frame range: an action or drivers on the object or
        its data (lens, energy, colour), a constraint, or an animated parent."""
        while ob is not None:
            for idb in (ob, ob.data):
                ad = getattr(idb, "animation_data", None) if idb is not None else None
                if ad and (ad.action or len(ad.drivers) or len(ad.nla_tracks)):
                    return True
            if len(ob.constraints):
                return True
            ob = ob.parent
        return False

    @staticmethod
    def _static_up(frames):
        """An up vector that gives shaft's camera Blender's roll at every sampled frame
        [(forward, up)], or None. shaft rebuilds the camera's up as the part of the (one,
        fixed) `up` orthogonal to the viewing direction; world Z is tried first (a camera that
        pans and tilts without roll), then the current frame's own up."""
        for cand in (Vector((0, 0, 1)), frames[-1][1]):
            ok = True
            for fwd, up in frames[:-1]:
                r = fwd.cross(cand)
                if r.length < 1e-6:
                    ok = False
                    break
                rebuilt = r.normalized().cross(fwd).normalized()
                if (rebuilt - up.normalized()).length > 1e-5:
                    ok = False
                    break
            if ok:
                return cand
        return None

    def animation(self, doc, light_obs, geometry_obs=()):
        """Samples the frame range; sets doc["keys"] and (for an animated camera) its up."""
        sc = self.scene
        cam_ob = sc.camera
        want_cam = self.animated(cam_ob)
        want_lights = [(i, ob) for i, ob in enumerate(light_obs) if self.animated(ob)]
        if not want_cam and not want_lights and not geometry_obs:
            return
        f0, f1 = sc.frame_start, sc.frame_end
        if f1 <= f0:
            return
        if f1 - f0 + 1 > 100000:
            raise ExportError("frame range %d-%d: more than 100 000 frames to sample (shorten the range)" % (f0, f1))
        current, current_sub = sc.frame_current, sc.frame_subframe
        cams, views, lights = [], [], {i: [] for i, _ in want_lights}
        moves = [[] for _ in geometry_obs]
        try:
            for f in range(f0, f1 + 1):
                sc.frame_set(f)
                for samples, (_, ob) in zip(moves, geometry_obs):
                    samples.append((f, self.transform(ob, samples[-1][1]["rotate"] if samples else None)))
                if want_cam:
                    c, fwd, up = self.camera_now()
                    cams.append((f, c))
                    views.append((fwd.copy(), up.copy()))
                for i, ob in want_lights:
                    lights[i].append((f, self.light(ob)))
        finally:
            sc.frame_set(current, subframe=current_sub)
        fps = sc.render.fps / sc.render.fps_base
        out = {"fps": fps, "start_frame": f0}
        if want_cam:
            name = cam_ob.name
            for k in ("resolution", "pixel_aspect"):
                vals = {json.dumps(c[k]) for _, c in cams}
                if len(vals) > 1:
                    raise ExportError("camera \"%s\": %s changes over frames %d-%d; shaft keys animate camera.from, "
                                      "camera.to and camera.fov only (keep the render %s fixed)"
                                      % (name, k.replace("_", " "), f0, f1, k.replace("_", " ")))
            cur_fwd, cur_up = self.camera_now()[1:]
            up = self._static_up(views + [(cur_fwd, cur_up)])
            if up is None:
                raise ExportError("camera \"%s\": its roll (the up vector around the viewing direction) changes over "
                                  "frames %d-%d; shaft's camera has one fixed up vector (keep the roll fixed, or "
                                  "export a frame at a time with --frame)" % (name, f0, f1))
            doc["camera"]["up"] = _v(up)
            for k in ("from", "to", "fov"):
                tr = shaft_keys.linear_keys([(f, c[k] if isinstance(c[k], list) else [c[k]]) for f, c in cams])
                if tr:
                    out["camera." + k] = tr
        for i, ob in want_lights:
            samples = lights[i]
            first = samples[0][1]
            for f, l in samples:
                if l is None:
                    break
                fixed = {k: v for k, v in l.items() if k not in shaft_keys.LIGHT_FIELDS}
                ref = {k: v for k, v in first.items() if k not in shaft_keys.LIGHT_FIELDS}
                if json.dumps(fixed, sort_keys=True) != json.dumps(ref, sort_keys=True):
                    changed = sorted(k for k in set(fixed) | set(ref) if fixed.get(k) != ref.get(k))
                    raise ExportError("light \"%s\": %s changes at frame %d; shaft keys animate a light's intensity, "
                                      "position, direction and color only" % (ob.name, ", ".join(changed), f))
            if any(l is None for _, l in samples):
                continue
            for k in shaft_keys.LIGHT_FIELDS:
                if k not in first:
                    continue
                tr = shaft_keys.linear_keys([(f, l[k] if isinstance(l[k], list) else [l[k]]) for f, l in samples])
                if tr:
                    out["lights.%d.%s" % (i, k)] = tr
        for samples, (indices, _) in zip(moves, geometry_obs):
            for k in ("translate", "rotate", "scale"):
                tr = shaft_keys.linear_keys([(f, t[k]) for f, t in samples])
                for i in indices if tr else ():
                    out["geometry.%d.%s" % (i, k)] = tr
        if len(out) > 2:
            doc["keys"] = out
            self.log("keys: frames %d-%d at %g fps, %d track(s) (render them with shaft-render --frames %d-%d)"
                     % (f0, f1, fps, len(out) - 2, f0, f1))

    # ---- the whole scene -----------------------------------------------------------------
    def run(self):
        sc = self.scene
        objects = [ob for ob in sc.objects
                   if not ob.hide_render and not any(c.hide_render for c in ob.users_collection)]
        doc = {"version": 1, "camera": self.camera(), "lights": [], "geometry": []}
        light_obs = []
        for ob in objects:
            if ob.type == "LIGHT":
                lj = self.light(ob)
                if lj:
                    doc["lights"].append(lj)
                    light_obs.append(ob)
        if not doc["lights"]:
            raise ExportError("no point, spot or sun light is rendered; shaft needs at least one")
        has_fluid = set()
        for ob in objects:
            if any(m.type == "FLUID" and m.fluid_type == "DOMAIN" for m in ob.modifiers):
                has_fluid.add(ob.name)
        geometry_obs = []  # ([item indices], object) of the meshes whose transform is keyed
        for ob in objects:
            if ob.type in ("MESH", "CURVE", "SURFACE", "META", "FONT") and ob.name not in has_fluid:
                animated = sc.frame_end > sc.frame_start and self.animated(ob)
                first = len(doc["geometry"])
                doc["geometry"] += self.mesh(ob, moving=animated and self.sample_animation)
                if animated and self.sample_animation:
                    geometry_obs.append((list(range(first, len(doc["geometry"]))), ob))
                elif animated:
                    self.log("note: object \"%s\" is animated; this export is of one frame (no keys), it is "
                             "exported as at frame %d" % (ob.name, sc.frame_current))
        vol, medium = self.volume(objects)
        if vol is None:
            raise ExportError("no volume: add a Volume object with the .vdb from shaft-bake (Add > Volume > Import OpenVDB)")
        doc["volume"] = vol
        model = dict(json.loads(sc["shaft_model"])) if "shaft_model" in sc else {}
        model.update(medium)  # the volume's material, as Cycles renders it, wins over the stored keys
        # Dust in Blender's units: the paper model's I_o is the single scattering Cycles renders
        # for the volume's Principled Volume in the thin limit (docs/blender.md "Brightness").
        # A scene imported from shaft keeps the units it was written in.
        for key, value in schema_props.HOST_DEFAULTS["model"].items():
            model.setdefault(key, value)
        doc["model"] = model
        if "shaft_render" in sc:
            doc["render"] = json.loads(sc["shaft_render"])
        if self.sample_animation:
            self.animation(doc, light_obs, geometry_obs)
        try:
            os.makedirs(self.out_dir, exist_ok=True)  # the output folder, as shaft-render makes its own
        except OSError as e:
            why = "a file of that name is in the way" if os.path.isfile(self.out_dir) else (e.strerror or e)
            raise ExportError("cannot create the output folder %s: %s" % (self.out_dir, why))
        for path, text in self.pending:
            _atomic_write(path, text, self.keep_identical)
        _atomic_write(self.out_path, json.dumps(doc, indent=2) + "\n", self.keep_identical)
        self.log("wrote %s: %d lights, %d geometry items (%d OBJ files), volume %s"
                 % (self.out_path, len(doc["lights"]), len(doc["geometry"]), len(self.pending), vol["path"]))
        return doc


def export_scene(out_path, scene=None, skip_unsupported=False, log=print):
    """Writes `scene` (default: the context's) as a shaft scene at `out_path`; returns the document."""
    scene = scene or bpy.context.scene
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return _Exporter(scene, depsgraph, out_path, skip_unsupported, log).run()

"""shaft scene -> Blender scene: camera, lights, geometry, volume (the exporter's inverse).

Used to check a scene visually and by the round-trip test (export -> import -> export gives
the same scene).  A scene's `keys` become linear fcurves: every track is evaluated as
shaft-render does at every integer frame of the keys' span, and those samples (runs and
linear stretches reduced to their ends) are keyed on the camera's location, rotation and
lens and the lights' location, rotation, energy and colour; the scene's frame range and fps
are set from the keys.  Geometry comes in with its world-space vertices and an identity object
transform; keys Blender has no place for (a directional light's `distance`, the `model` and
`render` objects) are kept as custom properties the exporter reads back.
"""

import json
import math
import os

import bpy
from mathutils import Matrix, Vector

from . import convert
from . import keys as shaft_keys

DEG = math.pi / 180.0


def _rotate_xyz(p, deg):
    """shaft's rotation: about X, then Y, then Z (degrees)."""
    x, y, z = p
    ax, ay, az = (d * DEG for d in deg)
    y, z = math.cos(ax) * y - math.sin(ax) * z, math.sin(ax) * y + math.cos(ax) * z
    x, z = math.cos(ay) * x + math.sin(ay) * z, -math.sin(ay) * x + math.cos(ay) * z
    x, y = math.cos(az) * x - math.sin(az) * y, math.sin(az) * x + math.cos(az) * y
    return (x, y, z)


def read_obj(path):
    """v and f lines of an OBJ file (what shaft reads); polygons kept as they are."""
    verts, faces = [], []
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.split("#", 1)[0].split()
            if not line:
                continue
            if line[0] == "v":
                verts.append(tuple(float(c) for c in line[1:4]))
            elif line[0] == "f":
                idx = []
                for tok in line[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                faces.append(idx)
    return verts, faces


def geometry_mesh(g, base_dir):
    """World-space vertices and faces of one shaft geometry item (shaft's own transform)."""
    kind = g.get("type", "box")
    if kind == "quad":
        c = Vector(g.get("corner", (0, 0, 0)))
        u = Vector(g.get("u", (1, 0, 0)))
        v = Vector(g.get("v", (0, 1, 0)))
        return [tuple(c), tuple(c + u), tuple(c + u + v), tuple(c + v)], [[0, 1, 2, 3]]
    if kind == "obj":
        path = g["path"]
        if not os.path.isabs(path):
            path = os.path.join(base_dir, path)
        verts, faces = read_obj(path)
        if g.get("up_axis", "z") == "y":
            verts = [convert.obj_yup_to_world(v) for v in verts]
        pivot = (0.0, 0.0, 0.0)
    else:
        a = g.get("min", (0, 0, 0))
        b = g.get("max", (1, 1, 1))
        verts = [((b[0] if i & 1 else a[0]), (b[1] if i & 2 else a[1]), (b[2] if i & 4 else a[2])) for i in range(8)]
        faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
        pivot = tuple(0.5 * (a[i] + b[i]) for i in range(3))
    s = g.get("scale", (1, 1, 1))
    r = g.get("rotate", (0, 0, 0))
    t = g.get("translate", (0, 0, 0))
    out = []
    for v in verts:
        q = _rotate_xyz(tuple((v[i] - pivot[i]) * s[i] for i in range(3)), r)
        out.append(tuple(q[i] + pivot[i] + t[i] for i in range(3)))
    return out, faces


def _look_at(frm, to, up):
    """World matrix of a Blender camera/light at `frm` whose -Z points at `to`, +Y toward `up`."""
    f = (Vector(to) - Vector(frm)).normalized()
    r = f.cross(Vector(up)).normalized()
    u = r.cross(f)
    m = Matrix((r, u, -f)).transposed().to_4x4()
    m.translation = Vector(frm)
    return m


def _aim(direction):
    """Rotation whose -Z is `direction`."""
    d = Vector(direction).normalized()
    return d.to_track_quat("-Z", "Y").to_matrix().to_4x4()


def _material(name, albedo):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    nt = mat.node_tree
    for n in list(nt.nodes):
        if n.type != "OUTPUT_MATERIAL":
            nt.nodes.remove(n)
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")  # shaft's surfaces are Lambertian
    bsdf.inputs["Color"].default_value = (albedo[0], albedo[1], albedo[2], 1.0)
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    mat.diffuse_color = (albedo[0], albedo[1], albedo[2], 1.0)
    return mat


def _volume_material(model):
    mat = bpy.data.materials.new("shaft_dust")
    mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        if n.type != "OUTPUT_MATERIAL":
            nt.nodes.remove(n)
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    pv = nt.nodes.new("ShaderNodeVolumePrincipled")
    d, c, a = convert.shaft_to_principled_volume(model.get("density_scale", 10.0), model.get("absorption", 0.0))
    pv.inputs["Density"].default_value = d
    pv.inputs["Color"].default_value = (c[0], c[1], c[2], 1.0)
    pv.inputs["Absorption Color"].default_value = (a[0], a[1], a[2], 1.0)
    pv.inputs["Anisotropy"].default_value = model.get("g", 0.0)
    nt.links.new(pv.outputs["Volume"], out.inputs["Volume"])
    return mat


def _fcurves(idb, channels):
    """Linear fcurves on `idb` (an object or its data): channels = {(data_path, index):
    [(frame, value)]}, each reduced to the keys a linear fcurve needs."""
    if not channels:
        return
    ad = idb.animation_data_create()
    if ad.action is None:
        ad.action = bpy.data.actions.new(idb.name + "_shaft_keys")
    for (path, index), samples in sorted(channels.items()):
        keep = shaft_keys.reduce_samples([(f, [v]) for f, v in samples], 1e-9)
        fc = ad.action.fcurves.new(path, index=index)
        fc.keyframe_points.add(len(keep))
        for kp, i in zip(fc.keyframe_points, keep):
            kp.co = (samples[i][0], samples[i][1])
            kp.interpolation = "LINEAR"
        fc.update()


def _animate(doc, sc, cob, cam_doc, light_objects):
    keys = doc.get("keys")
    if not keys or not shaft_keys.tracks(keys):
        return 0
    frames = shaft_keys.frames_of(keys)
    fps = float(keys.get("fps", 24.0))
    sc.render.fps = max(1, int(round(fps)))
    sc.render.fps_base = sc.render.fps / fps
    sc.frame_start = int(keys.get("start_frame", 1))
    sc.frame_end = max(sc.frame_start, frames[-1])

    def value(target, frame, static):
        return shaft_keys.track_at(keys, target, frame) if target in keys else static

    # The camera: look-at at every frame, with the scene's one up vector.
    if any(t in keys for t in shaft_keys.TARGETS_CAMERA):
        up = cam_doc.get("up", (0, 0, 1))
        loc, rot, lens = {}, {}, []
        prev = None
        cam = cob.data
        for f in frames:
            frm = value("camera.from", f, list(cam_doc.get("from", (0, -5, 1))))
            to = value("camera.to", f, list(cam_doc.get("to", (0, 0, 1))))
            fov = value("camera.fov", f, [cam_doc.get("fov", 40.0)])[0]
            m = _look_at(frm, to, up)
            e = m.to_euler("XYZ", prev) if prev is not None else m.to_euler("XYZ")
            prev = e
            for a in range(3):
                loc.setdefault(("location", a), []).append((f, frm[a]))
                rot.setdefault(("rotation_euler", a), []).append((f, e[a]))
            cam.angle_y = fov * DEG
            lens.append((f, cam.lens))
        cob.rotation_mode = "XYZ"
        _fcurves(cob, {**loc, **rot})
        _fcurves(cam, {("lens", 0): lens})
    # Lights: location, rotation (direction), energy and colour.
    for i, (ob, l) in enumerate(light_objects):
        pre = "lights.%d." % i
        if not any(pre + k in keys for k in shaft_keys.LIGHT_FIELDS):
            continue
        kind = l.get("type", "spot")
        ob_ch, data_ch = {}, {}
        prev = None
        for f in frames:
            if pre + "position" in keys:
                p = value(pre + "position", f, None)
                for a in range(3):
                    ob_ch.setdefault(("location", a), []).append((f, p[a]))
            if pre + "direction" in keys:
                e = _aim(value(pre + "direction", f, None)).to_euler("XYZ", prev) if prev is not None else \
                    _aim(value(pre + "direction", f, None)).to_euler("XYZ")
                prev = e
                for a in range(3):
                    ob_ch.setdefault(("rotation_euler", a), []).append((f, e[a]))
            if pre + "intensity" in keys:
                v = value(pre + "intensity", f, None)[0]
                w = convert.intensity_to_sun_strength(v) if kind == "directional" else convert.intensity_to_point_watts(v)
                data_ch.setdefault(("energy", 0), []).append((f, w))
            if pre + "color" in keys:
                c = value(pre + "color", f, None)
                for a in range(3):
                    data_ch.setdefault(("color", a), []).append((f, c[a]))
        if ("rotation_euler", 0) in ob_ch and ("location", 0) not in ob_ch and kind != "directional":
            p = l.get("position", (0, 0, 3))
            ob.location = Vector(p)
        ob.rotation_mode = "XYZ"
        _fcurves(ob, ob_ch)
        _fcurves(ob.data, data_ch)
    return len(shaft_keys.tracks(keys))


def import_scene(path, scene=None, clear=True, log=print):
    """Builds the shaft scene at `path` in `scene` (default: the context's). Returns the scene."""
    with open(path, encoding="utf-8") as f:
        doc = json.load(f)
    base = os.path.dirname(os.path.abspath(path))
    sc = scene or bpy.context.scene
    coll = sc.collection
    if clear:
        for ob in list(sc.objects):
            bpy.data.objects.remove(ob, do_unlink=True)

    cam_doc = doc.get("camera", {})
    cam = bpy.data.cameras.new("shaft_camera")
    cam.sensor_fit = "VERTICAL"
    cam.angle_y = cam_doc.get("fov", 40.0) * DEG
    cob = bpy.data.objects.new("shaft_camera", cam)
    cob.matrix_world = _look_at(cam_doc.get("from", (0, -5, 1)), cam_doc.get("to", (0, 0, 1)), cam_doc.get("up", (0, 0, 1)))
    coll.objects.link(cob)
    sc.camera = cob
    res = cam_doc.get("resolution", (640, 360))
    sc.render.resolution_x, sc.render.resolution_y = int(res[0]), int(res[1])
    sc.render.resolution_percentage = 100
    pa = float(cam_doc.get("pixel_aspect", 1.0))
    sc.render.pixel_aspect_x, sc.render.pixel_aspect_y = (pa, 1.0) if pa >= 1 else (1.0, 1.0 / pa)

    light_objects = []
    for i, l in enumerate(doc.get("lights", [])):
        kind = l.get("type", "spot")
        name = "shaft_%s_%d" % (kind, i)
        intensity = l.get("intensity", 1.0)
        if kind == "directional":
            L = bpy.data.lights.new(name, "SUN")
            L.energy = convert.intensity_to_sun_strength(intensity)
            L.angle = 0.0
        else:
            L = bpy.data.lights.new(name, "POINT" if kind == "point" else "SPOT")
            L.energy = convert.intensity_to_point_watts(intensity)
            L.shadow_soft_size = 0.0
            if kind == "spot":
                L.spot_size, L.spot_blend = convert.shaft_to_spot(l.get("cone_angle", 30.0), l.get("soft_edge", 5.0))
                if not l.get("axis_cosine", False):
                    log("note: light %d: Cycles spots fall off as cos(angle to the axis) too; shaft's "
                        "\"axis_cosine\": false spot is brighter toward its edge than this Blender spot" % i)
        L.color = tuple(l.get("color", (1, 1, 1)))
        ob = bpy.data.objects.new(name, L)
        m = _aim(l.get("direction", (0, 0, -1))) if kind != "point" else Matrix.Identity(4)
        if kind != "directional":
            m.translation = Vector(l.get("position", (0, 0, 3)))
        ob.matrix_world = m
        if kind == "directional" and "distance" in l:
            ob["shaft_distance"] = float(l["distance"])
        coll.objects.link(ob)
        light_objects.append((ob, l))

    for i, g in enumerate(doc.get("geometry", [])):
        verts, faces = geometry_mesh(g, base)
        name = "shaft_%s_%d" % (g.get("type", "box"), i)
        if g.get("type") == "obj":
            name = os.path.splitext(os.path.basename(g["path"]))[0]
        me = bpy.data.meshes.new(name)
        me.from_pydata(verts, [], faces)
        me.update()
        ob = bpy.data.objects.new(name, me)
        me.materials.append(_material(name, g.get("albedo", (0.5, 0.5, 0.5))))
        ob.visible_camera = bool(g.get("visible", True))
        ob.visible_shadow = bool(g.get("casts_shadow", True))
        coll.objects.link(ob)

    v = doc.get("volume")
    if v:
        vpath = os.path.normpath(v["path"] if os.path.isabs(v["path"]) else os.path.join(base, v["path"]))
        vol = bpy.data.volumes.new("shaft_volume")
        vol.filepath = vpath
        vob = bpy.data.objects.new("shaft_volume", vol)
        s = float(v.get("scale", 1.0))
        vob.matrix_world = Matrix.Translation(Vector(v.get("translate", (0, 0, 0)))) @ Matrix.Diagonal((s, s, s, 1.0))
        vob.data.materials.append(_volume_material(doc.get("model", {})))
        coll.objects.link(vob)
    tracks = _animate(doc, sc, cob, cam_doc, light_objects)
    model = dict(doc.get("model", {}))
    model.setdefault("units", "paper")  # the scene's own units, kept on export (not Blender's)
    sc["shaft_model"] = json.dumps(model)
    if "render" in doc:
        sc["shaft_render"] = json.dumps(doc["render"])
    log("imported %s: camera, %d lights, %d geometry items%s%s" % (
        path, len(doc.get("lights", [])), len(doc.get("geometry", [])), ", volume" if v else "",
        (", %d key track(s) over frames %d-%d" % (tracks, sc.frame_start, sc.frame_end)) if tracks else ""))
    return sc

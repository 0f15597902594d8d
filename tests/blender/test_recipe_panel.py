"""The dust recipe panel (tools/blender/shaft_blender/recipe_props.py, dust_bake.py): every key
of shaft.recipe_schema() has a property with the schema's default, keys of an if/then branch
show only while their choice holds, the properties say the recipe a user set (nothing set: the
built-in default), and "Bake dust" writes what shaft-bake writes for that recipe (value for
value), one file or the scene's frame range, beside the .blend, and points the volume at it;
a bad recipe fails with a one-line report and leaves the volume's file as it was.

Usage: blender -b --factory-startup --python tests/blender/test_recipe_panel.py -- --build BUILD --out OUT
"""
import json
import os
import shutil
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

OUT, BUILD = fx.engine_setup()
check = fx.check
from shaft_blender import dust_bake, engine, exporter, recipe_props  # noqa: E402
shaft = engine.find_module()
schema = shaft.recipe_schema()
f32 = lambda x: float(np.float32(x))  # noqa: E731


def walk(node, group, where, missing, wrong):
    """Compares the schema object `node` with the generated group, recursively."""
    rna = group.bl_rna.properties
    for key, p, cond in recipe_props.fields(node):
        if key == "version":
            continue
        ident = next((i for i, k, _, c, _ in group.shaft_layout.items if k == key and c == cond), None)
        if ident is None or ident not in rna:
            missing.append(where + key)
            continue
        r, v = rna[ident], getattr(group, ident)
        if p.get("type") == "object":
            walk(p, v, where + key + ".", missing, wrong)
            if "default" not in p and "use_" + ident not in rna:
                wrong.append(where + key + " (an optional section without its toggle)")
            continue
        if p.get("type") == "array" and p["items"].get("type") == "object":
            walk(p["items"], v.add(), where + key + "[].", missing, wrong)
            v.clear()
            continue
        d = p.get("default")
        if d is None and p.get("type") in ("number", "integer"):  # computed by the library (domain.dilate): only set values go out
            ok = r.type in ("FLOAT", "INT") and not group.is_property_set(ident)
        elif r.type == "FLOAT" and getattr(r, "array_length", 0) == 3:
            ok = list(v) == [f32(x) for x in d]
        elif r.type == "FLOAT":
            ok = v == f32(d)
        elif r.type == "ENUM":
            ok = v == str(d) and [i.identifier for i in r.enum_items] == [str(x) for x in p["enum"]]
        elif r.type == "STRING":
            ok = v == (d or "") and (r.subtype == "FILE_PATH") == (p.get("format") == "path")
        else:
            ok = v == d
        if not ok:
            wrong.append("%s%s (%r vs %r)" % (where, key, v, d))


sc = fx.empty_scene()
fx.camera((0.5, -4.0, 1.4), (0, 0, 0.5), res=(32, 18))
fx.light("SUN", location=(0, 0, 4), target=(0.3, 0.2, 0), energy=3.0)
ob = fx.volume(os.path.join(OUT, "none.vdb"))
bpy.context.view_layer.objects.active = ob
rec = ob.data.shaft_recipe
missing, wrong = [], []
walk(schema, rec, "", missing, wrong)
check(not missing, "every recipe key of the schema has a property: missing %s" % missing)
check(not wrong, "defaults, enum items, path pickers and toggles are the schema's: %s" % wrong)

# Conditions: a branch's keys show only while their choice holds.
shown = lambda g: {k for _, k, _, _ in recipe_props.visible(g)}  # noqa: E731
lognormal = shown(rec.density)
rec.density.model = "gabor"
gabor = shown(rec.density)
check({"mu", "sigma", "drivers"} <= lognormal and not ({"mu", "sigma", "drivers"} & gabor)
      and {"gabor", "contrast", "offset"} <= gabor and "contrast" not in lognormal,
      "density keys follow density.model (lognormal: %s; gabor: %s)" % (sorted(lognormal), sorted(gabor)))
rec.density.model = "lognormal"
rec.density.property_unset("model")
check("radius" not in shown(rec.domain), "domain.radius hides while the shape is a box")

# Nothing set: the built-in default recipe.
check(recipe_props.recipe_doc(rec) == {}, "no property set: the recipe is {} (%s)" % recipe_props.recipe_doc(rec))

# A user's settings become the recipe, at their typed decimals.
rec.seed = 7
rec.domain.voxel_size = 0.06
rec.domain.min = (-0.6, -0.6, 0.0)
rec.domain.max = (0.6, 0.6, 1.2)
rec.density.mu = -0.3
rec.domain.radius = 3.0  # set, then hidden by the box shape: not in the recipe
d = rec.density.drivers.add()
d.type = "radial"
d.radius = 0.9
d.center = (0.1, 0.0, 0.6)
rec.density.drivers.add()  # a white driver: {} (type's default)
doc = recipe_props.recipe_doc(rec)
want = {"seed": 7, "domain": {"shape": "box", "voxel_size": 0.06, "min": [-0.6, -0.6, 0.0], "max": [0.6, 0.6, 1.2]},
        "density": {"model": "lognormal", "mu": -0.3,
                    "drivers": [{"type": "radial", "center": [0.1, 0.0, 0.6], "radius": 0.9}, {}]}}
check(doc == want, "the properties say the recipe set: %s" % json.dumps(doc))



def bake_dust():
    """The operator's result and, when it failed, its report (Blender raises it headless)."""
    try:
        return bpy.ops.shaft.bake_dust(), None
    except RuntimeError as e:
        return {"CANCELLED"}, str(e).strip()


# "Bake dust" without a saved .blend: refused, nothing written.
r, msg = bake_dust()
check(r == {"CANCELLED"} and "save the .blend first" in (msg or "") and ob.data.filepath.endswith("none.vdb"),
      "an unsaved .blend: the bake is refused (%s) and the volume keeps its file" % msg)

folder = os.path.join(OUT, "shaft_dust")
shutil.rmtree(folder, ignore_errors=True)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(OUT, "shot.blend"))


def cli_bake(doc, name, *extra):
    rp = os.path.join(OUT, name + ".recipe.json")
    with open(rp, "w") as fh:
        json.dump(doc, fh)
    out = os.path.join(OUT, name)
    fx.run([os.path.join(BUILD, "shaft-bake"), rp, "-q", "-o", out, *extra])
    return out


def same_grids(a, b):
    ga, gb = shaft.read(a), shaft.read(b)
    return np.array_equal(ga.density_array(), gb.density_array()) and \
        np.array_equal(ga.direction_array(), gb.direction_array())


check(bake_dust() == ({"FINISHED"}, None), "Bake dust finishes")
baked = os.path.join(folder, "dust.vdb")
check(os.path.isfile(baked) and same_grids(baked, cli_bake(doc, "cli.vdb")),
      "the baked file holds what shaft-bake writes for the same recipe (value for value)")
check(ob.data.filepath == "//shaft_dust/dust.vdb" and not ob.data.is_sequence,
      "the volume points at the baked file, relative to the .blend (%s)" % ob.data.filepath)

# With motion: the scene's frame range, a sequence; t = 0 at the scene's first frame.
sc.frame_start, sc.frame_end = 2, 4
rec.use_motion = True
rec.motion.wind = (3.0, 0.0, 0.0)
check(bake_dust() == ({"FINISHED"}, None), "Bake dust with motion finishes")
mdoc = dict(doc, motion={"wind": [3.0, 0.0, 0.0], "fps": 24.0, "start_frame": 2})
cli_seq = cli_bake(mdoc, "cli.####.vdb", "--frames", "2-4")
files = [os.path.join(folder, "dust.%04d.vdb" % f) for f in (2, 3, 4)]
check(all(os.path.isfile(f) for f in files)
      and all(same_grids(f, cli_seq.replace("####", "%04d" % n)) for f, n in zip(files, (2, 3, 4))),
      "frames 2-4 are shaft-bake --frames 2-4 of the recipe with the scene's fps and first frame")
check(not same_grids(files[0], files[2]), "the dust moves between frames 2 and 4")
check(ob.data.is_sequence and ob.data.filepath == "//shaft_dust/dust.0002.vdb", "the volume is the sequence")
paths = []
for f in (2, 4):
    sc.frame_set(f)
    paths.append(exporter.export_scene(os.path.join(OUT, "export_%d" % f, "scene.json"), sc,
                                       log=lambda m: None)["volume"]["path"])
check([os.path.basename(p) for p in paths] == ["dust.0002.vdb", "dust.0004.vdb"],
      "Blender reads frame N's file at frame N (%s)" % paths)

# A bad recipe: a grid driver whose file is missing. One-line error, the volume unchanged.
before = ob.data.filepath
# The panel's + button (the operator the panel draws, on the path it draws it with).
check(bpy.ops.shaft.recipe_item_add(data_path=rec.density.path_from_id(), collection="drivers") == {"FINISHED"}
      and len(rec.density.drivers) == 3, "the + button adds a driver")
g = rec.density.drivers[2]
g.type = "grid"
g.file = os.path.join(OUT, "missing.vdb")
try:
    plan_doc, plan = dust_bake.bake_plan(sc, ob.data)
    dust_bake.bake_one(shaft.Baker(plan_doc), plan[0][0], plan[0][1] + ".x")
    message = None
except shaft.InputError as e:
    message = str(e)
check(message is not None and "\n" not in message.strip() and "density.drivers[2].file: " in message
      and "missing.vdb" in message,
      "a missing driver file is a one-line InputError naming it: %s" % message)
r, msg = bake_dust()
check(r == {"CANCELLED"} and "missing.vdb" in (msg or "") and len(msg.splitlines()) == 1 and ob.data.filepath == before
      and sorted(os.listdir(folder)) == ["dust.0002.vdb", "dust.0003.vdb", "dust.0004.vdb", "dust.vdb"],
      "the failed bake is one line in the report (%s) and leaves the volume's file and the folder as they "
      "were (%s)" % (msg, sorted(os.listdir(folder))))

check(bpy.ops.shaft.recipe_item_remove(data_path=rec.density.path_from_id(), collection="drivers", index=2)
      == {"FINISHED"} and [d.type for d in rec.density.drivers] == ["radial", "white"],
      "the x button removes that driver")
fx.finish(fx.failures)

"""The SHAFT engine's panels: scene.shaft_model and scene.shaft_render are made from
shaft.scene_schema() (every model.* key has a property of its kind, with the schema's default
and bounds), the panels draw for engine SHAFT, and a property the user sets renders as
`shaft-render --set` of that key does (bit for bit), while unset ones change nothing.

Usage: blender -b --factory-startup --python tests/blender/test_panels.py -- --build BUILD --out OUT
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

OUT, BUILD = fx.engine_setup()
check = fx.check
from shaft_blender import engine, exporter, schema_props  # noqa: E402
shaft = engine.find_module()
schema = shaft.scene_schema()

sc = fx.empty_scene()
pm, pr = sc.shaft_model_knobs, sc.shaft_render_knobs
f32 = lambda x: float(np.float32(x))  # noqa: E731  (FloatProperty holds float32)

for group, name in ((pm, "model"), (pr, "render")):
    props = schema_props.section(schema, name)["properties"]
    rna = group.bl_rna.properties
    missing, wrong = [], []
    for key, p in props.items():
        ident = schema_props.identifier(key)
        if ident not in rna:
            missing.append(key)
            continue
        r, v = rna[ident], getattr(group, ident)
        d = schema_props.HOST_DEFAULTS.get(name, {}).get(key, p["default"])  # Blender's units
        kind = {"FLOAT": float, "INT": int, "BOOLEAN": bool, "ENUM": str}[r.type]
        lo = p.get("minimum", p.get("exclusiveMinimum"))
        for b in p.get("anyOf", []):
            if b.get("type") == "number":
                lo = b.get("minimum", b.get("exclusiveMinimum"))
        ok = (v == f32(d) if r.type == "FLOAT" else v == d and type(v) is kind)
        if r.type in ("FLOAT", "INT") and lo is not None:
            ok = ok and r.hard_min == f32(lo)
        if r.type == "ENUM":
            ok = ok and [i.identifier for i in r.enum_items] == p["enum"]
        if not ok:
            wrong.append("%s (%r vs %r)" % (key, v, d))
    if name == "model":
        check(not missing, "every model.* key of the schema has a property (%d keys): missing %s" % (len(props), missing))
    else:
        check(missing == [k for k, p in props.items() if not isinstance(p.get("default"), (int, float, bool))
                          and "enum" not in p],
              "every render.* key with a number, boolean or enum default has a property (%d of %d; without: %s)"
              % (len(props) - len(missing), len(props), missing))
    check(not wrong, "%s: defaults, lower bounds and enum items are the schema's: %s" % (name, wrong))

# The panels draw for SHAFT (poll) and not for Cycles.
ctx = type("C", (), {"engine": "SHAFT"})
check(engine.SHAFT_PT_model.poll(ctx) and engine.SHAFT_PT_render.poll(ctx)
      and not engine.SHAFT_PT_model.poll(type("C", (), {"engine": "CYCLES"})),
      "the panels show for engine SHAFT only")
shown = sorted(p.__name__ for p in bpy.types.Panel.__subclasses__() if "SHAFT" in getattr(p, "COMPAT_ENGINES", ()))
check({"DATA_PT_lens", "DATA_PT_camera", "RENDER_PT_format", "DATA_PT_light"} <= set(shown),
      "Blender's camera, light and format panels show for SHAFT too (%d panels)" % len(shown))

VDB = fx.bake_box_dust(BUILD, os.path.join(OUT, "dust.vdb"), (-0.6, -0.6, 0.0), (0.6, 0.6, 1.2), voxel=0.06)
fx.box("floor", (-2, -2, -0.1), (2, 2, 0.0))
fx.light("SUN", location=(0, 0, 4), target=(0.3, 0.2, 0), energy=3.0)
fx.camera((0.5, -4.0, 1.4), (0, 0, 0.5), lens=35, res=(48, 27))
fx.volume(VDB)
sc.render.engine = "SHAFT"
sc.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
sc.render.image_settings.color_depth = "32"


def f12(name):
    sc.render.filepath = os.path.join(OUT, name)
    bpy.ops.render.render(write_still=True)
    img = fx.read_exr(sc.render.filepath)
    return np.stack([img["ViewLayer.Io." + c] for c in "RGB"], axis=2)


scene_json = os.path.join(OUT, "exported", "scene.json")
exporter.export_scene(scene_json, sc, log=lambda m: None)


def cli(name, *sets):
    img = fx.shaft_render(BUILD, scene_json, os.path.join(OUT, name), *sum((["--set", s] for s in sets), []))
    return np.stack([img["Io." + c] for c in "RGB"], axis=2)


check(schema_props.overrides(pm) == [] and schema_props.overrides(pr) == [], "no property set: no overrides")
base = f12("default.exr")
check(np.array_equal(base, cli("cli_default.exr")), "unset properties: the engine's Io is shaft-render's")
check(engine.last_rebuilt == {"medium": True, "geometry": True, "shadow_maps": True},
      "the first render loads the grids and builds the geometry and shadow maps: %s" % engine.last_rebuilt)
pm.io_gain = 0.25
check(schema_props.overrides(pm) == ["model.io_gain=0.25"], "overrides of the set properties: %s" % schema_props.overrides(pm))
changed = f12("io_gain.exr")
want = cli("cli_io_gain.exr", "model.io_gain=0.25")
check(np.array_equal(changed, want) and not np.array_equal(changed, base),
      "io_gain 0.25 renders as --set model.io_gain=0.25 (bit for bit; Io max %.4g, default %.4g)" % (changed.max(), base.max()))
check(engine.last_rebuilt == {"medium": False, "geometry": False, "shadow_maps": False},
      "a model knob re-renders from the kept grids, geometry and shadow maps: %s" % engine.last_rebuilt)
pr.preset = "draft"
check(schema_props.overrides(pr) == ["render.preset=\"draft\""], "render overrides: %s" % schema_props.overrides(pr))
draft = f12("draft.exr")
check(np.array_equal(draft, cli("cli_draft.exr", "model.io_gain=0.25", "render.preset=draft")),
      "then preset draft renders as --set model.io_gain=0.25 --set render.preset=draft (bit for bit)")
pm.c2 = 0.03  # typed as 0.03: the float32 0.029999999 goes out as 0.03
check("model.c2=0.03" in schema_props.overrides(pm), "a float property goes out at its typed decimal: %s"
      % [s for s in schema_props.overrides(pm) if "c2" in s])

fx.finish(fx.failures)

""""Add shaft dust pass" (tools/blender/shaft_blender/dust_pass.py): on a Cycles scene it makes a
scene linking the same objects (no copies) rendered by SHAFT and a compositor node group adding
its Io and Is over the Cycles render; one F12 of the main scene renders both, and the
composite equals the numpy sum of the layers (written by a File Output node) to float rounding.

Usage: blender -b --factory-startup --python tests/blender/test_dust_pass.py -- --build BUILD --out OUT
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

OUT, BUILD = fx.engine_setup()
check = fx.check
VDB = fx.bake_box_dust(BUILD, os.path.join(OUT, "dust.vdb"), (-0.6, -0.6, 0.0), (0.6, 0.6, 1.2), voxel=0.06)

sc = fx.empty_scene()
sc.name = "room"
fx.box("floor", (-2, -2, -0.1), (2, 2, 0.0))
fx.box("blocker", (-0.8, -0.8, 1.6), (0.1, 0.8, 1.7))
fx.light("SUN", location=(0, 0, 4), target=(0.3, 0.2, 0), energy=3.0)
fx.camera((0.5, -4.0, 1.4), (0, 0, 0.5), lens=35, res=(64, 36))
vol = fx.volume(VDB)
coll = bpy.data.collections.new("dust")
sc.collection.children.link(coll)
coll.objects.link(vol)
sc.collection.objects.unlink(vol)
fx.cycles(samples=1, bounces=0)
sc.render.image_settings.file_format = "OPEN_EXR"
sc.render.image_settings.color_mode = "RGBA"
sc.render.image_settings.color_depth = "32"

r = bpy.ops.scene.shaft_add_dust_pass()
dust = bpy.data.scenes.get("room shaft dust")
check(r == {"FINISHED"} and dust is not None and dust.render.engine == "SHAFT", "the operator makes a SHAFT scene: %s" % r)
check(dust is not None and dust.camera == sc.camera and {o.name for o in dust.objects} == {o.name for o in sc.objects}
      and len(bpy.data.objects) == 5, "the dust scene holds the same objects, no copies (%d objects in the file)"
      % len(bpy.data.objects))
check(sc.view_layers[0].layer_collection.children["dust"].exclude, "the dust collection is excluded from Cycles' view layer")

nt = sc.node_tree
fo = nt.nodes.new("CompositorNodeOutputFile")
fo.base_path = os.path.join(OUT, "layers_")
fo.format.file_format = "OPEN_EXR_MULTILAYER"
fo.format.color_depth = "32"
fo.file_slots.new("Io")
fo.file_slots.new("Is")
rl_main = next(n for n in nt.nodes if n.type == "R_LAYERS" and n.scene == sc)
rl_dust = next(n for n in nt.nodes if n.type == "R_LAYERS" and n.scene == dust)
nt.links.new(rl_main.outputs["Image"], fo.inputs["Image"])
nt.links.new(rl_dust.outputs["Io"], fo.inputs["Io"])
nt.links.new(rl_dust.outputs["Is"], fo.inputs["Is"])

comp_path = os.path.join(OUT, "composite.exr")
sc.render.filepath = comp_path
bpy.ops.render.render(write_still=True, scene=sc.name)
comp = fx.read_exr(comp_path)
lay = fx.read_exr(os.path.join(OUT, "layers_%04d.exr" % sc.frame_current))
img = np.stack([lay["Image." + c] for c in "RGB"], axis=2)
io = np.stack([lay["Io." + c] for c in "RGB"], axis=2)
is_ = np.stack([lay["Is." + c] for c in "RGB"], axis=2)
got = np.stack([comp[c] for c in "RGB"], axis=2)
want = (img + io) + is_  # float32, the Mix nodes' order
err = np.abs(got - want) / np.maximum(1.0, np.abs(want))
check(float(io.max()) > 0 and float(img.max()) > 0, "both layers rendered (Cycles max %.4g, Io max %.4g)" % (img.max(), io.max()))
check(float(err.max()) <= 2 ** -23, "composite = Image + Io + Is to float rounding (max relative difference %.3g)" % err.max())
check(np.array_equal(comp["A"], lay["Image.A"]), "the composite's alpha is Cycles'")
fx.finish(fx.failures)

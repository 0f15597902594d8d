"""The "Add shaft dust pass" operator: the main scene (Cycles or EEVEE) renders the room, a
linked scene rendered by the SHAFT engine renders the dust, and the main scene's compositor
adds the dust (Io + Is) over the main render.

The dust scene holds the main scene's objects and collections themselves (linked, no copies),
its camera, frame range and resolution; the depth holdout is shaft's own (a camera ray stops
at the first surface, so dust behind a wall is not there to add). Rendering the main scene
renders both scenes and composites them: Composite = Image + Io + Is (alpha: the main
render's).
"""

import bpy

GROUP = "shaft dust over"


def dust_group():
    """The node group Image, Io, Is -> Image + Io + Is (two Mix nodes, Add, factor 1, unclamped)."""
    ng = bpy.data.node_groups.get(GROUP)
    if ng is not None:
        return ng
    ng = bpy.data.node_groups.new(GROUP, "CompositorNodeTree")
    for name in ("Image", "Io", "Is"):
        ng.inputs.new("NodeSocketColor", name)
    ng.outputs.new("NodeSocketColor", "Image")
    gin = ng.nodes.new("NodeGroupInput")
    gout = ng.nodes.new("NodeGroupOutput")
    gin.location, gout.location = (-400, 0), (400, 0)
    add1 = ng.nodes.new("CompositorNodeMixRGB")
    add2 = ng.nodes.new("CompositorNodeMixRGB")
    for n, x in ((add1, -100), (add2, 150)):
        n.blend_type = "ADD"
        n.use_clamp = False
        n.inputs["Fac"].default_value = 1.0
        n.location = (x, 0)
    ng.links.new(gin.outputs["Image"], add1.inputs[1])
    ng.links.new(gin.outputs["Io"], add1.inputs[2])
    ng.links.new(add1.outputs["Image"], add2.inputs[1])
    ng.links.new(gin.outputs["Is"], add2.inputs[2])
    ng.links.new(add2.outputs["Image"], gout.inputs["Image"])
    return ng


def add_dust_pass(main):
    """Makes (or refreshes) the dust scene of `main` and its compositor nodes; returns the
    dust scene and the names of Volume objects the main scene still renders (not in a
    collection of their own)."""
    if main.render.engine == "SHAFT":
        raise ValueError("scene \"%s\" already renders with shaft: add the dust pass to the Cycles or EEVEE scene"
                         % main.name)
    if main.camera is None:
        raise ValueError("scene \"%s\" has no active camera" % main.name)
    name = main.name + " shaft dust"
    dust = bpy.data.scenes.get(name) or bpy.data.scenes.new(name)
    for ob in main.collection.objects:
        if ob.name not in dust.collection.objects:
            dust.collection.objects.link(ob)
    for c in main.collection.children:
        if c.name not in dust.collection.children:
            dust.collection.children.link(c)
    dust.camera = main.camera
    dust.world = main.world
    r, d = main.render, dust.render
    for k in ("resolution_x", "resolution_y", "resolution_percentage", "pixel_aspect_x", "pixel_aspect_y",
              "fps", "fps_base", "threads_mode", "threads"):
        setattr(d, k, getattr(r, k))
    dust.frame_start, dust.frame_end, dust.frame_step = main.frame_start, main.frame_end, main.frame_step
    d.engine = "SHAFT"
    # The dust is shaft's to render: a child collection holding only Volume objects is
    # excluded from the main scene's view layers (the dust scene keeps it).
    held = set()
    for vl in main.view_layers:
        for lc in vl.layer_collection.children:
            obs = lc.collection.all_objects
            if len(obs) and all(o.type == "VOLUME" for o in obs):
                lc.exclude = True
                held.update(o.name for o in obs)
    loose = [o.name for o in main.collection.objects if o.type == "VOLUME" and o.name not in held]

    main.use_nodes = True
    nt = main.node_tree
    rl_main = next((n for n in nt.nodes if n.type == "R_LAYERS" and n.scene in (None, main)), None)
    if rl_main is None:
        rl_main = nt.nodes.new("CompositorNodeRLayers")
        rl_main.scene = main
    rl_dust = next((n for n in nt.nodes if n.type == "R_LAYERS" and n.scene == dust), None)
    if rl_dust is None:
        rl_dust = nt.nodes.new("CompositorNodeRLayers")
        rl_dust.scene = dust
        rl_dust.name = rl_dust.label = "shaft dust"
    rl_dust.location = (rl_main.location.x, rl_main.location.y - 400)
    grp = next((n for n in nt.nodes if n.type == "GROUP" and n.node_tree and n.node_tree.name == GROUP), None)
    if grp is None:
        grp = nt.nodes.new("CompositorNodeGroup")
        grp.node_tree = dust_group()
        grp.name = grp.label = GROUP
    grp.location = (rl_main.location.x + 300, rl_main.location.y)
    comp = next((n for n in nt.nodes if n.type == "COMPOSITE"), None)
    if comp is None:
        comp = nt.nodes.new("CompositorNodeComposite")
    comp.location = (grp.location.x + 250, grp.location.y)
    for sock in list(comp.inputs["Image"].links):
        nt.links.remove(sock)
    nt.links.new(rl_main.outputs["Image"], grp.inputs["Image"])
    nt.links.new(rl_dust.outputs["Io"], grp.inputs["Io"])
    nt.links.new(rl_dust.outputs["Is"], grp.inputs["Is"])
    nt.links.new(grp.outputs["Image"], comp.inputs["Image"])
    return dust, loose


class SHAFT_OT_add_dust_pass(bpy.types.Operator):
    """Render the dust with shaft in a linked scene and add it over this scene's render in the compositor"""
    bl_idname = "scene.shaft_add_dust_pass"
    bl_label = "Add shaft dust pass"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            dust, loose = add_dust_pass(context.scene)
        except ValueError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        if loose:
            self.report({"WARNING"}, "%s also render in \"%s\": move the dust volume into a collection of its own so "
                        "that only shaft renders it" % (", ".join(loose), context.scene.name))
        self.report({"INFO"}, "scene \"%s\" renders the dust; the compositor adds it" % dust.name)
        return {"FINISHED"}


def _menu(self, context):
    self.layout.operator(SHAFT_OT_add_dust_pass.bl_idname)


def register():
    bpy.utils.register_class(SHAFT_OT_add_dust_pass)
    bpy.types.TOPBAR_MT_render.append(_menu)


def unregister():
    bpy.types.TOPBAR_MT_render.remove(_menu)
    bpy.utils.unregister_class(SHAFT_OT_add_dust_pass)

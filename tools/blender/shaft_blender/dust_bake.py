"""The dust recipe panel of a Volume object and its "Bake dust" operator.

The panel (Properties > Volume data > "shaft dust recipe") holds `volume.shaft_recipe`, the
recipe's keys made from `shaft.recipe_schema()` (recipe_props). "Bake dust" bakes that recipe
with the shaft module in Blender's process and points the volume at the result:
  * a recipe without motion: one file, `//shaft_dust/<volume>.vdb` beside the .blend;
  * with motion: the scene's frame range, `//shaft_dust/<volume>.####.vdb`, the volume a
    sequence starting at the scene's first frame. Unless the recipe sets them, motion.fps is
    the scene's frame rate and motion.start_frame its first frame (t = 0 there).
The frames are baked in order by one `shaft.Baker`, which carries a turbulent flow's
checkpoint from frame to frame (docs/bake.md), as `shaft-bake --frames` does. Each file is
written by the module (a temporary name, then a rename), so a failed or
cancelled bake leaves the files before it and no partial one, and the volume keeps its old
file. Progress goes to the window manager's progress bar and the status bar; Esc (when run
from the panel) stops after the frame being baked.
"""

import os

import bpy
from bpy.props import IntProperty, StringProperty

from . import recipe_props

_classes = []


class BakeFailure(Exception):
    """One line of Blender's report."""


def dust_folder(scene):
    if not bpy.data.filepath:
        raise BakeFailure("save the .blend first: the dust is written beside it (//shaft_dust/)")
    return os.path.join(os.path.dirname(bpy.path.abspath(bpy.data.filepath)), "shaft_dust")


def bake_plan(scene, volume_data):
    """(recipe dict, [(frame or None, path)]) of the volume's recipe."""
    doc = recipe_props.recipe_doc(volume_data.shaft_recipe)
    folder = dust_folder(scene)
    stem = bpy.path.clean_name(volume_data.name)
    if "motion" not in doc:
        return doc, [(None, os.path.join(folder, stem + ".vdb"))]
    motion = doc["motion"]
    motion.setdefault("fps", scene.render.fps / scene.render.fps_base)
    motion.setdefault("start_frame", scene.frame_start)
    frames = range(scene.frame_start, scene.frame_end + 1, max(1, scene.frame_step))
    return doc, [(f, os.path.join(folder, "%s.%04d.vdb" % (stem, f))) for f in frames]


def point_volume(volume_data, plan, scene):
    """Points the volume at the baked file or sequence (paths relative to the .blend)."""
    first = plan[0][1]
    volume_data.filepath = bpy.path.relpath(first)
    volume_data.is_sequence = plan[0][0] is not None
    if volume_data.is_sequence:
        volume_data.frame_start = plan[0][0]
        volume_data.frame_duration = plan[-1][0] - plan[0][0] + 1
        volume_data.frame_offset = plan[0][0] - 1  # file N at frame N (Blender counts from file 1)
        volume_data.sequence_mode = "CLIP"


def bake_one(baker, frame, path, progress=None):
    """One frame of a shaft.Baker (which carries a turbulent flow's checkpoint to the next)."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    baker.bake(frame, progress=progress).write(path)


def _module():
    from . import engine
    shaft = engine.find_module()
    if shaft is None:
        raise BakeFailure("the shaft Python module was not found: set the add-on's shaft build folder "
                          "(or $SHAFT_BUILD_DIR)")
    return shaft


def _threads(scene):
    return scene.render.threads if scene.render.threads_mode == "FIXED" else None


def _one_line(e):
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _volume_selected(context):
    ob = context.object
    return ob is not None and ob.type == "VOLUME"


class SHAFT_OT_bake_dust(bpy.types.Operator):
    """Bake the volume's shaft recipe to OpenVDB beside the .blend and point the volume at it"""
    bl_idname = "shaft.bake_dust"
    bl_label = "Bake dust"

    @classmethod
    def poll(cls, context):
        return _volume_selected(context)

    def prepare(self, context):
        self.shaft = _module()
        self.volume = context.object.data
        self.scene = context.scene
        self.doc, self.plan = bake_plan(self.scene, self.volume)
        self.baker = self.shaft.Baker(self.doc, threads=_threads(self.scene))
        self.done = 0
        context.window_manager.progress_begin(0, len(self.plan))

    def status(self, context, text):
        ws = getattr(context, "workspace", None)
        if ws is not None:
            ws.status_text_set(text)

    def step(self, context):
        frame, path = self.plan[self.done]
        n = len(self.plan)
        self.status(context, "shaft: baking %s (%d/%d)" % (os.path.basename(path), self.done + 1, n))

        def progress(phase, done, total):
            if total:
                context.window_manager.progress_update(self.done + min(1.0, done / total))
        bake_one(self.baker, frame, path, progress)
        self.done += 1
        context.window_manager.progress_update(self.done)

    def finish(self, context, ok):
        context.window_manager.progress_end()
        self.status(context, None)
        if ok:
            point_volume(self.volume, self.plan, self.scene)
            self.report({"INFO"}, "shaft: baked %d file(s) to %s" % (len(self.plan), os.path.dirname(self.plan[0][1])))

    def execute(self, context):
        try:
            self.prepare(context)
            while self.done < len(self.plan):
                self.step(context)
        except BaseException as e:  # the module's errors too: a report, never a crash
            self.report({"ERROR"}, "shaft: " + _one_line(e))
            if hasattr(self, "plan"):
                self.finish(context, False)
            return {"CANCELLED"}
        self.finish(context, True)
        return {"FINISHED"}

    def invoke(self, context, event):
        try:
            self.prepare(context)
        except BaseException as e:
            self.report({"ERROR"}, "shaft: " + _one_line(e))
            return {"CANCELLED"}
        self.timer = context.window_manager.event_timer_add(0.01, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            context.window_manager.event_timer_remove(self.timer)
            self.finish(context, False)
            self.report({"WARNING"}, "shaft: bake stopped after %d of %d file(s)" % (self.done, len(self.plan)))
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            self.step(context)
        except BaseException as e:
            context.window_manager.event_timer_remove(self.timer)
            self.report({"ERROR"}, "shaft: " + _one_line(e))
            self.finish(context, False)
            return {"CANCELLED"}
        if self.done < len(self.plan):
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self.timer)
        self.finish(context, True)
        return {"FINISHED"}


class _RecipeArray:
    """An operator on a recipe array: `collection` of the group at `data_path` (from the volume)."""
    bl_options = {"UNDO", "INTERNAL"}
    data_path: StringProperty()
    collection: StringProperty()

    def items(self, context):
        return getattr(context.object.data.path_resolve(self.data_path), self.collection)


class SHAFT_OT_recipe_item_add(_RecipeArray, bpy.types.Operator):
    """Add an element (a driver) to a recipe array"""
    bl_idname = "shaft.recipe_item_add"
    bl_label = "Add"

    def execute(self, context):
        self.items(context).add()
        return {"FINISHED"}


class SHAFT_OT_recipe_item_remove(_RecipeArray, bpy.types.Operator):
    """Remove this element from the recipe array"""
    bl_idname = "shaft.recipe_item_remove"
    bl_label = "Remove"
    index: IntProperty()

    def execute(self, context):
        self.items(context).remove(self.index)
        return {"FINISHED"}


class SHAFT_PT_recipe(bpy.types.Panel):
    """The dust recipe (shaft-bake's keys) of a Volume object."""
    bl_label = "shaft dust recipe"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "data"

    @classmethod
    def poll(cls, context):
        return _volume_selected(context)

    def draw(self, context):
        layout = self.layout
        recipe = getattr(context.object.data, "shaft_recipe", None)
        if recipe is None:
            layout.label(text="the shaft module was not found when the add-on was registered", icon="ERROR")
            return
        layout.operator(SHAFT_OT_bake_dust.bl_idname, icon="RENDER_ANIMATION")
        layout.use_property_split = True
        recipe_props.draw(layout, recipe)


def register():
    from . import engine
    shaft = engine.find_module()
    if shaft is not None:
        root, _ = recipe_props.make_groups(bpy, shaft.recipe_schema(), "recipe", _classes)
        for cls in _classes:
            bpy.utils.register_class(cls)
        bpy.types.Volume.shaft_recipe = bpy.props.PointerProperty(type=root)
    for cls in (SHAFT_OT_bake_dust, SHAFT_OT_recipe_item_add, SHAFT_OT_recipe_item_remove, SHAFT_PT_recipe):
        bpy.utils.register_class(cls)


def unregister():
    for cls in (SHAFT_PT_recipe, SHAFT_OT_recipe_item_remove, SHAFT_OT_recipe_item_add, SHAFT_OT_bake_dust):
        bpy.utils.unregister_class(cls)
    if hasattr(bpy.types.Volume, "shaft_recipe"):
        del bpy.types.Volume.shaft_recipe
    while _classes:
        bpy.utils.unregister_class(_classes.pop())

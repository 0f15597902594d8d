"""shaft for Blender: the SHAFT render engine (F12 renders the dust in process), export a
Blender shot as a shaft scene, import a shaft scene.

Install: Edit > Preferences > Add-ons > Install… and pick a zip of this folder
(`shaft_blender/`), or copy the folder into Blender's `scripts/addons/`. Then
File > Export > shaft scene (.json) and File > Import > shaft scene (.json).
Headless: tools/blender/shaft_export.py and shaft_import.py (docs/blender.md).
"""

bl_info = {
    "name": "shaft scene (.json)",
    "author": "shaft",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Render Properties > Render Engine > shaft; Volume Properties > shaft dust recipe; "
                "File > Export / Import > shaft scene",
    "description": "Render the dust with shaft (render engine SHAFT); export cameras, lights, meshes and the dust "
                   "volume to a shaft-render scene; import them back",
    "category": "Render",
}

try:
    import bpy
    from bpy.props import BoolProperty, StringProperty
    from bpy_extras.io_utils import ExportHelper, ImportHelper
except ImportError:  # imported outside Blender (convert.py is pure Python)
    bpy = None

if bpy is not None:

    class SHAFT_OT_export(bpy.types.Operator, ExportHelper):
        """Write the scene as a shaft-render scene (JSON) with world-space OBJ files beside it"""
        bl_idname = "export_scene.shaft"
        bl_label = "Export shaft scene"
        filename_ext = ".json"
        filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
        skip_unsupported: BoolProperty(name="Skip unsupported", default=False,
                                       description="Skip area lights and the like with a warning instead of refusing")

        def execute(self, context):
            from . import exporter
            try:
                exporter.export_scene(self.filepath, context.scene, self.skip_unsupported,
                                      log=lambda m: self.report({"INFO"}, m))
            except exporter.ExportError as e:
                self.report({"ERROR"}, str(e))
                return {"CANCELLED"}
            return {"FINISHED"}

    class SHAFT_OT_import(bpy.types.Operator, ImportHelper):
        """Build the camera, lights, geometry and volume of a shaft-render scene"""
        bl_idname = "import_scene.shaft"
        bl_label = "Import shaft scene"
        filename_ext = ".json"
        filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

        def execute(self, context):
            from . import importer
            importer.import_scene(self.filepath, context.scene, clear=False, log=lambda m: self.report({"INFO"}, m))
            return {"FINISHED"}

    def _menu_export(self, context):
        self.layout.operator(SHAFT_OT_export.bl_idname, text="shaft scene (.json)")

    def _menu_import(self, context):
        self.layout.operator(SHAFT_OT_import.bl_idname, text="shaft scene (.json)")

    class SHAFT_AP_preferences(bpy.types.AddonPreferences):
        bl_idname = __package__
        build_dir: StringProperty(name="shaft build folder", subtype="DIR_PATH",
                                  description="shaft's build tree (its python/ holds the shaft module, its "
                                              "shaft-render the fallback); empty: the module must be importable")

        def draw(self, context):
            self.layout.prop(self, "build_dir")

    def register():
        from . import dust_bake, dust_pass, engine
        bpy.utils.register_class(SHAFT_AP_preferences)
        engine.register()
        dust_pass.register()
        dust_bake.register()
        bpy.utils.register_class(SHAFT_OT_export)
        bpy.utils.register_class(SHAFT_OT_import)
        bpy.types.TOPBAR_MT_file_export.append(_menu_export)
        bpy.types.TOPBAR_MT_file_import.append(_menu_import)

    def unregister():
        bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
        bpy.types.TOPBAR_MT_file_export.remove(_menu_export)
        bpy.utils.unregister_class(SHAFT_OT_import)
        bpy.utils.unregister_class(SHAFT_OT_export)
        from . import dust_bake, dust_pass, engine
        dust_bake.unregister()
        dust_pass.unregister()
        engine.unregister()
        bpy.utils.unregister_class(SHAFT_AP_preferences)

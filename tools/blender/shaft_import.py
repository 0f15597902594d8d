"""Headless import of a shaft scene into Blender:

    blender -b --factory-startup --python tools/blender/shaft_import.py -- scene.json -o shot.blend

Builds the camera, lights, geometry and volume (replacing the startup scene's objects) and
saves the .blend.
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402

from shaft_blender import importer  # noqa: E402


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="shaft_import.py", description="Build a Blender scene from a shaft scene")
    ap.add_argument("scene", help="shaft scene JSON")
    ap.add_argument("-o", "--output", required=True, help=".blend to write")
    args = ap.parse_args(argv)
    try:
        importer.import_scene(args.scene, bpy.context.scene, clear=True,
                              log=lambda m: print("shaft_import: " + m, file=sys.stderr))
        bpy.context.scene.render.engine = "CYCLES"
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.output))
    except (OSError, ValueError, KeyError) as e:
        print("shaft_import: error: %s: %s" % (args.scene, e), file=sys.stderr)
        sys.stderr.flush()
        os._exit(2)


main()

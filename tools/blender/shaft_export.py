"""Headless export of a .blend to a shaft scene:

    blender -b shot.blend --python tools/blender/shaft_export.py -- -o scene.json [--frame N] [--skip-unsupported]

Writes scene.json and one world-space OBJ per mesh object (and material) beside it.
Exit status: 0 written, 2 the scene cannot be represented (the message says what to change).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bpy  # noqa: E402

from shaft_blender import exporter  # noqa: E402


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser(prog="shaft_export.py", description="Export the loaded .blend as a shaft scene")
    ap.add_argument("-o", "--output", required=True, help="scene JSON to write (OBJ files go beside it)")
    ap.add_argument("--frame", type=int, help="frame to export (default: the file's current frame)")
    ap.add_argument("--skip-unsupported", action="store_true",
                    help="skip objects shaft cannot represent (area lights, ...) with a warning")
    args = ap.parse_args(argv)
    if args.frame is not None:
        bpy.context.scene.frame_set(args.frame)
    try:
        exporter.export_scene(args.output, bpy.context.scene, args.skip_unsupported,
                              log=lambda m: print("shaft_export: " + m, file=sys.stderr))
    except exporter.ExportError as e:
        print("shaft_export: error: %s: %s" % (bpy.data.filepath or "(unsaved scene)", e), file=sys.stderr)
        sys.stderr.flush()
        os._exit(2)  # Blender ignores a script's exceptions and exits 0 in background mode
    except Exception as e:  # an I/O failure
        print("shaft_export: error: %s" % e, file=sys.stderr)
        sys.stderr.flush()
        os._exit(3)


main()

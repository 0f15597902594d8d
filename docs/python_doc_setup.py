"""What docs/python.md's picture scripts share: their command line (output, --build,
--resolution W,H, --voxel V: small pictures for docs/make_pictures.py --check), and the
shaft module of that build with matplotlib (Agg) and numpy imported."""
import argparse
import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def setup(description):
    """Parses the script's arguments; returns (args, shaft, pyplot, numpy)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("output")
    ap.add_argument("--build", default=str(ROOT / "build"))
    ap.add_argument("--resolution", default=None, help="W,H (default: the scene's 640x360)")
    ap.add_argument("--voxel", type=float, default=None, help="bake voxel size (default: the recipe's)")
    a = ap.parse_args()
    sys.path.insert(0, os.path.join(a.build, "python"))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import shaft
    return a, shaft, plt, np

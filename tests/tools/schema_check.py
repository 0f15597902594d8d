#!/usr/bin/env python3
"""The --schema dumps against an independent validator (Debian's python3-jsonschema).

usage: schema_check.py BIN_DIR SOURCE_DIR

Each dump must be a valid JSON Schema 2020-12; it must accept every bundled scene and
recipe and the tools' own resolved recipes, and reject what the tools reject: a misspelt
key, a key of another type (a spot's cone_angle on a point light), a value out of range,
a value not among the allowed ones. For each refused document the tool itself is run too,
so that the schema and the reader agree. Exit 77 (skipped) without python3-jsonschema.
"""
import glob
import json
import os
import subprocess
import sys
import tempfile

try:
    import jsonschema
except ImportError:
    print("schema_check: python3-jsonschema is not installed (scripts/setup-debian.sh installs it)")
    sys.exit(77)


def dump(tool):
    out = subprocess.run([tool, "--schema"], check=True, capture_output=True, text=True).stdout
    schema = json.loads(out)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def main():
    bin_dir, src = sys.argv[1], sys.argv[2]
    render, bake = os.path.join(bin_dir, "shaft-render"), os.path.join(bin_dir, "shaft-bake")
    scene_v, recipe_v = dump(render), dump(bake)
    failures = []

    def expect(validator, doc, valid, what):
        errors = list(validator.iter_errors(doc))
        if valid and errors:
            failures.append(f"{what}: refused by the schema: {errors[0].message}")
        if not valid and not errors:
            failures.append(f"{what}: accepted by the schema")

    scenes = sorted(glob.glob(f"{src}/grids/*scene*.json") + glob.glob(f"{src}/grids/fig5_*_th*.json") +
                    glob.glob(f"{src}/bench/trade/*scene*.json"))
    recipes = sorted(glob.glob(f"{src}/grids/*.recipe.json") + glob.glob(f"{src}/bench/trade/*.recipe.json"))
    assert len(scenes) >= 7 and len(recipes) >= 7, (scenes, recipes)
    for path in scenes:
        expect(scene_v, json.load(open(path)), True, path)
    for path in recipes:
        expect(recipe_v, json.load(open(path)), True, path)
        resolved = json.loads(subprocess.run([bake, path, "--print-recipe"], check=True, capture_output=True,
                                             text=True).stdout)
        expect(recipe_v, resolved, True, path + " (resolved)")

    base_scene = json.load(open(f"{src}/grids/default_scene.json"))
    bad_scenes = {
        "misspelt camera key": lambda d: d["camera"].update({"fvo": 30}),
        "misspelt top-level key": lambda d: d.update({"lihgts": []}),
        "a spot's key on a directional light": lambda d: d["lights"][0].update({"cone_angle": 20}),
        "an unknown light type": lambda d: d["lights"][0].update({"type": "laser"}),
        "fov out of range": lambda d: d["camera"].update({"fov": 200}),
        "no lights": lambda d: d.update({"lights": []}),
        "a preset that does not exist": lambda d: d.setdefault("render", {}).update({"preset": "ultra"}),
        "a resolution of 3 numbers": lambda d: d["camera"].update({"resolution": [1, 2, 3]}),
    }
    with tempfile.TemporaryDirectory() as tmp:
        for what, change in bad_scenes.items():
            doc = json.loads(json.dumps(base_scene))
            change(doc)
            expect(scene_v, doc, False, "scene with " + what)
            path = os.path.join(tmp, "bad.json")
            doc["volume"]["path"] = os.path.join(src, "grids", doc["volume"]["path"])
            json.dump(doc, open(path, "w"))
            run = subprocess.run([render, path, "-o", os.path.join(tmp, "x.exr")], capture_output=True, text=True)
            if run.returncode != 2:
                failures.append(f"scene with {what}: shaft-render exit {run.returncode}, expected 2")
        base_recipe = json.load(open(f"{src}/grids/default.recipe.json"))
        bad_recipes = {
            "misspelt density key": lambda d: d.setdefault("density", {}).update({"sigam": 0.5}),
            "a cone key on a box domain": lambda d: d.setdefault("domain", {}).update({"apex": [0, 0, 1]}),
            "sigma of 0": lambda d: d.setdefault("density", {}).update({"sigma": 0}),
            "an unknown direction model": lambda d: d.setdefault("direction", {}).update({"model": "spiral"}),
        }
        for what, change in bad_recipes.items():
            doc = json.loads(json.dumps(base_recipe))
            change(doc)
            expect(recipe_v, doc, False, "recipe with " + what)
            path = os.path.join(tmp, "bad.recipe.json")
            json.dump(doc, open(path, "w"))
            run = subprocess.run([bake, path, "--print-recipe"], capture_output=True, text=True)
            if run.returncode != 2:
                failures.append(f"recipe with {what}: shaft-bake exit {run.returncode}, expected 2")
    for f in failures:
        print("FAIL", f)
    checked = len(scenes) + 2 * len(recipes) + len(bad_scenes) + len(bad_recipes)
    print(f"schema_check: {checked - len(failures)} passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

"""Scene: the library's parsing, key access, re-validation."""
import json

import pytest

import shaft
from conftest import SOURCE


def test_dict_and_path_agree(scene_file):
    doc = json.loads(scene_file.read_text())
    a = shaft.Scene(scene_file)
    b = shaft.Scene(doc, base_dir=scene_file.parent)
    assert a.resolved == b.resolved
    assert a.file == str(scene_file) and b.file is None


def test_keys_come_from_the_resolved_scene(scene_file):
    s = shaft.Scene(scene_file)
    keys = s.keys()
    assert "model.k_c" in keys and "camera.fov" in keys and "lights[0].intensity" in keys
    for k in keys:
        assert k in s
        s[k]  # every key reads
    schema = shaft.scene_schema()  # shaft-render --schema
    assert "\"k_c\"" in json.dumps(schema) and "\"fov\"" in json.dumps(schema)
    assert "mu" in json.dumps(shaft.recipe_schema())


def test_item_and_attribute_access(scene_file):
    s = shaft.Scene(scene_file)
    assert s["model.k_c"] == s.model.k_c == s.resolved["model"]["k_c"]
    assert s.lights[0].type == "directional" and s["lights.0.type"] == "directional"
    assert s.camera.resolution == [640, 360]
    s["model.k_c"] = 3
    assert s.model.k_c == 3
    s.model.c2 = [0.01, 0.02, 0.03]
    assert s["model.c2"] == [0.01, 0.02, 0.03]
    s.lights[0].intensity = 5
    assert s.resolved["lights"][0]["intensity"] == 5
    s.camera["from"] = [-1.8, -1.3, 1.2]
    assert s.camera["from"] == [-1.8, -1.3, 1.2]
    s.update({"camera.fov": 40, "render.spp": 2})
    assert s.camera.fov == 40 and s.render.spp == 2
    with pytest.raises(AttributeError, match="did you mean model.k_c"):
        s.model.kc
    with pytest.raises(KeyError):
        s["model.nonsense"]


def test_bad_value_raises_and_keeps_the_scene(scene_file):
    s = shaft.Scene(scene_file)
    before = s.resolved
    with pytest.raises(shaft.InputError, match=r"default_scene.json: model.k_c: expected a number in \[0, inf\)"):
        s.model.k_c = -1
    with pytest.raises(shaft.InputError, match="unknown key"):
        s["model.kc"] = 1
    with pytest.raises(shaft.InputError, match="camera.resolution"):
        s["camera.resolution"] = [0, 10]
    with pytest.raises(ValueError):
        s["model.k_c"] = float("nan")
    assert s.resolved == before


def test_preset_and_overrides_fold(scene_file):
    s = shaft.Scene(scene_file, preset="draft", overrides=["model.io_gain=2"])
    assert s.render.preset == "draft" and s.model.io_gain == 2
    draft_step = s.render.step
    # Later changes of the same keys win (the preset and --set were folded into the document).
    s["render.step"] = draft_step * 2
    assert s.render.step == draft_step * 2
    s["model.io_gain"] = 3
    assert s.model.io_gain == 3
    # render.preset as --set render.preset does: the preset's knobs replace the file's.
    s["render.preset"] = "final"
    assert s.render.preset == "final" and s.render.spp == shaft.Scene(scene_file, preset="final").render.spp


def test_shorthand_model(scene_file):
    s = shaft.Scene(scene_file)
    s["model"] = "physical"
    assert s.model.name == "physical"


def test_references():
    assert "model.k_c" in shaft.scene_reference()
    assert "density.mu" in shaft.recipe_reference()
    assert shaft.preset_names() == ["draft", "preview", "final", "reference"]
    assert (SOURCE / "grids/default_scene.json").exists()

"""shaft: dust in a shaft of light (Shin & Olano's model), in process.

    import shaft
    grids = shaft.bake({"density": {"mu": 0.5, "sigma": 0.5}})   # or a recipe path
    grids.write("dust.vdb")
    scene = shaft.Scene("grids/default_scene.json", preset="draft")
    scene["volume.path"] = "dust.vdb"
    r = shaft.Renderer(scene, threads=2)
    frame = r.render()                 # frame.beauty: (h, w, 4) float32, no copy
    scene.model.k_c = 3                # re-validated; the next render keeps grids and shadow maps
    frame = r.render()
    frame.write_exr("out.exr", preview="out.png")

Errors are shaft.InputError (also a ValueError), shaft.RuntimeFailure and
shaft.Cancelled (a KeyboardInterrupt: Ctrl-C during a bake or render), with the messages
of shaft-bake and shaft-render. docs/python.md has the reference and a worked example.
"""
from . import _shaft
from ._shaft import (Baker, Cancelled, Error, Frame, Grids, InputError, RuntimeFailure, bake, library_versions,
                     preset_names, read, recipe_reference, recipe_schema, scene_reference, scene_schema)

__version__ = _shaft.__version__
__all__ = ["Baker", "Cancelled", "Error", "Frame", "Grids", "InputError", "Renderer", "RuntimeFailure", "Scene", "bake",
           "library_versions", "preset_names", "read", "recipe_reference", "recipe_schema", "scene_reference",
           "scene_schema"]

Scene = _shaft.Scene


def _join(path, name):
    if isinstance(name, int):
        return f"{path}[{name}]"
    return f"{path}.{name}" if path else name


def _wrap(scene, path, error=KeyError):
    try:
        value = scene[path]
    except KeyError as e:
        raise error(e.args[0] if e.args else path) from None
    if isinstance(value, dict) or (isinstance(value, list) and value and isinstance(value[0], dict)):
        return _Node(scene, path)
    return value


class _Node:
    """A section of a Scene (scene.model, scene.lights[0]): attribute and item access to its
    keys, read from and written to the scene (every write re-validated)."""

    __slots__ = ("_scene", "_path")

    def __init__(self, scene, path):
        object.__setattr__(self, "_scene", scene)
        object.__setattr__(self, "_path", path)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return _wrap(self._scene, _join(self._path, name), AttributeError)

    def __setattr__(self, name, value):
        self._scene[_join(self._path, name)] = value

    def __getitem__(self, key):
        if isinstance(key, int) and key < 0:
            key += len(self)
        return _wrap(self._scene, _join(self._path, key))

    def __setitem__(self, key, value):
        if isinstance(key, int) and key < 0:
            key += len(self)
        self._scene[_join(self._path, key)] = value

    def __len__(self):
        return len(self._scene[self._path])

    def __iter__(self):
        value = self._scene[self._path]
        if isinstance(value, list):
            return (self[i] for i in range(len(value)))
        return iter(value)

    def __dir__(self):
        value = self._scene[self._path]
        return list(value) if isinstance(value, dict) else []

    def __eq__(self, other):
        other = other.value() if isinstance(other, _Node) else other
        return self.value() == other

    def value(self):
        """The section as plain Python values (a dict or a list)."""
        return self._scene[self._path]

    def __repr__(self):
        return f"<shaft.Scene {self._path}: {self.value()!r}>"


def _scene_getattr(self, name):
    if name.startswith("_"):
        raise AttributeError(name)
    return _wrap(self, name, AttributeError)


def _scene_setattr(self, name, value):
    if not name.startswith("_") and name in self.resolved:
        self[name] = value
    else:
        raise AttributeError(f"shaft.Scene has no section {name!r} (sections: {', '.join(self.resolved)})")


def _scene_dir(self):
    return sorted(set(object.__dir__(self)) | set(self.resolved))


Scene.__getattr__ = _scene_getattr
Scene.__setattr__ = _scene_setattr
Scene.__dir__ = _scene_dir


class Renderer(_shaft.Renderer):
    __doc__ = _shaft.Renderer.__doc__

    def __init__(self, scene, *, threads=None, progress=None):
        """A renderer of `scene` (a Scene, or a dict or path it is made from); `threads`: the
        worker threads (None: all cores; the image is the same for any count); `progress`:
        a callable (phase, done, total), called in this thread at most 10 times a second."""
        if not isinstance(scene, _shaft.Scene):
            scene = Scene(scene)
        super().__init__(scene, threads=threads, progress=progress)

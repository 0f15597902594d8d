"""Blender properties made from shaft's declared scene schema (`shaft.scene_schema()`, the
JSON Schema `shaft-render --schema` prints): nothing here lists a key.

Each property of the schema's `model` object and `render` object becomes a property of a
PropertyGroup (`scene.shaft_model_knobs`, `scene.shaft_render_knobs`):
  * "number" (or an anyOf whose first number branch is taken: a number or [r, g, b]; a number
    or "auto") -> FloatProperty, min/max from minimum/maximum (exclusive bounds become the
    limit; the library refuses the bound itself), default = the schema's default;
  * "integer" -> IntProperty (bounds clipped to Blender's 32-bit range);
  * "boolean" -> BoolProperty;
  * a string with an enum -> EnumProperty.
A key whose default is not of its property's kind (render.exposure's "auto") is left out.
HOST_DEFAULTS are the keys whose default in Blender is not the library's: a scene made in
Blender renders its dust in Blender's units (the exporter writes them unless the scene came from
shaft, and the panel shows them as the property's default).
Only the properties a user has set (`is_property_set`) become overrides (`--set key=value`),
so an untouched property leaves the scene's own value (the volume material's, the preset's).
"""

import json

INT_MAX = 2 ** 31 - 1
HOST_DEFAULTS = {"model": {"units": "radiometric"}}
RESERVED = {"name", "rna_type"}  # PropertyGroup's own attributes


def section(schema, name):
    """The object schema of scene section `name` ("model", "render")."""
    node = schema["properties"][name]
    if "properties" in node:
        return node
    for branch in node.get("anyOf", []):
        if branch.get("type") == "object" and "properties" in branch:
            return branch
    raise KeyError("the scene schema has no object for %s" % name)


def _number_branch(p):
    if p.get("type") in ("number", "integer"):
        return p
    for b in p.get("anyOf", []):
        if b.get("type") == "number":
            return b
    return None


def knob(key, p):
    """(kind, spec) for schema property p: kind in float, int, bool, enum; None when Blender
    cannot hold it."""
    default = p.get("default")
    desc = p.get("description", "")
    if p.get("unit"):
        desc += " [%s]" % p["unit"]
    if p.get("type") == "string" and "enum" in p:
        if default not in p["enum"]:
            return None
        return "enum", {"items": list(p["enum"]), "default": default, "description": desc}
    if p.get("type") == "boolean":
        if not isinstance(default, bool):
            return None
        return "bool", {"default": default, "description": desc}
    b = _number_branch(p)
    if b is None or isinstance(default, bool) or not isinstance(default, (int, float)):
        return None
    lo = b.get("minimum", b.get("exclusiveMinimum"))
    hi = b.get("maximum", b.get("exclusiveMaximum"))
    if b.get("type") == "integer":
        spec = {"default": int(default), "description": desc,
                "min": max(-INT_MAX - 1, int(lo)) if lo is not None else -INT_MAX - 1,
                "max": min(INT_MAX, int(hi)) if hi is not None else INT_MAX}
        return "int", spec
    spec = {"default": float(default), "description": desc}
    if lo is not None:
        spec["min"] = float(lo)
    if hi is not None:
        spec["max"] = float(hi)
    return "float", spec


def knobs(schema, name):
    """[(key, kind, spec)] of section `name` in the schema's order (sorted keys), with Blender's
    HOST_DEFAULTS in place of the library's defaults."""
    out = []
    host = HOST_DEFAULTS.get(name, {})
    for key, p in section(schema, name)["properties"].items():
        if key in host:
            p = dict(p, default=host[key])
        k = knob(key, p)
        if k is not None:
            out.append((key, k[0], k[1]))
    return out


def identifier(key):
    return key + "_" if key in RESERVED else key


def make_property(kind, spec, label):
    """The Blender property of a knob (kind, spec)."""
    from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty
    if kind == "float":
        return FloatProperty(name=label, precision=4, step=1, **spec)
    if kind == "int":
        return IntProperty(name=label, **spec)
    if kind == "bool":
        return BoolProperty(name=label, **spec)
    return EnumProperty(name=label, items=[(v, v, "") for v in spec["items"]], default=spec["default"],
                        description=spec["description"])


def make_group(bpy, schema, name):
    """A PropertyGroup class for section `name` with one property per knob; its
    `shaft_keys` maps property identifiers to schema keys."""
    ann, keys = {}, {}
    for key, kind, spec in knobs(schema, name):
        ident = identifier(key)
        keys[ident] = key
        ann[ident] = make_property(kind, spec, key.replace("_", " "))
    cls = type("SHAFT_PG_" + name, (bpy.types.PropertyGroup,), {"__annotations__": ann, "shaft_keys": keys,
                                                                 "shaft_section": name})
    return cls


def value_text(v):
    """The `--set` value of a Blender property value: floats by their shortest decimal at
    float32 precision (a typed 0.03 is 0.03, not 0.029999999)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return json.dumps(float("%.7g" % v))
    return json.dumps(v)


def overrides(group):
    """`--set` assignments of the properties set on a PropertyGroup made by make_group."""
    out = []
    for ident, key in group.shaft_keys.items():
        if group.is_property_set(ident):
            out.append("%s.%s=%s" % (group.shaft_section, key, value_text(getattr(group, ident))))
    return out

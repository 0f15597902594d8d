"""The dust recipe as Blender properties, made from shaft's declared recipe schema
(`shaft.recipe_schema()`, the JSON Schema `shaft-bake --schema` prints): nothing here lists a key.

A schema object becomes a PropertyGroup class; its keys become properties:
  * number / integer / boolean / a string or integer with an enum: as in schema_props.knob (a
    number whose default the library computes starts at its lower bound);
  * [x, y, z] (an array of three numbers) -> FloatVectorProperty;
  * a string -> StringProperty (a file path when the schema says "format": "path");
  * an object -> a PointerProperty to the object's own group; an object without a default (an
    optional section, "motion") also gets a toggle `use_<key>`: the recipe has the section only
    when it is on;
  * an array of objects ("drivers") -> a CollectionProperty of the element's group; empty means
    the schema's default.
Keys of an `allOf` if/then branch ("mu" when density.model is "lognormal") carry their
condition: the panel draws them, and the recipe holds them, only while it holds.

`recipe_doc(group)` is the recipe the properties say: the keys a user has set
(`is_property_set`), the choices that decide which keys exist, the sections switched on, and
the non-empty arrays. An untouched group is `{}`: the built-in default recipe.
"""

from . import schema_props

INT_MAX = schema_props.INT_MAX


def fields(node, cond=()):
    """[(key, schema, condition)] of an object schema: its own properties, then each if/then
    branch's, whose condition is a tuple of (choice key, allowed values)."""
    out = [(k, p, cond) for k, p in node.get("properties", {}).items()]
    for a in node.get("allOf", []):
        if "if" not in a:
            continue
        (ck, cp), = a["if"]["properties"].items()
        out += fields(a["then"], cond + ((ck, tuple(cp["enum"])),))
    return out


def _is_vec3(p):
    return p.get("type") == "array" and p.get("minItems") == 3 and p.get("maxItems") == 3 \
        and p.get("items", {}).get("type") == "number"


def _is_object_array(p):
    return p.get("type") == "array" and p.get("items", {}).get("type") == "object"


def _description(p):
    desc = p.get("description", "")
    return desc + (" [%s]" % p["unit"] if p.get("unit") else "")


class Layout:
    """What a generated group holds: for each property identifier its schema key, kind
    ("value", "int_enum", "vec3", "string", "object", "optional", "array"), condition and, for
    objects and arrays, the child Layout."""

    def __init__(self):
        self.items = []  # (ident, key, kind, cond, child)

    def add(self, ident, key, kind, cond, child=None):
        self.items.append((ident, key, kind, cond, child))


def _ident(key, cond, used):
    ident = schema_props.identifier(key)
    if ident in used:  # the same key under two conditions (different meanings): keep both
        ident = "%s__%s" % (ident, "_".join(v for _, vals in cond for v in vals))
    used.add(ident)
    return ident


def make_groups(bpy, node, name, classes):
    """The PropertyGroup class of object schema `node` (children first into `classes`, the
    order to register them in) and its Layout."""
    from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatVectorProperty, PointerProperty,
                           StringProperty)
    ann, layout, used = {}, Layout(), set()
    for key, p, cond in fields(node):
        if key == "version":  # the recipe format's, not the dust's
            continue
        ident = _ident(key, cond, used)
        label = key.replace("_", " ")
        desc = _description(p)
        if p.get("type") == "object":
            child_cls, child = make_groups(bpy, p, name + "_" + key, classes)
            ann[ident] = PointerProperty(type=child_cls, name=label, description=desc)
            optional = "default" not in p
            if optional:
                ann["use_" + ident] = BoolProperty(name=label, default=False, description=desc)
            layout.add(ident, key, "optional" if optional else "object", cond, child)
        elif _is_object_array(p):
            child_cls, child = make_groups(bpy, p["items"], name + "_" + key, classes)
            ann[ident] = CollectionProperty(type=child_cls, name=label, description=desc)
            layout.add(ident, key, "array", cond, child)
        elif _is_vec3(p):
            d = p.get("default", [0.0, 0.0, 0.0])
            b = p["items"]
            spec = {"size": 3, "default": [float(x) for x in d], "description": desc, "name": label}
            if "minimum" in b:
                spec["min"] = float(b["minimum"])
            if "maximum" in b:
                spec["max"] = float(b["maximum"])
            ann[ident] = FloatVectorProperty(**spec)
            layout.add(ident, key, "vec3", cond)
        elif "enum" in p and all(isinstance(v, int) and not isinstance(v, bool) for v in p["enum"]):
            items = [(str(v), str(v), "") for v in p["enum"]]
            ann[ident] = EnumProperty(name=label, items=items, default=str(p.get("default", p["enum"][0])),
                                      description=desc)
            layout.add(ident, key, "int_enum", cond)
        elif p.get("type") == "string" and "enum" not in p:
            sub = "FILE_PATH" if p.get("format") == "path" else "NONE"
            ann[ident] = StringProperty(name=label, default=p.get("default", ""), subtype=sub, description=desc)
            layout.add(ident, key, "string", cond)
        else:
            if p.get("type") in ("number", "integer") and "default" not in p:
                # A default the library computes (domain.dilate: "7 units"): the property starts
                # at the lower bound and goes into the recipe only when set.
                p = dict(p, default=p.get("minimum", p.get("exclusiveMinimum", 0)))
            k = schema_props.knob(key, p)
            if k is None:
                continue
            ann[ident] = schema_props.make_property(k[0], k[1], label)
            layout.add(ident, key, "value", cond)
    cls = type("SHAFT_PG_" + name, (bpy.types.PropertyGroup,), {"__annotations__": ann, "shaft_layout": layout})
    classes.append(cls)
    return cls, layout


def _holds(group, layout, cond):
    """Whether every (choice key, values) of `cond` holds for the group's current values."""
    for ck, vals in cond:
        ident = next(i for i, k, _, c, _ in layout.items if k == ck)
        if getattr(group, ident) not in vals:
            return False
    return True


def visible(group):
    """[(ident, key, kind, child)] of the properties whose conditions hold."""
    layout = group.shaft_layout
    return [(i, k, kind, child) for i, k, kind, c, child in layout.items if _holds(group, layout, c)]


def _choice_keys(layout):
    return {ck for _, _, _, c, _ in layout.items for ck, _ in c}


def _value(group, ident, kind):
    v = getattr(group, ident)
    if kind == "vec3":
        return [float("%.7g" % x) for x in v]
    if kind == "int_enum":
        return int(v)
    if isinstance(v, float):
        return float("%.7g" % v)  # the typed decimal, not float32's expansion (schema_props.value_text)
    return v


def recipe_doc(group):
    """The recipe (a dict) that the group's properties say."""
    doc = {}
    choices = _choice_keys(group.shaft_layout)
    for ident, key, kind, _child in visible(group):
        if kind in ("object", "optional"):
            if kind == "optional" and not getattr(group, "use_" + ident):
                continue
            sub = recipe_doc(getattr(group, ident))
            if sub or kind == "optional":
                doc[key] = sub
        elif kind == "array":
            items = getattr(group, ident)
            if len(items):
                doc[key] = [recipe_doc(item) for item in items]
        elif group.is_property_set(ident) or key in choices:
            doc[key] = _value(group, ident, kind)
    if doc and set(doc) <= choices and all(not group.is_property_set(k) for k in doc):
        return {}  # only the choices, at their defaults: nothing said
    return doc


def draw(layout, group, owner_path=""):
    """Draws the group's visible properties; objects as boxes, arrays with add/remove buttons."""
    for ident, key, kind, child in visible(group):
        if kind in ("object", "optional"):
            box = layout.box()
            head = box.row()
            if kind == "optional":
                head.prop(group, "use_" + ident, text=key)
                if not getattr(group, "use_" + ident):
                    continue
            else:
                head.label(text=key)
            draw(box, getattr(group, ident))
        elif kind == "array":
            items = getattr(group, ident)
            box = layout.box()
            head = box.row()
            head.label(text="%s (%s)" % (key, len(items) or "default"))
            op = head.operator("shaft.recipe_item_add", text="", icon="ADD")
            op.data_path, op.collection = group.path_from_id(), ident
            for n, item in enumerate(items):
                sub = box.box()
                row = sub.row()
                row.label(text="%s[%d]" % (key, n))
                op = row.operator("shaft.recipe_item_remove", text="", icon="X")
                op.data_path, op.collection, op.index = group.path_from_id(), ident, n
                draw(sub, item)
        else:
            layout.prop(group, ident)

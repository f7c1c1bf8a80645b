"""Add > Loomlight Cloth Tile: operators that model weave, knit and heightfield tiles as objects.

Each operator turns its properties into the backend's parameter records
(the properties are generated from the records' field metadata, see
:class:`ParamGroup`), builds the tile with the backend and hands the result to
:mod:`.tile_objects`, which makes the objects. A ``preset`` property lists the
bundled presets of the operator's kind; choosing one fills the parameters.

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

import math
import re
from dataclasses import MISSING, dataclass, fields

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, IntVectorProperty, StringProperty

from ..precompute import presets as presets_mod
from ..precompute.core.errors import InputError, LoomlightError
from ..precompute.geometry.heightfields import GENERATORS, tile_from_generator
from ..precompute.geometry.knit import KnitSpec, build_knit
from ..precompute.geometry.weave import WeaveSpec, build_weave
from ..precompute.geometry.yarn import YarnSpec
from ..precompute.core.schema import Rule, record_problems
from . import tile_objects

#: Preset enum item meaning "the parameters as they are".
CUSTOM = "CUSTOM"
#: Albedo of material ids without a preset material (linear Rec.709).
PALETTE = ((0.80, 0.74, 0.62), (0.10, 0.16, 0.42), (0.62, 0.10, 0.08), (0.80, 0.80, 0.80), (0.20, 0.45, 0.20))


# ---------------------------------------------------------------------------
# Operator properties generated from parameter records


def _rule(f):
    return next((m for m in f.metadata.values() if isinstance(m, Rule)), None)


def _int_bounds(rule):
    lo = None if rule.lo is None else int(math.floor(rule.lo)) + (1 if rule.lo_open else 0)
    hi = None if rule.hi is None else int(math.ceil(rule.hi)) - (1 if rule.hi_open else 0)
    return {k: v for k, v in (("min", lo), ("max", hi)) if v is not None}


def _float_bounds(rule):
    # Closed bounds are hard limits; open ones only soft (the backend rejects the bound itself).
    out = {}
    if rule.lo is not None:
        out["soft_min" if rule.lo_open else "min"] = float(rule.lo)
    if rule.hi is not None:
        out["soft_max" if rule.hi_open else "max"] = float(rule.hi)
    return out


def matrix_text(matrix) -> str:
    """``((1, 0), (0, 1))`` → ``"10,01"`` (rows, row 0 first)."""
    return ",".join("".join(str(int(c)) for c in row) for row in matrix)


_MATRIX_TEXT = re.compile(r"[01]+(?:\s*[,;\s]\s*[01]+)*")


def parse_matrix(text: str):
    """``"10,01"`` (rows separated by ``,``, ``;`` or spaces) → ``[[1, 0], [0, 1]]``; other text unchanged."""
    stripped = text.strip()
    if _MATRIX_TEXT.fullmatch(stripped):
        return [[int(c) for c in row] for row in re.split(r"[,;\s]+", stripped)]
    return stripped


def parse_ids(text: str):
    """``"0, 0, 2"`` → ``[0, 0, 2]``; ``""`` → ``[]``; text with other words unchanged (the record rejects it)."""
    parts = [p for p in re.split(r"[,;\s]+", text.strip()) if p]
    if all(re.fullmatch(r"\d+", p) for p in parts):
        return [int(p) for p in parts]
    return text


def _float32_clean(v: float) -> float:
    """A float property's single-precision value back as the decimal the user typed (7 digits)."""
    return float(f"{v:.7g}")


@dataclass(frozen=True)
class ParamField:
    prop: str  # operator property name
    name: str  # record field name
    rule: Rule


@dataclass(frozen=True)
class ParamGroup:
    """Operator properties for the fields of one :class:`~precompute.core.schema.Record` class.

    Parameters
    ----------
    key : str
        Name of the group in the stored JSON parameters.
    cls : type
        The record class.
    prefix : str
        Property name = prefix + field name.
    defaults : dict
        Property defaults for fields without one (required fields) or to override.
    skip : tuple of str
        Fields not offered (their record default is used).
    """

    key: str
    cls: type
    prefix: str = ""
    defaults: tuple = ()
    skip: tuple = ()

    @property
    def fields(self) -> tuple:
        out = []
        for f in fields(self.cls):
            rule = _rule(f)
            if rule is None and isinstance(f.default, tuple) and f.name.endswith("_materials"):
                # Material id lists are plain fields checked by the record itself.
                rule = Rule("idlist", doc=f.metadata.get("doc", f"{f.name.replace('_', ' ')}: ids, comma separated"))
            if rule is None or f.name in self.skip or rule.kind in ("direction", "directions"):
                continue
            out.append(ParamField(self.prefix + f.name, f.name, rule))
        return tuple(out)

    @property
    def checked_by_schema(self) -> bool:
        """Every field has a schema rule, so :func:`record_problems` sees them all."""
        return all(_rule(f) is not None for f in fields(self.cls))

    def _default(self, f):
        overrides = dict(self.defaults)
        if f.name in overrides:
            return overrides[f.name]
        field = next(x for x in fields(self.cls) if x.name == f.name)
        return None if field.default is MISSING else field.default

    def annotations(self) -> dict:
        """``{property name: bpy.props.…}`` for the record's fields."""
        out = {}
        for f in self.fields:
            rule, default = f.rule, self._default(f)
            label = f.name.replace("_", " ").title()
            common = dict(name=label, description=(rule.doc or label)[:1].upper() + (rule.doc or label)[1:])
            kind = rule.kind
            if kind == "number":
                out[f.prop] = FloatProperty(default=0.0 if default is None else float(default),
                                            **_float_bounds(rule), **common)
            elif kind == "integer":
                out[f.prop] = IntProperty(default=0 if default is None else int(default), **_int_bounds(rule), **common)
            elif kind == "boolean":
                out[f.prop] = BoolProperty(default=bool(default), **common)
            elif kind == "choice":
                items = [(c, c, "") for c in rule.choices]
                out[f.prop] = EnumProperty(items=items, default=default or rule.choices[0], **common)
            elif kind in ("number2", "rgb"):
                n = 3 if kind == "rgb" else 2
                value = (0.0,) * n if default is None else tuple(float(v) for v in default)
                extra = {"subtype": 'COLOR'} if kind == "rgb" else {}
                out[f.prop] = FloatVectorProperty(size=n, default=value, **_float_bounds(rule), **extra, **common)
            elif kind == "integer2":
                value = (1, 1) if default is None else tuple(int(v) for v in default)
                out[f.prop] = IntVectorProperty(size=2, default=value, **_int_bounds(rule), **common)
            elif kind in ("pattern", "matrix01"):
                text = default if isinstance(default, str) else ("" if default is None else matrix_text(default))
                hint = "; rows of 0/1 separated by commas, row 0 first (\"10,01\")"
                if kind == "pattern":
                    hint += ", or a name: \"plain\", \"twill 2/2\", \"satin 5\", \"basket 2\""
                common["description"] += hint
                out[f.prop] = StringProperty(default=text, **common)
            elif kind == "path":
                out[f.prop] = StringProperty(default=default or "", subtype='FILE_PATH', **common)
            elif kind == "idlist":
                common["description"] += " (comma separated, e.g. \"0, 0, 2\"; empty = none)"
                out[f.prop] = StringProperty(default=", ".join(str(int(v)) for v in default or ()), **common)
            else:  # "string"
                out[f.prop] = StringProperty(default=default or "", **common)
        return out

    def values(self, props) -> dict:
        """Field values read from the operator's properties, for :func:`record_problems`."""
        out = {}
        for f in self.fields:
            v = getattr(props, f.prop)
            kind = f.rule.kind
            if isinstance(v, str) and not v.strip() and self._default(f) is None and kind != "path":
                continue  # an optional field left empty: the record's default (None)
            if kind == "number":
                v = _float32_clean(v)
            elif kind in ("number2", "rgb"):
                v = [_float32_clean(x) for x in v]
            elif kind == "integer2":
                v = [int(x) for x in v]
            elif kind in ("pattern", "matrix01"):
                v = parse_matrix(v)
            elif kind == "path":
                v = bpy.path.abspath(v) if v else v
            elif kind == "idlist":
                v = parse_ids(v)
            out[f.name] = v
        return out

    def record(self, props):
        """The record built from the properties; InputError with every problem in one line."""
        values = self.values(props)
        if not self.checked_by_schema:
            return self.cls(**values)  # the record checks its own extra fields (message: "<label>: …")
        values, problems = record_problems(self.cls, values, self.key)
        if problems:
            raise InputError("; ".join(problems))
        return self.cls(**values)

    def fill(self, props, record, *, only_unset: bool = False) -> None:
        """Set the properties from a record (or a mapping of field values)."""
        get = record.get if isinstance(record, dict) else (lambda name, d=None: getattr(record, name, d))
        for f in self.fields:
            if only_unset and props.is_property_set(f.prop):
                continue
            v = get(f.name, None)
            if v is None:
                if self._default(f) is None and f.rule.kind in ("pattern", "matrix01", "string"):
                    setattr(props, f.prop, "")  # an optional field the source leaves out
                continue
            if f.rule.kind in ("pattern", "matrix01") and not isinstance(v, str):
                v = matrix_text(v)
            elif f.rule.kind == "idlist":
                v = ", ".join(str(int(x)) for x in v)
            elif f.rule.kind in ("number2", "rgb", "integer2"):
                v = tuple(v)
            setattr(props, f.prop, v)

    def draw(self, layout, props) -> None:
        for f in self.fields:
            layout.prop(props, f.prop)


# ---------------------------------------------------------------------------
# Presets of a kind


_preset_cache: dict = {}  # kind → {stem: Preset}
_enum_items: dict = {}  # kind → enum items (kept alive: Blender does not copy dynamic item strings)


def preset_kind(preset) -> str:
    """``"weave"``, ``"knit"``, ``"heightfield"`` … of a loaded preset."""
    kind = getattr(preset, "kind", None)
    if kind:
        return str(kind)
    return "heightfield" if getattr(preset, "heightfield", None) is not None else "unknown"


def presets_of_kind(kind: str) -> dict:
    """The bundled presets of one kind, ``{file stem: Preset}``, in file-name order.

    Presets that fail to load are left out of the list (``python -m precompute
    validate`` reports them); they could not fill the parameters anyway.
    """
    if kind not in _preset_cache:
        found = {}
        for path in presets_mod.bundled():
            try:
                preset = presets_mod.load(path)
            except LoomlightError:
                continue
            if preset_kind(preset) == kind:
                found[path.stem] = preset
        _preset_cache[kind] = found
    return _preset_cache[kind]


def _preset_items(kind: str):
    if kind not in _enum_items:
        found = presets_of_kind(kind)
        default = presets_mod.DEFAULT_PRESET.stem  # offered first, so it is what the menu entry makes
        stems = sorted(found, key=lambda stem: (stem != default, stem))
        items = [(stem, stem, (found[stem].description or stem)[:200]) for stem in stems]
        items.append((CUSTOM, "Custom", "The parameters as set below"))
        _enum_items[kind] = items
    return _enum_items[kind]


def _preset_property(kind: str):
    def items(self, context):
        return _preset_items(kind)

    def update(self, context):
        if self.preset != CUSTOM:
            apply_preset(self, kind, self.preset)

    return EnumProperty(
        name="Preset", description=f"Bundled {kind} preset; choosing one fills the parameters",
        items=items, default=0, update=update,
    )


def apply_preset(props, kind: str, stem: str, *, only_unset: bool = False) -> None:
    """Fill the operator's properties from the bundled preset ``stem`` of ``kind``."""
    preset = presets_of_kind(kind).get(stem)
    if preset is None:
        raise InputError(f"no bundled {kind} preset named {stem!r}")
    BUILDERS[kind].fill_from_preset(props, preset, only_unset=only_unset)
    props.preset_applied = stem


def _materials(prefix: str, names, preset, count: int) -> list:
    """Blender materials for ids 0..count-1: the preset's colours where it has them."""
    specs = tuple(getattr(preset, "materials", ())) if preset is not None else ()
    mats = []
    for k in range(count):
        spec = specs[k] if k < len(specs) else None
        if spec is not None:
            name, albedo = spec.name, spec.albedo
        else:
            name = names[k] if k < len(names) and names[k] else f"material {k}"
            albedo = PALETTE[k % len(PALETTE)]
        mats.append(tile_objects.ensure_material(prefix, name, albedo, spec))
    return mats


# ---------------------------------------------------------------------------
# Builders: properties → backend → (name, MeshTile, period, params, yarns, strands)


class HeightfieldBuilder:
    kind = "heightfield"
    groups = {name: ParamGroup(f"heightfield.{name}", gen.params, prefix=f"{name}_",
                               defaults={"weave": (("pattern", "plain"),), "vgroove": (("slope", 1.0),),
                                         "sine": (("amplitude", 0.1),), "image": (("file", ""),)}.get(name, ()))
              for name, gen in GENERATORS.items()}

    @classmethod
    def annotations(cls) -> dict:
        lo, hi = presets_mod.RESOLUTION_MIN, presets_mod.RESOLUTION_MAX
        out = {
            "generator": EnumProperty(
                name="Generator", description="Heightfield generator",
                items=[(name, name.title(), gen.doc) for name, gen in GENERATORS.items()], default="weave",
            ),
            "resolution": IntVectorProperty(
                name="Resolution", description="Texels (rows along y, columns along x); an image uses its own size",
                size=2, default=(64, 64), min=lo, max=hi,
            ),
            "extent": FloatVectorProperty(
                name="Extent", description="Tile size along x and y in scene units (the period)",
                size=2, default=(1.0, 1.0), soft_min=1e-3, unit='LENGTH',
            ),
            "periodic": BoolProperty(name="Periodic", description="The tile repeats", default=True),
        }
        for group in cls.groups.values():
            out.update(group.annotations())
        return out

    @classmethod
    def fill_from_preset(cls, props, preset, *, only_unset=False):
        hf = preset.heightfield
        for prop, value in (("generator", hf.generator), ("resolution", hf.resolution),
                            ("extent", hf.extent), ("periodic", hf.periodic)):
            if value is not None and not (only_unset and props.is_property_set(prop)):
                setattr(props, prop, tuple(value) if isinstance(value, tuple) else value)
        cls.groups[hf.generator].fill(props, hf.params, only_unset=only_unset)

    @classmethod
    def build(cls, props, name):
        generator = props.generator
        params = cls.groups[generator].record(props)
        resolution = None if generator == "image" else tuple(props.resolution)
        extent = tuple(_float32_clean(v) for v in props.extent)
        tile = tile_from_generator(generator, params, resolution, extent, bool(props.periodic), tile_name=name)
        mesh_tile = presets_mod.heightfield_mesh_tile(tile)
        count = max(mesh_tile.material_count, GENERATORS[generator].materials)
        data = {"generator": generator, "resolution": list(tile.resolution), "extent": list(tile.extent),
                "periodic": tile.periodic, generator: params.to_dict()}
        return dict(mesh_tile=mesh_tile, period=tile.extent if tile.periodic else None, params=data, names=(),
                    count=count)

    @classmethod
    def draw(cls, layout, props):
        for prop in ("generator", "resolution", "extent", "periodic"):
            layout.prop(props, prop)
        cls.groups[props.generator].draw(layout, props)


class ClothBuilder:
    """Weave or knit: the spec record, the yarn structure and the mesh settings (as in a preset)."""

    kind = ""
    spec = None  # ParamGroup of the WeaveSpec / KnitSpec
    yarn = ParamGroup("yarn", YarnSpec, prefix="yarn_")
    mesh = ParamGroup("mesh", presets_mod.MeshSettings)

    @staticmethod
    def make(spec, yarn, name):
        raise NotImplementedError

    @classmethod
    def annotations(cls) -> dict:
        return {**cls.spec.annotations(), **cls.mesh.annotations(), **cls.yarn.annotations()}

    @classmethod
    def fill_from_preset(cls, props, preset, *, only_unset=False):
        spec = getattr(preset, cls.kind, None)
        if spec is None:
            raise InputError(f"preset {preset.name!r} has no [{cls.kind}] table")
        cls.spec.fill(props, spec, only_unset=only_unset)
        for group, record in ((cls.yarn, preset.yarn), (cls.mesh, preset.mesh_settings)):
            group.fill(props, record if record is not None else group.cls(), only_unset=only_unset)

    @classmethod
    def build(cls, props, name):
        spec = cls.spec.record(props)
        yarn = cls.yarn.record(props)
        settings = cls.mesh.record(props)
        cloth = cls.make(spec, yarn, name)
        # The same mesher as presets (voxel is a fraction of the thinnest yarn radius).
        mesh_tile = settings.mesh(cloth)
        data = {cls.kind: spec.to_dict(), "yarn": yarn.to_dict(), "mesh": settings.to_dict()}
        count = max(mesh_tile.material_count, len(cloth.material_names),
                    1 + max((int(y.materials.max()) for y in cloth.yarns), default=0))
        return dict(mesh_tile=mesh_tile, period=tuple(float(v) for v in cloth.period), params=data,
                    names=cloth.material_names, count=count, yarns=cloth.yarns, strands=cloth.strands)

    @classmethod
    def draw(cls, layout, props):
        cls.spec.draw(layout, props)
        layout.separator()
        layout.prop(props, "mesher")
        layout.prop(props, "sides" if props.mesher == "tubes" else "voxel")
        layout.separator()
        layout.label(text="Yarn")
        cls.yarn.draw(layout, props)


class WeaveBuilder(ClothBuilder):
    kind = "weave"
    spec = ParamGroup("weave", WeaveSpec)
    make = staticmethod(lambda spec, yarn, name: build_weave(spec, yarn, name=name))


class KnitBuilder(ClothBuilder):
    kind = "knit"
    spec = ParamGroup("knit", KnitSpec)
    make = staticmethod(lambda spec, yarn, name: build_knit(spec, yarn, name=name))


#: Builder per tile kind.
BUILDERS = {"heightfield": HeightfieldBuilder, "weave": WeaveBuilder, "knit": KnitBuilder}


# ---------------------------------------------------------------------------
# Operators


class AddTileMixin:
    """Shared execute/draw of the ``loomlight.add_*`` operators (``builder`` set per class)."""

    builder = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == 'OBJECT'

    def execute(self, context):
        builder = self.builder
        try:
            if self.preset != CUSTOM and self.preset != self.preset_applied:
                # Set by a script (bpy.ops …(preset=…)): no update callback ran.
                # Parameters the caller gave explicitly win over the preset's.
                apply_preset(self.properties, builder.kind, self.preset, only_unset=True)
            preset = presets_of_kind(builder.kind).get(self.preset) if self.preset != CUSTOM else None
            name = self.preset if preset is not None else builder.kind
            built = builder.build(self, name)
            mesh_tile = built["mesh_tile"]
            params = {"kind": builder.kind, "preset": self.preset if preset is not None else None, **built["params"]}
            materials = _materials(name, built["names"], preset, built["count"])
            tile_objects.link_tile(
                context, name=name, kind=builder.kind, mesh_tile=mesh_tile, period=built["period"],
                params=params, materials=materials, yarns=built.get("yarns", ()), strands=built.get("strands", ()),
            )
        except LoomlightError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return {'FINISHED'}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(self, "preset")
        self.builder.draw(layout, self)


def _common(kind: str) -> dict:
    return {
        "preset": _preset_property(kind),
        "preset_applied": StringProperty(
            name="Applied Preset", description="The preset whose values the parameters hold",
            options={'HIDDEN', 'SKIP_SAVE'},
        ),
    }


class LOOMLIGHT_OT_add_heightfield(AddTileMixin, bpy.types.Operator):
    """Add a heightfield cloth tile (weave, corduroy, plaid knit, test surfaces, image) as a mesh"""

    bl_idname = "loomlight.add_heightfield"
    bl_label = "Heightfield Tile"
    bl_options = {'REGISTER', 'UNDO'}
    builder = HeightfieldBuilder
    __annotations__ = {**_common("heightfield"), **HeightfieldBuilder.annotations()}


class LOOMLIGHT_OT_add_weave(AddTileMixin, bpy.types.Operator):
    """Add a woven cloth tile: yarn tubes as a mesh and the warp and weft centrelines as curves"""

    bl_idname = "loomlight.add_weave"
    bl_label = "Weave Tile"
    bl_options = {'REGISTER', 'UNDO'}
    builder = WeaveBuilder
    __annotations__ = {**_common("weave"), **WeaveBuilder.annotations()}


class LOOMLIGHT_OT_add_knit(AddTileMixin, bpy.types.Operator):
    """Add a weft-knit cloth tile: yarn tubes as a mesh and the course centrelines as curves"""

    bl_idname = "loomlight.add_knit"
    bl_label = "Knit Tile"
    bl_options = {'REGISTER', 'UNDO'}
    builder = KnitBuilder
    __annotations__ = {**_common("knit"), **KnitBuilder.annotations()}


class LOOMLIGHT_MT_add_tile(bpy.types.Menu):
    """Loomlight cloth tiles: weaves, knits and heightfields"""

    bl_idname = "LOOMLIGHT_MT_add_tile"
    bl_label = "Loomlight Cloth Tile"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = 'INVOKE_REGION_WIN'
        for cls in OPERATORS:
            layout.operator(cls.bl_idname, text=cls.bl_label.replace(" Tile", ""))


def draw_add_menu(self, context):
    """Entry in the 3D viewport's Add menu."""
    self.layout.separator()
    self.layout.menu(LOOMLIGHT_MT_add_tile.bl_idname, icon='MESH_GRID')


OPERATORS = (LOOMLIGHT_OT_add_weave, LOOMLIGHT_OT_add_knit, LOOMLIGHT_OT_add_heightfield)

classes = (*OPERATORS, LOOMLIGHT_MT_add_tile)

menus = (("VIEW3D_MT_add", draw_add_menu),)

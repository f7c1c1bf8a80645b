"""Tile builders of the ``loomlight.add_*`` operators: properties → backend → tile.

A builder per tile kind offers the operator properties of its parameter
records (:class:`.param_groups.ParamGroup`), fills them from a preset,
draws them, and builds the tile with the backend. :meth:`build` returns a
dict: ``mesh_tile`` (MeshTile), ``period`` ((px, py) or None), ``params``
(JSON-ready), ``names`` (material names), ``count`` (material ids) and, for
weaves and knits, ``yarns`` and ``strands`` (the centrelines).

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

from bpy.props import BoolProperty, EnumProperty, FloatVectorProperty, IntVectorProperty

from ...precompute import presets as presets_mod
from ...precompute.core.errors import InputError
from ...precompute.geometry.heightfields import GENERATORS, tile_from_generator
from ...precompute.geometry.knit import KnitSpec, build_knit
from ...precompute.geometry.weave import WeaveSpec, build_weave
from ...precompute.geometry.yarn import YarnSpec
from .param_groups import ParamGroup, float32_clean


class HeightfieldBuilder:
    """A heightfield tile: the generator, its parameters (one :class:`ParamGroup` per generator), size and period."""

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
        extent = tuple(float32_clean(v) for v in props.extent)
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
    """A woven tile (:class:`~precompute.geometry.weave.WeaveSpec`)."""

    kind = "weave"
    spec = ParamGroup("weave", WeaveSpec)
    make = staticmethod(lambda spec, yarn, name: build_weave(spec, yarn, name=name))


class KnitBuilder(ClothBuilder):
    """A weft-knit tile (:class:`~precompute.geometry.knit.KnitSpec`)."""

    kind = "knit"
    spec = ParamGroup("knit", KnitSpec)
    make = staticmethod(lambda spec, yarn, name: build_knit(spec, yarn, name=name))


#: Builder per tile kind.
BUILDERS = {"heightfield": HeightfieldBuilder, "weave": WeaveBuilder, "knit": KnitBuilder}

"""Materials from bundles: built, refreshed after a rebake, purged when unused.

A Loomlight material holds one group node (Heightfield Cloth, BTF Cloth or
BRDF Level) and two outputs: target EEVEE (the Per-Light output where Blender has the
per-light nodes, else the Key Light output) and target CYCLES (always Key
Light: Cycles renders the per-light nodes black). The Key inputs are driven
by the key light (``Scene.loomlight.key_light``, else the first sun), Ambient
by the world's Background colour × strength (:mod:`.light_drivers`). With
the distance blend on, a BRDF Level group (the bundle's BRDF table drawn as
a BTF of 1×1 images, azimuths kept) is mixed in with the distance to the
camera (:mod:`.brdf_level`).

A bundle with a ``btf`` product (a mesh tile, thesis 7.4.2) gets the BTF
Cloth material (:mod:`.btf_cloth`): blended, with transparent shadows,
so its holes show what is behind. Its distance blend goes to the bundle's
BRDF table on the BTF's own grids (:mod:`.brdf_level`), holes included.

Materials are per (bundle, settings): groups and materials carry the bundle's
name (with a short hash of its path where another bundle of that name is in
the file, :func:`bundle_label`), and :func:`material_for` gives each object
the bundle's material whose real scale fits it, or a new one. Tiling,
Strength, Tint and the distance blend live on the material's nodes
(:class:`ClothSettings`); rebuilding a material (re-apply, load, rebake)
reuses it and keeps them.
The operators that put these materials on objects are in :mod:`..ops.materials`.
"""

import contextlib
import hashlib
import re
from dataclasses import dataclass, replace

import bpy

from ...precompute.core.errors import LoomlightError
from ...precompute.shading import HeightfieldCloth
from ..data import cloth_scale
from ..data.bundle_images import FILE_KEY, btf_image, btf_layout, heightfield_images
from ..data.bundles import absolute
from . import brdf_level, btf_cloth, heightfield_cloth, knit_volume, svbrdf_cloth
from .cloth_terms import material_outputs
from .groups import BUILDER_KEY
from .light_drivers import default_key_light, drive_ambient, drive_key_light
from .material_tags import tag_material

MATERIAL_PREFIX = "Loomlight"
#: Label of the Map Range node of the distance blend (:func:`.brdf_level.distance_blend`).
LEVEL_LABEL = "Level of Detail"
_GROUP_NAMES = (heightfield_cloth.group_name, btf_cloth.group_name, brdf_level.group_name, svbrdf_cloth.group_name)


@dataclass(frozen=True)
class ClothSettings:
    """What an artist sets on a cloth material; its group node and distance blend hold them.

    Attributes
    ----------
    tiling : (float, float)
        Tile repeats along U and V.
    strength : float
        Bump strength (heightfield) or hole strength (BTF).
    tint : (float, float, float)
        Linear RGB multiplier.
    use_lod, lod_near, lod_far : bool, float, float
        The distance blend to the BRDF level and its range (scene units).
    filter_bias : float
        Added to the footprint's mip level (BTF and SVBRDF cloth; 0 where the group has no such input).
    """

    tiling: tuple = (1.0, 1.0)
    strength: float = 1.0
    tint: tuple = (1.0, 1.0, 1.0)
    use_lod: bool = False
    lod_near: float = 5.0
    lod_far: float = 20.0
    filter_bias: float = 0.0


def tiling_pair(tiling) -> tuple:
    """``tiling`` as (x, y) floats: one number repeats the tile equally along U and V."""
    if isinstance(tiling, (int, float)):
        return float(tiling), float(tiling)
    return float(tiling[0]), float(tiling[1])


def bundle_key(path) -> str:
    """Six hex digits of the bundle's absolute path: tells apart bundles of one name."""
    return hashlib.sha256(str(path).encode()).hexdigest()[:6]


def material_name(bundle_name: str, kind: str = 'HEIGHTFIELD') -> str:
    """``"Loomlight <bundle>"`` plus `` (BRDF level)`` or `` (BTF)`` by ``kind``."""
    suffix = {"HEIGHTFIELD": "", "BRDF": " (BRDF level)", "BTF": " (BTF)", "SVBRDF": " (SVBRDF)"}[kind]
    return f"{MATERIAL_PREFIX} {bundle_name}{suffix}"


def bundle_label(b) -> str:
    """The name the groups and materials of bundle ``b`` carry.

    The bundle's name, or the name and :func:`bundle_key` where groups or
    materials of that name already belong to another bundle (two bakes of
    one preset in different folders must not re-point each other).
    """
    path = str(b.path)
    groups = {name(b.name) for name in _GROUP_NAMES}
    for tree in bpy.data.node_groups:
        if tree.name in groups and tree.get(BUILDER_KEY) and tree.get("loomlight_bundle", path) != path:
            return f"{b.name} {bundle_key(path)}"
    bases = {material_name(b.name, k) for k in ('HEIGHTFIELD', 'BRDF', 'BTF', 'SVBRDF')}
    for mat in loomlight_materials():
        if re.sub(r"\.\d{3}$", "", mat.name) in bases:
            if _bundle_of(mat) != b.path:
                return f"{b.name} {bundle_key(path)}"
    return b.name


def settings_of(mat):
    """The :class:`ClothSettings` a Loomlight material holds (read from its nodes), or None if it has none."""
    nodes = cloth_scale.cloth_nodes(mat)
    if not nodes:
        return None
    inputs = nodes[0].inputs
    blend = level_blend(mat)
    return ClothSettings(
        tiling=tuple(inputs["Tiling"].default_value)[:2] if inputs["Tiling"].type == 'VECTOR'
        else tiling_pair(inputs["Tiling"].default_value),
        strength=float(inputs["Strength"].default_value) if "Strength" in inputs else 1.0,
        tint=tuple(inputs["Tint"].default_value)[:3] if "Tint" in inputs else (1.0, 1.0, 1.0),
        use_lod=blend is not None,
        filter_bias=float(inputs["Filter Bias"].default_value) if "Filter Bias" in inputs else 0.0,
        **({} if blend is None else dict(lod_near=blend[0], lod_far=blend[1])),
    )


def level_blend(mat):
    """(near, far) of a material's distance blend to the BRDF level (:mod:`.brdf_level`), or None."""
    rng = level_node(mat)
    if rng is None:
        return None
    return rng.inputs["From Min"].default_value, rng.inputs["From Max"].default_value


def level_node(mat):
    """The Map Range node of a material's distance blend, or None."""
    tree = mat.node_tree
    if tree is None:
        return None
    return next((n for n in tree.nodes if n.bl_idname == "ShaderNodeMapRange" and n.label == LEVEL_LABEL), None)


def _settings(scene, mat, tiling=None, use_lod=None) -> ClothSettings:
    """The settings to build ``mat`` with: its own (a rebuild keeps them), else new-material defaults.

    New materials take the distance blend from ``Scene.loomlight``; an
    explicit ``tiling``/``use_lod`` overrides either.
    """
    opts = settings_of(mat) if mat is not None else None
    if opts is None:
        s = getattr(scene, "loomlight", None)
        opts = ClothSettings() if s is None else ClothSettings(use_lod=s.use_lod, lod_near=s.lod_near,
                                                              lod_far=s.lod_far)
    if tiling is not None:
        opts = replace(opts, tiling=tiling_pair(tiling))
    if use_lod is not None:
        opts = replace(opts, use_lod=bool(use_lod))
    return opts


def check_heightfield_bundle(b, *, need_brdf: bool = False) -> None:
    """Read every map the materials need (BundleError, one line, for a bad bundle)."""
    HeightfieldCloth.from_bundle(b)
    if need_brdf:
        b.brdf  # noqa: B018 - reads and checks the table


def build_heightfield_material(b, scene, *, name=None, interpolation='Linear', key_light=None,
                               tiling=None, use_lod=None, uv_scale=None, fresh=False):
    """Build (or rebuild) the heightfield-cloth material of bundle ``b``; returns the material.

    Parameters
    ----------
    b : precompute.bundle.Bundle
    scene : bpy.types.Scene
        Gives the key light and the world ambient (and new materials' distance blend).
    name : str, optional
        Material name (default ``material_name(bundle_label(b))``). An existing
        material of that name is rebuilt keeping its :class:`ClothSettings`.
    tiling : float or (float, float), optional
        Sets the tiling (and turns Real Scale off on a new material).
    use_lod : bool, optional
        Overrides the distance blend.
    uv_scale : (float, float), optional
        World length per UV unit of the object the material is for (:func:`.cloth_scale.uv_scale`).
    fresh : bool
        Always make a new material (Blender numbers a taken name).

    Everything is read and checked first: a bad bundle raises BundleError
    before any data-block changes.
    """
    mat = _existing(name or material_name(bundle_label(b)), fresh)
    opts = _settings(scene, mat, tiling, use_lod)
    check_heightfield_bundle(b, need_brdf=opts.use_lod)
    key_light = key_light if key_light is not None else default_key_light(scene)
    images = heightfield_images(b)
    label = bundle_label(b)
    with _keeping_settings(b):
        group = heightfield_cloth.build(b, images, name=heightfield_cloth.group_name(label),
                                        interpolation=interpolation)
        far_group = brdf_level.build(b, name=brdf_level.group_name(label)) if opts.use_lod else None
    return _material(mat, name or material_name(label), 'HEIGHTFIELD', heightfield_cloth.BUILDER, b,
                     key_light, lambda m: _fill(m, group, far_group, scene, key_light, opts), tiling, uv_scale)


@contextlib.contextmanager
def _keeping_settings(b):
    """Rebuild bundle ``b``'s groups in the block; its other materials keep their group inputs.

    Rebuilding a group's interface resets the inputs of every group node
    that uses it, in every material: they are written back afterwards.
    """
    saved = [(m, settings_of(m)) for m in loomlight_materials(b.path)]
    try:
        yield
    finally:
        for mat, opts in saved:
            if opts is not None:
                for node in cloth_scale.cloth_nodes(mat):
                    _set_inputs(node, opts)


def _set_inputs(node, opts) -> None:
    """Write the Tiling, Strength, Tint and Filter Bias of :class:`ClothSettings` ``opts`` into a group node."""
    if "Tiling" in node.inputs:
        node.inputs["Tiling"].default_value = (*opts.tiling, 1.0)
    if "Strength" in node.inputs:
        node.inputs["Strength"].default_value = float(opts.strength)
    if "Tint" in node.inputs:
        node.inputs["Tint"].default_value = (*opts.tint, 1.0)
    if "Filter Bias" in node.inputs:
        node.inputs["Filter Bias"].default_value = float(opts.filter_bias)


def _existing(name: str, fresh: bool):
    """The Loomlight material ``name`` to rebuild, or None (``fresh``, or no such Loomlight material)."""
    mat = None if fresh else bpy.data.materials.get(name)
    return mat if mat is not None and mat.loomlight.kind != 'NONE' else None


def _material(mat, name, kind, builder, b, key_light, fill, tiling, uv_scale):
    """Fill ``mat`` (or a new material ``name``) with ``fill(mat)``; tag it with ``kind`` and its bundle.

    A material created here is removed again when ``fill`` fails, so a
    failed build leaves no half-made material behind. A new material takes
    the tile's real size; with no explicit ``tiling`` its Tiling follows the
    real scale (:mod:`..data.cloth_scale`).
    """
    created = mat is None
    if created:
        mat = bpy.data.materials.new(name)
    try:
        fill(mat)
    except BaseException:
        if created:
            bpy.data.materials.remove(mat)
        raise
    tag_material(mat, kind, b, key_light, builder, created=created, tiling=tiling, uv_scale=uv_scale)
    return mat


def material_kind(b, kind='AUTO') -> str:
    """The material a bundle gets: 'AUTO' is SVBRDF where the bundle has an svbrdf product, else BTF where it
    has a btf product, else heightfield (a knit-volume bundle: its volume)."""
    if kind != 'AUTO':
        return kind
    if "volume" in b.products and "normals" not in b.products and "btf" not in b.products:
        return 'VOLUME'  # a knit-volume bundle (chapter 9)
    if "svbrdf" in b.products:
        return 'SVBRDF'  # the fitted SVBRDF (chapter 8): compact, mip-mapped per pixel
    return 'BTF' if "btf" in b.products else 'HEIGHTFIELD'


def build_btf_material(b, scene, *, name=None, interpolation='Mipmap', key_light=None, tiling=None, grid=None,
                       use_lod=None, uv_scale=None, fresh=False):
    """Build (or rebuild) the BTF-cloth material of bundle ``b``; returns the material.

    The BTF is read and resampled first (and, with the distance blend, the
    BRDF table): a bundle without a btf product or with a broken atlas (or
    without a brdf product when ``use_lod``) raises BundleError before any
    data-block changes. ``grid`` sets the light/view grid side (default
    ``precompute.shading.btf_grid_size``); the BRDF level uses the same grids.
    The other parameters are those of :func:`build_heightfield_material`.
    """
    label = bundle_label(b)
    mat = _existing(name or material_name(label, 'BTF'), fresh)
    opts = _settings(scene, mat, tiling, use_lod)
    layout = btf_layout(b, grid)  # the prepared atlas (or resampled once): checked before data-blocks change
    far_model = brdf_level.level_model(b, (layout.grid_lights, layout.grid_views)) if opts.use_lod else None
    key_light = key_light if key_light is not None else default_key_light(scene)
    image, layout = btf_image(b, layout=layout)
    try:
        with _keeping_settings(b):
            group = btf_cloth.build(b, image, layout, name=btf_cloth.group_name(label), interpolation=interpolation)
            far_group = (brdf_level.build(b, name=brdf_level.group_name(label), model=far_model)
                         if far_model is not None else None)
    except BaseException:
        if image.users == 0:
            bpy.data.images.remove(image)
        raise

    def fill(m):
        _fill(m, group, far_group, scene, key_light, opts)
        btf_cloth.configure_material(m, scene)

    return _material(mat, name or material_name(label, 'BTF'), 'BTF', btf_cloth.BUILDER, b, key_light, fill,
                     tiling, uv_scale)


def build_svbrdf_material(b, scene, *, name=None, key_light=None, tiling=None, grid=None, uv_scale=None,
                          fresh=False):
    """Build (or rebuild) the SVBRDF-cloth material of bundle ``b`` (:mod:`.svbrdf_cloth`); returns the material.

    Its fitted mip levels are its level of detail (no distance blend); rendered like the BTF cloth
    (``btf_cloth.configure_material``: render method, transparent shadows, footprint drivers). The
    parameters are those of :func:`build_btf_material`.
    """
    label = bundle_label(b)
    mat = _existing(name or material_name(label, 'SVBRDF'), fresh)
    opts = replace(_settings(scene, mat, tiling), use_lod=False)
    key_light = key_light if key_light is not None else default_key_light(scene)
    with _keeping_settings(b):
        group = svbrdf_cloth.build_for_bundle(b, label, grid)  # checks the bundle before data-blocks change

    def fill(m):
        _fill(m, group, None, scene, key_light, opts)
        btf_cloth.configure_material(m, scene)

    return _material(mat, name or material_name(label, 'SVBRDF'), 'SVBRDF', svbrdf_cloth.BUILDER, b, key_light,
                     fill, tiling, uv_scale)


def build_brdf_material(b, scene, *, name=None, key_light=None, uv_scale=None, fresh=False):
    """The plain BRDF-level material of bundle ``b`` (for distant objects).

    Parameters as in :func:`build_heightfield_material`.
    """
    b.brdf  # noqa: B018 - checks the product before anything changes
    label = bundle_label(b)
    mat = _existing(name or material_name(label, 'BRDF'), fresh)
    model = brdf_level.level_model(b, brdf_level.current_grids(b) if b.is_mesh else None)  # mesh tile: BTF grids, holes
    key_light = key_light if key_light is not None else default_key_light(scene)
    with _keeping_settings(b):
        group = brdf_level.build(b, name=brdf_level.group_name(label), model=model)
    opts = replace(_settings(scene, mat), use_lod=False)

    def fill(m):
        _fill(m, group, None, scene, key_light, opts)
        if b.is_mesh:
            btf_cloth.configure_material(m)
        elif hasattr(m, "use_transparent_shadow"):
            # A heightfield's BRDF level is opaque (transparency 0), but the group's Transparent mix makes
            # EEVEE evaluate it in every shadow-map update: 0.4x a Principled BSDF's render time with 4 lights
            # (docs/benchmarks.md, "Shading at 512²"). Opaque shadows cast the same shadow.
            m.use_transparent_shadow = False

    return _material(mat, name or material_name(label, 'BRDF'), 'BRDF', brdf_level.BUILDER, b, key_light, fill,
                     None, uv_scale)


def _fill(mat, group, far_group, scene, key_light, opts) -> None:
    if mat.node_tree is None:
        # Blender < 5.0 creates materials without a node tree until asked.
        mat.use_nodes = True
    tree = mat.node_tree
    if tree.animation_data is not None:
        for fc in list(tree.animation_data.drivers):
            tree.animation_data.drivers.remove(fc)
    tree.nodes.clear()
    nodes = [_group_node(tree, group, scene, key_light, opts, (-200, 0))]
    if far_group is not None:
        nodes.append(_group_node(tree, far_group, scene, key_light, opts, (-200, -500)))
    eevee, cycles = material_outputs(tree)
    per_light = "Per-Light" in nodes[0].outputs

    def out(node, which):
        return node.outputs[which if which in node.outputs else "Key Light"]

    for output, which in ((eevee, "Per-Light" if per_light else "Key Light"), (cycles, "Key Light")):
        sock = out(nodes[0], which)
        if far_group is not None:
            sock = brdf_level.distance_blend(tree, sock, out(nodes[1], which), opts.lod_near, opts.lod_far)
        tree.links.new(sock, output.inputs["Surface"])
    eevee.is_active_output = True


def _group_node(tree, group, scene, key_light, opts, location):
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.location = location
    node.name = node.label = group.name
    if "UV" in node.inputs:
        uv = tree.nodes.new("ShaderNodeTexCoord")
        uv.location = (location[0] - 250, location[1])
        tree.links.new(uv.outputs["UV"], node.inputs["UV"])
    _set_inputs(node, opts)
    drive_key_light(node, key_light)
    drive_ambient(node, scene)
    return node


def _bundle_of(mat):
    """Absolute bundle path of a Loomlight material, or None where it cannot be resolved."""
    try:
        return absolute(mat.loomlight.bundle_path)
    except LoomlightError:
        return None


def material_for(b, kind: str, scene, obj):
    """The material of bundle ``b`` and ``kind`` for object ``obj``, built; returns (material, uv scale or None).

    The object's own material of that bundle and kind is rebuilt keeping
    its settings (a re-apply), else a material of the bundle whose real
    scale fits the object's UV scale is shared, else a new one is made. An
    object without a usable UV map gets a UV scale of 1 m per UV unit.
    """
    scale = cloth_scale.uv_scale(obj)
    target = scale or (1.0, 1.0)

    def fits(m):
        return m.loomlight.use_real_scale and all(abs(p - q) <= 1e-6 * max(p, q)
                                                  for p, q in zip(m.loomlight.uv_scale, target))

    own = obj.active_material
    # The object's own material is kept unless re-measuring it would change another object's.
    candidates = [own] if own is not None and (own.users <= 1 or not own.loomlight.use_real_scale or fits(own)) else []
    candidates += [m for m in loomlight_materials(b.path) if fits(m)]
    mat = next((m for m in candidates if m.loomlight.kind == kind and _bundle_of(m) == b.path), None)
    build = {'HEIGHTFIELD': build_heightfield_material, 'BTF': build_btf_material, 'BRDF': build_brdf_material,
             'VOLUME': knit_volume.build_volume_material, 'SVBRDF': build_svbrdf_material}[kind]
    extra = {"steps": knit_volume.march_steps(scene)} if kind == 'VOLUME' else {}  # Apply follows the panel
    if mat is not None:
        return build(b, scene, name=mat.name, uv_scale=target, **extra), scale
    return build(b, scene, uv_scale=target, fresh=True, **extra), scale


def loomlight_materials(bundle_path=None) -> list:
    """Loomlight materials (optionally only those of the bundle at absolute path ``bundle_path``)."""
    out = []
    for mat in bpy.data.materials:
        s = getattr(mat, "loomlight", None)
        if s is None or s.kind == 'NONE':
            continue
        if bundle_path is not None and _bundle_of(mat) != bundle_path:
            continue
        out.append(mat)
    return out


def refresh_materials(b, scene) -> int:
    """Rebuild the materials of bundle ``b`` (after a rebake or a load), keeping their settings; returns how many."""
    count = 0
    for mat in loomlight_materials(b.path):
        if mat.loomlight.kind == 'HEIGHTFIELD':
            build_heightfield_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'BRDF':
            build_brdf_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'BTF':
            build_btf_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'SVBRDF':
            build_svbrdf_material(b, scene, name=mat.name)
        elif mat.loomlight.kind == 'VOLUME':
            knit_volume.build_volume_material(b, scene, name=mat.name)
        else:
            continue
        count += 1
    return count


def purge_unused() -> None:
    """Remove Loomlight materials, groups and bundle images that nothing uses any more."""
    for mat in list(bpy.data.materials):
        if mat.users == 0 and getattr(mat, "loomlight", None) is not None and mat.loomlight.kind != 'NONE':
            bpy.data.materials.remove(mat)
    for _ in range(2):  # groups inside groups
        for tree in list(bpy.data.node_groups):
            if tree.users == 0 and tree.get(BUILDER_KEY):
                bpy.data.node_groups.remove(tree)
    for img in list(bpy.data.images):
        if img.users == 0 and img.get(FILE_KEY):
            bpy.data.images.remove(img)

"""What every Loomlight material records about itself (``Material.loomlight``), in one place.

Both the surface cloth materials (:mod:`.materials`) and the knit volume
(:mod:`.knit_volume`) tag the material they build the same way: kind, bundle,
light mode, key light, builder version, and — for a new material — the tile's
real size and the object's UV scale.
"""

from __future__ import annotations

from ..data import cloth_scale
from ..data.bundles import stored
from .groups import BUILDER_KEY
from .lights import has_light_nodes

__all__ = ["tag_material"]


def tag_material(mat, kind: str, b, key_light, builder: str, *, created: bool, tiling=None, uv_scale=None,
                 set_tiling: bool = False) -> None:
    """Record on ``mat.loomlight`` what the material was built from.

    Parameters
    ----------
    mat : bpy.types.Material
    kind : str
        A ``MATERIAL_KINDS`` identifier ('HEIGHTFIELD', 'BTF', 'SVBRDF', 'BRDF', 'VOLUME').
    b : precompute.bundle.Bundle
    key_light : bpy.types.Object or None
    builder : str
        Version tag of the builder, stored under ``BUILDER_KEY``.
    created : bool
        The material is new: take the tile size and UV scale, and use Real Scale unless ``tiling`` is given.
    tiling : float or (float, float), optional
    uv_scale : (float, float), optional
        World length of one UV unit on the object it is applied to (a re-apply measures it again).
    set_tiling : bool
        Also write ``tiling`` into the material's group nodes (the knit volume does it here).
    """
    s = mat.loomlight
    s.kind = kind
    s.bundle_path = stored(b.path)
    s.light_mode = 'PER_LIGHT' if has_light_nodes() else 'KEY_LIGHT'
    s.key_light = key_light.name if key_light is not None else ""
    mat[BUILDER_KEY] = builder
    if created:
        s.use_real_scale = False  # no Tiling writes while the sizes are set
        s.tile_size = cloth_scale.tile_size(b)
        if uv_scale is not None:
            s.uv_scale = uv_scale
        s.use_real_scale = tiling is None
        if set_tiling and tiling is not None:
            cloth_scale.set_tiling(mat, (tiling, tiling) if isinstance(tiling, (int, float)) else tiling)
    elif uv_scale is not None:
        s.uv_scale = uv_scale  # a re-apply measures the object again (Real Scale follows it)

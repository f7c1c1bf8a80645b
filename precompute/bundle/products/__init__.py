"""Product codecs, looked up by product name.

Each module here is the codec of one product of the bundle format
(``docs/bundle-format.md``): it names the product (``NAME``), writes it
(``write(writer, value, **options) -> dict``, the manifest entry) and reads
it back (``read(bundle, entry)``); its ``ENTRY`` is the schema of its
manifest entry (:mod:`precompute.bundle.schema`), checked when a bundle is
opened and shown in the docs. A codec depends on the layout and schema
helpers and on the data classes of its product, never on the reader:
``bundle`` is any object with ``read_file``, ``fail``, ``unpack_atlas``,
``path``, ``tile``, ``tile_size``, ``is_mesh``, ``directions`` and
``direction_set`` (the reader's :class:`~precompute.bundle.reader.Bundle`),
plus the products a codec builds on (mesh visibility reads ``bundle.surface``).

A new product is one new module here, added to :data:`CODECS`, and its
table in ``docs/bundle-format.md``.
"""

from __future__ import annotations

from types import ModuleType
from typing import Mapping

from ...core.errors import BundleError
from . import (brdf, btf, btf_grid, curvature_ellipses, height, illumination, material, mesh_materials, normals,
               scatter_regions, shadow_ellipses, shadow_fractions, surface, svbrdf, svbrdf_grid, visibility,
               volume, volume_atlas)

#: Product name → codec module (``NAME``, ``write``, ``read``).
CODECS: dict[str, ModuleType] = {
    c.NAME: c for c in (height, normals, material, mesh_materials, visibility, shadow_ellipses,
                        curvature_ellipses, illumination, scatter_regions, brdf, btf, btf_grid, surface,
                        shadow_fractions, svbrdf, svbrdf_grid, volume, volume_atlas)
}


def codec(name: str) -> ModuleType:
    """The codec of product ``name``.

    Parameters
    ----------
    name : str
        A product name of the bundle format.

    Returns
    -------
    module
        With ``NAME``, ``write(writer, value, **options)`` and ``read(bundle, entry)``.

    Raises
    ------
    BundleError
        If no codec has that name.
    """
    try:
        return CODECS[name]
    except KeyError:
        raise BundleError(f"no codec for bundle product {name!r} (known: {', '.join(sorted(CODECS))})") from None


def entry_keys(name: str, mesh: bool) -> Mapping:
    """The schema of product ``name``'s manifest entry in a heightfield (or ``mesh``) bundle.

    Parameters
    ----------
    name : str
        A key of :data:`CODECS`.
    mesh : bool
        Whether the bundle is a mesh bundle (``visibility`` differs).

    Returns
    -------
    mapping of str to :class:`~precompute.bundle.schema.Key`
    """
    c = codec(name)
    return getattr(c, "MESH_ENTRY", c.ENTRY) if mesh else c.ENTRY

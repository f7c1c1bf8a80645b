"""Bake stages of the prepared products (issue 16): what the add-on's node groups sample, made at bake time.

Applying a cloth material then only loads images: the SVBRDF atlas of
the "SVBRDF Cloth" group (product ``svbrdf_grid``, beside ``svbrdf``) and the
packed knit volume of the "Knit Volume" group (product ``volume_atlas``,
beside ``volume``). The BTF's ``btf_grid`` is written by the mesh bake itself.

Each is made from the values *as the bundle stores them* (:func:`as_stored_svbrdf`,
:func:`as_stored_volume`: the half-float files rounded the same way), so it
holds the same bytes an add-on would derive from the bundle (and has
derived, for bundles baked before the product): the CPU twins, which read
the bundle, and Blender sample the same data.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..shading.svbrdf_cloth import SVBRDFCloth
from ..volume.shade import KnitMaterials

__all__ = ["svbrdf_products", "volume_atlas_product", "as_stored_svbrdf", "as_stored_volume"]


def svbrdf_products(w, svbrdf) -> dict:
    """Write the fitted ``svbrdf`` and its ``svbrdf_grid`` (default view grid); their manifest entries by name.

    Parameters
    ----------
    w : BundleWriter
    svbrdf : precompute.fitting.SVBRDF

    Returns
    -------
    dict
        ``{"svbrdf": entry, "svbrdf_grid": entry}``.
    """
    return {"svbrdf": w.product("svbrdf", svbrdf),
            "svbrdf_grid": w.product("svbrdf_grid", SVBRDFCloth.from_svbrdf(as_stored_svbrdf(svbrdf)))}


def volume_atlas_product(w, volume, materials_entry: dict) -> dict:
    """Write the ``volume_atlas`` of ``volume`` packed with the bundle's materials; its entry by name.

    Parameters
    ----------
    w : BundleWriter
    volume : precompute.volume.Volume
    materials_entry : dict
        The bundle's ``mesh_materials`` manifest entry (its ``materials``: albedo, specular, exponent).

    Returns
    -------
    dict
        ``{"volume_atlas": entry}``.
    """
    materials = KnitMaterials.from_dicts(materials_entry["materials"])
    return {"volume_atlas": w.product("volume_atlas", as_stored_volume(volume), materials=materials)}


def _half(a):
    """``a`` rounded to half floats (as an RGBA half EXR stores it), float32; None stays None."""
    return None if a is None else np.asarray(a, np.float32).astype(np.float16).astype(np.float32)


def as_stored_svbrdf(svbrdf):
    """``svbrdf`` as the ``svbrdf`` codec reads it back: parameters float32, view tables half floats."""
    levels = tuple(replace(lv, rho=np.asarray(lv.rho, np.float32), lobes=np.asarray(lv.lobes, np.float32),
                           frames=np.asarray(lv.frames, np.float32), table=_half(lv.table))
                   for lv in svbrdf.levels)
    return replace(svbrdf, levels=levels)


def as_stored_volume(volume):
    """``volume`` as the ``volume`` codec reads it back: direction, opacity and shadow fractions half floats."""
    levels = tuple(replace(lv, direction=_half(lv.direction), opacity=np.clip(_half(lv.opacity), 0.0, 1.0),
                           shadow=None if lv.shadow is None else np.clip(_half(lv.shadow), 0.0, 1.0))
                   for lv in volume.levels)
    return replace(volume, levels=levels)

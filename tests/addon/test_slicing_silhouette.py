"""The knitwear silhouette test of issue 14 (thesis Figs. 9.10 vs 10.14), headless.

A sleeve (an open cylinder, ``precompute.slicing.silhouette.Sleeve``) carries
the jersey-wool knit volume baked by ``python -m precompute volume``; an
orthographic close-up looks across its rim, so the view grazes the garment
near the silhouette. Ground truth is the CPU march of the volume's level 0
through the exact cylindrical shell. Inside the reference's silhouette the
share of pixels where a method shows background the volume does not let
through (coverage below the reference's by more than 0.25) is measured for

* the add-on's Knit Shells + Knit Volume material as a user gets them (the
  panel's default layer count), rendered by EEVEE — and the same shells on
  the CPU (``shell_coverage``, checked against that render), which lets the
  layer count and the view-angle compensation be varied;
* the hardware slicing algorithm with the bundle's levels.
"""

import bpy
import numpy as np
import pytest

from tests.addon.conftest import bake_jersey_volume

TU = 8.0


@pytest.fixture(scope="module")
def jersey(source_addon, tmp_path_factory):
    return bake_jersey_volume(tmp_path_factory.mktemp("silhouette") / "jersey.loom")


@pytest.mark.slow
def test_the_slicer_shows_no_background_where_the_default_shells_see_between_layers(jersey):
    from loomlight.addon.gpu import render, volume_sources
    from loomlight.precompute import bundle
    from loomlight.precompute.slicing import silhouette
    from workers import slicing_silhouette as scene

    volume = bundle.open(jersey).volume
    sleeve = silhouette.Sleeve(thickness=float(volume.size[2] / volume.size[0] * 1.6 / TU), tiling=(TU, 10.0))
    view = scene.View()
    scene.setup_scene(view)
    obj = scene.sleeve_object(sleeve)
    ref = scene.reference_render(jersey, sleeve, view)
    render.ensure_gpu()
    sliced = scene.slicer_render(jersey, sleeve, view)
    shells, layers = scene.shells_render(jersey, obj, sleeve)
    assert layers == bpy.context.scene.loomlight_knit.layers           # the panel's default (8)

    # The EEVEE shells are the CPU shells: same layers, compensation and (dithered) mip level, λ = 0.32.
    levels = volume_sources.bundle_levels(jersey)
    origins, direction = silhouette.ortho_rays(view.centre, view.forward, view.up, view.half, view.size, 2.0)
    lam = float(np.log2((2 * view.half / view.size) / (sleeve.length / TU / volume.shape[2])))
    twin = silhouette.shell_coverage(levels, sleeve, origins, direction, layers, lam=lam).reshape(shells.shape[:2])
    assert np.abs(twin - shells[..., 3]).mean() < 0.02

    rim = np.repeat(((np.arange(view.size) + 0.5) / view.size * 2 * view.half + view.centre[1] - view.half
                     >= sleeve.radius)[:, None], view.size, axis=1)          # rays that miss the garment surface
    result = {}
    for name, alpha in (("shells", shells[..., 3]), ("slicer", sliced[..., 3])):
        r = silhouette.see_through(alpha, ref[..., 3])
        inside = ref[..., 3] > 0.5
        result[name] = (r.fraction, r.mask[rim & inside].sum() / (rim & inside).sum())
    thesis = silhouette.see_through(
        silhouette.shell_coverage(levels, sleeve, origins, direction, layers, lam=lam, compensate=False).reshape(
            shells.shape[:2]), ref[..., 3])
    marched, _ = scene.shells_render(jersey, obj, sleeve, marched=True)
    r = silhouette.see_through(marched[..., 3], ref[..., 3])
    result["marched"] = (r.fraction, r.mask[rim & inside].sum() / (rim & inside).sum())
    print({k: tuple(round(float(x), 3) for x in v) for k, v in result.items()}, "thesis shells", thesis.fraction)
    assert (ref[..., 3] > 0.5).sum() > 0.3 * view.size ** 2
    assert result["shells"][0] > 0.08 and result["shells"][1] > 0.3    # gaps, mostly at the rim
    assert result["slicer"][0] <= 0.01 and result["slicer"][1] <= 0.02
    assert result["slicer"][0] < result["shells"][0] / 10
    assert result["slicer"][0] < result["marched"][0] / 10  # one drawn surface: its own rim, no better
    assert thesis.fraction > result["shells"][0]                        # compensation narrows the gaps, no more

"""The prepared products of issue 16: ``svbrdf_grid`` and ``volume_atlas``, made at bake time.

What the add-on's SVBRDF and Knit Volume groups sample is stored in the
bundle so applying a material only loads images. The independent reference
is what the add-on derives from the bundle's own ``svbrdf`` / ``volume``
products for a bundle without them (``SVBRDFCloth.from_bundle(b).atlas()``;
``atlas(level_fields(b.volume, …))``): the stored product must hold exactly
those bytes, so Blender and the CPU twins (which read the bundle) sample
the same data whichever bundle they were given.
"""

import json
import shutil

import numpy as np
import pytest

from precompute import bundle, directions, fitting
from precompute.bake.prepared import as_stored_svbrdf, svbrdf_products, volume_atlas_product
from precompute.bundle.products import volume_atlas as volume_atlas_codec
from precompute.cli import app
from precompute.core.errors import BundleError
from precompute.core.images import write_image
from precompute.shading import SVBRDFCloth, view_grid
from precompute.volume.shade import KnitMaterials, atlas, level_fields
from tests.precompute import _svbrdf, knit_volumes

TILE = {"resolution": [0, 0], "extent": [1.0, 1.0], "periodic": True, "discretization": None, "vertices": 0,
        "faces": 0, "z_range": [0.0, 1.0]}


def commit(w, name, products):
    return w.commit({"name": name, "kind": "mesh", "tile": TILE, "products": products})


@pytest.fixture(scope="module")
def svbrdf_path(tmp_path_factory):
    svbrdf = _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=2, n_views=16, n_lights=24, seed=3)
    out = tmp_path_factory.mktemp("sv") / "sv.loom"
    with bundle.BundleWriter(out) as w:
        return commit(w, "sv", svbrdf_products(w, svbrdf))


@pytest.fixture(scope="module")
def volume_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("vol") / "vol.loom"
    with bundle.BundleWriter(out) as w:
        products = {"volume": w.product("volume", knit_volumes.stitch_like(shape=(4, 16, 8))),
                    "mesh_materials": w.product("mesh_materials", list(knit_volumes.MATERIALS),
                                                names=[m["name"] for m in knit_volumes.MATERIALS])}
        products.update(volume_atlas_product(w, knit_volumes.stitch_like(shape=(4, 16, 8)),
                                             products["mesh_materials"]))
        return commit(w, "vol", products)


def copy_with(src, tmp_path, edit):
    """A copy of bundle ``src`` whose manifest ``edit(manifest)`` changed."""
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    m = json.loads((dst / "bundle.json").read_text())
    edit(m)
    (dst / "bundle.json").write_text(json.dumps(m))
    return dst


# -- svbrdf_grid -------------------------------------------------------------------------------------------


def test_the_stored_svbrdf_atlas_is_what_the_add_on_derives_from_the_fit(svbrdf_path):
    b = bundle.open(svbrdf_path)
    stored = b.product("svbrdf_grid")
    derived = SVBRDFCloth.from_bundle(b)  # the fallback of bundles without the product, from the stored fit
    assert stored.layout == derived.layout
    assert stored.layout.grid_views == view_grid(len(b.svbrdf.views)) == b.products["svbrdf_grid"]["grid_views"]
    assert stored.atlas.dtype == np.float32 and stored.atlas.shape == derived.atlas().shape
    np.testing.assert_array_equal(stored.atlas, derived.atlas())


def test_as_stored_svbrdf_rounds_what_the_codec_rounds(svbrdf_path):
    svbrdf = _svbrdf.synthetic(fitting, directions, resolution=8, n_lobes=2, n_views=16, n_lights=24, seed=3)
    back = bundle.open(svbrdf_path).svbrdf
    for lv, got in zip(as_stored_svbrdf(svbrdf).levels, back.levels):
        for name in ("rho", "lobes", "frames", "table"):
            np.testing.assert_array_equal(getattr(lv, name), getattr(got, name))
    # the fit itself is not rounded: the tables differ by up to half precision
    assert any(np.abs(lv.table - got.table).max() > 0 for lv, got in zip(svbrdf.levels, back.levels))


# -- volume_atlas ------------------------------------------------------------------------------------------


def test_the_stored_volume_atlas_is_what_the_add_on_packs_from_the_volume(volume_path):
    b = bundle.open(volume_path)
    stored = b.product("volume_atlas")
    materials = KnitMaterials.from_bundle(b)
    image, table = atlas(level_fields(b.volume, materials))  # from the stored (half-float) volume
    np.testing.assert_array_equal(stored.image, image)
    np.testing.assert_array_equal(stored.table, table)
    assert stored.materials == volume_atlas_codec.materials_key(materials)
    entry = b.products["volume_atlas"]
    assert entry["levels"] == [list(lv.shape) for lv in b.volume.levels]
    assert volume_atlas_codec.atlas_size(entry["groups"], entry["levels"]) == image.shape[:2]


def test_the_materials_key_tells_materials_apart():
    a = KnitMaterials([[0.8, 0.6, 0.4]], [0.1], [16.0])
    assert volume_atlas_codec.materials_key(a) == volume_atlas_codec.materials_key(
        KnitMaterials.from_dicts([{"albedo": [0.8, 0.6, 0.4], "specular": 0.1, "exponent": 16.0}]))
    assert volume_atlas_codec.materials_key(a) != volume_atlas_codec.materials_key(
        KnitMaterials([[0.8, 0.6, 0.4]], [0.1], [17.0]))


def test_the_volume_command_stores_the_atlas_of_the_bundles_own_materials(tmp_path):
    out = tmp_path / "j.loom"
    argv = ["volume", "jersey-wool", "--out", str(out), "--size", "12", "10", "3", "--shadow-directions", "8",
            "--shadow-rays", "8", "--quiet"]
    assert app.main(argv) == 0
    b = bundle.open(out)
    stored = b.product("volume_atlas")
    image, table = atlas(level_fields(b.volume, KnitMaterials.from_bundle(b)))
    np.testing.assert_array_equal(stored.image, image)
    np.testing.assert_array_equal(stored.table, table)
    # same inputs, same bytes
    assert app.main(argv[:3] + [str(tmp_path / "k.loom")] + argv[4:]) == 0
    assert (out / "volume_atlas.exr").read_bytes() == (tmp_path / "k.loom" / "volume_atlas.exr").read_bytes()


# -- both: broken entries and files are refused ------------------------------------------------------------


@pytest.mark.parametrize("which, product, key, value", [
    ("svbrdf", "svbrdf_grid", "size", [7, 7]),
    ("svbrdf", "svbrdf_grid", "pages", ["rho"]),
    ("svbrdf", "svbrdf_grid", "resolution", 4),
    ("volume", "volume_atlas", "levels", [[4, 16, 8]]),
    ("volume", "volume_atlas", "groups", 2),
])
def test_an_inconsistent_entry_is_refused(request, tmp_path, which, product, key, value):
    path = copy_with(request.getfixturevalue(f"{which}_path"), tmp_path,
                     lambda m: m["products"][product].__setitem__(key, value))
    with pytest.raises(BundleError, match=f"{product}.{key}"):
        bundle.open(path).product(product)


@pytest.mark.parametrize("which, product", [("svbrdf", "svbrdf_grid"), ("volume", "volume_atlas")])
def test_a_file_of_another_size_is_refused(request, tmp_path, which, product):
    path = copy_with(request.getfixturevalue(f"{which}_path"), tmp_path, lambda m: None)
    write_image(str(path / f"{product}.exr"), np.zeros((6, 5, 4), np.float32), dtype="float", channels=list("RGBA"))
    with pytest.raises(BundleError, match=product):
        bundle.open(path).product(product)

"""The cloth asset library end to end: built from two tiny presets, registered, dropped on a garment, rendered.

One library (a heightfield weave and a plain-weave mesh tile with a BTF) is
built for the module by the real command path (``precompute.library``: the
batch on a local cluster of one worker, then the ``asset_library`` Blender
worker). A material appended and one linked from it into a saved garment
file (``workers/garment_scene.py``), fitted with ``loomlight.fit_cloth_asset``,
must render like the same bundle's material put on by
``loomlight.apply_material`` — in EEVEE and Cycles, 48 px, few samples: not
black, no missing-texture pink, a small mean difference.
"""

import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np
import pytest
from mathutils import Vector

from tests.addon._cloth import REPO, TINY_PRESET
from tests.precompute.tiles import weave_preset_text

SIZE = 48
#: UV units per UV unit of the draped panel in the test garment (see :func:`_garment`).
UV_DENSITY = 150.0
#: Largest mean absolute difference (display values, 0..1) between a dropped material's render and apply_material's.
MAX_MEAN_DIFFERENCE = 0.01

#: The mesh preset of the library: a tiny plain weave with a BTF, and a description for its asset.
WEAVE_PRESET = weave_preset_text("tiny-cotton").replace(
    'name = "tiny-cotton"\n', 'name = "tiny-cotton"\ndescription = "A tiny plain weave mesh tile for tests."\n')

HF_MATERIAL = "Loomlight tiny-weave"
BTF_MATERIAL = "Loomlight tiny-cotton (BTF)"


@dataclass(frozen=True)
class Library:
    blend: Path
    catalogs: Path
    sheet: Path
    assets: tuple  # dicts: material, level, catalog, bundle (relative to the library folder)


@pytest.fixture(scope="module")
def library(tmp_path_factory, source_addon):
    """The library built by ``python -m precompute assets`` in a subprocess (a batch on one local worker)."""
    root = tmp_path_factory.mktemp("asset-library")
    (root / "tiny-weave.toml").write_text(TINY_PRESET.replace("directions = 48", "directions = 32"), encoding="utf-8")
    (root / "tiny-cotton.toml").write_text(WEAVE_PRESET, encoding="utf-8")
    folder = root / "assets"
    proc = subprocess.run([sys.executable, "-m", "precompute", "assets", str(root / "tiny-weave.toml"),
                           str(root / "tiny-cotton.toml"), "--out-dir", str(folder), "--local", "1",
                           "--preview-size", "32", "--samples", "2", "--sheet", str(root / "previews.png"),
                           "--quiet"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines[-1].startswith(f"wrote {folder / 'Loomlight Cloth.blend'}: 2 materials"), proc.stdout
    assets = []
    for line in lines[:-1]:
        catalog, level, rest = line.split(None, 2)
        material, bundle = rest.rsplit("  (", 1)
        assets.append({"catalog": catalog, "level": level, "material": material, "bundle": bundle.rstrip(")")})
    return Library(folder / "Loomlight Cloth.blend", folder / "blender_assets.cats.txt", root / "previews.png",
                   tuple(assets))


def test_the_library_holds_one_marked_material_per_preset_with_catalog_and_preview(library):
    from loomlight.addon.data import asset_library
    from loomlight.precompute import library as backend

    assert (asset_library.LIBRARY_NAME, asset_library.BLEND_NAME) == (backend.LIBRARY_NAME, backend.BLEND_NAME)
    folder = library.blend.parent
    assert sorted(p.name for p in folder.iterdir()) == ["Loomlight Cloth.blend", "blender_assets.cats.txt", "bundles"]
    cats = {line.split(":")[1]: line.split(":")[0] for line in library.catalogs.read_text().splitlines()
            if line and not line.startswith("#") and ":" in line}
    assert set(cats) == {"Woven", "Knitted", "Heightfield"}
    assert cats["Woven"] == str(uuid.uuid5(uuid.uuid5(uuid.NAMESPACE_URL, "https://loomlight/asset-catalogs"), "Woven"))
    with bpy.data.libraries.load(str(library.blend), assets_only=True) as (src, dst):
        assert sorted(src.materials) == sorted([HF_MATERIAL, BTF_MATERIAL])
        dst.materials = list(src.materials)
    by_name = {m.name: m for m in dst.materials}
    assert by_name[HF_MATERIAL].asset_data.catalog_id == cats["Heightfield"]
    assert by_name[BTF_MATERIAL].asset_data.catalog_id == cats["Woven"]
    assert by_name[BTF_MATERIAL].asset_data.description == "A tiny plain weave mesh tile for tests."
    for mat in dst.materials:
        assert mat.loomlight.bundle_path.startswith("//bundles/")  # relative: the folder can move
        preview = mat.preview
        assert tuple(preview.image_size) == (32, 32)
        px = np.array(preview.image_pixels_float[:], dtype=np.float32).reshape(32, 32, 4)
        assert 0.05 < px[..., :3].mean() < 0.95 and px[..., :3].std() > 0.005  # a render, not a flat fill
        assert mat.node_tree.animation_data is None or not mat.node_tree.animation_data.drivers
    assert {a["level"] for a in library.assets} == {"HEIGHTFIELD", "BTF"}
    assert library.sheet.is_file()
    library_images = [i for i in bpy.data.images if i.library is not None or i.filepath]
    assert all(i.filepath.startswith("//") for i in library_images if i.library is not None)


def _render(engine: str, path: Path) -> np.ndarray:
    scene = bpy.context.scene
    scene.render.engine = engine
    if engine == 'CYCLES':
        scene.cycles.samples = 4
        scene.cycles.use_denoising = False
        scene.cycles.seed = 0
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path), check_existing=False)
    px = np.empty(len(img.pixels), dtype=np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(SIZE, SIZE, 4)[..., :3]


def _garment(tmp: Path):
    """A fresh, saved garment file (relative paths are then resolved against it) with the draped panel."""
    from loomlight.workers import garment_scene

    bpy.ops.wm.read_homefile(use_empty=True)
    objs = garment_scene.build_draped_panel(24, 1, SIZE, 4)
    # Unlike the library's preview scene: the sun from the right, and UVs 150× denser, so the tile
    # (1 mm) repeats ~8 times across the panel — a wrong Tiling, key light or ambient shows.
    objs["lights"][0].rotation_quaternion = Vector((-0.9, 1.0, -1.1)).to_track_quat('-Z', 'Y')
    uv = objs["garment"].data.uv_layers.active.data
    flat = np.empty(len(uv) * 2, dtype=np.float32)
    uv.foreach_get("uv", flat)
    uv.foreach_set("uv", flat * UV_DENSITY)
    tmp.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp / "garment.blend"))
    g = objs["garment"]
    for ob in bpy.context.scene.objects:
        ob.select_set(ob == g)
    bpy.context.view_layer.objects.active = g
    return g


def _drop(garment, blend: Path, name: str, link: bool):
    """What the Asset Browser does on a drop: bring the material in, put it on the object; then Fit to Garment."""
    with bpy.data.libraries.load(str(blend), link=link) as (_src, dst):
        dst.materials = [name]
    mat = dst.materials[0]
    garment.data.materials.clear()
    garment.data.materials.append(mat)
    assert bpy.ops.loomlight.fit_cloth_asset() == {'FINISHED'}
    return mat


@pytest.mark.parametrize("name,modes", [(HF_MATERIAL, ("append", "link")), (BTF_MATERIAL, ("append",))])
def test_a_dropped_material_renders_like_apply_material_in_eevee_and_cycles(library, tmp_path, name, modes):
    asset = next(a for a in library.assets if a["material"] == name)
    bundle = library.blend.parent / asset["bundle"]
    for engine in ('BLENDER_EEVEE', 'CYCLES'):
        garment = _garment(tmp_path / "direct")
        bpy.ops.loomlight.load_bundle(filepath=str(bundle))
        bpy.ops.loomlight.apply_material(kind=asset["level"])
        direct = _render(engine, tmp_path / f"direct-{engine}.png")
        assert direct.mean() > 0.03, f"{engine}: the applied material renders black"
        for mode in modes:
            garment = _garment(tmp_path / mode)
            mat = _drop(garment, library.blend, name, link=(mode == "link"))
            assert (mat.library is not None) == (mode == "link")
            images = [n.image for t in _trees(mat) for n in t.nodes if n.bl_idname == "ShaderNodeTexImage" and n.image]
            assert images and all(Path(bpy.path.abspath(i.filepath, library=i.library)).is_file() for i in images)
            dropped = _render(engine, tmp_path / f"{mode}-{engine}.png")
            pink = (dropped[..., 0] > 0.9) & (dropped[..., 1] < 0.1) & (dropped[..., 2] > 0.9)
            assert not pink.any(), f"{mode} {engine}: missing textures"
            diff = float(np.abs(dropped - direct).mean())
            assert diff < MAX_MEAN_DIFFERENCE, f"{mode} {engine}: mean difference {diff:.4f} to apply_material"
            if mode == "append":
                assert mat.loomlight.bundle_path and Path(bpy.path.abspath(mat.loomlight.bundle_path)).resolve() \
                    == bundle.resolve()


def test_an_unfitted_drop_renders_with_the_library_defaults_and_fit_reports_errors(library, tmp_path):
    garment = _garment(tmp_path)
    with bpy.data.libraries.load(str(library.blend), link=False) as (_src, dst):
        dst.materials = [HF_MATERIAL]
    garment.data.materials.append(dst.materials[0])
    unfitted = _render('BLENDER_EEVEE', tmp_path / "unfitted.png")
    assert unfitted.mean() > 0.03  # defaults: 1 m per UV unit, the preview's key light and ambient
    bundle = library.blend.parent / "bundles" / "tiny-weave.loom"
    garment = _garment(tmp_path / "direct")
    bpy.ops.loomlight.load_bundle(filepath=str(bundle))
    bpy.ops.loomlight.apply_material(kind='HEIGHTFIELD')
    direct = _render('BLENDER_EEVEE', tmp_path / "direct.png")
    diff = float(np.abs(unfitted - direct).mean())
    assert diff > 2 * MAX_MEAN_DIFFERENCE, f"the comparison cannot tell a fitted drop from an unfitted one ({diff:.4f})"
    garment = _garment(tmp_path)
    with pytest.raises(RuntimeError, match="no material from the Loomlight Cloth asset library"):
        bpy.ops.loomlight.fit_cloth_asset()


def test_dropped_materials_in_a_reopened_file_are_not_missing_bundles(library, tmp_path, capfd):
    from loomlight.addon.data import relocate

    garment = _garment(tmp_path)
    _drop(garment, library.blend, HF_MATERIAL, link=True)
    with bpy.data.libraries.load(str(library.blend), link=False) as (_src, dst):
        dst.materials = [BTF_MATERIAL]
    garment.data.materials.append(dst.materials[0])
    assert bpy.ops.loomlight.fit_cloth_asset() == {'FINISHED'}  # rebases the appended one's bundle path
    bpy.ops.wm.save_mainfile()
    capfd.readouterr()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "garment.blend"))  # runs the add-on's load handlers
    assert "not found" not in capfd.readouterr().err
    assert relocate.missing_bundles() == []
    mats = {m.name: m for m in bpy.data.materials}
    assert mats[HF_MATERIAL].library is not None and mats[BTF_MATERIAL].library is None
    assert bpy.data.objects["garment"].get("loomlight_fitted") == 1.0


class _Layout:
    """Records what a panel draws (UILayout cannot draw headless)."""

    def __init__(self, log):
        self.log = log

    def box(self):
        return self

    row = box

    def label(self, text="", icon='NONE'):
        self.log.append(text)

    def operator(self, idname, **_kwargs):
        assert hasattr(bpy.types, "LOOMLIGHT_OT_" + idname.split(".")[1]), idname
        self.log.append(idname)


def test_the_panel_offers_fit_to_garment_for_a_dropped_material(library, tmp_path, monkeypatch):
    from loomlight.addon.data import asset_library
    from loomlight.addon.ui.asset_panel import draw_asset_library

    monkeypatch.setattr(asset_library, "library_folder", lambda: library.blend.parent)
    garment = _garment(tmp_path)
    log = []
    draw_asset_library(_Layout(log), bpy.context)
    assert "loomlight.fit_cloth_asset" not in log  # nothing dropped yet
    with bpy.data.libraries.load(str(library.blend), link=False) as (_src, dst):
        dst.materials = [HF_MATERIAL]
    garment.data.materials.append(dst.materials[0])
    log = []
    draw_asset_library(_Layout(log), bpy.context)
    assert "loomlight.fit_cloth_asset" in log and any(t.startswith("Not fitted") for t in log)
    bpy.ops.loomlight.fit_cloth_asset()
    log = []
    draw_asset_library(_Layout(log), bpy.context)
    assert not any(t.startswith("Not fitted") for t in log)
    assert any("Asset Browser" in t or "not registered" in t for t in log)


def _trees(mat):
    out, todo = [], [mat.node_tree]
    while todo:
        tree = todo.pop()
        out.append(tree)
        todo += [n.node_tree for n in tree.nodes if n.bl_idname == "ShaderNodeGroup" and n.node_tree is not None]
    return out

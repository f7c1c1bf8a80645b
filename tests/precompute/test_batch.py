"""Batch bakes split below the preset (no dask here): plans, blocks, and merges byte-identical to local bakes."""

import inspect

import numpy as np
import pytest

from precompute import bake, directions, visibility
from precompute.bake.volume import bake_volume
from precompute.batch import plan as planmod
from precompute.batch import merge, tasks
from precompute.batch.plan import DEPENDS, LIGHT_BLOCK, Block, inputs_of, spans
from precompute.core.errors import InputError
from precompute.measure.meshgonio import MeshGonio
from tests.precompute.batch_helpers import differences, heightfield_preset, knit_volume_preset, mesh_preset


def run_in_process(plan, order=None):
    """Every block of ``plan`` run here (in ``order`` of block names if given): block name → TaskResult."""
    blocks = list(plan.blocks)
    if order is not None:
        blocks.sort(key=lambda b: order.index(b.name))
    results = {}
    for b in blocks:
        spec = tasks.TaskSpec(plan.preset, plan.digest, b, volume_only=plan.kind == "volume")
        if b.kind in DEPENDS:
            merged = [results[v.name] for v in inputs_of(plan, b)]
            results[b.name] = tasks.run_block(spec, *merged)
        else:
            results[b.name] = tasks.run_block(spec)
    return results


def test_spans_cover_in_order_and_refuse_empty_sets():
    assert spans(40, 16) == [(0, 16), (16, 32), (32, 40)]
    assert spans(16, 16) == [(0, 16)]
    with pytest.raises(InputError):
        spans(0, 16)


def test_light_blocks_are_the_transports_light_batch():
    # Split anywhere else, a light would go through other sums than in a local bake.
    assert inspect.signature(MeshGonio.radiance).parameters["batch"].default == LIGHT_BLOCK


def test_plans_split_heightfields_by_directions_and_meshes_by_lights(tmp_path):
    hp = planmod.plan_preset(heightfield_preset(tmp_path, directions=40), tmp_path, visibility_block=16)
    assert hp.kind == "heightfield" and hp.out == tmp_path / "bh.loom"
    assert [(b.kind, b.lo, b.hi) for b in hp.blocks] == [
        ("visibility", 0, 16), ("visibility", 16, 32), ("visibility", 32, 40), ("rest", 0, 0)]
    mp = planmod.plan_preset(mesh_preset(tmp_path), tmp_path)
    assert [b.name for b in mp.blocks] == ["brdf-000", "brdf-001", "btf-000", "btf-001", "surface-000"]
    assert mp.of_kind("btf")[1] == Block("btf", 1, 16, 20)
    assert mp.key.startswith("bw-") and len(mp.digest) == 64


def test_a_visibility_block_is_the_whole_sets_trace_of_its_directions():
    h = np.random.default_rng(3).random((12, 12)) * 0.2
    dset = directions.make(24)
    whole = visibility.heightfield(h, (1.0, 1.0), dset)
    part = visibility.heightfield(h, (1.0, 1.0), dset, block=slice(8, 16))
    assert part.direction_set is None and np.array_equal(part.directions, whole.directions[8:16])
    for name in ("hit_uv", "escaped", "distance"):
        assert np.array_equal(getattr(part, name), getattr(whole, name)[8:16], equal_nan=True), name


def test_blocks_that_do_not_cover_the_set_are_refused(tmp_path):
    plan = planmod.plan_preset(heightfield_preset(tmp_path, directions=20), tmp_path, visibility_block=8)
    first = tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, plan.blocks[0]))
    with pytest.raises(InputError, match="do not cover"):
        tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, plan.of_kind("rest")[0]), first)


@pytest.mark.parametrize("make", [heightfield_preset, mesh_preset], ids=["heightfield", "mesh"])
def test_a_merged_bundle_is_byte_identical_to_a_local_bake(tmp_path, make):
    preset = make(tmp_path)
    plan = planmod.plan_preset(preset, tmp_path / "batch", visibility_block=16)
    (tmp_path / "batch").mkdir()
    assert len(plan.blocks) >= 4
    # Blocks in reverse (the rest block after the ones it merges): the order they finish in does not matter.
    names = [b.name for b in reversed(plan.blocks) if b.kind != "rest"]
    results = run_in_process(plan, order=names + [b.name for b in plan.of_kind("rest")])
    merged = merge.write_preset(plan, results, force=False)
    local = bake.bake_preset(preset, tmp_path / f"{plan.name}.loom")
    assert differences(merged, local) == [], (merged, local)


def test_a_changed_preset_is_refused_by_its_blocks(tmp_path):
    preset = heightfield_preset(tmp_path, name="changing", directions=8)
    plan = planmod.plan_preset(preset, tmp_path)
    preset.write_text(preset.read_text().replace("amplitude = 0.1", "amplitude = 0.2"))
    tasks.job_of.cache_clear()
    with pytest.raises(InputError, match="changed since the batch was planned"):
        tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, plan.blocks[0]))


@pytest.mark.slow
def test_an_svbrdf_split_into_acquisition_light_blocks_is_byte_identical(tmp_path):
    preset = mesh_preset(tmp_path, name="sv", lights=2, brdf_lights=3)
    preset.write_text(preset.read_text() + "svbrdf = true\n")
    plan = planmod.plan_preset(preset, tmp_path / "batch")
    (tmp_path / "batch").mkdir()
    assert [b.name for b in plan.blocks if b.kind.startswith("svbrdf")] == ["svbrdf_btf-000", "svbrdf_btf-001",
                                                                            "svbrdf-000"]
    order = ["svbrdf_btf-001", "svbrdf_btf-000"] + [b.name for b in plan.blocks if not b.kind.startswith("svbrdf")]
    results = run_in_process(plan, order=order + ["svbrdf-000"])
    merged = merge.write_preset(plan, results, force=False)
    local = bake.bake_preset(preset, tmp_path / "sv.loom")
    assert differences(merged, local) == [], (merged, local)


VOLUME_BLOCKS = ["volume_slab-000", "volume_slab-001", "volume_grid-000", "volume_shadow-000", "volume_shadow-001",
                 "volume_lit-000"] + [f"volume_scatter-{i:03d}" for i in range(4)]


def test_a_knit_volume_splits_into_slabs_and_shadow_blocks(tmp_path):
    plan = planmod.plan_preset(knit_volume_preset(tmp_path), tmp_path)
    assert [b.name for b in plan.blocks] == ["brdf-000", "btf-000"] + VOLUME_BLOCKS + ["surface-000"]
    assert [(b.lo, b.hi) for b in plan.of_kind("volume_slab")] == [(0, 32), (32, 40)]
    assert [(b.lo, b.hi) for b in plan.of_kind("volume_shadow")] == [(0, 16), (16, 20)]
    alone = planmod.plan_preset(knit_volume_preset(tmp_path, bake_volume=False, scatter=False), tmp_path,
                                volume_only=True)
    assert alone.kind == "volume" and [b.name for b in alone.blocks] == VOLUME_BLOCKS[:6]
    # 3 layers in blocks of 2, two scattering orders; order 1 takes the lit grid and all of order 0
    sc = plan.of_kind("volume_scatter")
    assert [(b.lo, b.hi, b.order) for b in sc] == [(0, 2, 0), (2, 3, 0), (0, 2, 1), (2, 3, 1)]
    assert inputs_of(plan, sc[0]) == plan.of_kind("volume_lit")
    assert inputs_of(plan, sc[3]) == plan.of_kind("volume_lit") + sc[:2]
    assert [b.kind for b in inputs_of(plan, plan.of_kind("volume_lit")[0])] == ["volume_grid"] + ["volume_shadow"] * 2
    with pytest.raises(InputError, match="needs a knit"):
        planmod.plan_preset(heightfield_preset(tmp_path), tmp_path, volume_only=True)


def reversed_volume_order(plan):
    """Block names with the blocks of each kind (and scattering order) in reverse, still after those they take."""
    out = []
    for kind in planmod.KINDS:
        for order in sorted({b.order for b in plan.of_kind(kind)}):
            out += [b.name for b in reversed(plan.of_kind(kind)) if b.order == order]
    return out


@pytest.mark.parametrize("volume_only", [False, True], ids=["bake-volume-true", "volume-command"])
def test_a_merged_knit_volume_is_byte_identical_to_the_local_bake(tmp_path, volume_only):
    preset = knit_volume_preset(tmp_path, bake_volume=not volume_only)
    (tmp_path / "batch").mkdir()
    plan = planmod.plan_preset(preset, tmp_path / "batch", volume_only=volume_only)
    results = run_in_process(plan, order=reversed_volume_order(plan))
    merged = merge.write_preset(plan, results, force=False)
    local = tmp_path / "bk.loom"
    local = bake_volume(preset, local) if volume_only else bake.bake_preset(preset, local)
    assert differences(merged, local) == [], (merged, local)
    assert any(p.name.startswith("volume_0_scatter") for p in merged.iterdir())
    if volume_only:  # the volume command's bundle: the volume and the materials alone
        assert "brdf" not in merged.joinpath("bundle.json").read_text()


def test_volume_blocks_of_a_changed_preset_are_refused(tmp_path):
    preset = knit_volume_preset(tmp_path, name="vchanging", bake_volume=False)
    plan = planmod.plan_preset(preset, tmp_path, volume_only=True)
    preset.write_text(preset.read_text().replace("layers = 3", "layers = 2"))
    tasks.volume_alone.cache_clear()
    with pytest.raises(InputError, match="changed since the batch was planned"):
        tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, plan.blocks[0], volume_only=True))

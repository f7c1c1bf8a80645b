"""The bake drivers: stage progress, job records, the driver chosen for a preset."""

import pickle

import numpy as np
import pytest

from precompute import bake, bundle, presets
from precompute.bake.stages import StageClock, stages
from precompute.core.errors import InputError


def test_stage_shares_follow_the_plan_and_skip_what_is_not_wanted():
    seen = []
    stage = stages(lambda f, m: seen.append(f), [("a", 1.0), ("b", 2.0), ("c", 1.0)], {"c"}, always=("a",))
    stage("a")(1.0, "a done")
    stage("c")(0.5, "c half")
    assert seen == [0.5, 0.75]
    with pytest.raises(KeyError):
        stage("b")


def test_stage_clock_records_finished_stages_only():
    clock = StageClock()
    with clock("one"):
        pass
    with pytest.raises(RuntimeError), clock("two"):
        raise RuntimeError
    assert list(clock.timings) == ["one"] and clock.timings["one"] >= 0.0


def test_heightfield_bake_progress_never_goes_back(tmp_path):
    # Every stage runs and reports: their shares must be laid out in the order they run.
    fractions = []
    path = bake.bake_preset(presets.find("vgroove"), tmp_path / "v.loom",
                            progress=lambda f, m: fractions.append(f))
    assert fractions[0] == 0.0 and fractions[-1] == 1.0
    assert np.all(np.diff(fractions) >= 0), fractions
    assert set(bundle.open(path).manifest["products"]) >= set(bake.PRODUCTS)


def test_jobs_are_plain_picklable_records():
    job = bake.job_from_preset(presets.find("vgroove"))
    again = pickle.loads(pickle.dumps(job))
    assert np.array_equal(again.height, job.height) and again.settings == job.settings
    mesh_job = bake.mesh_job_from_preset(presets.find("plain-weave-cotton"))
    assert np.array_equal(pickle.loads(pickle.dumps(mesh_job)).mesh.faces, mesh_job.mesh.faces)


def test_a_preset_gets_the_job_of_its_kind_with_its_file():
    hf = bake.preset_job(presets.find("vgroove"))
    weave = bake.preset_job(presets.find("plain-weave-cotton"))
    assert isinstance(hf, bake.BakeJob) and isinstance(weave, bake.MeshBakeJob)
    assert weave.products == bake.MESH_PRODUCTS and hf.products == bake.PRODUCTS
    for job in (hf, weave):
        assert set(job.source) == {"preset", "preset_sha256", "preset_file"}
    loaded = bake.preset_job(presets.load(presets.find("vgroove")))
    assert "preset_file" not in loaded.source and loaded.source["preset_sha256"] == hf.source["preset_sha256"]


@pytest.mark.parametrize("threads", [0, 1.5, True])
def test_threads_must_be_a_whole_number(tmp_path, threads):
    job = bake.job_from_preset(presets.find("vgroove"), products=("visibility",))
    with pytest.raises(InputError, match="threads must be a whole number"):
        bake.run_job(job, tmp_path / "t.loom", threads=threads)
    assert not (tmp_path / "t.loom").exists()

"""Batch bakes on a real dask.distributed LocalCluster of 2 worker processes on loopback.

Each test keeps the cluster small (2 processes, 1 thread each) and bounded
(``timeout``); the cluster is torn down by :func:`precompute.batch.run_batch`
on every exit path. The CLI tests run ``python -m precompute batch`` in a
subprocess with a hard timeout.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

import dask  # noqa: E402
from dask.distributed import LocalCluster  # noqa: E402

from precompute import bake  # noqa: E402
from precompute.core.errors import InputError  # noqa: E402
from precompute.batch import WORK_DIR, plan_preset, run_batch  # noqa: E402
from precompute.batch import run as runmod  # noqa: E402
from precompute.batch import tasks  # noqa: E402
from precompute.bake.volume import bake_volume  # noqa: E402
from tests.precompute.batch_helpers import (differences, heightfield_preset, knit_volume_preset,  # noqa: E402
                                            mesh_preset)

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 240


def cli(*args, timeout=TIMEOUT, **kw):
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout, **kw)


def test_two_workers_bake_every_preset_byte_identical_to_local_bakes_and_report_each(tmp_path):
    presets = [heightfield_preset(tmp_path, directions=40), mesh_preset(tmp_path)]
    broken = tmp_path / "broken.toml"
    broken.write_text("schema = 1\nname = \"broken\"\n[heightfield]\ngenerator = \"nope\"\n")
    events = []
    (tmp_path / "out").mkdir()
    old = bake.bake_preset(heightfield_preset(tmp_path / "out", directions=8), tmp_path / "out" / "bh.loom")
    out = run_batch([presets[0], broken, presets[1]], tmp_path / "out", workers=2, events=events.append,
                    timeout=TIMEOUT, visibility_block=16, force=True)  # --force: replaces the 8-direction bh
    assert out[0].bundle == old
    assert [o.status for o in out] == ["baked", "failed", "baked"]
    assert "\n" not in out[1].error and out[1].error
    for o, p in ((out[0], presets[0]), (out[2], presets[1])):
        local = bake.bake_preset(p, tmp_path / f"{o.preset}.loom")
        assert differences(o.bundle, local) == [], o.preset
        assert o.workers and o.seconds > 0 and o.blocks >= 4
    # Both worker processes took part, progress went up to 1 for each preset and overall.
    assert len({w for o in out for w in o.workers}) == 2
    assert events[-1]["overall"] == 1.0
    assert {e["preset"] for e in events if e["fraction"] == 1.0} == {"bh", "bw"}
    assert not (tmp_path / "out" / WORK_DIR / plan_preset(presets[0], tmp_path).key).exists()


def test_resume_skips_finished_bundles_and_reuses_finished_blocks(tmp_path):
    hp, mp = heightfield_preset(tmp_path, directions=40), mesh_preset(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    # A stopped earlier run: the heightfield's bundle is done, two of the mesh's blocks are kept.
    bake.bake_preset(hp, out_dir / "bh.loom")  # a bundle of the same preset, however it was made
    plan = plan_preset(mp, out_dir)
    kept = {}
    for b in plan.blocks[:2]:
        r = tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, b))
        runmod.save_block(runmod.work_dir(out_dir, plan), r)
        kept[b.name] = r
    # Through a running scheduler, as on a farm (its workers keep this process's BLAS threads, docs/farm.md).
    blas = {f"distributed.nanny.pre-spawn-environ.{k}": None for k in runmod.BLAS_THREAD_VARIABLES}
    with dask.config.set(blas), LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                             dashboard_address=None, silence_logs=40) as cluster:
        again = run_batch([hp, mp], out_dir, scheduler=cluster.scheduler_address, resume=True, timeout=TIMEOUT)
    assert [o.status for o in again] == ["skipped", "baked"]
    assert again[1].reused == 2 and again[1].blocks == len(plan.blocks)
    local = bake.bake_preset(mp, tmp_path / "bw.loom")
    assert differences(again[1].bundle, local) == []
    # Without --resume an existing bundle is that preset's error; --force replaces it.
    # Without --resume an existing bundle is that preset's error (--force replaces it: the test above).
    plain = run_batch([hp], out_dir, workers=2, timeout=TIMEOUT)
    assert plain[0].status == "failed" and "exists" in plain[0].error


def test_knit_volumes_alone_on_two_workers_resume_their_blocks_and_report_a_preset_without_strands(tmp_path):
    kp, hp = knit_volume_preset(tmp_path, bake_volume=False), heightfield_preset(tmp_path, directions=8)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    plan = plan_preset(kp, out_dir, volume_only=True)
    kept = plan.of_kind("volume_slab")  # a stopped run left the slabs
    for b in kept:
        runmod.save_block(runmod.work_dir(out_dir, plan),
                          tasks.run_block(tasks.TaskSpec(plan.preset, plan.digest, b, volume_only=True)))
    events = []
    out = run_batch([kp, hp], out_dir, workers=2, resume=True, volume_only=True, events=events.append,
                    timeout=TIMEOUT)
    assert [o.status for o in out] == ["baked", "failed"]
    assert out[0].reused == len(kept) and out[0].blocks == len(plan.blocks)
    assert "needs a knit" in out[1].error and "\n" not in out[1].error
    assert differences(out[0].bundle, bake_volume(kp, tmp_path / "bk.loom")) == []
    done = [e["message"] for e in events if e["preset"] == "bk" and " done on " in e["message"]]
    assert {m.split()[0] for m in done} == {b.name for b in plan.blocks} - {b.name for b in kept}
    assert events[-1]["overall"] == 1.0


def test_the_cli_prints_json_progress_and_the_summary_table(tmp_path):
    hp = heightfield_preset(tmp_path, directions=24)
    r = cli("batch", hp, tmp_path / "missing.toml", "--out-dir", tmp_path / "out", "--local", "2",
            "--progress-format", "json", "--timeout", TIMEOUT)
    assert r.returncode == 2, r.stderr
    lines = [json.loads(x) for x in r.stderr.splitlines() if x.startswith("{")]
    assert lines and all({"preset", "fraction", "overall", "message"} <= set(x) for x in lines)
    table = r.stdout.splitlines()
    assert table[0].split() == ["preset", "status", "bundle", "seconds", "worker"]
    assert table[1].split()[:3] == ["bh", "baked", "bh.loom"]
    assert any(x.startswith("error:") and "missing.toml" in x for x in table)
    assert (tmp_path / "out" / "bh.loom" / "bundle.json").is_file()


def test_the_cli_volume_flag_refuses_a_preset_without_strands_in_one_line(tmp_path):
    r = cli("batch", heightfield_preset(tmp_path, directions=8), "--volume", "--out-dir", tmp_path / "out",
            "--quiet", timeout=120)
    assert r.returncode == 2, r.stderr
    table = r.stdout.splitlines()
    assert table[1].split()[1:3] == ["failed", "-"]  # the preset did not plan: named by its file
    assert any(x.startswith("error:") and "needs a knit" in x for x in table), r.stdout
    assert not list((tmp_path / "out").glob("*.loom"))


def test_sigint_cancels_every_task_and_leaves_nothing_half_written(tmp_path):
    presets = [heightfield_preset(tmp_path, name=f"big{i}", directions=256) for i in range(3)]
    for p in presets:
        p.write_text(p.read_text().replace("resolution = [16, 16]", "resolution = [64, 64]"))
    out_dir = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "precompute", "batch", *map(str, presets), "--out-dir",
                             str(out_dir), "--local", "2", "--progress-format", "json", "--visibility-block", "8",
                             "--timeout", str(TIMEOUT)], cwd=REPO, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + TIMEOUT
        for line in proc.stderr:  # the first finished block: the cluster is up and working
            if '"done on' in line or "done on" in line:
                break
            assert time.monotonic() < deadline
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc == 130
    for entry in out_dir.iterdir():
        # Only whole bundles and whole blocks: no temporary siblings, no half bundle.
        assert entry.name == WORK_DIR or (entry.suffix == ".loom" and (entry / "bundle.json").is_file()), entry
    for block in (out_dir / WORK_DIR).rglob("*"):
        assert block.is_dir() or block.suffix == ".pkl", block


def test_help_lists_batch_without_dask():
    code = ("import sys; sys.modules['dask'] = None; sys.modules['distributed'] = None\n"
            "from precompute.cli.app import build_parser\n"
            "assert 'batch' in build_parser().format_help()\n"
            "from precompute.cli.app import main\n"
            "import tempfile, pathlib\n"
            "d = pathlib.Path(tempfile.mkdtemp())\n"
            "(d / 'p.toml').write_text(open(sys.argv[1]).read())\n"
            "sys.exit(main(['batch', str(d / 'p.toml'), '--out-dir', str(d / 'o')]))\n")
    src = REPO / "presets" / "vgroove.toml"
    r = subprocess.run([sys.executable, "-c", code, str(src)], cwd=REPO, capture_output=True, text=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert r.returncode == 2 and "dask[distributed]" in r.stderr and "\n" not in r.stderr.strip(), r.stderr


def test_an_unreachable_scheduler_is_one_user_error(tmp_path):
    with pytest.raises(InputError, match="cannot reach the dask scheduler"):
        run_batch([heightfield_preset(tmp_path, directions=8)], tmp_path / "out", scheduler="tcp://127.0.0.1:9",
                  timeout=2)

"""Signals at random points of the bpy-side subprocesses: ``preview`` and the Blender workers (needs ``bpy``).

The promise (``docs/reliability.md``, "Faults"): SIGINT or SIGTERM at any
point of ``python -m precompute preview`` ends it with exit 130 and nothing
written (no PNG, no temporary sibling, no job folder), or with exit 0 and a
whole PNG where it finished first; a Blender worker (``python -m workers``)
ends at once on either signal, even inside a render, and answers nothing
(no ``result.json``). Interrupted runs are drawn from a seeded generator and
wait for an event (the worker's job folder, its first image), not a fixed time.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from precompute.core.images import read_image
from tests.precompute.progress_lines import finish

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 120
#: Seed of the interrupted runs.
SEED = 20261216


def wait_for(predicate, proc: subprocess.Popen, what: str, timeout: float = TIMEOUT) -> bool:
    """Poll ``predicate()`` until it holds (True) or ``proc`` ends first (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    raise AssertionError(f"{what} did not happen within {timeout} s")


def preview_runs(n: int = 4) -> list:
    """(signal, seconds after the worker's job folder appears) of ``n`` interrupted previews."""
    rng = random.Random(SEED)
    return [(rng.choice((signal.SIGINT, signal.SIGTERM)), round(rng.uniform(0.0, 2.5), 3)) for _ in range(n)]


@pytest.mark.slow
@pytest.mark.parametrize("signum,delay", preview_runs(),
                         ids=[f"{signal.Signals(s).name}+{d * 1000:.0f}ms" for s, d in preview_runs()])
def test_a_signal_at_a_random_point_of_preview_leaves_a_whole_png_or_nothing(tmp_path, signum, delay):
    temp, out_dir = tmp_path / "tmp", tmp_path / "out"
    temp.mkdir()
    out_dir.mkdir()
    out = out_dir / "garter.png"
    proc = subprocess.Popen([sys.executable, "-m", "precompute", "preview", "garter", "--out", str(out),
                             "--size", "48", "--samples", "8"], cwd=REPO, env={**os.environ, "TMPDIR": str(temp)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if wait_for(lambda: any(temp.glob("loomlight-preview-*")), proc, "the preview's job folder"):
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signum)
    status, stdout, stderr = finish(proc)

    assert "Traceback" not in stderr, stderr
    assert status in (0, 130), (status, stderr)
    assert list(temp.iterdir()) == []  # the job folder is gone either way
    if status == 130:
        assert stdout == "" and stderr.strip().splitlines()[-1] == "cancelled; nothing written", stderr
        assert sorted(os.listdir(out_dir)) == []
    else:
        assert sorted(os.listdir(out_dir)) == [out.name]
        assert read_image(str(out)).shape == (48, 48, 3)


def btf_render_job(folder: Path, res: int, samples: list) -> Path:
    """A job folder for the ``btf-render`` worker: one flat square tile, one view–light pair along the normal."""
    folder.mkdir()
    arrays = {
        "vertices": np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64),
        "faces": np.array([[0, 1, 2], [0, 2, 3]], np.int64), "normals": np.array([[0, 0, 1.0]] * 4),
        "face_material": np.zeros(2, np.int32), "period": np.array([1.0, 1.0]),
        "albedo": np.array([[0.5, 0.5, 0.5]]), "views": np.array([[0, 0, 1.0]]), "lights": np.array([[0, 0, 1.0]]),
    }
    for key, array in arrays.items():
        np.save(folder / f"{key}.npy", array, allow_pickle=False)
    (folder / "job.json").write_text(json.dumps({"samples": samples, "res": res, "bounces": 1, "tiles": 3}))
    return folder


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_the_btf_render_worker_ends_at_once_inside_a_render(tmp_path, signum):
    job = btf_render_job(tmp_path / "job", res=128, samples=[1, 4096])
    proc = subprocess.Popen([sys.executable, "-m", "workers", "btf-render", str(job)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = job / "pair0_s1.exr"
    assert wait_for(first.is_file, proc, "the first render"), finish(proc)
    time.sleep(random.Random(SEED + signum).uniform(0.0, 0.3))  # somewhere in the long second render
    assert proc.poll() is None, "the worker finished before it could be cancelled"
    sent = time.monotonic()
    proc.send_signal(signum)
    status, output, _ = finish(proc)

    assert status == -signum, (status, output[-2000:])  # ended by the signal itself, no handler in the way
    assert time.monotonic() - sent < 10
    assert not (job / "result.json").exists() and not (job / "pair0_s4096.exr").exists()

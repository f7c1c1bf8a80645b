"""Outputs that cannot leave debris: full disks, SIGKILL, concurrent runs, symlinked outputs.

Everything here runs real processes: ``python -m precompute …`` with a real
``RLIMIT_FSIZE`` (the size a file may grow to; SIGXFSZ ignored, so a write
past it fails with EFBIG like a full disk), real SIGKILLs and real symlinks.
The rules are in ``docs/reliability.md`` (group "outputs").
"""

from __future__ import annotations

import importlib.util
import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from precompute import bundle as bundlemod
from tests.precompute.tiles import heightfield_preset_text

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 300

def limited(max_bytes):
    """``preexec_fn`` of a child whose files may not grow past ``max_bytes`` (SIGXFSZ ignored)."""
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))
    return apply


def env():
    e = dict(os.environ)
    e.pop("LOOMLIGHT_MAX_MEMORY", None)
    e["PYTHONDONTWRITEBYTECODE"] = "1"  # no .pyc writes that the size limit would trip
    return e


def cli(*args, fsize=None, timeout=TIMEOUT) -> subprocess.CompletedProcess:
    """``python -m precompute ARGS`` (files limited to ``fsize`` bytes when given)."""
    return subprocess.run([sys.executable, "-m", "precompute", *map(str, args)], cwd=REPO, env=env(),
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=None if fsize is None else limited(fsize))


def one_error_line(res: subprocess.CompletedProcess, *contains: str) -> str:
    """Exit 2 and exactly one stderr line ``error: …`` holding each of ``contains``; no traceback."""
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Traceback" not in res.stderr
    for c in contains:
        assert c in lines[0], (c, lines[0])
    return lines[0]


def debris(folder: Path) -> list[str]:
    """Hidden temporary or moved-aside siblings in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and (".tmp-" in p.name or
                                                                                ".old-" in p.name))


def snapshot(directory: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture(scope="module")
def preset(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("preset") / "tiny.toml"
    p.write_text(heightfield_preset_text(resolution=16), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def reference(tmp_path_factory, preset) -> Path:
    """One bundle of the preset, baked without limits (sizes and a source for copies)."""
    out = tmp_path_factory.mktemp("ref") / "ref.loom"
    r = cli("bake", preset, "--out", out, "--contact-sheet", out.parent / "ref.png", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


def existing_bundle(reference: Path, folder: Path, name="swatch.loom") -> Path:
    """A copy of the reference bundle at ``folder/name`` (the old output a failed run must keep)."""
    out = folder / name
    out.mkdir()
    for f in reference.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    return out


# ------------------------------------------------------------------ full disk
def test_full_disk_while_bundle_json_is_written_keeps_the_old_bundle(tmp_path):
    preset = tmp_path / "small.toml"
    preset.write_text(heightfield_preset_text(resolution=4), encoding="utf-8")  # EXRs smaller than bundle.json
    out = tmp_path / "swatch.loom"
    assert cli("bake", preset, "--out", out, "--quiet").returncode == 0
    sizes = {f.name: f.stat().st_size for f in out.iterdir()}
    exr = max(v for k, v in sizes.items() if k.endswith(".exr"))
    assert sizes["bundle.json"] > exr + 64  # the limit below fails bundle.json only
    before = snapshot(out)
    r = cli("bake", preset, "--out", out, "--force", "--quiet", fsize=exr + 32)
    one_error_line(r, f"cannot write {out}: File too large", "bundle.json")
    assert snapshot(out) == before and debris(tmp_path) == []


def test_full_disk_while_an_exr_is_written_keeps_the_old_bundle(tmp_path, preset, reference):
    out = existing_bundle(reference, tmp_path)
    before = snapshot(out)
    r = cli("bake", preset, "--out", out, "--force", "--quiet", fsize=300)
    one_error_line(r, f"cannot write {out}: File too large")
    assert snapshot(out) == before and debris(tmp_path) == []


def test_full_disk_contact_sheet_is_reported_and_keeps_the_old_sheet(tmp_path, reference):
    sheet = tmp_path / "sheet.png"
    sheet.write_bytes((reference.parent / "ref.png").read_bytes())
    before = sheet.read_bytes()
    r = cli("contact-sheet", reference, "--out", sheet, fsize=4096)
    one_error_line(r, f"cannot write {sheet}: File too large")
    assert sheet.read_bytes() == before and debris(tmp_path) == []


@pytest.mark.parametrize("outputs", [("tile.ply",), ("tile.obj", "--strands", "tile.json")])
def test_full_disk_model_outputs_keep_the_old_files(tmp_path, outputs):
    args = [str(tmp_path / a) if a.endswith((".ply", ".obj", ".json")) else a for a in outputs]
    first = cli("model", "plain-weave-cotton", "--out", *args)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    r = cli("model", "plain-weave-cotton", "--out", *args, "--force", fsize=2048)
    one_error_line(r, "cannot write", "File too large")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="the preview worker needs the PyPI bpy module")
def test_full_disk_preview_writes_nothing(tmp_path):
    out = tmp_path / "p.png"
    out.write_bytes(b"old picture")
    # The job's arrays (~40 KB) fit under the limit, a 512² PNG does not.
    r = cli("preview", "vgroove", "--out", out, "--size", "512", "--samples", "1", "--force", fsize=100_000)
    one_error_line(r, f"cannot write {out}")
    assert out.read_bytes() == b"old picture" and debris(tmp_path) == []


# ------------------------------------------------------------------ killed runs
HOLD = textwrap.dedent("""\
    import os, sys, time, numpy as np
    from precompute.bundle import BundleWriter
    from precompute.tilefiles import Staging
    out, kind, go = sys.argv[1:4]

    def wait():  # until the test creates ``go`` (or is done with this process)
        print("writing", flush=True)
        for _ in range(1200):
            if os.path.exists(go):
                return
            time.sleep(0.05)

    if kind == "bundle":
        with BundleWriter(out, force=True) as w:
            w.image("height.exr", np.zeros((8, 8), np.float32))
            wait()
            w.commit({"name": "held", "kind": "heightfield", "products": {}})
    else:
        with Staging() as stage:
            stage.write_bytes(out, b"half a file")
            wait()
    """)


def holder(out: Path, kind: str, go: Path) -> subprocess.Popen:
    """A process in the middle of writing ``out`` (a bundle or one file) until ``go`` exists; returns once it writes."""
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(out), kind, str(go)], cwd=REPO, env=env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "writing", p.stderr.read()
    return p


def killed_midway(out: Path, kind: str) -> list[str]:
    """SIGKILL a process while it writes ``out``; returns the debris it left."""
    p = holder(out, kind, out.parent / "never")
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    left = debris(out.parent)
    assert left, "the killed run should have left its temporary sibling"
    return left


def test_sigkill_mid_bake_then_rerun_cleans_up(tmp_path, preset):
    out = tmp_path / "swatch.loom"
    killed_midway(out, "bundle")
    r = cli("bake", preset, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert debris(tmp_path) == [] and bundlemod.open(out).name == "tiny"


@pytest.mark.parametrize("delay", [0.0, 0.3, 0.8])
def test_a_bake_killed_at_any_point_then_rerun_leaves_one_whole_bundle(tmp_path, preset, delay):
    out = tmp_path / "swatch.loom"
    p = subprocess.Popen([sys.executable, "-m", "precompute", "bake", str(preset), "--out", str(out),
                          "--progress-format", "json"], cwd=REPO, env=env(), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    assert json.loads(p.stderr.readline())["fraction"] == 0.0  # it is working
    time.sleep(delay)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    r = cli("bake", preset, "--out", out, "--force", "--quiet")
    assert r.returncode == 0, r.stderr
    bundlemod.open(out).verify()
    assert debris(tmp_path) == []


def test_sigkill_mid_write_then_model_cleans_up(tmp_path):
    out = tmp_path / "tile.ply"
    killed_midway(out, "file")
    r = cli("model", "plain-weave", "--out", out)
    assert r.returncode == 0, r.stderr
    assert debris(tmp_path) == [] and out.read_bytes().startswith(b"ply")


def test_inspect_reports_and_removes_stale_siblings(tmp_path, reference):
    out = existing_bundle(reference, tmp_path)
    left = killed_midway(out, "bundle")
    r = cli("inspect", out)
    assert r.returncode == 0, r.stderr
    for name in left:
        assert f"stale temporary {tmp_path / name} left by a killed run; removed" in r.stderr
    assert debris(tmp_path) == []


def test_a_live_runs_temporary_sibling_is_left_alone(tmp_path, preset):
    out = tmp_path / "swatch.loom"
    go = tmp_path / "go"
    other = holder(out, "bundle", go)  # writing out, alive
    theirs = debris(tmp_path)
    r = cli("bake", preset, "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    assert set(theirs) <= set(debris(tmp_path))  # not removed under the live run's feet
    go.touch()
    _, err = other.communicate(timeout=60)
    # It started before this bake's bundle existed, so it must not replace it.
    assert other.returncode != 0 and "was written by another run" in err
    assert debris(tmp_path) == [] and bundlemod.open(out).name == "tiny"


def concurrent_bakes(preset: Path, out: Path, *extra: str) -> list[subprocess.CompletedProcess]:
    """Two ``bake`` runs to ``out`` started together; their results."""
    runs = [subprocess.Popen([sys.executable, "-m", "precompute", "bake", str(preset), "--out", str(out),
                              "--quiet", *extra], cwd=REPO, env=env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True) for _ in range(2)]
    return [subprocess.CompletedProcess(p.args, p.wait(timeout=TIMEOUT), *p.communicate()) for p in runs]


def test_concurrent_bakes_to_one_output_one_wins(tmp_path, preset):
    out = tmp_path / "swatch.loom"
    results = concurrent_bakes(preset, out)
    assert sorted(r.returncode for r in results) == [0, 2], [(r.returncode, r.stderr) for r in results]
    one_error_line(next(r for r in results if r.returncode == 2), str(out))
    bundlemod.open(out).verify()
    assert debris(tmp_path) == []


def test_concurrent_forced_bakes_leave_one_whole_bundle(tmp_path, preset, reference):
    out = existing_bundle(reference, tmp_path)
    results = concurrent_bakes(preset, out, "--force")
    assert 0 in [r.returncode for r in results], [(r.returncode, r.stderr) for r in results]
    for r in results:
        if r.returncode != 0:
            one_error_line(r, str(out), "another run")
    bundlemod.open(out).verify()
    assert debris(tmp_path) == []


# ------------------------------------------------------------------ symlinks
def test_force_through_a_symlinked_bundle_replaces_the_target(tmp_path, preset, reference):
    real = existing_bundle(reference, tmp_path, "real.loom")
    link = tmp_path / "link.loom"
    link.symlink_to(real)
    r = cli("bake", preset, "--out", link, "--force", "--quiet")
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert json.loads((real / "bundle.json").read_text())["name"] == "tiny"
    assert debris(tmp_path) == []


def test_dangling_symlink_output_creates_its_target(tmp_path, preset):
    link = tmp_path / "link.loom"
    link.symlink_to(tmp_path / "made.loom")
    r = cli("bake", preset, "--out", link, "--quiet")
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and (tmp_path / "made.loom" / "bundle.json").is_file()
    sheet = tmp_path / "sheet.png"
    sheet.symlink_to(tmp_path / "made.png")
    assert cli("contact-sheet", link, "--out", sheet).returncode == 0
    assert sheet.is_symlink() and (tmp_path / "made.png").read_bytes()[:4] == b"\x89PNG"
    assert debris(tmp_path) == []


@pytest.mark.parametrize("command", ["bake", "model", "contact-sheet"])
def test_symlink_into_a_missing_folder_is_refused_before_any_work(tmp_path, preset, reference, command):
    suffix = {"bake": ".loom", "model": ".ply", "contact-sheet": ".png"}[command]
    link = tmp_path / f"out{suffix}"
    link.symlink_to(tmp_path / "missing" / f"x{suffix}")
    args = {"bake": ("bake", preset, "--out", link),
            "model": ("model", "plain-weave", "--out", link),
            "contact-sheet": ("contact-sheet", reference, "--out", link)}[command]
    t0 = time.perf_counter()
    r = cli(*args)
    one_error_line(r, str(link), "symlink", "does not exist")
    assert time.perf_counter() - t0 < 30
    assert sorted(p.name for p in tmp_path.iterdir()) == [link.name]


def test_exists_message_says_what_force_will_do(tmp_path, preset):
    out = tmp_path / "file.loom"
    out.write_text("not a bundle")
    line = one_error_line(cli("bake", preset, "--out", out))
    assert "--force" in line and "use --force" not in line and "even with --force" in line
    one_error_line(cli("bake", preset, "--out", out, "--force"), "even with --force")
    assert out.read_text() == "not a bundle"
    folder = tmp_path / "tile.ply"
    folder.mkdir()
    one_error_line(cli("model", "plain-weave", "--out", folder), "is a directory", "even with --force")

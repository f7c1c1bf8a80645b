"""Fault injection across whole bakes: signals at random points, SIGKILL then rerun, concurrent bakes, a full disk.

Every test runs real ``python -m precompute …`` processes on tiny presets,
with the outputs in a folder of their own, so "nothing left behind" is that
folder's listing: no ``.NAME.tmp-*`` / ``.NAME.old-*`` siblings, no half
bundle. How each fault must end (``docs/reliability.md``, "Faults"):

* SIGINT / SIGTERM at any point: exit 130 and nothing written (an existing
  bundle replaced with ``--force`` stays as it was), or exit 0 with every
  output whole when the bake finished first;
* SIGKILL while the bundle is written: the debris stays, and the next run on
  the same output with the same arguments succeeds and removes it;
* two bakes to one output started together: one bundle, whole; the other
  exits 2 with one line, or 0 with ``--force`` (the swaps are serialized);
* a full disk (``RLIMIT_FSIZE``) at any file of a bake: exit 2, one line
  ``error: …`` naming the output, the old bundle intact.

First, the piece that makes a cancel safe at all: :func:`deferred_cancel`
holds SIGINT/SIGTERM back over a step an exception must not split (the
import of OpenImageIO, whose nanobind types abort the process when an
exception cuts their set-up short).

The signal runs are drawn from a seeded generator (:data:`SEED`), and wait
for the bake's first progress line (``--progress-format json``) or for its
bundle's temporary sibling instead of sleeping a fixed time.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from precompute import bundle as bundlemod
from precompute.core.signals import deferred_cancel
from tests.precompute.progress_lines import finish
from tests.precompute.tiles import heightfield_preset_text, weave_preset_text

REPO = Path(__file__).resolve().parents[2]
TIMEOUT = 120
#: Seed of the signal runs (the figures in docs/reliability.md are of this seed).
SEED = 20261216
#: Signal runs per test session.
SIGNAL_RUNS = 12
#: The messages the CLI ends with.
CANCELLED = "cancelled; nothing written"


# ----------------------------------------------------------------- helpers
#: Preset kind → TOML text: an 8×8 heightfield whose manifest is its largest
#: file (the full-disk cases need that), a 32×32 one that takes longer, and a
#: plain-weave mesh.
PRESETS = {
    "small": heightfield_preset_text("faults", 8, 16),
    "heightfield": heightfield_preset_text("faults", 32, 64),
    "weave": weave_preset_text(),
}


def cli_env() -> dict:
    """This environment under the default memory budget, without bytecode writes (they would meet RLIMIT_FSIZE)."""
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def cli_argv(*args) -> list:
    return [sys.executable, "-m", "precompute", *map(str, args)]


def run_cli(*args, file_limit: int | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m precompute ARGS`` to its end; ``file_limit`` caps every file it writes (RLIMIT_FSIZE, bytes)."""
    def limit_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_limit, file_limit))

    return subprocess.run(cli_argv(*args), cwd=REPO, env=cli_env(), capture_output=True, text=True,
                          timeout=TIMEOUT, preexec_fn=None if file_limit is None else limit_files)


def start_cli(*args) -> subprocess.Popen:
    return subprocess.Popen(cli_argv(*args), cwd=REPO, env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def listing(folder: Path) -> list:
    """Every entry of ``folder``, hidden ones included, sorted."""
    return sorted(os.listdir(folder))


def snapshot(directory: Path) -> dict:
    """{file name: bytes} of a bundle directory."""
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def write_preset(folder: Path, kind: str) -> Path:
    p = folder / f"{kind}.toml"
    p.write_text(PRESETS[kind], encoding="utf-8")
    return p


def assert_whole(out: Path) -> None:
    """``out`` is a bundle that opens and whose every listed file has its recorded size and channels."""
    bundlemod.open(out).verify()


def assert_one_error_line(status: int, stdout: str, stderr: str, *contains: str) -> str:
    """Exit 2 and exactly one stderr line ``error: …`` containing each of ``contains``; returns it."""
    assert status == 2, (status, stdout, stderr)
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for text in contains:
        assert text in lines[0], (text, lines[0])
    # The user's path, not an internal temporary one.
    assert ".tmp-" not in lines[0] and ".old-" not in lines[0], lines[0]
    return lines[0]


def wait_for_sibling(proc: subprocess.Popen, out: Path, timeout: float = TIMEOUT) -> bool:
    """Poll until a temporary sibling of ``out`` appears (the bundle is being written); False if ``proc`` ended first."""
    prefix = f".{out.name}.tmp-"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(name.startswith(prefix) for name in os.listdir(out.parent)):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    raise AssertionError(f"no temporary sibling of {out} within {timeout} s")


@pytest.fixture(scope="module")
def presets(tmp_path_factory) -> dict:
    """Preset kind → its TOML file."""
    folder = tmp_path_factory.mktemp("presets")
    return {kind: write_preset(folder, kind) for kind in PRESETS}


@pytest.fixture(scope="module")
def reference(tmp_path_factory, presets) -> dict:
    """One bake of each preset kind with its contact sheet: kind → (bundle, sheet), to copy as "old" outputs."""
    folder = tmp_path_factory.mktemp("reference")
    made = {}
    for kind, preset in presets.items():
        out, sheet = folder / f"{kind}.loom", folder / f"{kind}.png"
        res = run_cli("bake", preset, "--out", out, "--contact-sheet", sheet, "--quiet")
        assert res.returncode == 0, res.stderr
        made[kind] = (out, sheet)
    return made


def place_old(reference, kind: str, folder: Path, out: Path) -> dict:
    """Copy the reference bundle of ``kind`` to ``folder/out``; returns its snapshot."""
    shutil.copytree(reference[kind][0], out)
    return snapshot(out)


# -------------------------------------------------------- holding a cancel back
class Cancelled(Exception):
    pass


@pytest.fixture
def raising_sigterm():
    """SIGTERM raises :class:`Cancelled` (as the CLI's handler raises CancelledError) for the test."""
    def cancel(signum, frame):
        raise Cancelled

    old = signal.signal(signal.SIGTERM, cancel)
    yield
    signal.signal(signal.SIGTERM, old)


@pytest.mark.parametrize("drop", [False, True], ids=["delivered", "dropped"])
def test_a_cancel_during_a_deferred_block_comes_after_it_or_not_at_all(raising_sigterm, drop):
    steps = []
    with pytest.raises(Cancelled) if not drop else contextlib.nullcontext():
        with deferred_cancel(drop=drop):
            signal.raise_signal(signal.SIGTERM)
            steps.append("after the signal")  # still inside the block: the handler has not run
        steps.append("after the block")
    assert steps == ["after the signal"] + ["after the block"] * drop


def test_default_actions_are_left_alone():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with deferred_cancel():
        assert signal.getsignal(signal.SIGTERM) == before[signal.SIGTERM] == signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) != before[signal.SIGINT]  # Python's default_int_handler: held
    assert {s: signal.getsignal(s) for s in before} == before


IMPORT_UNDER_FIRE = """
import signal, sys, threading
from precompute.core.signals import deferred_cancel
def cancel(signum, frame):
    raise KeyboardInterrupt
signal.signal(signal.SIGINT, cancel)
threading.Timer({delay}, signal.pthread_kill, (threading.main_thread().ident, signal.SIGINT)).start()
try:
    with deferred_cancel():
        import OpenImageIO
    threading.Event().wait(5)
except KeyboardInterrupt:
    print("OpenImageIO" in sys.modules)
"""


@pytest.mark.parametrize("delay", [0.01, 0.03, 0.05, 0.06, 0.07, 0.08])
def test_a_cancel_during_the_import_of_openimageio_waits_for_its_end(delay):
    """nanobind aborts the process (SIGABRT) when an exception is raised while OpenImageIO sets up its types."""
    res = subprocess.run([sys.executable, "-c", IMPORT_UNDER_FIRE.format(delay=delay)], cwd=REPO, env=cli_env(),
                         capture_output=True, text=True, timeout=TIMEOUT)
    assert res.returncode == 0 and res.stdout == "True\n", (res.returncode, res.stdout, res.stderr[-2000:])


# -------------------------------------------------------- signals at random points
@dataclass(frozen=True)
class SignalRun:
    """One interrupted bake: which signal, when, on what."""

    signum: int
    preset: str
    #: "progress": after the first progress line; "writing": once the bundle's temporary sibling exists.
    anchor: str
    #: Extra seconds after the anchor.
    delay: float
    #: Over an existing bundle with --force.
    force: bool
    #: With --contact-sheet.
    sheet: bool

    def __str__(self) -> str:
        return (f"{signal.Signals(self.signum).name}-{self.preset}-{self.anchor}+{self.delay * 1000:.0f}ms"
                f"{'-force' if self.force else ''}{'-sheet' if self.sheet else ''}")


def signal_runs(seed: int = SEED, n: int = SIGNAL_RUNS) -> list:
    """``n`` :class:`SignalRun` drawn from ``random.Random(seed)``."""
    rng = random.Random(seed)
    runs = []
    for _ in range(n):
        anchor = rng.choice(("progress", "writing"))
        runs.append(SignalRun(
            signum=rng.choice((signal.SIGINT, signal.SIGTERM)),
            preset=rng.choice(("heightfield", "weave")),
            anchor=anchor,
            # Past the first progress line a tiny bake runs ~0.2–0.5 s; its bundle is written in ~0.05–0.1 s.
            delay=round(rng.uniform(0.0, 0.5 if anchor == "progress" else 0.09), 3),
            force=rng.random() < 0.4,
            sheet=rng.random() < 0.3,
        ))
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("run", signal_runs(), ids=str)
def test_a_signal_at_a_random_point_leaves_a_whole_bundle_or_nothing(tmp_path, presets, reference, run):
    folder = tmp_path / "out"
    folder.mkdir()
    out, sheet = folder / "fabric.loom", folder / "fabric.png"
    old = place_old(reference, run.preset, folder, out) if run.force else None
    args = ["bake", presets[run.preset], "--out", out, "--progress-format", "json"]
    args += ["--force"] * run.force + ["--contact-sheet", sheet] * run.sheet
    proc = start_cli(*args)
    first = proc.stderr.readline()
    assert json.loads(first)["fraction"] == 0.0, first + proc.stderr.read()
    if run.anchor == "progress" or wait_for_sibling(proc, out):
        time.sleep(run.delay)
        if proc.poll() is None:
            proc.send_signal(run.signum)
    status, stdout, stderr = finish(proc, TIMEOUT)

    assert "Traceback" not in stderr, stderr
    assert status in (0, 130), (status, stderr)  # never killed by the signal, never an error
    if status == 130:
        assert stderr.splitlines()[-1] == CANCELLED, stderr
        assert stdout == "", stdout
        if old is None:
            assert listing(folder) == []
        else:
            assert listing(folder) == [out.name] and snapshot(out) == old
    else:
        assert listing(folder) == sorted([out.name] + [sheet.name] * run.sheet)
        assert_whole(out)
        assert stdout.startswith(f"wrote {out}"), stdout


# -------------------------------------------------------- SIGKILL then rerun
@pytest.mark.parametrize("force", [False, True], ids=["new", "force"])
def test_a_rerun_after_sigkill_while_writing_succeeds_and_removes_the_debris(tmp_path, presets, reference, force):
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "fabric.loom"
    if force:
        place_old(reference, "heightfield", folder, out)
    args = ["bake", presets["heightfield"], "--out", out, "--progress-format", "json"] + ["--force"] * force
    proc = start_cli(*args)
    assert wait_for_sibling(proc, out), "the bake ended before it wrote its bundle"
    time.sleep(random.Random(SEED + force).uniform(0.0, 0.02))
    proc.send_signal(signal.SIGKILL)
    status, _, _ = finish(proc, TIMEOUT)
    assert status == -signal.SIGKILL
    debris = [name for name in listing(folder) if name != out.name]
    assert debris, "SIGKILL while writing left nothing behind; the test did not hit the write"

    status, stdout, stderr = finish(start_cli(*args))
    assert status == 0, stderr
    assert listing(folder) == [out.name], f"left {listing(folder)} (debris of the killed run: {debris})"
    assert_whole(out)


# -------------------------------------------------------- two bakes, one output
@pytest.mark.parametrize("force", [False, True], ids=["new", "force"])
def test_two_bakes_started_together_leave_one_whole_bundle(tmp_path, presets, force):
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "fabric.loom"
    args = ["bake", presets["heightfield"], "--out", out, "--quiet"] + ["--force"] * force
    procs = [start_cli(*args) for _ in range(2)]
    results = [finish(p) for p in procs]

    statuses = sorted(status for status, _, _ in results)
    assert statuses == [0, 2] or (force and statuses == [0, 0]), results
    for status, stdout, stderr in results:
        if status == 2:
            assert_one_error_line(status, stdout, stderr, str(out))
        else:
            assert stderr == "", stderr
    assert listing(folder) == [out.name]
    assert_whole(out)


# -------------------------------------------------------- a full disk
def bundle_sizes(bundle: Path) -> dict:
    return {p.name: p.stat().st_size for p in bundle.iterdir()}


def file_limit_at(where: str, sizes: dict) -> int:
    """The file size limit (bytes) at which a bake of the reference's files first fails ``where``."""
    images = sorted(v for k, v in sizes.items() if k.endswith(".exr"))
    return {"the first image": 64, "the middle image": images[len(images) // 2] - 1,
            "the largest image": images[-1] - 1, "the manifest": sizes["bundle.json"] // 2}[where]


@pytest.mark.parametrize("where", ["the first image", "the middle image", "the largest image", "the manifest"])
def test_a_full_disk_during_a_bake_keeps_the_old_bundle(tmp_path, presets, reference, where):
    folder = tmp_path / "out"
    folder.mkdir()
    out = folder / "fabric.loom"
    old = place_old(reference, "small", folder, out)
    sizes = bundle_sizes(reference["small"][0])
    limit = file_limit_at(where, sizes)
    if where == "the manifest":  # every image fits, bundle.json does not
        assert max(v for k, v in sizes.items() if k != "bundle.json") < limit
    res = run_cli("bake", presets["small"], "--out", out, "--force", "--quiet", file_limit=limit)

    assert_one_error_line(res.returncode, res.stdout, res.stderr, "cannot write", out.name)
    assert listing(folder) == [out.name]
    assert snapshot(out) == old


def test_a_full_disk_at_the_contact_sheet_of_a_bake(tmp_path, presets, reference):
    """The bundle fits, the sheet does not: exit 2 naming the sheet; the bundle is whole, no sheet, no debris."""
    folder = tmp_path / "out"
    folder.mkdir()
    out, sheet = folder / "fabric.loom", folder / "fabric.png"
    largest = max(bundle_sizes(reference["small"][0]).values())
    sheet_size = reference["small"][1].stat().st_size
    assert sheet_size > largest * 1.2, (sheet_size, largest)
    res = run_cli("bake", presets["small"], "--out", out, "--contact-sheet", sheet, "--quiet",
                  file_limit=(largest + sheet_size) // 2)

    assert_one_error_line(res.returncode, res.stdout, res.stderr, "cannot write", str(sheet))
    assert listing(folder) == [out.name]
    assert_whole(out)


@pytest.mark.parametrize("fraction", [0.0, 0.5, 0.99])
def test_a_full_disk_while_a_contact_sheet_is_rewritten_keeps_the_old_sheet(tmp_path, reference, fraction):
    folder = tmp_path / "out"
    folder.mkdir()
    bundle, old_sheet = reference["small"]
    sheet = folder / "sheet.png"
    shutil.copyfile(old_sheet, sheet)
    res = run_cli("contact-sheet", bundle, "--out", sheet, file_limit=int(fraction * old_sheet.stat().st_size))

    assert_one_error_line(res.returncode, res.stdout, res.stderr, "cannot write", str(sheet))
    assert listing(folder) == [sheet.name]
    assert sheet.read_bytes() == old_sheet.read_bytes()

"""The long-job machinery without the real backend: protocol parser, worker, modal mixin.

Workers here are tiny Python scripts speaking the progress protocol; the
modal operator is driven by hand with fake window-manager objects (background
mode has no event loop), so every exit path's cleanup can be checked.
"""

import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

# A worker speaking the protocol: N progress lines DELAY seconds apart, a garbage line,
# a line split over two writes, and a last line without newline. On SIGTERM it
# writes MARKER (its "cleanup") and exits 3. MODE "error" prints a user error.
FAKE_WORKER = textwrap.dedent(r'''
    import json, signal, sys, time
    marker, n, delay, mode = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    def stop(signum, frame):
        open(marker, "w").write("cleaned up")
        sys.exit(3)
    signal.signal(signal.SIGTERM, stop)
    if mode == "ignore-term":
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    err = sys.stderr
    if mode == "error":
        err.write("error: the heightfield has NaN values\n"); err.flush()
        sys.exit(2)
    if mode == "crash":
        raise RuntimeError("backend bug")
    for i in range(n):
        err.write(json.dumps({"fraction": i / n, "message": f"step {i}/{n}"}) + "\n"); err.flush()
        time.sleep(delay)
    err.write("this is not protocol\n")
    err.write('{"fraction": 0.99, "mess'); err.flush()
    time.sleep(0.05)
    err.write('age": "almost"}\n')
    err.write('{"fraction": 1.0, "message": "done"}'); err.flush()
''')


@pytest.fixture(scope="module")
def jobs(source_package):
    from loomlight.addon.ops import jobs

    return jobs


@pytest.fixture
def fake_worker(tmp_path):
    script = tmp_path / "fake_worker.py"
    script.write_text(FAKE_WORKER)
    marker = tmp_path / "terminated"

    def argv(n=3, delay=0.01, mode="ok"):
        return [sys.executable, str(script), str(marker), str(n), str(delay), mode]

    argv.marker = marker
    return argv


def wait_until(predicate, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def process_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie still answers kill(0); it is gone once reaped, which Popen.wait() did.
    return False


# -- parser ------------------------------------------------------------------


def test_parse_line_kinds(jobs):
    assert jobs.parse_line('{"fraction": 0.42, "message": "visibility 54/128"}\n') == jobs.ProgressEvent(0.42, "visibility 54/128")
    assert jobs.parse_line("error: no such file\r\n") == jobs.ErrorEvent("no such file")
    assert jobs.parse_line("   \n") is None
    assert jobs.parse_line("Traceback (most recent call last):") == jobs.TextEvent("Traceback (most recent call last):")
    # JSON that is not a progress object is kept as text, never raises.
    for garbage in ('{"fraction": "half"}', '{"fraction": NaN}', '{"fraction": true}', "[0.5]", '{"message": "x"}', "{not json"):
        assert isinstance(jobs.parse_line(garbage), jobs.TextEvent), garbage
    # Out-of-range fractions are clamped, a missing message is empty.
    assert jobs.parse_line('{"fraction": 1.5}') == jobs.ProgressEvent(1.0, "")
    assert jobs.parse_line('{"fraction": -2, "message": 7}') == jobs.ProgressEvent(0.0, "7")


def test_parser_joins_partial_lines_and_characters(jobs):
    parser = jobs.ProtocolParser()
    data = '{"fraction": 0.5, "message": "fädenzähler"}\nerror: bad\ngarbage\n{"fraction": 1}'.encode()
    events = []
    for i in range(len(data)):  # one byte at a time: splits lines and UTF-8 sequences
        events += parser.feed(data[i:i + 1])
    assert events == [jobs.ProgressEvent(0.5, "fädenzähler"), jobs.ErrorEvent("bad"), jobs.TextEvent("garbage")]
    assert parser.close() == [jobs.ProgressEvent(1.0, "")]
    assert parser.close() == []


def test_parser_replaces_invalid_utf8(jobs):
    parser = jobs.ProtocolParser()
    assert parser.feed(b"\xff\xfe oops\n") == [jobs.TextEvent("\ufffd\ufffd oops")]


# -- worker ------------------------------------------------------------------


def test_worker_runs_to_completion(jobs, fake_worker, tmp_path):
    worker = jobs.Worker(fake_worker(n=4), cwd=tmp_path)
    worker.start()
    seen = []
    assert wait_until(lambda: (seen.extend(worker.poll()), worker.finished)[1])
    seen += worker.poll()
    assert worker.wait() == 0
    fractions = [e.fraction for e in seen if isinstance(e, jobs.ProgressEvent)]
    assert fractions == [0.0, 0.25, 0.5, 0.75, 0.99, 1.0]
    assert worker.fraction == 1.0 and worker.message == "done"
    assert list(worker.tail) == ["this is not protocol"]
    assert worker.error is None and not worker.cancelled


def test_worker_user_error(jobs, fake_worker, tmp_path):
    worker = jobs.Worker(fake_worker(mode="error"), cwd=tmp_path)
    worker.start()
    assert worker.wait(10) == 2
    assert worker.error == "the heightfield has NaN values"


def test_worker_cancel_terminates_and_waits(jobs, fake_worker, tmp_path):
    worker = jobs.Worker(fake_worker(n=1000, delay=0.05), cwd=tmp_path)
    worker.start()
    assert wait_until(lambda: worker.poll() or worker.fraction > 0.0)
    worker.cancel(grace=5.0)
    assert worker.cancelled and not worker.killed
    assert worker.returncode == 3 and worker.finished
    assert fake_worker.marker.read_text() == "cleaned up"  # it got SIGTERM and ran its handler
    assert process_gone(worker.pid)


def test_worker_killed_after_grace(jobs, fake_worker, tmp_path):
    worker = jobs.Worker(fake_worker(n=1000, delay=0.05, mode="ignore-term"), cwd=tmp_path)
    worker.start()
    assert wait_until(lambda: worker.poll() or worker.fraction > 0.0)
    t0 = time.monotonic()
    worker.cancel(grace=0.3)
    assert worker.killed and worker.returncode != 0
    assert time.monotonic() - t0 < 5.0
    assert process_gone(worker.pid)


def test_cancel_after_exit_is_harmless(jobs, fake_worker, tmp_path):
    worker = jobs.Worker(fake_worker(n=1), cwd=tmp_path)
    worker.start()
    assert worker.wait(10) == 0
    worker.cancel()
    assert not worker.cancelled and worker.returncode == 0


def test_backend_env_resolves_precompute_of_the_extension(jobs, tmp_path):
    env = jobs.backend_env({"PATH": os.environ.get("PATH", ""), "PYTHONPATH": "/nonexistent"})
    paths = env["PYTHONPATH"].split(os.pathsep)
    assert paths[0] == str(jobs.ROOT)
    assert "/nonexistent" not in paths
    assert all(Path(p).name in ("site-packages", "dist-packages") for p in paths[1:])
    code = "import json, precompute, numpy, sys; print(json.dumps([precompute.__file__, 'bpy' in sys.modules]))"
    out = subprocess.run([*jobs.backend_argv()[:1], "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, check=True, timeout=60)
    file, has_bpy = json.loads(out.stdout)
    assert Path(file) == jobs.ROOT / "precompute" / "__init__.py"
    assert not has_bpy
    assert jobs.backend_argv("inspect", "x.loom")[1:] == ["-m", "precompute", "inspect", "x.loom"]


# -- the modal operator mixin, driven by hand ---------------------------------


class FakeWindowManager:
    def __init__(self):
        self.calls = []
        self.timers = set()

    def event_timer_add(self, step, window=None):
        timer = object()
        self.timers.add(timer)
        self.calls.append("timer_add")
        return timer

    def event_timer_remove(self, timer):
        self.timers.remove(timer)
        self.calls.append("timer_remove")

    def progress_begin(self, lo, hi):
        self.calls.append("progress_begin")

    def progress_update(self, value):
        self.calls.append(("progress", round(value, 3)))

    def progress_end(self):
        self.calls.append("progress_end")

    def modal_handler_add(self, op):
        self.calls.append("modal_handler_add")
        return True


class FakeWorkspace:
    def __init__(self):
        self.texts = []

    def status_text_set(self, text):
        self.texts.append(text)


class FakeContext:
    def __init__(self):
        self.window_manager = FakeWindowManager()
        self.window = object()
        self.workspace = FakeWorkspace()


class FakeEvent:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


@pytest.fixture
def modal_op(jobs, fake_worker, tmp_path, monkeypatch):
    """A JobOperatorMixin instance whose worker is the fake script; returns (op, context, job)."""

    class FakeOperator(jobs.JobOperatorMixin):
        def __init__(self):
            self.reports = []

        def report(self, kind, message):
            self.reports.append((next(iter(kind)), message))

    def make(**worker_args):
        monkeypatch.setattr(jobs, "backend_argv", lambda *args: fake_worker(**worker_args))
        workdir = Path(tempfile.mkdtemp(prefix="job-", dir=tmp_path))
        job = jobs.Job(title="Fake bake", cli_args=("bake",), run_inline=None, workdir=workdir, output=tmp_path / "x.loom")
        op, context = FakeOperator(), FakeContext()
        assert op._start_worker(context, job) == {'RUNNING_MODAL'}
        assert op in jobs._running
        return op, context, job

    return make


def drive(op, context, timeout=20.0, until=None):
    """Send timer events until the operator leaves the modal state (or ``until()``)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        result = op.modal(context, FakeEvent('TIMER'))
        if result != {'PASS_THROUGH'} or (until and until()):
            return result
        time.sleep(0.02)
    raise AssertionError("modal operator did not finish")


def assert_released(jobs, op, context, job):
    wm = context.window_manager
    assert not wm.timers, "timer left behind"
    assert wm.calls.count("progress_begin") == wm.calls.count("progress_end") == 1
    assert context.workspace.texts[-1] is None, "status text not cleared"
    assert not job.workdir.exists(), "job directory left behind"
    assert op not in jobs._running and op._worker is None


def test_modal_success(jobs, modal_op):
    op, context, job = modal_op(n=3)
    assert drive(op, context) == {'FINISHED'}
    assert_released(jobs, op, context, job)
    assert ("progress", 1.0) in context.window_manager.calls
    assert any(t and "Fake bake: step" in t and "Esc to cancel" in t for t in context.workspace.texts)
    assert op.reports and op.reports[-1][0] == 'INFO'


def test_modal_escape_cancels(jobs, modal_op, fake_worker):
    op, context, job = modal_op(n=1000, delay=0.05)
    worker = op._worker
    drive(op, context, until=lambda: worker.fraction > 0.0)
    assert op.modal(context, FakeEvent('ESC', 'PRESS')) == {'CANCELLED'}
    assert worker.cancelled and worker.finished and process_gone(worker.pid)
    assert fake_worker.marker.exists()
    assert_released(jobs, op, context, job)
    assert op.reports[-1][0] == 'WARNING'
    # A stray event after the end is ignored.
    assert op.modal(context, FakeEvent('TIMER')) == {'CANCELLED'}


def test_modal_user_error_is_reported(jobs, modal_op):
    op, context, job = modal_op(mode="error")
    assert drive(op, context) == {'CANCELLED'}
    assert op.reports == [('ERROR', "the heightfield has NaN values")]
    assert_released(jobs, op, context, job)


def test_modal_crash_reports_last_line(jobs, modal_op):
    op, context, job = modal_op(mode="crash")
    assert drive(op, context) == {'CANCELLED'}
    kind, message = op.reports[-1]
    assert kind == 'ERROR' and "exit status 1" in message and "RuntimeError: backend bug" in message
    assert_released(jobs, op, context, job)


def test_blender_cancel_and_cancel_all(jobs, modal_op):
    op, context, job = modal_op(n=1000, delay=0.05)
    worker = op._worker
    op.cancel(context)  # what Blender calls when it aborts the modal operator
    assert worker.finished and process_gone(worker.pid)
    assert_released(jobs, op, context, job)
    op2, context2, job2 = modal_op(n=1000, delay=0.05)
    worker2 = op2._worker
    jobs.cancel_all()  # what unregister() does
    assert worker2.finished and process_gone(worker2.pid)
    assert_released(jobs, op2, context2, job2)


def test_job_cleanup_after_kill_removes_the_workers_leftovers(jobs, tmp_path):
    out = tmp_path / "fabric.loom"
    workdir = tmp_path / "w"
    workdir.mkdir()
    mine = tmp_path / ".fabric.loom.tmp-4321-abcdef12"
    other = tmp_path / ".fabric.loom.tmp-999-abcdef12"  # another process's bake
    mine.mkdir()
    other.mkdir()
    job = jobs.Job(title="t", cli_args=(), run_inline=None, workdir=workdir, output=out)
    job.cleanup()
    assert not workdir.exists()
    assert mine.exists()  # a normal end leaves the worker's business alone
    job.cleanup(killed_pid=4321)
    assert not mine.exists() and other.exists()

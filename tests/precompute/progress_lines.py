"""Following a ``python -m precompute … --progress-format json`` subprocess from a test.

Tests that cancel a running job wait for a progress line that shows real
work (``fraction > 0``) instead of sleeping a fixed time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time


def wait_for_work(proc: subprocess.Popen, timeout: float = 60.0) -> list[dict]:
    """Read JSON progress lines from ``proc.stderr`` until one has ``fraction > 0``.

    Parameters
    ----------
    proc : subprocess.Popen
        A job started with ``--progress-format json`` and ``stderr=PIPE`` in text mode.
    timeout : float
        Seconds to wait for such a line.

    Returns
    -------
    list of dict
        The progress records read, the last one past the start.

    Raises
    ------
    AssertionError
        If the job ends, writes something that is not a progress record, or
        shows no progress within ``timeout``.
    """
    deadline = time.monotonic() + timeout
    records = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            raise AssertionError(f"the job ended (exit {proc.wait()}) before it showed progress: {records}")
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            raise AssertionError(f"not a progress record: {line}{proc.stderr.read()}") from None
        if records[-1]["fraction"] > 0:
            return records
    raise AssertionError(f"no progress past the start within {timeout} s: {records}")


def cancel_once_working(args: list, cwd) -> tuple[int, str, str]:
    """Start ``python -m precompute ARGS --progress-format json``, SIGTERM it once it works; (status, stdout, stderr).

    ``LOOMLIGHT_MAX_MEMORY`` is dropped from the environment, so the job runs
    under the default budget. The stderr returned is what followed the
    progress lines read by :func:`wait_for_work`; it must still be running
    when the signal is sent.
    """
    env = dict(os.environ)
    env.pop("LOOMLIGHT_MAX_MEMORY", None)
    cmd = [sys.executable, "-m", "precompute", *map(str, args), "--progress-format", "json"]
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        records = wait_for_work(proc)  # into the work (tracing), not just past the first line
        assert records[0]["fraction"] == 0.0, records
        assert proc.poll() is None, "the job finished before it could be cancelled"
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stdout, stderr


def finish(proc: subprocess.Popen, timeout: float = 120.0) -> tuple[int, str, str]:
    """Wait for ``proc`` and collect its output, killing it past ``timeout`` s: (status, stdout, stderr).

    The stdout and stderr returned are what was left to read (``""`` where
    not piped); a process still running at the timeout is killed and the
    ``TimeoutExpired`` is raised.
    """
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stdout or "", stderr or ""

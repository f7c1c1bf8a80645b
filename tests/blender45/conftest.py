"""Smoke run against another Blender (``make test-blender45``: PyPI bpy 4.5 LTS, Python 3.11).

The extension is installed from its zip like a user would, into a temporary
BLENDER_USER_RESOURCES, so nothing here touches the real user folders. The
PyPI bpy module does not put Blender's bundled site-packages (OpenImageIO,
…) on ``sys.path`` the way Blender's own Python does; we add it so the
add-on sees what it sees inside Blender.
"""

import os
import shutil
import sys
import tempfile
from pathlib import Path

_RESOURCES = Path(tempfile.mkdtemp(prefix="loomlight-b45-"))
os.environ["BLENDER_USER_RESOURCES"] = str(_RESOURCES)

import importlib.util  # noqa: E402

_spec = importlib.util.find_spec("bpy")
if _spec is not None and _spec.submodule_search_locations:
    _root = Path(_spec.submodule_search_locations[0])
    for _site in _root.glob("*/python/lib/python3.*/site-packages"):
        if str(_site) not in sys.path:
            sys.path.append(str(_site))

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def user_resources() -> Path:
    return _RESOURCES


_exit_status = [0]


def pytest_sessionfinish(session, exitstatus):
    _exit_status[0] = int(exitstatus)
    shutil.rmtree(_RESOURCES, ignore_errors=True)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """End the process here, before the ``bpy`` module is finalized.

    Finalizing PyPI bpy 4.5 runs Blender's exit sequence, which can leave its
    file-closing thread waiting and then block forever in a static destructor
    (``GlobalState::~GlobalState`` waiting on that thread's condition
    variable; seen on Linux, depending on what was imported). Everything is
    reported by now, so the exit status is all that is left to give.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status[0])

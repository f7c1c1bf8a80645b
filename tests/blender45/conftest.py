"""Smoke run against another Blender (``make test-blender45``: PyPI bpy 4.5 LTS, Python 3.11).

The extension is installed from its zip like a user would, into a temporary
BLENDER_USER_RESOURCES, so nothing here touches the real user folders. The
PyPI bpy module does not put Blender's bundled site-packages (OpenImageIO,
…) on ``sys.path`` the way Blender's own Python does; we add it so the
add-on sees what it sees inside Blender.
"""

import os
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

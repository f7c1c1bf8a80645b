"""Fixtures for the add-on tests (PyPI ``bpy`` in background mode).

``BLENDER_USER_RESOURCES`` is pointed at a session temporary directory before
``bpy`` is imported: Blender's user config and extension folders then live
there, so installing the extension never touches the real user folders.
"""

import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

assert "bpy" not in sys.modules, "bpy was imported before tests/addon/conftest.py set BLENDER_USER_RESOURCES"
_USER_RESOURCES = tempfile.mkdtemp(prefix="loomlight-test-blender-user-")
os.environ["BLENDER_USER_RESOURCES"] = _USER_RESOURCES

import bpy  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: Name the source tree is imported under (Blender would use bl_ext.<repo>.loomlight).
SOURCE_PACKAGE = "loomlight"
#: RNA types whose properties an add-on might extend.
_PROPERTY_OWNERS = (
    "Scene", "Object", "Image", "Material", "World", "Mesh", "NodeTree", "ShaderNodeTree",
    "WindowManager", "WorkSpace", "Screen", "Preferences", "ViewLayer",
)


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_USER_RESOURCES, ignore_errors=True)


@pytest.fixture(scope="session")
def user_resources() -> Path:
    """The temporary Blender user-resources directory of this session."""
    return Path(_USER_RESOURCES)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """Temporary files of the operator go to a folder of this test, to check they are removed."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


@pytest.fixture(autouse=True)
def empty_file():
    """Every test starts from an empty file without orphan data."""
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.data.orphans_purge(do_local_ids=True, do_linked_ids=True, do_recursive=True)
    yield


@pytest.fixture(scope="session")
def source_package():
    """The repository root imported as the package ``loomlight`` (not registered)."""
    if SOURCE_PACKAGE in sys.modules:
        return sys.modules[SOURCE_PACKAGE]
    spec = importlib.util.spec_from_file_location(
        SOURCE_PACKAGE, REPO / "__init__.py", submodule_search_locations=[str(REPO)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[SOURCE_PACKAGE] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def source_addon(source_package):
    """The source tree's add-on, registered for the module's tests."""
    source_package.register()
    yield source_package
    source_package.unregister()


def blender_state(package_prefix: str) -> dict:
    """What an add-on could leave behind, as comparable values.

    Class names in ``bpy.types``, lengths of every ``bpy.app.handlers`` list
    and the functions in them from ``package_prefix``, the draw functions
    appended to every menu/header/panel, properties of common RNA types, and
    functions of ``package_prefix`` modules still registered as timers.
    """
    handlers = {}
    for name in dir(bpy.app.handlers):
        value = getattr(bpy.app.handlers, name)
        if isinstance(value, list):
            handlers[name] = (len(value), sorted(f"{f.__module__}.{f.__qualname__}" for f in value
                                                 if getattr(f, "__module__", "").startswith(package_prefix)))
    draw_funcs = set()
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name)
        for func in getattr(getattr(cls, "draw", None), "_draw_funcs", ()):
            if getattr(func, "__qualname__", "") == f"{name}.draw":
                continue  # the class's own draw, kept in the list once something was appended
            draw_funcs.add((name, getattr(func, "__module__", ""), getattr(func, "__qualname__", repr(func))))
    properties = {
        name: frozenset(getattr(bpy.types, name).bl_rna.properties.keys())
        for name in _PROPERTY_OWNERS if hasattr(bpy.types, name)
    }
    timers = set()
    for mod_name, module in list(sys.modules.items()):
        if mod_name == package_prefix or mod_name.startswith(package_prefix + "."):
            for attr, value in vars(module).items():
                if callable(value) and bpy.app.timers.is_registered(value):
                    timers.add(f"{mod_name}.{attr}")
    return {
        "types": frozenset(dir(bpy.types)),
        "handlers": handlers,
        "draw_funcs": frozenset(draw_funcs),
        "properties": properties,
        "timers": frozenset(timers),
    }


def assert_same_state(before: dict, after: dict) -> None:
    """Fail with the differences between two :func:`blender_state` results."""
    problems = []
    for key in before:
        if before[key] != after[key]:
            if isinstance(before[key], frozenset):
                problems.append(f"{key}: added {sorted(after[key] - before[key])}, removed {sorted(before[key] - after[key])}")
            else:
                diff = {k: (before[key].get(k), after[key].get(k)) for k in set(before[key]) | set(after[key])
                        if before[key].get(k) != after[key].get(k)}
                problems.append(f"{key}: {diff}")
    assert not problems, "left behind: " + "; ".join(problems)


@pytest.fixture(scope="session")
def state():
    """:func:`blender_state` and :func:`assert_same_state` for the tests."""

    class State:
        snapshot = staticmethod(blender_state)
        assert_same = staticmethod(assert_same_state)

    return State


def operator_registered(idname: str) -> bool:
    """True when ``bpy.ops.<idname>`` is a registered operator."""
    module, name = idname.split(".")
    try:
        getattr(getattr(bpy.ops, module), name).get_rna_type()
    except (KeyError, AttributeError):
        return False
    return True


@pytest.fixture(scope="session")
def is_registered():
    return operator_registered


def bake_jersey_volume(out: Path, size=(32, 32, 8), shadow_directions: int = 8) -> Path:
    """``python -m precompute volume`` on the jersey-wool preset into ``out`` (a small knit volume bundle)."""
    import subprocess
    r = subprocess.run([sys.executable, "-m", "precompute", "volume", str(REPO / "presets" / "jersey-wool.toml"),
                        "--out", str(out), "--size", *map(str, size), "--shadow-directions", str(shadow_directions),
                        "--shadow-rays", "8", "--quiet"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out

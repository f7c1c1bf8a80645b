#!/usr/bin/env python3
"""Build and validate Loomlight's extension zips (one per platform).

Development tool, standard library only (plus ``pip`` for downloading wheels)::

    python tools/build_extension.py [--output-dir dist] [--platform linux-x64 ...] [--wheels-dir wheels]

Steps:

1. download the runtime wheels Blender does not ship (embreex, xatlas) for
   CPython 3.11 (Blender 4.2-5.0) and 3.13 (Blender 5.1+) and every requested
   platform into the wheels directory, skipping those already there;
2. when every platform of the manifest is built, rewrite the ``wheels = [...]``
   list of ``blender_manifest.toml`` (and nothing else in it) to match;
3. run Blender's own extension tool, shipped in the PyPI ``bpy`` wheel
   (``bpy/<ver>/scripts/addons_core/bl_pkg/cli/blender_ext.py``):
   ``build --split-platforms``, then ``validate`` on every zip;
4. print the zip paths on stdout, one per line (the tools' chatter goes to stderr).

A subset of platforms (``--platform linux-x64``, as the tests do) or a wheels
directory outside the repository is built from a temporary copy of the source
whose manifest lists only those platforms and wheels, so the committed
manifest is never rewritten with a partial list.

Exit status: 0 on success, 1 when a download, build or validation fails,
2 when pip or Blender's tool is missing or the arguments are wrong; errors are
one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MANIFEST = "blender_manifest.toml"

#: Runtime wheels, pinned like requirements.txt.
PACKAGES: tuple[tuple[str, str], ...] = (("embreex", "4.4.0.post1"), ("xatlas", "0.0.11"))
#: CPython versions of the Blender releases we support (4.2-5.0 and 5.1+).
PYTHON_VERSIONS: tuple[str, ...] = ("3.11", "3.13")
#: Wheel platform tags pip may pick for each Blender platform, most preferred first.
#: pip matches ``--platform`` tags exactly, so several are passed.
PLATFORM_TAGS: dict[str, tuple[str, ...]] = {
    "linux-x64": (
        "manylinux_2_28_x86_64",
        "manylinux_2_27_x86_64",
        "manylinux_2_17_x86_64",
        "manylinux2014_x86_64",
    ),
    "windows-x64": ("win_amd64",),
    "macos-arm64": (
        "macosx_15_0_arm64",
        "macosx_14_0_arm64",
        "macosx_13_0_arm64",
        "macosx_12_0_arm64",
        "macosx_11_0_arm64",
        "macosx_11_0_universal2",
    ),
}

# Never copied into a staging tree: large, generated or version control.
_STAGE_SKIP_TOP = {"wheels", "dist", "out", "build", ".git"}


class BuildError(Exception):
    """A failure with a one-line message; ``status`` is the exit status."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class WheelSpec:
    """One wheel to ship: a package for one CPython version on one Blender platform."""

    name: str
    version: str
    python: str  # "3.11"
    platform: str  # Blender platform, e.g. "linux-x64"

    @property
    def cp(self) -> str:
        return "cp" + self.python.replace(".", "")

    def matches(self, filename: str) -> bool:
        """True when ``filename`` is a wheel pip could have picked for this spec."""
        if not filename.endswith(".whl"):
            return False
        parts = filename[: -len(".whl")].split("-")
        if len(parts) not in (5, 6):
            return False
        name, version, py_tag, abi_tag, plat_tag = parts[0], parts[1], parts[-3], parts[-2], parts[-1]
        return (
            name.lower().replace("_", "-") == self.name.lower().replace("_", "-")
            and version == self.version
            and self.cp in py_tag.split(".")
            and (self.cp in abi_tag.split(".") or "abi3" in abi_tag.split("."))
            and bool(set(plat_tag.split(".")) & set(PLATFORM_TAGS[self.platform]))
        )


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def find_blender_ext() -> Path:
    """Path of ``blender_ext.py`` inside the installed ``bpy`` wheel (without importing bpy)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise BuildError(
            f"the bpy wheel is not installed for {sys.executable} "
            f"(its bl_pkg/cli/blender_ext.py builds the zip); run `make venv` and use .venv/bin/python",
            2,
        )
    found: list[Path] = []
    for location in spec.submodule_search_locations:
        found.extend(Path(location).glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise BuildError(f"bpy is installed but ships no bl_pkg/cli/blender_ext.py under {spec.submodule_search_locations[0]}", 2)
    # Newest Blender version directory first ("5.3" > "4.2").
    return max(found, key=lambda p: tuple(int(x) for x in re.findall(r"\d+", p.parents[4].name)))


def check_pip() -> None:
    proc = subprocess.run([sys.executable, "-m", "pip", "--version"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"pip is not available for {sys.executable}; install it (python -m ensurepip) or run `make extension`", 2)


def wheel_specs(platforms: list[str]) -> list[WheelSpec]:
    return [
        WheelSpec(name, version, python, platform)
        for platform in platforms
        for python in PYTHON_VERSIONS
        for name, version in PACKAGES
    ]


def find_wheel(spec: WheelSpec, wheels_dir: Path) -> Path | None:
    if not wheels_dir.is_dir():
        return None
    matches = sorted(p for p in wheels_dir.iterdir() if spec.matches(p.name))
    return matches[-1] if matches else None


def fetch_wheels(specs: list[WheelSpec], wheels_dir: Path) -> list[Path]:
    """Wheel files for ``specs``, downloading the missing ones with pip."""
    wheels_dir.mkdir(parents=True, exist_ok=True)
    result: list[Path] = []
    pip_checked = False
    for spec in specs:
        wheel = find_wheel(spec, wheels_dir)
        if wheel is None:
            if not pip_checked:
                check_pip()
                pip_checked = True
            log(f"downloading {spec.name}=={spec.version} for {spec.cp} {spec.platform}")
            cmd = [
                sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
                "--no-deps", "--only-binary=:all:", "--python-version", spec.python,
                *(arg for tag in PLATFORM_TAGS[spec.platform] for arg in ("--platform", tag)),
                "--dest", str(wheels_dir), f"{spec.name}=={spec.version}",
            ]
            proc = subprocess.run(cmd, stdout=sys.stderr)
            wheel = find_wheel(spec, wheels_dir)
            if proc.returncode != 0 or wheel is None:
                raise BuildError(f"pip could not download {spec.name}=={spec.version} for {spec.cp} {spec.platform} (see pip's output above)")
        result.append(wheel)
    return result


def replace_toml_list(text: str, key: str, values: list[str]) -> str:
    """``text`` with the top-level ``key = [...]`` array replaced; nothing else changes."""
    pattern = re.compile(rf"^{re.escape(key)}\s*=\s*\[[^\]]*\]", re.MULTILINE)
    body = "".join(f'  "{v}",\n' for v in values)
    new = f"{key} = [\n{body}]"
    if not pattern.search(text):
        raise BuildError(f"{MANIFEST} has no top-level `{key} = [...]` list to rewrite")
    text = pattern.sub(lambda _m: new, text, count=1)
    tomllib.loads(text)  # never write a manifest that does not parse
    return text


def manifest_wheel_paths(wheels: list[Path]) -> list[str]:
    return sorted(f"./wheels/{w.name}" for w in wheels)


def stage_source(stage: Path, skip: set[Path]) -> None:
    """Copy the repository into ``stage`` without the big or generated trees.

    Blender's tool applies the manifest's ``paths_exclude_pattern`` to the copy
    as it would to the repository; this only keeps the copy cheap.
    """

    def ignore(directory: str, names: list[str]) -> set[str]:
        here = Path(directory).resolve()
        out: set[str] = set()
        for name in names:
            if (
                name in ("__pycache__", ".pytest_cache")
                or name.startswith(".venv")
                or (name.endswith(".loom") and here != REPO / "assets" / "bundles")  # the asset library's go in
                or ".loom.tmp-" in name
                or (here == REPO and name in _STAGE_SKIP_TOP | {MANIFEST})
                or (here / name).resolve() in skip
            ):
                out.add(name)
        return out

    shutil.copytree(REPO, stage, ignore=ignore, symlinks=True)


def link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def run_tool(tool: Path, *args: str) -> None:
    cmd = [sys.executable, str(tool), *args]
    proc = subprocess.run(cmd, stdout=sys.stderr)
    if proc.returncode != 0:
        raise BuildError(f"Blender's extension tool failed ({args[0]} exited {proc.returncode}, see its output above)")


def build(output_dir: Path, platforms: list[str] | None, wheels_dir: Path) -> list[Path]:
    """Download wheels, build one zip per platform into ``output_dir``, validate; return the zips.

    ``platforms`` None means every platform of the manifest.
    """
    if sys.version_info < (3, 11):
        raise BuildError("Python 3.11 or newer is needed (Blender's extension tool uses tomllib)", 2)
    tool = find_blender_ext()
    manifest_path = REPO / MANIFEST
    manifest_text = manifest_path.read_text(encoding="utf-8")
    manifest = tomllib.loads(manifest_text)
    all_platforms = list(manifest.get("platforms", []))
    platforms = all_platforms if platforms is None else platforms
    unknown = [p for p in platforms if p not in all_platforms]
    if unknown:
        raise BuildError(f"platform {unknown[0]!r} is not in the manifest's platforms {all_platforms}", 2)
    platforms = [p for p in all_platforms if p in platforms]  # manifest order, no duplicates
    untagged = [p for p in platforms if p not in PLATFORM_TAGS]
    if untagged:
        raise BuildError(f"no wheel platform tags known for {untagged[0]!r}; add them to PLATFORM_TAGS in {Path(__file__).name}", 2)

    wheels = fetch_wheels(wheel_specs(platforms), wheels_dir)
    wheel_paths = manifest_wheel_paths(wheels)
    full = platforms == all_platforms
    if full:
        new_text = replace_toml_list(manifest_text, "wheels", wheel_paths)
        if new_text != manifest_text:
            manifest_path.write_text(new_text, encoding="utf-8")
            log(f"updated the wheels list of {manifest_path}")
        manifest_text = new_text

    output_dir.mkdir(parents=True, exist_ok=True)
    zips = [output_dir / f"{manifest['id']}-{manifest['version']}-{p.replace('-', '_')}.zip" for p in platforms]
    if full and wheels_dir.resolve() == (REPO / "wheels").resolve():
        run_tool(tool, "build", "--source-dir", str(REPO), "--output-dir", str(output_dir), "--split-platforms")
    else:
        with tempfile.TemporaryDirectory(prefix="loomlight-build-") as tmp:
            stage = Path(tmp) / "loomlight"
            stage_source(stage, skip={output_dir.resolve(), wheels_dir.resolve()})
            text = replace_toml_list(manifest_text, "wheels", wheel_paths)
            text = replace_toml_list(text, "platforms", platforms)
            (stage / MANIFEST).write_text(text, encoding="utf-8")
            (stage / "wheels").mkdir()
            for wheel in wheels:
                link_or_copy(wheel, stage / "wheels" / wheel.name)
            run_tool(tool, "build", "--source-dir", str(stage), "--output-dir", str(output_dir), "--split-platforms")
    for zip_path in zips:
        if not zip_path.is_file():
            raise BuildError(f"Blender's extension tool did not write {zip_path}")
        run_tool(tool, "validate", str(zip_path))
    return zips


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output-dir", type=Path, default=REPO / "dist", help="where the zips go (default: dist/)")
    parser.add_argument(
        "--platform", action="append", dest="platforms", metavar="PLATFORM", choices=sorted(PLATFORM_TAGS),
        help="build only this Blender platform (repeatable; default: all of the manifest's)",
    )
    parser.add_argument("--wheels-dir", type=Path, default=REPO / "wheels", help="wheel download cache (default: wheels/)")
    args = parser.parse_args(argv)
    try:
        zips = build(args.output_dir.absolute(), args.platforms, args.wheels_dir.absolute())
    except BuildError as ex:
        print(f"error: {ex}", file=sys.stderr)
        return ex.status
    for zip_path in zips:
        print(zip_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

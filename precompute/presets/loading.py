"""Reading preset files and finding the bundled ones."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..core.errors import InputError, PresetError
from ..core.limits import MAX_PRESET_BYTES, check_file_size, check_nesting
from ..core.schema import did_you_mean
from .drafts import wif_preset
from .preset import Preset
from .validation import from_dict

__all__ = ["PRESETS_DIR", "DEFAULT_PRESET", "load", "bundled", "find"]

#: The bundled presets (the repository root is the extension package).
PRESETS_DIR = Path(__file__).resolve().parents[2] / "presets"
#: The demo preset (``make demo``).
DEFAULT_PRESET = PRESETS_DIR / "plain-weave.toml"


def load(path) -> Preset:
    """Read and validate a preset file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.toml`` preset. Relative image paths inside it are resolved
        against its folder. A ``.wif`` weaving draft gives the weave preset
        of :func:`~precompute.presets.drafts.wif_preset` (materials from its
        colours, its thread spacing or default counts).

    Returns
    -------
    Preset
        As :func:`~precompute.presets.validation.from_dict` gives it.

    Raises
    ------
    PresetError
        The file cannot be read, is larger than
        :data:`~precompute.core.limits.MAX_PRESET_BYTES`, is not UTF-8, nests
        deeper than :data:`~precompute.core.limits.MAX_NESTING`, has a TOML
        syntax error (with its line and column) or fails validation (every
        problem listed).
    """
    p = Path(path)
    where = str(p)
    if p.suffix.lower() == ".wif":
        try:
            data = wif_preset(p)
        except InputError as exc:
            raise PresetError(where, [str(exc).removeprefix(f"{where}: ")]) from None
        return from_dict(data, where, base_dir=p.parent)
    try:
        check_file_size(p, MAX_PRESET_BYTES, "preset")
        raw = p.read_bytes()
    except InputError as exc:
        raise PresetError(where, [str(exc).removeprefix(f"{where}: ")]) from None
    except OSError as exc:
        raise PresetError(where, [f"cannot read the file: {exc.strerror}"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PresetError(where, [f"not UTF-8 text (byte {exc.start})"]) from None
    try:
        check_nesting(text, where)
    except InputError as exc:
        raise PresetError(where, [str(exc).removeprefix(f"{where}: ")]) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        # The message ends in "(at line L, column C)" on every Python we support.
        raise PresetError(where, [f"TOML syntax error: {exc}"]) from None
    return from_dict(data, where, base_dir=p.parent)


def bundled() -> tuple:
    """Paths of the presets shipped in ``presets/``, sorted by name."""
    return tuple(sorted(PRESETS_DIR.glob("*.toml")))


def find(name_or_path) -> Path:
    """A preset file: an existing path as given, else the bundled ``presets/NAME.toml``.

    Raises
    ------
    PresetError
        Neither exists (with a hint among the bundled names).
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    candidate = PRESETS_DIR / f"{name_or_path}.toml"
    if candidate.is_file():
        return candidate
    names = [q.stem for q in bundled()]
    hint = did_you_mean(str(name_or_path), names)
    raise PresetError(str(name_or_path), [f"no such preset file or bundled preset{hint}; bundled: {', '.join(names)}"])

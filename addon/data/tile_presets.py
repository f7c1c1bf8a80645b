"""The bundled presets by tile kind (weave, knit, heightfield), loaded once per session."""

from ...precompute import presets
from ...precompute.core.errors import LoomlightError

_preset_cache: dict = {}  # kind → {stem: Preset}


def preset_kind(preset) -> str:
    """``"weave"``, ``"knit"``, ``"heightfield"`` … of a loaded preset."""
    kind = getattr(preset, "kind", None)
    if kind:
        return str(kind)
    return "heightfield" if getattr(preset, "heightfield", None) is not None else "unknown"


def presets_of_kind(kind: str) -> dict:
    """The bundled presets of one kind, ``{file stem: Preset}``, in file-name order.

    Presets that fail to load are left out of the list (``python -m precompute
    validate`` reports them); they could not fill the parameters anyway.
    """
    if kind not in _preset_cache:
        found = {}
        for path in presets.bundled():
            try:
                preset = presets.load(path)
            except LoomlightError:
                continue
            if preset_kind(preset) == kind:
                found[path.stem] = preset
        _preset_cache[kind] = found
    return _preset_cache[kind]

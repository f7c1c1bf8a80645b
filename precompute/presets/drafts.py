"""Weave presets from WIF drafts: ``[weave] wif = "draft.wif"`` and a whole preset made from a draft.

:func:`apply_wif` replaces a ``[weave]`` table's ``wif`` key by the draft's
interlacing matrix (``pattern``) and, unless the table gives them, its
per-thread colours as ``warp_materials`` / ``weft_materials``: material k is
the k-th distinct colour in order of first use (warps left to right, then
picks). :func:`draft_materials` makes those materials for a preset without
``[[materials]]`` (albedo = the colour in linear Rec.709). :func:`wif_preset`
is the preset ``python -m precompute model draft.wif`` builds: the draft's
thread spacing when it records one, else :data:`WIF_DEFAULTS`.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..core.errors import InputError
from ..core.schema import Rule, coerce
from ..tilefiles.wif import WifDraft, read_wif, srgb_to_linear

__all__ = ["WIF_DEFAULTS", "WIF_SPECULAR", "WIF_EXPONENT", "apply_wif", "draft_materials", "wif_preset"]

#: Thread counts and yarn of a preset made from a draft that records no spacing: a medium cotton cloth.
WIF_DEFAULTS = {"ends_per_cm": 20.0, "picks_per_cm": 20.0, "tex": 30.0, "fibre": "cotton"}
#: Specular coefficient and exponent of the materials made from a draft's colours.
WIF_SPECULAR, WIF_EXPONENT = 0.03, 10.0


def _material_ids(draft: WifDraft):
    order = {k: i for i, k in enumerate(draft.used_colors())}
    return [order[int(k)] for k in draft.warp_colors], [order[int(k)] for k in draft.weft_colors]


def apply_wif(table, base_dir: Path):
    """The ``[weave]`` table with its ``wif`` key read (see the module notes).

    Returns
    -------
    table : dict
        Without ``wif``; with ``pattern`` and the material lists it did not give.
    draft : WifDraft or None
    problems : list of str
    """
    if "wif" not in table:
        return dict(table), None, []
    out = {k: v for k, v in table.items() if k != "wif"}
    value, ps = coerce(Rule("path"), table["wif"])
    if ps:
        return out, None, [f"weave.wif: {msg}" for _, msg in ps]
    path = Path(value).expanduser()
    path = path if path.is_absolute() else base_dir / path
    if "pattern" in out:
        return out, None, ["weave.pattern: the draft weave.wif gives the pattern; leave pattern out"]
    try:
        draft = read_wif(path)
    except InputError as exc:
        return out, None, [f"weave.wif: {exc}"]
    out["pattern"] = draft.pattern.tolist()
    warp, weft = _material_ids(draft)
    out.setdefault("warp_materials", warp)
    out.setdefault("weft_materials", weft)
    return out, draft, []


def draft_materials(draft: WifDraft) -> list:
    """``[[materials]]`` tables of a draft's colours in order of first use, named ``"colour K"`` (K the WIF index)."""
    out = []
    for k in draft.used_colors():
        lin = srgb_to_linear(draft.palette[k])
        albedo = [float(min(c, 1.0 - WIF_SPECULAR)) for c in lin]
        out.append({"name": f"colour {k + 1}", "albedo": albedo, "specular": WIF_SPECULAR, "exponent": WIF_EXPONENT})
    return out


def wif_preset(path) -> dict:
    """Preset data (for :func:`~precompute.presets.from_dict`) of a WIF draft on its own.

    The name is the file's stem (lower case, other characters → ``-``); the
    thread counts are the draft's ``Spacing`` where it has them, else
    :data:`WIF_DEFAULTS`; materials come from its colours.

    Raises
    ------
    InputError
        The draft cannot be read.
    """
    path = Path(path)
    draft = read_wif(path)
    name = re.sub(r"[^a-z0-9_-]+", "-", path.stem.lower()).strip("-") or "draft"
    if not name[0].isalnum():
        name = "d" + name
    weave = {"wif": str(path.resolve()),
             "ends_per_cm": draft.ends_per_cm or WIF_DEFAULTS["ends_per_cm"],
             "picks_per_cm": draft.picks_per_cm or WIF_DEFAULTS["picks_per_cm"]}
    return {"schema": 1, "name": name, "description": f"Woven from the WIF draft {path.name}.",
            "weave": weave, "yarn": {"tex": WIF_DEFAULTS["tex"], "fibre": WIF_DEFAULTS["fibre"]},
            "materials": draft_materials(draft)}

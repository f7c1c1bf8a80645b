"""WIF weaving drafts (Weaving Information File 1.1): threading, tie-up, treadling or liftplan, colours.

A WIF file is INI-like text: ``[SECTION]`` headers and ``key=value`` lines
(``;`` starts a comment). What a draft needs:

* ``[WEAVING]`` ``Shafts``, ``Treadles`` and ``Rising Shed`` (default yes);
* ``[WARP]`` / ``[WEFT]`` ``Threads`` (and optionally a default ``Color``,
  ``Spacing`` with ``Units``: ``centimeters``, ``inches`` or ``decipoints``);
* ``[THREADING]``: warp thread → its shaft(s), ``i=s[,s…]``;
* either ``[LIFTPLAN]``: pick → the shafts it raises, or ``[TIEUP]``
  (treadle → shafts) with ``[TREADLING]`` (pick → treadle(s)); when both
  are given they must agree;
* optionally ``[COLOR TABLE]`` (``k=r,g,b``) with ``[COLOR PALETTE]``
  ``Range`` (default ``0,255``), ``[WARP COLORS]`` and ``[WEFT COLORS]``
  (thread → colour index).

Warp thread ``c`` (1-based) becomes column ``c − 1`` of the interlacing
matrix, pick ``r`` row ``r − 1``: the warp is over the weft (``1``) where
one of its shafts is raised (rising shed; a sinking shed lowers the tie-up's
shafts, so the warp is over where *none* of its shafts is lowered). A warp
on no shaft and a pick that raises nothing are allowed (always under; never
lifted). Colours are display (sRGB) values scaled by the palette range.

Every problem is one :class:`~precompute.core.errors.InputError` line
naming the file, the section and the key: a missing section, a number that
is not one, a thread or shaft outside its declared count, a liftplan that
disagrees with tie-up × treadling, counts over
:data:`~precompute.core.limits.MAX_DRAFT_THREADS` /
:data:`~precompute.core.limits.MAX_DRAFT_SHAFTS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.limits import MAX_DRAFT_BYTES, MAX_DRAFT_SHAFTS, MAX_DRAFT_THREADS
from .reading import read_limited

__all__ = ["WifDraft", "parse_wif", "read_wif", "srgb_to_linear"]

_UNITS_CM = {"centimeters": 1.0, "centimetres": 1.0, "inches": 2.54, "decipoints": 2.54 / 720.0}


@dataclass(frozen=True, eq=False)
class WifDraft:
    """A weaving draft read from a WIF file.

    Attributes
    ----------
    pattern : (R, C) int8
        Interlacing matrix: row = pick (weft), column = warp thread, 1 = warp over weft.
    palette : (K, 3) float64
        Display (sRGB) colours in [0, 1]; K >= 1 (a draft without colours has one grey).
    warp_colors : (C,) int64
        Palette index of every warp thread.
    weft_colors : (R,) int64
        Palette index of every pick.
    ends_per_cm, picks_per_cm : float or None
        From ``[WARP]`` / ``[WEFT]`` ``Spacing`` and ``Units``, when given.
    """

    pattern: np.ndarray
    palette: np.ndarray
    warp_colors: np.ndarray
    weft_colors: np.ndarray
    ends_per_cm: Optional[float] = None
    picks_per_cm: Optional[float] = None

    def used_colors(self) -> tuple:
        """Palette indices in order of first use (warps left to right, then picks bottom to top)."""
        seen = {}
        for k in list(self.warp_colors) + list(self.weft_colors):
            seen.setdefault(int(k), len(seen))
        return tuple(seen)


def srgb_to_linear(c) -> np.ndarray:
    """sRGB display values in [0, 1] → linear Rec.709 (the IEC 61966-2-1 curve), float64."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _sections(text: str, where: str) -> dict:
    """``{SECTION: {key: value}}`` with upper-case section names and lower-case keys."""
    out, current = {}, None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise InputError(f"{where}: line {n}: a section header must end in ']'")
            current = line[1:-1].strip().upper()
            if current in out:
                raise InputError(f"{where}: line {n}: section [{current}] appears twice")
            out[current] = {}
            continue
        if current is None:
            raise InputError(f"{where}: line {n}: 'key=value' before the first [SECTION]")
        if "=" not in line:
            raise InputError(f"{where}: line {n} in [{current}]: expected key=value, got {line[:40]!r}")
        key, value = (s.strip() for s in line.split("=", 1))
        out[current][key.lower()] = value
    return out


class _Reader:
    """Typed access to the sections of one file, every error one line naming file, section and key."""

    def __init__(self, sections: dict, where: str):
        self.s, self.where = sections, where

    def fail(self, section: str, key: Optional[str], msg: str):
        at = f"[{section}]" + (f" {key}" if key is not None else "")
        raise InputError(f"{self.where}: {at}: {msg}")

    def section(self, name: str, required: bool = True) -> Optional[dict]:
        if name not in self.s:
            if required:
                raise InputError(f"{self.where}: missing section [{name}]; not a weaving draft this reader "
                                 f"supports (WIF 1.1 with threading and a treadling or liftplan)")
            return None
        return self.s[name]

    def integer(self, section: str, key: str, lo: int, hi: int, value: Optional[str] = None,
                default: Optional[int] = None) -> int:
        if value is None:
            value = self.s.get(section, {}).get(key)
        if value is None:
            if default is not None:
                return default
            self.fail(section, key, "missing")
        try:
            v = int(value)
        except ValueError:
            self.fail(section, key, f"expected a whole number, got {value[:40]!r}")
        if not lo <= v <= hi:
            self.fail(section, key, f"{v} is outside {lo}..{hi}")
        return v

    def number(self, section: str, key: str) -> Optional[float]:
        value = self.s.get(section, {}).get(key)
        if value is None:
            return None
        try:
            v = float(value)
        except ValueError:
            self.fail(section, key, f"expected a number, got {value[:40]!r}")
        if not (np.isfinite(v) and v > 0):
            self.fail(section, key, f"must be a positive number, got {value[:40]!r}")
        return v

    def yes(self, section: str, key: str, default: bool) -> bool:
        value = self.s.get(section, {}).get(key)
        if value is None:
            return default
        v = value.lower()
        if v in ("yes", "true", "on", "1"):
            return True
        if v in ("no", "false", "off", "0"):
            return False
        self.fail(section, key, f"expected yes or no, got {value[:40]!r}")

    def lists(self, section: str, count: int, lo: int, hi: int, required: bool = True) -> Optional[list]:
        """``[[ints of entry 1], …, [ints of entry count]]`` of a section of ``i=a,b,…`` lines (missing: [])."""
        table = self.section(section, required)
        if table is None:
            return None
        out = [[] for _ in range(count)]
        for key, value in table.items():
            i = self.integer(section, key, 1, count, value=key)
            items = [v.strip() for v in value.split(",") if v.strip()] if value.strip() else []
            if len(items) > MAX_DRAFT_SHAFTS:
                self.fail(section, key, f"more than {MAX_DRAFT_SHAFTS} entries")
            out[i - 1] = [self.integer(section, key, lo, hi, value=v) for v in items]
        return out


def _spacing_per_cm(r: _Reader, section: str) -> Optional[float]:
    sp = r.number(section, "spacing")
    if sp is None:
        return None
    units = r.s[section].get("units", r.s.get("WEAVING", {}).get("units", "centimeters")).lower()
    if units not in _UNITS_CM:
        r.fail(section, "units", f"unknown units {units!r}; WIF uses centimeters, inches or decipoints")
    return 1.0 / (sp * _UNITS_CM[units])


def _palette(r: _Reader) -> np.ndarray:
    table = r.section("COLOR TABLE", required=False)
    if not table:
        return np.full((1, 3), 0.5)
    lo, hi = 0.0, 255.0
    rng = r.s.get("COLOR PALETTE", {}).get("range")
    if rng is not None:
        parts = rng.split(",")
        if len(parts) != 2:
            r.fail("COLOR PALETTE", "range", f"expected two numbers lo,hi, got {rng[:40]!r}")
        lo = float(r.integer("COLOR PALETTE", "range", 0, 1 << 24, value=parts[0].strip()))
        hi = float(r.integer("COLOR PALETTE", "range", 1, 1 << 24, value=parts[1].strip()))
        if hi <= lo:
            r.fail("COLOR PALETTE", "range", f"the upper end must exceed the lower, got {rng!r}")
    n = r.integer("COLOR PALETTE", "entries", 1, 1 << 16, default=max(r.integer("COLOR TABLE", k, 1, 1 << 16, value=k)
                                                                       for k in table))
    out = np.full((n, 3), np.nan)
    for key, value in table.items():
        i = r.integer("COLOR TABLE", key, 1, n, value=key)
        parts = value.split(",")
        if len(parts) != 3:
            r.fail("COLOR TABLE", key, f"expected r,g,b, got {value[:40]!r}")
        rgb = [r.integer("COLOR TABLE", key, int(lo), int(hi), value=p.strip()) for p in parts]
        out[i - 1] = (np.array(rgb, dtype=np.float64) - lo) / (hi - lo)
    return np.where(np.isnan(out), 0.5, out)


def _thread_colors(r: _Reader, family: str, count: int, n_colors: int) -> np.ndarray:
    """(count,) int64 palette indices of a family's threads: ``[FAMILY] Color``, then ``[FAMILY COLORS]``."""
    if "COLOR TABLE" not in r.s:  # no colours: every thread the one grey
        return np.zeros(count, dtype=np.int64)
    colors = np.full(count, r.integer(family, "color", 1, n_colors, default=1) - 1, dtype=np.int64)
    table = r.section(f"{family} COLORS", required=False) or {}
    for key, value in table.items():
        i = r.integer(f"{family} COLORS", key, 1, count, value=key)
        colors[i - 1] = r.integer(f"{family} COLORS", key, 1, n_colors, value=value.split(",")[0].strip()) - 1
    return colors


def parse_wif(text: str, where: str = "<wif>") -> WifDraft:
    """Read a WIF draft from its text (see the module notes).

    Raises
    ------
    InputError
        One line naming ``where``, the section and the key.
    """
    r = _Reader(_sections(text, where), where)
    r.section("WEAVING")
    shafts = r.integer("WEAVING", "shafts", 1, MAX_DRAFT_SHAFTS)
    treadles = r.integer("WEAVING", "treadles", 0, MAX_DRAFT_SHAFTS, default=0)
    rising = r.yes("WEAVING", "rising shed", True)
    r.section("WARP")
    r.section("WEFT")
    ends = r.integer("WARP", "threads", 1, MAX_DRAFT_THREADS)
    picks = r.integer("WEFT", "threads", 1, MAX_DRAFT_THREADS)
    threading = r.lists("THREADING", ends, 1, shafts)
    lift = r.lists("LIFTPLAN", picks, 1, shafts, required=False)
    if treadles and ("TREADLING" in r.s or "TIEUP" in r.s):
        tieup = r.lists("TIEUP", treadles, 1, shafts)
        treadling = r.lists("TREADLING", picks, 1, treadles)
        from_treadles = [sorted({s for t in row for s in tieup[t - 1]}) for row in treadling]
        if lift is not None:
            for k, (a, b) in enumerate(zip(lift, from_treadles)):
                if sorted(set(a)) != b:
                    raise InputError(f"{where}: [LIFTPLAN] {k + 1}: shafts {sorted(set(a))} disagree with "
                                     f"[TIEUP] × [TREADLING], which raise {b}; give one of them")
        lift = from_treadles
    elif lift is None:
        raise InputError(f"{where}: missing section [LIFTPLAN] (or [TIEUP] with [TREADLING] and "
                         f"[WEAVING] Treadles); not a weaving draft this reader supports")
    shaft_of = np.zeros((ends, shafts + 1), dtype=bool)
    for c, ss in enumerate(threading):
        shaft_of[c, ss] = True
    raised = np.zeros((picks, shafts + 1), dtype=bool)
    for p, ss in enumerate(lift):
        raised[p, ss] = True
    over = (raised.astype(np.int32) @ shaft_of.T.astype(np.int32)) > 0  # (R, C): a raised shaft holds the warp
    if not rising:  # the tie-up lowers its shafts: the warp is over where none of its shafts went down
        over = ~over
    palette = _palette(r)
    return WifDraft(pattern=over.astype(np.int8), palette=palette,
                    warp_colors=_thread_colors(r, "WARP", ends, len(palette)),
                    weft_colors=_thread_colors(r, "WEFT", picks, len(palette)),
                    ends_per_cm=_spacing_per_cm(r, "WARP"), picks_per_cm=_spacing_per_cm(r, "WEFT"))


def read_wif(path) -> WifDraft:
    """Read a WIF file (see :func:`parse_wif`).

    Raises
    ------
    InputError
        Missing, unreadable, larger than :data:`~precompute.core.limits.MAX_DRAFT_BYTES`,
        not text, or not a draft this reader supports.
    """
    path = Path(path)
    raw = read_limited(path, MAX_DRAFT_BYTES, "WIF draft")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # WIF predates UTF-8; its keys are ASCII
    if "\x00" in text:
        raise InputError(f"{path}: not a text file")
    return parse_wif(text, str(path))

"""Checked records: the parameter schema machinery shared by generators and presets.

A field's kind and range live in its dataclass metadata (:func:`param`), so
one description drives both the Python API (a :class:`Record` raises
:class:`~precompute.core.errors.InputError` on construction) and the preset
validator (:func:`record_problems` collects every problem, so a preset with
several mistakes reports them all at once).
"""

from __future__ import annotations

import difflib
import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Callable, Optional

import numpy as np

from .errors import InputError

_RULE = "loomlight"


@dataclass(frozen=True)
class Rule:
    """How one record field is checked.

    Parameters
    ----------
    kind : str
        ``"number"`` (finite real, bool rejected), ``"integer"`` (bool
        rejected), ``"boolean"``, ``"string"``, ``"path"`` (non-empty string or
        path-like), ``"choice"`` (one of ``choices``), ``"number2"`` /
        ``"integer2"`` (two of them), ``"rgb"`` (three numbers),
        ``"direction"`` (three numbers, non-zero, z > 0; normalized),
        ``"directions"`` (a non-empty array of directions), ``"matrix01"`` (a
        rectangular non-empty 0/1 matrix) or ``"pattern"`` (a matrix01, or a
        string that ``parse`` turns into one, e.g. a weave pattern name such
        as ``"twill 2/2"``).
    lo, hi : float or None
        Bounds, applied to each number of the value.
    lo_open, hi_open : bool
        Whether the bound itself is excluded.
    choices : tuple of str
        Allowed strings for ``"choice"``.
    doc : str
        One line for documentation.
    parse : callable or None
        For ``"pattern"``: ``str -> (R, C) 0/1 array``, raising
        :class:`~precompute.core.errors.InputError` for an unknown name
        (:func:`~precompute.geometry.patterns.pattern_from_spec`). It is passed
        in by the record that declares the field, so this module needs no
        knowledge of weaves.
    """

    kind: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    doc: str = ""
    parse: Optional[Callable] = None


def param(default=MISSING, *, kind, lo=None, hi=None, lo_open=False, hi_open=False, choices=(), doc="", parse=None):
    """A dataclass field carrying a :class:`Rule` (no default: the key is required)."""
    rule = Rule(kind, lo, hi, lo_open, hi_open, tuple(choices), doc, parse)
    return field(default=default, metadata={_RULE: rule})


def did_you_mean(word, options) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``options``, or ``""``."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def describe(value) -> str:
    """A short description of a value for messages, e.g. ``"boolean true"``."""
    if isinstance(value, (bool, np.bool_)):
        return f"boolean {'true' if value else 'false'}"
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return f"string {text!r}"
    if isinstance(value, numbers.Integral):
        return f"integer {int(value)}"
    if isinstance(value, numbers.Real):
        return f"number {_fmt(float(value))}"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple, np.ndarray)):
        return f"an array of {len(value)}"
    return f"a {type(value).__name__}"


def _fmt(v) -> str:
    if isinstance(v, numbers.Integral) and not isinstance(v, bool):
        return str(int(v))
    return f"{float(v):.6g}"


def is_int(v) -> bool:
    """True for a Python or numpy integer; False for booleans (``true`` is not a count in a preset)."""
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def is_real(v) -> bool:
    """True for a Python or numpy real number, integers, NaN and infinities included; False for booleans."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _is_seq(v) -> bool:
    return isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim >= 1)


def _range_problem(rule: Rule, v) -> Optional[str]:
    lo, hi = rule.lo, rule.hi
    low = lo is not None and (v <= lo if rule.lo_open else v < lo)
    high = hi is not None and (v >= hi if rule.hi_open else v > hi)
    if not (low or high):
        return None
    if lo is not None and hi is not None:
        left, right = "(" if rule.lo_open else "[", ")" if rule.hi_open else "]"
        return f"must be in {left}{_fmt(lo)}, {_fmt(hi)}{right}, got {_fmt(v)}"
    if lo is not None:
        return f"must be {'>' if rule.lo_open else '>='} {_fmt(lo)}, got {_fmt(v)}"
    return f"must be {'<' if rule.hi_open else '<='} {_fmt(hi)}, got {_fmt(v)}"


def _number(rule: Rule, v, integer: bool):
    """(value, problem or None) for one number."""
    if integer:
        if not is_int(v):
            return None, f"expected an integer, got {describe(v)}"
        v = int(v)
    else:
        if not is_real(v):
            return None, f"expected a number, got {describe(v)}"
        v = float(v)
        if not math.isfinite(v):
            return None, f"must be finite, got {v}"
    return v, _range_problem(rule, v)


def _numbers(rule: Rule, v, n: int, integer: bool):
    """(tuple, [(subpath, message)]) for an array of ``n`` numbers."""
    what = "integers" if integer else "numbers"
    if not _is_seq(v) or (isinstance(v, np.ndarray) and v.ndim != 1):
        return None, [("", f"expected an array of {n} {what}, got {describe(v)}")]
    if len(v) != n:
        return None, [("", f"expected {n} {what}, got {len(v)}")]
    out, problems = [], []
    for k, item in enumerate(v):
        x, problem = _number(rule, item, integer)
        if problem:
            problems.append((f"[{k}]", problem))
        out.append(x)
    return (None, problems) if problems else (tuple(out), [])


def _direction(v):
    """(unit tuple, [(subpath, message)]) for a direction above the surface."""
    vec, problems = _numbers(Rule("number"), v, 3, False)
    if problems:
        return None, problems
    norm = math.sqrt(sum(c * c for c in vec))
    if norm == 0.0:
        return None, [("", "must not be the zero vector")]
    if vec[2] <= 0.0:
        return None, [("", f"must point above the surface (z > 0), got [{', '.join(_fmt(c) for c in vec)}]")]
    # Normalize only when needed so that coercing twice gives the same bits
    # (a round trip through to_dict/from_dict must compare equal).
    if abs(norm - 1.0) > 1e-12:
        vec = tuple(c / norm for c in vec)
    return vec, []


def _matrix01(v):
    """(tuple of tuples of int, [(subpath, message)]) for a rectangular 0/1 matrix."""
    if isinstance(v, np.ndarray):
        if v.ndim != 2:
            return None, [("", f"expected a 2-D 0/1 matrix, got a {v.ndim}-D array")]
        if v.size == 0:
            return None, [("", "must not be empty")]
        if v.dtype.kind not in "biuf":
            return None, [("", f"expected a 0/1 matrix, got an array of {v.dtype}")]
        bad = np.argwhere((v != 0) & (v != 1))
        if len(bad):
            i, j = (int(t) for t in bad[0])
            return None, [(f"[{i}][{j}]", f"must be 0 or 1, got {_fmt(v[i, j])}")]
        return tuple(tuple(int(c) for c in row) for row in v), []
    if not _is_seq(v):
        return None, [("", f"expected a matrix (an array of rows of 0/1), got {describe(v)}")]
    if len(v) == 0:
        return None, [("", "must not be empty")]
    for i, row in enumerate(v):
        if not _is_seq(row):  # one line is enough: usually a flat list where a matrix was meant
            return None, [(f"[{i}]", f"expected a row (an array of 0/1), got {describe(row)}")]
    problems = []
    lengths = [len(row) for row in v]
    if min(lengths) == 0:
        return None, [(f"[{lengths.index(0)}]", "empty row")]
    if len(set(lengths)) > 1:
        return None, [("", f"rows differ in length ({', '.join(map(str, lengths))}); the matrix must be rectangular")]
    for i, row in enumerate(v):
        for j, c in enumerate(row):
            if not is_int(c) or int(c) not in (0, 1):
                problems.append((f"[{i}][{j}]", f"must be 0 or 1, got {describe(c)}"))
    if problems:
        more = [("", f"{len(problems) - 3} more entries are not 0 or 1")] if len(problems) > 3 else []
        return None, problems[:3] + more
    return tuple(tuple(int(c) for c in row) for row in v), []


def coerce(rule: Rule, value):
    """Check ``value`` against ``rule``.

    Returns
    -------
    value : object
        The value in canonical form (tuples, floats, normalized directions).
    problems : list of (str, str)
        ``(subpath, message)`` pairs, e.g. ``("[1]", "expected an integer, got boolean true")``;
        empty when the value is fine.
    """
    kind = rule.kind
    if kind in ("number", "integer"):
        v, problem = _number(rule, value, kind == "integer")
        return v, ([("", problem)] if problem else [])
    if kind in ("number2", "integer2", "rgb"):
        n = 3 if kind == "rgb" else 2
        return _numbers(rule, value, n, kind == "integer2")
    if kind == "boolean":
        if not isinstance(value, (bool, np.bool_)):
            return None, [("", f"expected true or false, got {describe(value)}")]
        return bool(value), []
    if kind == "string":
        if not isinstance(value, str):
            return None, [("", f"expected a string, got {describe(value)}")]
        return value, []
    if kind == "path":
        if isinstance(value, os.PathLike):
            value = os.fspath(value)
        if not isinstance(value, str) or not value:
            return None, [("", f"expected a file path (a non-empty string), got {describe(value)}")]
        return value, []
    if kind == "choice":
        if not isinstance(value, str) or value not in rule.choices:
            options = ", ".join(repr(c) for c in rule.choices)
            return None, [("", f"must be one of {options}, got {describe(value)}{did_you_mean(value, rule.choices)}")]
        return value, []
    if kind == "direction":
        return _direction(value)
    if kind == "directions":
        if not _is_seq(value) or len(value) == 0:
            return None, [("", f"expected a non-empty array of [x, y, z] directions, got {describe(value)}")]
        out, problems = [], []
        for k, item in enumerate(value):
            vec, ps = _direction(item)
            problems += [(f"[{k}]{sub}", msg) for sub, msg in ps]
            out.append(vec)
        return (None if problems else tuple(out)), problems
    if kind == "matrix01":
        return _matrix01(value)
    if kind == "pattern":
        if isinstance(value, str) and rule.parse is not None:
            try:
                return _matrix01(rule.parse(value))
            except InputError as exc:
                return None, [("", str(exc))]
        return _matrix01(value)
    raise ValueError(f"unknown rule kind {kind!r}")  # a bug, not user input


def _at(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def record_problems(cls, values: Mapping, where: str = ""):
    """Check ``values`` for the record class ``cls``, collecting every problem.

    Parameters
    ----------
    cls : type
        A dataclass whose fields were made with :func:`param`.
    values : Mapping
        Field values by name (e.g. a TOML table).
    where : str
        Key path for messages, e.g. ``"heightfield.weave"``.

    Returns
    -------
    values : dict
        Canonical values of the fields that passed, defaults filled in.
    problems : list of str
        One line per problem: unknown keys (with a "did you mean" hint),
        missing required keys, wrong types, out-of-range values and the
        record's cross-field rules.
    """
    rules = {f.name: f for f in fields(cls) if _RULE in f.metadata}
    problems = []
    for key in values:
        if key not in rules:
            problems.append(f"{_at(where, str(key))}: unknown key{did_you_mean(key, rules)}")
    out = {}
    for name, f in rules.items():
        if name in values:
            v, ps = coerce(f.metadata[_RULE], values[name])
            if ps:
                problems += [f"{_at(where, name)}{sub}: {msg}" for sub, msg in ps]
            else:
                out[name] = v
        elif f.default is not MISSING:
            out[name] = f.default
        else:
            problems.append(f"{_at(where, name)}: missing required key")
    cross = getattr(cls, "_cross_problems", None)
    if cross is not None:
        problems += [f"{_at(where, key)}: {msg}" for key, msg in cross(out)]
    return out, problems


def _plain(value):
    """Tuples → lists, recursively (TOML/JSON-ready)."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


class Record:
    """Mixin for frozen dataclasses of :func:`param` fields: checked on construction.

    ``__post_init__`` coerces every field to its canonical form (tuples,
    floats, unit directions) or raises :class:`~precompute.core.errors.InputError`
    listing every problem; a class may add ``_cross_problems(values) ->
    [(key, message)]`` for rules across fields, and override :meth:`check`
    for fields the rule kinds do not cover.
    """

    _label = "parameters"

    @classmethod
    def check(cls, values: Mapping, where: str = "") -> tuple:
        """Check a mapping of this record's fields, collecting every problem.

        Parameters
        ----------
        values : Mapping
            Field values by name (e.g. a TOML table).
        where : str
            Key path for messages.

        Returns
        -------
        values : dict
            Canonical values of the fields that passed, defaults filled in.
        problems : list of str
            One line per problem; see :func:`record_problems`.
        """
        return record_problems(cls, values, where)

    def _values_to_check(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def __post_init__(self):
        out, problems = type(self).check(self._values_to_check())
        if problems:
            raise InputError(f"{self._label}: " + "; ".join(problems))
        for name, v in out.items():
            object.__setattr__(self, name, v)

    def to_dict(self) -> dict:
        """Field values as plain TOML/JSON types (lists, not tuples)."""
        return {f.name: _plain(getattr(self, f.name)) for f in fields(self)}


class OptionalRecord(Record):
    """A :class:`Record` whose fields with default None may stay None (not checked then)."""

    def _values_to_check(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)
                if not (getattr(self, f.name) is None and f.default is None)}

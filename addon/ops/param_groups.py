"""Operator properties generated from parameter records (``precompute.core.schema``).

One :class:`ParamGroup` turns the fields of one :class:`~precompute.core.schema.Record`
class into ``bpy.props`` annotations (bounds, defaults and descriptions from
the field's schema :class:`~precompute.core.schema.Rule`), reads the
properties back into a checked record, fills them from a preset, and draws
them: one field description drives validation, defaults, docs and the
redo panel.

No ``from __future__ import annotations`` here: Blender reads the property
annotations of registered classes as objects, not strings.
"""

import math
import re
from dataclasses import MISSING, dataclass, fields

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, IntVectorProperty, StringProperty

from ...precompute.core.errors import InputError
from ...precompute.core.schema import Rule, record_problems


def _rule(f):
    return next((m for m in f.metadata.values() if isinstance(m, Rule)), None)


def _int_bounds(rule):
    lo = None if rule.lo is None else int(math.floor(rule.lo)) + (1 if rule.lo_open else 0)
    hi = None if rule.hi is None else int(math.ceil(rule.hi)) - (1 if rule.hi_open else 0)
    return {k: v for k, v in (("min", lo), ("max", hi)) if v is not None}


def _float_bounds(rule):
    # Closed bounds are hard limits; open ones only soft (the backend rejects the bound itself).
    out = {}
    if rule.lo is not None:
        out["soft_min" if rule.lo_open else "min"] = float(rule.lo)
    if rule.hi is not None:
        out["soft_max" if rule.hi_open else "max"] = float(rule.hi)
    return out


def matrix_text(matrix) -> str:
    """``((1, 0), (0, 1))`` → ``"10,01"`` (rows, row 0 first)."""
    return ",".join("".join(str(int(c)) for c in row) for row in matrix)


_MATRIX_TEXT = re.compile(r"[01]+(?:\s*[,;\s]\s*[01]+)*")


def parse_matrix(text: str):
    """``"10,01"`` (rows separated by ``,``, ``;`` or spaces) → ``[[1, 0], [0, 1]]``; other text unchanged."""
    stripped = text.strip()
    if _MATRIX_TEXT.fullmatch(stripped):
        return [[int(c) for c in row] for row in re.split(r"[,;\s]+", stripped)]
    return stripped


def parse_ids(text: str):
    """``"0, 0, 2"`` → ``[0, 0, 2]``; ``""`` → ``[]``; text with other words unchanged (the record rejects it)."""
    parts = [p for p in re.split(r"[,;\s]+", text.strip()) if p]
    if all(re.fullmatch(r"\d+", p) for p in parts):
        return [int(p) for p in parts]
    return text


def float32_clean(v: float) -> float:
    """A float property's single-precision value back as the decimal the user typed (7 digits).

    Blender stores float properties in single precision: 0.1 reads back as
    0.10000000149…, which a record would keep and the tile's JSON show.
    """
    return float(f"{v:.7g}")


@dataclass(frozen=True)
class ParamField:
    """One record field offered as an operator property: property name, field name, schema rule."""

    prop: str  # operator property name
    name: str  # record field name
    rule: Rule


@dataclass(frozen=True)
class ParamGroup:
    """Operator properties for the fields of one :class:`~precompute.core.schema.Record` class.

    Parameters
    ----------
    key : str
        Name of the group in the stored JSON parameters.
    cls : type
        The record class.
    prefix : str
        Property name = prefix + field name.
    defaults : dict
        Property defaults for fields without one (required fields) or to override.
    skip : tuple of str
        Fields not offered (their record default is used).
    """

    key: str
    cls: type
    prefix: str = ""
    defaults: tuple = ()
    skip: tuple = ()

    @property
    def fields(self) -> tuple:
        out = []
        for f in fields(self.cls):
            rule = _rule(f)
            if rule is None and isinstance(f.default, tuple) and f.name.endswith("_materials"):
                # Material id lists are plain fields checked by the record itself.
                rule = Rule("idlist", doc=f.metadata.get("doc", f"{f.name.replace('_', ' ')}: ids, comma separated"))
            if rule is None or f.name in self.skip or rule.kind in ("direction", "directions"):
                continue
            out.append(ParamField(self.prefix + f.name, f.name, rule))
        return tuple(out)

    @property
    def checked_by_schema(self) -> bool:
        """Every field has a schema rule, so :func:`record_problems` sees them all."""
        return all(_rule(f) is not None for f in fields(self.cls))

    def _default(self, f):
        overrides = dict(self.defaults)
        if f.name in overrides:
            return overrides[f.name]
        field = next(x for x in fields(self.cls) if x.name == f.name)
        return None if field.default is MISSING else field.default

    def annotations(self) -> dict:
        """``{property name: bpy.props.…}`` for the record's fields."""
        out = {}
        for f in self.fields:
            rule, default = f.rule, self._default(f)
            label = f.name.replace("_", " ").title()
            common = dict(name=label, description=(rule.doc or label)[:1].upper() + (rule.doc or label)[1:])
            kind = rule.kind
            if kind == "number":
                out[f.prop] = FloatProperty(default=0.0 if default is None else float(default),
                                            **_float_bounds(rule), **common)
            elif kind == "integer":
                out[f.prop] = IntProperty(default=0 if default is None else int(default), **_int_bounds(rule), **common)
            elif kind == "boolean":
                out[f.prop] = BoolProperty(default=bool(default), **common)
            elif kind == "choice":
                items = [(c, c, "") for c in rule.choices]
                out[f.prop] = EnumProperty(items=items, default=default or rule.choices[0], **common)
            elif kind in ("number2", "rgb"):
                n = 3 if kind == "rgb" else 2
                value = (0.0,) * n if default is None else tuple(float(v) for v in default)
                extra = {"subtype": 'COLOR'} if kind == "rgb" else {}
                out[f.prop] = FloatVectorProperty(size=n, default=value, **_float_bounds(rule), **extra, **common)
            elif kind == "integer2":
                value = (1, 1) if default is None else tuple(int(v) for v in default)
                out[f.prop] = IntVectorProperty(size=2, default=value, **_int_bounds(rule), **common)
            elif kind in ("pattern", "matrix01"):
                text = default if isinstance(default, str) else ("" if default is None else matrix_text(default))
                hint = "; rows of 0/1 separated by commas, row 0 first (\"10,01\")"
                if kind == "pattern":
                    hint += ", or a name: \"plain\", \"twill 2/2\", \"satin 5\", \"basket 2\""
                common["description"] += hint
                out[f.prop] = StringProperty(default=text, **common)
            elif kind == "path":
                out[f.prop] = StringProperty(default=default or "", subtype='FILE_PATH', **common)
            elif kind == "idlist":
                common["description"] += " (comma separated, e.g. \"0, 0, 2\"; empty = none)"
                out[f.prop] = StringProperty(default=", ".join(str(int(v)) for v in default or ()), **common)
            else:  # "string"
                out[f.prop] = StringProperty(default=default or "", **common)
        return out

    def values(self, props) -> dict:
        """Field values read from the operator's properties, for :func:`record_problems`."""
        out = {}
        for f in self.fields:
            v = getattr(props, f.prop)
            kind = f.rule.kind
            if isinstance(v, str) and not v.strip() and self._default(f) is None and kind != "path":
                continue  # an optional field left empty: the record's default (None)
            if kind == "number":
                v = float32_clean(v)
            elif kind in ("number2", "rgb"):
                v = [float32_clean(x) for x in v]
            elif kind == "integer2":
                v = [int(x) for x in v]
            elif kind in ("pattern", "matrix01"):
                v = parse_matrix(v)
            elif kind == "path":
                v = bpy.path.abspath(v) if v else v
            elif kind == "idlist":
                v = parse_ids(v)
            out[f.name] = v
        return out

    def record(self, props):
        """The record built from the properties; InputError with every problem in one line."""
        values = self.values(props)
        if not self.checked_by_schema:
            return self.cls(**values)  # the record checks its own extra fields (message: "<label>: …")
        values, problems = record_problems(self.cls, values, self.key)
        if problems:
            raise InputError("; ".join(problems))
        return self.cls(**values)

    def fill(self, props, record, *, only_unset: bool = False) -> None:
        """Set the properties from a record (or a mapping of field values)."""
        get = record.get if isinstance(record, dict) else (lambda name, d=None: getattr(record, name, d))
        for f in self.fields:
            if only_unset and props.is_property_set(f.prop):
                continue
            v = get(f.name, None)
            if v is None:
                if self._default(f) is None and f.rule.kind in ("pattern", "matrix01", "string"):
                    setattr(props, f.prop, "")  # an optional field the source leaves out
                continue
            if f.rule.kind in ("pattern", "matrix01") and not isinstance(v, str):
                v = matrix_text(v)
            elif f.rule.kind == "idlist":
                v = ", ".join(str(int(x)) for x in v)
            elif f.rule.kind in ("number2", "rgb", "integer2"):
                v = tuple(v)
            setattr(props, f.prop, v)

    def draw(self, layout, props) -> None:
        for f in self.fields:
            layout.prop(props, f.prop)

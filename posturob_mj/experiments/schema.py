r"""The experiment-file schema, stated once: every key, its type, bounds, unit, default and meaning.

One declarative description of the file is read three ways:

* :meth:`Scenario.from_dict <posturob_mj.experiments.scenario.Scenario.from_dict>` checks a file against
  it (one-line errors naming the key path, ``stimulus.tilt[1].amplitude_deg: expected ...``);
* :func:`markdown` writes the reference of every key (``docs/experiment-files.md``);
* :func:`json_schema` writes a JSON Schema (draft 07) that editors use to complete and check TOML files
  (``docs/experiment-file.schema.json``, ``posturob-mj schema``).

A test checks that the two committed files are what this module generates.

Where defaults live
-------------------
A key that fills an argument of a class (a waveform's, a controller's, :class:`EventRules
<posturob_mj.experiments.events.EventRules>`, :class:`OutputSpec`, :class:`Parameters
<posturob_mj.physics.parameters.Parameters>`) takes its default and its description from that class: the
dataclass field's default and the numpydoc ``Parameters`` entry of its docstring. The schema adds what a
file needs beyond the class: the key's name and unit (``t0_s`` fills ``t0``, ``amplitude_deg`` fills
``amplitude`` in rad), bounds, and keys of the file itself (``duration_s``, ``engine``...), whose defaults
are stated here.

Adding to it
------------
* a waveform: a :class:`Waveform` entry in :data:`WAVEFORMS` (its class, its keys, its channels);
* a controller: a :class:`ControllerType` entry in :data:`CONTROLLERS` (its class; the keys are the
  class's constructor arguments, typed by their defaults; ``check`` adds what a file may not ask for);
* a section (``[robot]``...): a :class:`Section` entry in :data:`SECTIONS` (its keys, or a reader and a
  JSON Schema of its own, and what it builds). :func:`read_sections` reads a file's sections from any
  such mapping, so a reader that leaves a section out passes a mapping without it.

Units are in the key names and converted to SI on reading: ``_deg``/``_rad`` (angles), ``_s``, ``_hz``,
``_m``/``_mm``, ``_N``, ``_deg_s``/``_rad_s`` (rates). Where a quantity may be given in two units, give
exactly one of the two keys.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from posturob_mj.control.controllers import Controller, IndependentChannel, JointPD, ZeroTorque
from posturob_mj.control.dec import DEC
from posturob_mj.experiments import events
from posturob_mj.physics import analytic
from posturob_mj.physics import robot as robot_model
from posturob_mj.physics.parameters import FIELD_UNITS, Parameters
from posturob_mj.simulation import mujoco_engine
from posturob_mj.stimuli import waveforms as stimuli
from posturob_mj.stimuli.disturbance import Disturbance

__all__ = [
    "Key",
    "Table",
    "Waveform",
    "ControllerType",
    "ControllerSpec",
    "OutputSpec",
    "Section",
    "Context",
    "CHANNELS",
    "WAVEFORMS",
    "CONTROLLERS",
    "SECTIONS",
    "TOP",
    "ENGINES",
    "FOOT_MODES",
    "INTEGRATORS",
    "read_sections",
    "json_schema",
    "markdown",
    "REQUIRED",
]

ENGINES = ("mujoco", "analytic", "both")
FOOT_MODES = mujoco_engine.FOOT_MODES
INTEGRATORS = mujoco_engine.INTEGRATORS

_DEG = math.pi / 180.0
#: Stimulus channels: the units their amounts may be given in (suffix -> factor to SI), and the largest
#: amplitude accepted [SI].
CHANNELS: Mapping[str, tuple[Mapping[str, float], float]] = MappingProxyType(
    {
        "tilt": (MappingProxyType({"deg": _DEG, "rad": 1.0}), 45.0 * _DEG),
        "translation": (MappingProxyType({"m": 1.0, "mm": 1e-3}), 2.0),
        "push": (MappingProxyType({"N": 1.0}), 5000.0),
    }
)
_ANGLE = MappingProxyType({"deg": _DEG, "rad": 1.0})
_RATE = MappingProxyType({"deg_s": _DEG, "rad_s": 1.0})

MAX_DURATION_S = 3600.0
MAX_PARAMETER = 1e6  # |a parameter| in SI: beyond it the models' arithmetic overflows
MAX_STEPS = 4_000_000
DT_RANGE_S = (1e-5, 0.01)
MAX_TIME_S = 3600.0
#: Shortest rise, fade, edge or pulse [s] (a shorter one is a typo, and its derivatives overflow).
MIN_SPAN_S = 1e-6
COMTEST_DT_S = 1.0 / stimuli.COMTEST_SAMPLE_RATE_HZ  # COMTEST reads every file as 100 Hz
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a key that must be given.
REQUIRED: Any = _Required()
#: The default of a key that fills a class's argument: that argument's default.
FROM_CLASS: Any = type("_FromClass", (), {"__repr__": lambda self: "FROM_CLASS"})()


# ---- reading one table ------------------------------------------------------------------------------
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def key_name(key: str) -> str:
    """A key as TOML writes it: bare, or quoted when it is empty or holds other characters."""
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


class _Table:
    """One TOML table being read: every value checked, every key accounted for.

    ``allow(keys)`` first rejects any key not in ``keys``; the readers then take values one by one and
    raise ``ValueError("<where>: <path>.<key>: expected ..., got ...")``.
    """

    def __init__(self, data: Any, path: str, where: str):
        self.path, self.where = path, where
        if not isinstance(data, dict):
            raise ValueError(f"{where}: {path or '(top level)'}: expected a table, got {_show(data)}")
        self.data = data

    def key(self, key: str) -> str:
        return f"{self.path}.{key_name(key)}" if self.path else key_name(key)

    def error(self, key: str, expected: str, value: Any = REQUIRED) -> ValueError:
        got = "but it is missing" if value is REQUIRED else f"got {_show(value)}"
        return ValueError(f"{self.where}: {self.key(key)}: expected {expected}, {got}")

    def allow(self, keys, hint: Callable[[str], str | None] | None = None) -> None:
        keys = set(keys)
        for key in self.data:
            if key not in keys:
                extra = hint(key) if hint else None
                raise ValueError(
                    f"{self.where}: {self.key(key)}: unknown key; "
                    + (extra or f"expected one of {', '.join(sorted(keys))}")
                )

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = REQUIRED, expected: str = "a value") -> Any:
        if key not in self.data:
            if default is REQUIRED:
                raise self.error(key, expected)
            return default
        return self.data[key]

    def absent(self, key: str, default: Any, expected: str) -> bool:
        """True if ``key`` is not given and has a default; raise if it is required."""
        if key in self.data:
            return False
        if default is REQUIRED:
            raise self.error(key, expected)
        return True

    def number(
        self,
        key: str,
        default: Any = REQUIRED,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        unit: str = "",
        scale: float = 1.0,
        absolute: bool = False,
    ) -> float:
        """A finite number, in range, times ``scale`` (bounds are given after scaling, in SI)."""
        expected = _expected_number(lo, hi, lo_open, unit, scale, absolute)
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        if not _finite(v):
            raise self.error(key, expected, v)
        x = float(v) * scale
        y = abs(x) if absolute else x
        if (lo is not None and (y <= lo if lo_open else y < lo)) or (hi is not None and y > hi):
            raise self.error(key, expected, v)
        return x

    def integer(self, key: str, default: Any = REQUIRED, *, lo: int, hi: int) -> int:
        expected = f"an integer from {lo} to {hi}"
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.error(key, expected, v)
        return v

    def boolean(self, key: str, default: Any = REQUIRED) -> bool:
        if self.absent(key, default, "true or false"):
            return default
        v = self.data[key]
        if not isinstance(v, bool):
            raise self.error(key, "true or false", v)
        return v

    def string(
        self, key: str, default: Any = REQUIRED, *, choices=None, pattern=None, expected: str = "a string"
    ) -> str:
        if choices is not None:
            expected = f"one of {', '.join(repr(c) for c in choices)}"
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        if (
            not isinstance(v, str)
            or (choices is not None and v not in choices)
            or (pattern is not None and not pattern.fullmatch(v))
        ):
            raise self.error(key, expected, v)
        return v

    def numbers(
        self,
        key: str,
        default: Any = REQUIRED,
        *,
        lo=None,
        hi=None,
        lo_open=False,
        unit: str = "",
        scale: float = 1.0,
        absolute: bool = False,
        length: int | None = None,
        max_length: int = 1000,
    ) -> tuple[float, ...]:
        what = (
            f"a list of {length} finite numbers" if length else f"a list of 1 to {max_length} finite numbers"
        )
        rng = _expected_number(lo, hi, lo_open, unit, scale, absolute)[len("a finite number") :]
        expected = what + rng
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        ok = (
            isinstance(v, list)
            and 1 <= len(v) <= max_length
            and (length is None or len(v) == length)
            and all(_finite(x) for x in v)
        )
        if ok:
            xs = tuple(float(x) * scale for x in v)
            ys = tuple(abs(x) for x in xs) if absolute else xs
            ok = all((lo is None or (y > lo if lo_open else y >= lo)) and (hi is None or y <= hi) for y in ys)
        if not ok:
            raise self.error(key, expected, v)
        return xs

    def array(self, key: str, *, bound: float = 1e9, max_size: int = 1000) -> tuple:
        """A list, or a list of lists, of finite numbers within +-``bound``, as nested tuples."""
        expected = f"a list (or a list of lists) of finite numbers within +-{bound:g}"
        v = self.raw(key, REQUIRED, expected)

        def conv(x, depth):
            if isinstance(x, list) and depth < 2 and 1 <= len(x) <= max_size:
                items = [conv(e, depth + 1) for e in x]
                return None if any(i is None for i in items) else tuple(items)
            if _finite(x) and abs(x) <= bound:
                return float(x)
            return None

        out = conv(v, 0) if isinstance(v, list) else None
        if out is None:
            raise self.error(key, expected, v)
        return out

    def integers(self, key: str, default: Any = REQUIRED, *, allowed, length: int) -> tuple[int, ...]:
        expected = f"a list of {length} integers in {{{', '.join(map(str, allowed))}}}"
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        if not (
            isinstance(v, list)
            and len(v) == length
            and all(not isinstance(x, bool) and isinstance(x, int) and x in allowed for x in v)
        ):
            raise self.error(key, expected, v)
        return tuple(v)

    # -- quantities with a unit suffix: exactly one of base_<unit> -----------------------------------
    def unit_keys(self, base: str, units: Mapping[str, float]) -> list[str]:
        return [f"{base}_{u}" for u in units]

    def amount(
        self, base: str, units: Mapping[str, float], default: Any = REQUIRED, *, many: bool = False, **bounds
    ) -> Any:
        keys = [k for k in self.unit_keys(base, units) if k in self.data]
        if len(keys) > 1:
            raise ValueError(f"{self.where}: {self.key(keys[1])}: give one of {', '.join(keys)}, not both")
        if not keys:
            if default is not REQUIRED:
                return default
            names = " or ".join(self.unit_keys(base, units))
            raise ValueError(f"{self.where}: {self.path}: expected {names}, but it is missing")
        key = keys[0]
        unit = key[len(base) + 1 :]
        read = self.numbers if many else self.number
        return read(key, unit=unit.replace("_", "/"), scale=units[unit], **bounds)


def _finite(v: Any) -> bool:
    """A TOML number that is a finite float (huge integers included, which ``float()`` cannot take)."""
    if isinstance(v, bool):
        return False
    if isinstance(v, int):
        return abs(v) <= 10**300
    return isinstance(v, float) and math.isfinite(v)


def _expected_number(lo, hi, lo_open, unit, scale, absolute) -> str:
    """'a finite number ...' with the bounds converted from SI back to the key's unit."""
    text = "a finite number"
    conv = (lambda b: b / scale) if scale else (lambda b: b)
    if absolute and hi is not None:
        text += f" from {-conv(hi):.6g} to {conv(hi):.6g}"
        if lo is not None and (lo > 0 or lo_open):
            text += f", {'above' if lo_open else 'at least'} {conv(lo):.6g} in size"
    elif lo is not None and hi is not None:
        text += f" {'>' if lo_open else '>='} {conv(lo):.6g} and <= {conv(hi):.6g}"
    elif lo is not None:
        text += f" {'>' if lo_open else '>='} {conv(lo):.6g}"
    elif hi is not None:
        text += f" <= {conv(hi):.6g}"
    return text + (f" [{unit}]" if unit else "")


# ---- the context of one file ------------------------------------------------------------------------
@dataclasses.dataclass
class Context:
    """What the reading of one file knows so far: where it is, and the sections already read.

    ``values`` holds each section's result once read (``values["parameters"]`` is a
    :class:`~posturob_mj.physics.parameters.Parameters`), so a later section may depend on an earlier one.
    """

    where: str
    base_dir: Path = Path(".")
    values: dict = dataclasses.field(default_factory=dict)
    channel: str | None = None

    @property
    def dt_s(self) -> float:
        return self.values[""]["dt_s"]

    @property
    def duration_s(self) -> float:
        return self.values[""]["duration_s"]

    @property
    def n_samples(self) -> int:
        return round(self.duration_s / self.dt_s) + 1


Bound = float | Callable[[Context, dict], float] | None


def _at(x, ctx: Context, got: dict):
    return x(ctx, got) if callable(x) else x


# ---- one key ----------------------------------------------------------------------------------------
_KINDS = ("number", "numbers", "integer", "integers", "boolean", "string", "array", "column", "value")


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a table: how it is read, documented and described in JSON Schema.

    Parameters
    ----------
    name : str
        The TOML key; with ``units``, the stem of ``<name>_<unit>`` (``amplitude`` -> ``amplitude_deg``).
    kind : str
        ``number`` (a finite float), ``numbers`` (a list of them), ``integer``, ``integers`` (a list of
        digits from ``allowed``), ``boolean``, ``string``, ``array`` (a list or a list of lists of numbers),
        ``column`` (a CSV column: a name or a 0-based index), ``value`` (a number, a list, a string or a
        bool, checked by the class it fills).
    doc : str
        One line; empty: the numpydoc entry of ``arg`` in the class the key fills.
    default : any
        In SI; :data:`REQUIRED` if the key must be given, :data:`FROM_CLASS` for the default of ``arg``
        in the class the key fills, ``None`` for an optional key without a value.
    arg : str, optional
        The argument the value fills (default: ``name``).
    units : mapping of str to float, or "channel"
        The unit suffixes the key may have and their factors to SI; ``"channel"``: the stimulus
        channel's units (:data:`CHANNELS`).
    unit : str
        Unit of a key without ``units`` (for messages and docs), e.g. ``"s"``.
    unit_note : callable, optional
        ``(ctx, values so far) -> str``: what an error message says in place of ``unit``, for bounds
        that depend on other keys (``"Hz; 10 samples a period at dt_s = 0.001"``).
    scale : float
        Factor from ``unit`` to SI for a key without ``units`` (``fall_com_angle_deg``).
    lo, hi : float or callable, optional
        Bounds in SI (a callable ``(ctx, values so far) -> float`` for a bound that depends on other
        keys; ``bound_doc`` then says it in words). ``hi`` is on the size with ``absolute``.
    lo_open, absolute : bool
    or_zero : bool
        A span that may be 0 (off) or else at least ``lo``.
    choices, pattern, expected
        A string's choices, or its pattern and what the message calls it.
    length : int or callable, optional
        Length of an ``integers`` list.
    allowed : tuple of int, optional
        Digits of an ``integers`` list.
    bound_doc : str
        Bounds that depend on other keys, in words, for the docs.
    """

    name: str
    kind: str = "number"
    doc: str = ""
    default: Any = REQUIRED
    arg: str | None = None
    units: Mapping[str, float] | str | None = None
    unit: str = ""
    unit_note: Callable[[Context, dict], str] | None = None
    scale: float = 1.0
    lo: Bound = None
    hi: Bound = None
    lo_open: bool = False
    absolute: bool = False
    or_zero: bool = False
    choices: tuple | None = None
    pattern: re.Pattern | None = None
    expected: str | None = None
    length: int | Callable[[Context, dict], int] | None = None
    allowed: tuple[int, ...] | None = None
    bound_doc: str = ""

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"Key {self.name}: kind must be one of {_KINDS}, got {self.kind!r}")

    @property
    def target(self) -> str:
        return self.arg or self.name

    def unit_map(self, ctx_units: Mapping[str, float] | None) -> Mapping[str, float] | None:
        return ctx_units if self.units == "channel" else self.units  # type: ignore[return-value]

    def names(self, ctx_units: Mapping[str, float] | None = None) -> list[str]:
        """The TOML key names (one per unit for a key with ``units``)."""
        if self.units == "channel" and ctx_units is None:
            return [f"{self.name}_<unit>"]
        units = self.unit_map(ctx_units)
        return [f"{self.name}_{u}" for u in units] if units else [self.name]

    def read(self, t: _Table, ctx: Context, got: dict, default: Any, units=None) -> Any:
        """The key's value from ``t``, checked, in SI (``default`` if absent and not required)."""
        lo, hi = _at(self.lo, ctx, got), _at(self.hi, ctx, got)
        unit = self.unit_note(ctx, got) if self.unit_note else self.unit
        bounds = dict(lo=lo, hi=hi, lo_open=self.lo_open, absolute=self.absolute)
        units = self.unit_map(units)
        k = self.kind
        if k in ("number", "numbers") and units:
            return t.amount(self.name, units, default, many=k == "numbers", **bounds)
        if k == "number":
            v = t.number(self.name, default, unit=unit, scale=self.scale, **bounds)
            if self.or_zero and t.has(self.name) and 0.0 < v < MIN_SPAN_S:
                raise t.error(self.name, f"0 or at least {MIN_SPAN_S:g} [s]", t.data[self.name])
            return v
        if k == "numbers":
            return t.numbers(self.name, default, unit=unit, scale=self.scale, **bounds)
        if k == "integer":
            return t.integer(self.name, default, lo=int(lo), hi=int(hi))
        if k == "integers":
            return t.integers(self.name, default, allowed=self.allowed, length=_at(self.length, ctx, got))
        if k == "boolean":
            return t.boolean(self.name, default)
        if k == "string":
            return t.string(
                self.name,
                default,
                choices=self.choices,
                pattern=self.pattern,
                expected=self.expected or "a string",
            )
        if k == "array":
            return t.array(self.name) if t.has(self.name) or default is REQUIRED else default
        if k == "column":
            v = t.raw(self.name, default)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (str, int))):
                raise t.error(self.name, "a column name or a 0-based index", v)
            return v
        # "value": the class checks it
        if not t.has(self.name):
            return t.raw(self.name, default)
        v = t.data[self.name]
        if isinstance(v, list):
            return t.array(self.name)
        if isinstance(v, (str, bool)):
            return v
        return t.number(self.name)

    # ---- documentation ----------------------------------------------------------------------------
    def json(self, default: Any, doc: str, ctx_units=None, channel: str | None = None) -> dict[str, dict]:
        """``{toml key: JSON Schema}`` for each spelling of the key."""
        units = self.unit_map(ctx_units)
        out = {}
        for name in self.names(ctx_units):
            scale = units[name[len(self.name) + 1 :]] if units else self.scale
            unit = name[len(self.name) + 1 :].replace("_", "/") if units else self.unit
            s = self._json_value(scale, channel)
            d = _in_unit(default, scale)
            if d is not None and d is not REQUIRED:
                s["default"] = list(d) if isinstance(d, tuple) else d
            desc = doc + (f" [{unit}]" if unit and "[" not in doc else "")
            if self.bound_doc:
                desc += f"; {self.bound_doc}"
            s["description"] = desc
            out[name] = s
        return out

    def _json_value(self, scale: float, channel: str | None) -> dict:
        k = self.kind
        if k in ("number", "numbers"):
            item: dict = {"type": "number"}
            lo = None if callable(self.lo) else self.lo
            hi = None if callable(self.hi) else self.hi
            if self.hi is _limit and channel is not None:
                hi = CHANNELS[channel][1]
            if self.absolute:
                if hi is not None:
                    item["minimum"], item["maximum"] = _round(-hi / scale), _round(hi / scale)
            else:
                if lo is not None and not self.or_zero:
                    item["exclusiveMinimum" if self.lo_open else "minimum"] = _round(lo / scale)
                elif self.or_zero:
                    item["minimum"] = 0
                if hi is not None:
                    item["maximum"] = _round(hi / scale)
            return item if k == "number" else {"type": "array", "items": item, "minItems": 1}
        if k == "integer":
            bounds = {"minimum": self.lo, "maximum": self.hi}
            return {"type": "integer"} | {b: v for b, v in bounds.items() if not callable(v)}
        if k == "integers":
            return {"type": "array", "items": {"enum": list(self.allowed)}, "minItems": 1}
        if k == "boolean":
            return {"type": "boolean"}
        if k == "string":
            if self.choices is not None:
                return {"enum": list(self.choices)}
            return {"type": "string"} | ({"pattern": f"^{self.pattern.pattern}$"} if self.pattern else {})
        if k == "array":
            return {"type": "array", "items": {"type": ["number", "array"], "items": {"type": "number"}}}
        if k == "column":
            return {"type": ["string", "integer"], "minimum": 0}
        return {"type": ["number", "string", "boolean", "array"]}

    def describe_type(self, ctx_units=None) -> str:
        """The type and bounds in words, in the key's own unit, for the docs."""
        units = self.unit_map(ctx_units)
        k = self.kind
        if k in ("number", "numbers"):
            scale = next(iter(units.values())) if units else self.scale
            unit = next(iter(units)).replace("_", "/") if units else self.unit
            text = _expected_number(
                None if callable(self.lo) else self.lo,
                None if callable(self.hi) else self.hi,
                self.lo_open,
                "",
                scale,
                self.absolute,
            )
            text = text.replace("a finite number", "number" if k == "number" else "list of numbers")
            if self.or_zero:
                text = f"0, or a number >= {MIN_SPAN_S:g} and <= {self.hi:g}"
            if unit:
                text += f" (in {unit})" if units else f" [{unit}]"
            return text + (f"; {self.bound_doc}" if self.bound_doc else "")
        if k == "integer":
            text = f"integer >= {self.lo}" if callable(self.hi) else f"integer {self.lo} to {self.hi}"
            return text + (f"; {self.bound_doc}" if self.bound_doc else "")
        if k == "integers":
            return f"list of digits in {{{', '.join(map(str, self.allowed))}}}" + (
                f"; {self.bound_doc}" if self.bound_doc else ""
            )
        if k == "string":
            if self.choices is not None:
                return " \\| ".join(f'`"{c}"`' for c in self.choices)
            return self.expected or "string"
        if k == "array":
            return "list (or list of lists) of numbers" + (f"; {self.bound_doc}" if self.bound_doc else "")
        if k == "column":
            return "column name or 0-based index" + (f"; {self.bound_doc}" if self.bound_doc else "")
        return {"boolean": "true \\| false"}.get(k, "number, list, string or bool")


def _round(x: float) -> float:
    """A bound for the docs: 12 significant digits (1 rad in deg is not worth 17)."""
    y = float(f"{x:.12g}")
    return int(y) if y.is_integer() and abs(y) < 1e15 else y


def _in_unit(default: Any, scale: float) -> Any:
    """A default in SI, in the key's unit (12 significant digits)."""
    if isinstance(default, bool) or not isinstance(default, (int, float, tuple)):
        return default
    if isinstance(default, tuple):
        return tuple(_in_unit(d, scale) for d in default)
    return _round(default / scale) if scale != 1.0 else default


def _show_default(default: Any, scale: float = 1.0) -> str:
    d = _in_unit(default, scale)
    if d is REQUIRED:
        return "required"
    if d is None:
        return "none"
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return f'`"{d}"`'
    if isinstance(d, tuple):
        return "`" + json.dumps(d).replace(" ", "") + "`"
    return f"`{d:g}`" if isinstance(d, float) else f"`{d}`"


# ---- numpydoc entries: a class's own description of its arguments -----------------------------------
def param_docs(obj: Any) -> dict[str, str]:
    """``{argument: its numpydoc description, on one line}`` from ``obj``'s docstring."""
    doc = inspect.getdoc(obj) or ""
    m = re.search(r"^Parameters\n-+\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", doc, re.S | re.M)
    if not m:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    for line in m.group(1).splitlines():
        if line and not line[0].isspace():
            names = [n.strip() for n in line.split(":")[0].split(",")]
            for n in names:
                out[n] = ""
        elif names and line.strip():
            for n in names:
                out[n] = (out[n] + " " + line.strip()).strip()
    return {k: v for k, v in out.items() if k}


@functools.cache
def _arguments_of(cls: type) -> Mapping[str, inspect.Parameter]:
    """``cls``'s constructor arguments (read once per class: every file read asks for them)."""
    return MappingProxyType(dict(inspect.signature(cls).parameters))


def _class_default(cls: type, arg: str) -> Any:
    """The default of ``cls``'s argument ``arg`` (REQUIRED if it has none)."""
    p = _arguments_of(cls).get(arg)
    if p is None:
        raise ValueError(f"{cls.__name__} has no argument {arg!r}")
    return REQUIRED if p.default is inspect.Parameter.empty else p.default


# ---- a table of keys --------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Table:
    """A TOML table of :class:`Key` s that fills the arguments of ``cls`` (or a dict, without one).

    ``build(values, t, ctx)`` makes the section's object from the values read, and does the checks
    that involve several keys; the default builds ``cls(**values)``.
    """

    keys: tuple[Key, ...]
    cls: type | None = None
    doc: str = ""
    build: Callable[[dict, _Table, Context], Any] | None = None

    def default(self, key: Key) -> Any:
        if key.default is FROM_CLASS:
            return _class_default(self.cls, key.target)
        return key.default

    def key_doc(self, key: Key) -> str:
        if key.doc:
            return key.doc
        text = param_docs(self.cls).get(key.target, "") if self.cls is not None else ""
        return text or key.name

    def names(self, units=None) -> list[str]:
        return [n for k in self.keys for n in k.names(units)]

    def read_values(self, t: _Table, ctx: Context, units=None) -> dict:
        got: dict = {}
        for key in self.keys:
            got[key.target] = key.read(t, ctx, got, self.default(key), units)
        return got

    def make(self, values: dict, t: _Table, ctx: Context) -> Any:
        if self.build is not None:
            return self.build(values, t, ctx)
        return self.cls(**values) if self.cls is not None else values

    def json(self, units=None, extra: Mapping[str, dict] | None = None, channel: str | None = None) -> dict:
        props: dict = dict(extra or {})
        required, groups = [], []
        for key in self.keys:
            default = self.default(key)
            props.update(key.json(default, self.key_doc(key), units, channel))
            names = key.names(units)
            if len(names) > 1:
                groups.append((names, default is REQUIRED))
            elif default is REQUIRED:
                required.append(names[0])
        s: dict = {"type": "object", "properties": props, "additionalProperties": False}
        if required:
            s["required"] = required
        constraints = []
        for names, needed in groups:
            if needed:
                constraints.append({"oneOf": [{"required": [n]} for n in names]})
            else:
                constraints.append({"not": {"required": names}})
        if constraints:
            s["allOf"] = constraints
        return s

    def rows(self, units=None) -> list[str]:
        """Markdown table rows: key, type and bounds, default, meaning."""
        out = []
        for key in self.keys:
            default = self.default(key)
            names = key.names(units)
            um = key.unit_map(units)
            scale = next(iter(um.values())) if um else key.scale
            shown = " \\| ".join(f"`{n}`" for n in names)
            doc = self.key_doc(key).replace("|", "\\|")
            out.append(f"| {shown} | {key.describe_type(units)} | {_show_default(default, scale)} | {doc} |")
        return out


_ROW_HEAD = ["| key | type and range | default | meaning |", "|---|---|---|---|"]


# ---- stimuli ----------------------------------------------------------------------------------------
def _start(doc: str = "") -> Key:
    """``t0_s``, a waveform's start; 0 (the start of the run) unless given, for every waveform."""
    return Key("t0_s", arg="t0", default=0.0, lo=0.0, hi=MAX_TIME_S, unit="s", doc=doc)


def _span(name: str, arg: str | None = None, default: Any = FROM_CLASS, doc: str = "") -> Key:
    return Key(name, arg=arg, default=default, lo=MIN_SPAN_S, hi=MAX_TIME_S, unit="s", doc=doc)


def _span_or_zero(name: str, arg: str | None = None, doc: str = "") -> Key:
    return Key(name, arg=arg, default=FROM_CLASS, lo=0.0, hi=MAX_TIME_S, unit="s", or_zero=True, doc=doc)


def _limit(ctx: Context, got: dict) -> float:
    return CHANNELS[ctx.channel][1]


_LIMIT_DOC = "size at most the channel's limit (tilt 45 deg, translation 2 m, push 5000 N)"


def _amplitude(doc: str = "", **kw) -> Key:
    return Key("amplitude", units="channel", hi=_limit, absolute=True, doc=doc, bound_doc=_LIMIT_DOC, **kw)


def _freq_hi(ctx: Context, got: dict) -> float:
    return 0.1 / ctx.dt_s  # ten samples per period at least


def _freq_unit(ctx: Context, got: dict) -> str:
    return f"Hz; 10 samples a period at dt_s = {ctx.dt_s:g}"


_FREQ_DOC = "at most 0.1 / dt_s (ten samples a period)"
_PHASE_KW = dict(units=_ANGLE, hi=1e3, absolute=True, default=FROM_CLASS)


def _build_sum_of_sines(v: dict, t: _Table, ctx: Context):
    n = len(v["amplitudes"])
    for key in ("freqs_hz", "phases_rad"):
        if v[key] is not None and len(v[key]) != n:
            given = [k for k in t.unit_keys("phases", _ANGLE) if t.has(k)]
            name = "freqs_hz" if key == "freqs_hz" else given[0]
            raise t.error(name, f"a list as long as the amplitudes ({n})", t.data[name])
    return stimuli.SumOfSines(**v)


_PRTS_REGISTER_KEYS = ("n_stages", "state_s", "start_s", "feedback", "seed")
_PRESETS = MappingProxyType({"comtest": stimuli.PRTS.comtest, "peterka": stimuli.PRTS.peterka})


def _prts_cycles_ok(v: dict, t: _Table) -> None:
    n, cycles = v["n_stages"], v["cycles"]
    if cycles * (3**n - 1) > 1_000_000:
        most = 1_000_000 // (3**n - 1)
        raise t.error("cycles", f"at most {most} cycles of {3**n - 1} states (n_stages = {n})", cycles)


def _build_prts(v: dict, t: _Table, ctx: Context):
    amp = v.pop("amplitude")
    preset = v.pop("preset")
    if preset is not None:
        for key in _PRTS_REGISTER_KEYS:
            if t.has(key):
                raise ValueError(
                    f"{t.where}: {t.key(key)}: fixed by preset = {preset!r}; remove it or remove the preset"
                )
        s = _PRESETS[preset](abs(amp), cycles=v["cycles"], t0=v["t0"], edge_s=v["edge_s"])
    else:
        _prts_cycles_ok(v, t)
        if (v["feedback"] is None) != (v["seed"] is None):
            missing = "seed" if v["seed"] is None else "feedback"
            raise t.error(missing, f"feedback and seed together ({v['n_stages']} digits each)")
        s = stimuli.PRTS(abs(amp), **v)
    return -s if amp < 0 else s


def _build_profile(v: dict, t: _Table, ctx: Context):
    units, limit = CHANNELS[ctx.channel]
    file = v["file"]
    if v["column"] is not None and v["column"] == v["time_column"]:
        raise t.error(
            "column", f"a value column, not the time column (time_column = {v['time_column']!r})", v["column"]
        )
    path = Path(file) if Path(file).is_absolute() else ctx.base_dir / file
    try:
        s = stimuli.Profile.from_csv(path, v["column"], time_column=v["time_column"], scale=units[v["unit"]])
    except ValueError as err:
        raise ValueError(f"{t.where}: {t.key('file')}: {err}") from None
    if np.max(np.abs(s.value)) > limit:
        raise t.error("file", f"samples within +-{limit / units[v['unit']]:g} {v['unit']}", file)
    return s


def _unit_choices(ctx: Context, got: dict):
    return tuple(CHANNELS[ctx.channel][0])


def _period_lo(ctx: Context, got: dict) -> float:
    return got["duration_s"]


def _period_unit(ctx: Context, got: dict) -> str:
    return f"s; at least duration_s = {got['duration_s']:g}"


@dataclasses.dataclass(frozen=True)
class Waveform:
    """A waveform type a stimulus channel can name (``type = "..."``): its class and its keys."""

    cls: type[stimuli.Stimulus]
    keys: tuple[Key, ...]
    channels: tuple[str, ...] = tuple(CHANNELS)
    build: Callable[[dict, _Table, Context], Any] | None = None
    doc: str = ""

    @property
    def table(self) -> Table:
        return Table(self.keys, self.cls, self.doc, self.build)

    def summary(self) -> str:
        if self.doc:
            return self.doc
        return (inspect.getdoc(self.cls) or "").split("\n\n")[0].replace("\n", " ")


#: Waveform types, ``[stimulus.<channel>] type = "..."``; one entry adds one.
WAVEFORMS: Mapping[str, Waveform] = MappingProxyType(
    {
        "step": Waveform(
            stimuli.Step,
            (_amplitude("final displacement"), _start(), _span("rise_s")),
        ),
        "ramp": Waveform(
            stimuli.Ramp,
            (_amplitude("final displacement"), _start(), _span("duration_s"), _span("edge_s")),
        ),
        "sine": Waveform(
            stimuli.Sine,
            (
                _amplitude("zero to peak"),
                Key(
                    "freq_hz",
                    hi=_freq_hi,
                    lo=0.0,
                    lo_open=True,
                    unit="Hz",
                    unit_note=_freq_unit,
                    bound_doc=_FREQ_DOC,
                ),
                Key("phase", arg="phase_rad", **_PHASE_KW),
                _start(),
                _span_or_zero("fade_s"),
            ),
        ),
        "sum_of_sines": Waveform(
            stimuli.SumOfSines,
            (
                Key(
                    "amplitudes",
                    "numbers",
                    units="channel",
                    hi=_limit,
                    absolute=True,
                    doc="zero to peak, one per sine",
                    bound_doc=_LIMIT_DOC,
                ),
                Key("freqs_hz", "numbers", hi=_freq_hi, lo=0.0, lo_open=True, unit="Hz", bound_doc=_FREQ_DOC),
                Key("phases", "numbers", arg="phases_rad", **_PHASE_KW),
                _start(),
                _span_or_zero("fade_s"),
            ),
            build=_build_sum_of_sines,
        ),
        "raised_cosine": Waveform(
            stimuli.RaisedCosine,
            (_amplitude("final displacement"), _span("duration_s"), _start()),
        ),
        "prts": Waveform(
            stimuli.PRTS,
            (
                _amplitude(
                    "peak to peak, non-zero; a negative amplitude flips the sequence", lo=0.0, lo_open=True
                ),
                Key("cycles", "integer", default=FROM_CLASS, lo=1, hi=1000),
                _start(),
                _span_or_zero("edge_s"),
                Key(
                    "preset",
                    "string",
                    default=None,
                    choices=tuple(_PRESETS),
                    doc="COMTEST's 80-state or Peterka's 242-state sequence; it fixes the register keys",
                ),
                Key("n_stages", "integer", default=FROM_CLASS, lo=2, hi=12),
                Key("state_s", default=FROM_CLASS, lo=1e-3, hi=100.0, unit="s"),
                Key("start_s", default=FROM_CLASS, lo=0.0, hi=MAX_TIME_S, unit="s"),
                Key(
                    "feedback",
                    "integers",
                    default=None,
                    allowed=(-1, 0, 1, 2),
                    length=lambda ctx, got: got["n_stages"],
                    bound_doc="n_stages digits, with seed",
                ),
                Key(
                    "seed",
                    "integers",
                    default=None,
                    allowed=(0, 1, 2),
                    length=lambda ctx, got: got["n_stages"],
                    bound_doc="n_stages digits, with feedback",
                ),
            ),
            build=_build_prts,
        ),
        "profile": Waveform(
            stimuli.Profile,
            (
                Key("unit", "string", doc="the unit of the values: one of the channel's units"),
                Key("file", "string", expected="a CSV file name", doc="CSV file, relative to this file"),
                Key("column", "column", default=None, doc="value column [the only one besides time]"),
                Key("time_column", "column", default=0, doc="time column [s]"),
            ),
            build=_build_profile,
            doc="A sampled profile (a `time,value` CSV) through a cubic spline.",
        ),
        "push_pulse": Waveform(
            stimuli.PushPulse,
            (_amplitude("peak force", arg="amplitude_N"), _start(), _span("duration_s")),
            channels=("push",),
        ),
        "pulse_train": Waveform(
            stimuli.PulseTrain,
            (
                _amplitude("peak force of each pulse", arg="amplitude_N"),
                _start(),
                _span("duration_s"),
                Key(
                    "period_s",
                    lo=_period_lo,
                    hi=MAX_TIME_S,
                    unit="s",
                    unit_note=_period_unit,
                    bound_doc="at least duration_s",
                ),
                Key("count", "integer", default=1, lo=1, hi=100_000),
            ),
            channels=("push",),
        ),
    }
)


def _unit_key_fix(w: Waveform, ctx: Context) -> tuple[Key, ...]:
    """The profile's ``unit`` key takes the channel's unit names as choices."""
    if w.cls is not stimuli.Profile:
        return w.keys
    return tuple(
        dataclasses.replace(k, choices=_unit_choices(ctx, {})) if k.name == "unit" else k for k in w.keys
    )


def read_waveform(data: Any, path: str, channel: str, ctx: Context) -> stimuli.Stimulus:
    """One waveform table of a channel."""
    ctx.channel = channel
    t = _Table(data, path, ctx.where)
    units, _ = CHANNELS[channel]
    kinds = [k for k, w in WAVEFORMS.items() if channel in w.channels]
    kind = t.string("type", choices=kinds)
    w = WAVEFORMS[kind]
    allowed = set(Table(w.keys).names(units)) | {"type"}

    def hint(key: str) -> str | None:
        for k in w.keys:
            alternatives = k.unit_map(units)
            if alternatives and key.startswith(k.name + "_"):
                return f"wrong unit: {path} takes {' or '.join(k.names(units))}"
        return f"a {kind} takes {', '.join(sorted(allowed))}"

    t.allow(allowed, hint)
    table = dataclasses.replace(w.table, keys=_unit_key_fix(w, ctx))
    try:
        return table.make(table.read_values(t, ctx, units), t, ctx)
    except ValueError as err:
        msg = str(err)
        if msg.startswith(ctx.where + ": "):
            raise
        raise ValueError(f"{ctx.where}: {path}: {msg}") from None


def read_channel(data: Any, path: str, channel: str, ctx: Context) -> stimuli.Stimulus:
    """A channel: one waveform table, or an array of them that add."""
    if isinstance(data, list):
        if not 1 <= len(data) <= 100:
            raise ValueError(f"{ctx.where}: {path}: expected 1 to 100 waveforms, got {len(data)}")
        return stimuli.Sum(tuple(read_waveform(d, f"{path}[{i}]", channel, ctx) for i, d in enumerate(data)))
    return read_waveform(data, path, channel, ctx)


def _read_stimulus(data: Any, ctx: Context) -> Disturbance:
    ts = _Table({} if data is None else data, "stimulus", ctx.where)
    ts.allow(CHANNELS)
    chans = {ch: read_channel(ts.data[ch], f"stimulus.{ch}", ch, ctx) for ch in CHANNELS if ts.has(ch)}
    for ch, s in chans.items():
        _channel_within_limit(s, f"stimulus.{ch}", ch, ctx)
    return Disturbance(**chans)


def _peak_bound(s: stimuli.Stimulus) -> float:
    """An upper bound of ``|pos(t)|`` for every ``t`` (inf where none is known)."""
    if isinstance(s, stimuli.Sum):
        return sum(_peak_bound(x) for x in s.terms)
    if isinstance(s, stimuli.Scaled):
        return abs(s.gain) * _peak_bound(s.stimulus)
    if isinstance(s, stimuli.SumOfSines):
        return float(sum(abs(a) for a in s.amplitudes))
    if isinstance(s, stimuli.Profile):
        return float(np.max(np.abs(s.value)))
    for name in ("amplitude", "amplitude_N"):  # a step, ramp, sine, raised cosine, PRTS or pulse
        if hasattr(s, name):
            return abs(getattr(s, name))
    return math.inf


_CHUNK = 100_000  # samples evaluated at a time when a channel's sum must be sampled


def _channel_within_limit(s: stimuli.Stimulus, path: str, channel: str, ctx: Context) -> None:
    """The channel's command, all its waveforms added, within the channel's limit at every sample.

    Each waveform's amplitude is bounded when it is read; waveforms that add (an array of tables, or
    the sines of a ``sum_of_sines``) may exceed the limit together, so their sum is sampled at the
    run's steps, unless the sum of their amplitudes already stays within it.
    """
    units, limit = CHANNELS[channel]
    if _peak_bound(s) <= limit:
        return
    for start in range(0, ctx.n_samples, _CHUNK):
        t = np.arange(start, min(start + _CHUNK, ctx.n_samples)) * ctx.dt_s
        pos = np.abs(s(t).pos)
        k = int(np.argmax(pos))
        if pos[k] > limit:
            unit, scale = next(iter(units.items()))
            peak = f"{pos[k] / scale:.6g} {unit} at t = {t[k]:g} s"
            raise ValueError(
                f"{ctx.where}: {path}: the waveforms add up to {peak}; "
                f"expected a command within +-{limit / scale:g} {unit} (the channel's limit)"
            )


def _waveform_json(channel: str, w: Waveform) -> dict:
    units = CHANNELS[channel][0]
    keys = w.keys
    if w.cls is stimuli.Profile:
        keys = tuple(dataclasses.replace(k, choices=tuple(units)) if k.name == "unit" else k for k in keys)
    s = Table(keys, w.cls, w.doc, w.build).json(units, {"type": {"const": "?"}}, channel)
    s["required"] = ["type"] + s.get("required", [])
    s["description"] = w.summary()
    return s


def _stimulus_json() -> dict:
    props = {}
    for ch in CHANNELS:
        options = []
        for kind, w in WAVEFORMS.items():
            if ch in w.channels:
                s = _waveform_json(ch, w)
                s["properties"]["type"] = {"const": kind}
                options.append(s)
        one = {"oneOf": options}
        props[ch] = {"anyOf": [one, {"type": "array", "items": one, "minItems": 1, "maxItems": 100}]}
    return {
        "type": "object",
        "description": "Platform tilt, platform translation and the push on the torso; an array of tables "
        "adds its waveforms",
        "properties": props,
        "additionalProperties": False,
    }


# ---- controller -------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A controller type (a key of :data:`CONTROLLERS`) and its constructor arguments (SI)."""

    type: str = "joint_pd"
    kwargs: Mapping[str, Any] = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    def build(self) -> Controller:
        """The controller's configuration (immutable: each run makes its own law, with its own state)."""
        return CONTROLLERS[self.type].cls(**self.kwargs)


@dataclasses.dataclass(frozen=True)
class ControllerType:
    """A controller a file can name: its class, whose constructor arguments are the table's keys.

    Each argument's kind follows its default's type (a bool, an int, a float, a tuple: a list of
    numbers, a str); the class checks the values (shapes, ranges, delays against the step).
    ``check(controller)`` adds what a file must not ask for although the class allows it (a negative
    gain), raising ``ValueError("<argument>: expected ..., got ...")``; ``note`` says it in the reference.
    """

    cls: type[Controller]
    check: Callable[[Controller], None] | None = None
    note: str = ""

    def arguments(self) -> dict[str, inspect.Parameter]:
        return {
            name: p
            for name, p in _arguments_of(self.cls).items()
            if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and not name.startswith("_")
        }

    def keys(self) -> tuple[Key, ...]:
        out = []
        for name, p in self.arguments().items():
            d = p.default
            default = REQUIRED if d is inspect.Parameter.empty else FROM_CLASS
            if isinstance(d, bool):
                out.append(Key(name, "boolean", default=default))
            elif isinstance(d, int):
                out.append(Key(name, "integer", default=default, lo=-(10**9), hi=10**9))
            elif isinstance(d, float):
                out.append(Key(name, default=default, lo=-1e9, hi=1e9, unit=_unit_of(name)))
            elif isinstance(d, (tuple, list)):
                out.append(Key(name, "array", default=default))
            elif isinstance(d, str):
                out.append(Key(name, "string", default=default))
            else:
                out.append(Key(name, "value", default=default))
        return tuple(out)

    def table(self) -> Table:
        return Table(self.keys(), self.cls)


def _gains_not_negative(*names: str, diagonal: bool = False) -> Callable[[Controller], None]:
    """A check that the gains ``names`` (their diagonals: ``diagonal``) are >= 0.

    A negative stiffness or damping pushes the robot away from its reference: a sign typo, not an
    experiment. Cross gains of a full gain matrix (off the diagonal) may have either sign.
    """

    def check(c: Controller) -> None:
        for name in names:
            g = np.asarray(getattr(c, name), dtype=float)
            values = np.diag(g) if diagonal and g.ndim == 2 else g.ravel()
            if np.any(values < 0.0):
                what = "a gain matrix whose diagonal is" if diagonal else "gains"
                raise ValueError(
                    f"{name}: expected {what} >= 0 (a negative gain pushes the robot away from its "
                    f"reference), got {_show(_plain(getattr(c, name)))}"
                )

    return check


def _plain(x: Any) -> Any:
    """Nested tuples as lists, as a file writes them."""
    return [_plain(v) for v in x] if isinstance(x, (tuple, list)) else x


#: Controllers a file can name, ``[controller] type = "..."``; one entry adds one.
CONTROLLERS: Mapping[str, ControllerType] = MappingProxyType(
    {
        "joint_pd": ControllerType(JointPD, _gains_not_negative("kp", "kd"), "Gains are >= 0."),
        "independent_channel": ControllerType(
            IndependentChannel,
            _gains_not_negative("kp", "kd", "ki", diagonal=True),
            "The gain matrices' diagonals are >= 0 (cross gains may have either sign).",
        ),
        "dec": ControllerType(DEC, _gains_not_negative("kp", "kd", "ki"), "Gains are >= 0."),
        "zero_torque": ControllerType(ZeroTorque),
    }
)


def _unit_of(name: str) -> str:
    suffixes = (
        ("_rad_s", "rad/s"),
        ("_m_s2", "m/s^2"),
        ("_N_m", "N m"),
        ("_s", "s"),
        ("_deg", "deg"),
        ("_rad", "rad"),
        ("_hz", "Hz"),
        ("_m", "m"),
        ("_N", "N"),
    )
    for suffix, unit in suffixes:
        if name.endswith(suffix):
            return unit
    return ""


def _read_controller(data: Any, ctx: Context) -> ControllerSpec:
    where = ctx.where
    if data is None:
        data = {"type": "joint_pd"}
    t = _Table(data, "controller", where)
    kind = t.string("type", choices=tuple(CONTROLLERS))
    entry = CONTROLLERS[kind]
    sig = entry.arguments()
    t.allow(set(sig) | {"type"}, lambda key: f"a {kind} takes {', '.join(sorted(set(sig) | {'type'}))}")
    kwargs = {}
    for key in entry.keys():
        if key.name not in t.data:
            if key.default is REQUIRED:
                raise t.error(key.name, "a value (required by this controller)")
            continue
        kwargs[key.name] = key.read(t, ctx, kwargs, REQUIRED)
    spec = ControllerSpec(kind, MappingProxyType(kwargs))
    try:
        c = spec.build()
        c.delay_samples(ctx.dt_s)
        if entry.check is not None:
            entry.check(c)
    except (ValueError, TypeError) as err:
        msg = str(err)
        head = msg.split(":", 1)[0]
        path = f"controller.{msg}" if head in sig else f"controller: {msg}"
        raise ValueError(f"{where}: {path}") from None
    given = [k for k in ("sensory_delay_s", "motor_delay_s") if k in kwargs]
    delay = getattr(c, "sensory_delay_s", 0.0) + getattr(c, "motor_delay_s", 0.0)
    if given and delay >= ctx.duration_s:  # nothing the controller senses would act within the run
        raise t.error(
            given[0],
            f"delays shorter than the run (duration_s = {ctx.duration_s:g} s; sensory + motor = "
            f"{delay:g} s here, so the controller would never act)",
            t.data[given[0]],
        )
    return spec


def _controller_json() -> dict:
    options = []
    for kind, entry in CONTROLLERS.items():
        s = entry.table().json(extra={"type": {"const": kind}})
        s["required"] = ["type"] + s.get("required", [])
        s["description"] = (inspect.getdoc(entry.cls) or "").split("\n")[0]
        options.append(s)
    return {
        "description": "The controller (default: a joint_pd with its defaults)",
        "oneOf": options,
    }


# ---- outputs ----------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class OutputSpec:
    """Which result files to write (``summary.json`` always).

    Parameters
    ----------
    trajectory : bool
        ``trajectory.npz`` (and ``trajectory_analytic.npz`` for engine ``both``).
    decimation : int
        Keep every ``decimation``-th sample in the ``.npz`` files (the summary uses every sample).
    com_csv : bool
        ``com.csv``, COMTEST's input, at 100 Hz (``dt_s`` must divide 0.01 s).
    comtest_start_s : float
        Simulation time of ``com.csv``'s first row [s], a multiple of 0.01 s.
    comtest_input : {"none", "tilt", "translation"}
        Add column 3, ``tilt_deg`` (the realized tilt) or ``translation_m``, which COMTEST's sine
        analysis reads as its input (column 2, ``COM_x_sway_deg``, is the response).
    """

    trajectory: bool = True
    decimation: int = 1
    com_csv: bool = True
    comtest_start_s: float = 0.0
    comtest_input: str = "none"


def _build_outputs(v: dict, t: _Table, ctx: Context) -> OutputSpec:
    out = OutputSpec(**v)
    if out.com_csv:
        ratio = COMTEST_DT_S / ctx.dt_s
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(
                f"{ctx.where}: outputs.com_csv: COMTEST's 100 Hz needs dt_s to divide 0.01 s, "
                f"got dt_s = {ctx.dt_s:g}; set com_csv = false or change dt_s"
            )
        if t.has("comtest_start_s"):
            k = out.comtest_start_s / COMTEST_DT_S
            if abs(k - round(k)) > 1e-6:
                raise t.error("comtest_start_s", "a multiple of 0.01 s", t.data["comtest_start_s"])
    return out


_OUTPUTS = Table(
    (
        Key("trajectory", "boolean", default=FROM_CLASS),
        Key(
            "decimation",
            "integer",
            default=FROM_CLASS,
            lo=1,
            hi=lambda ctx, got: ctx.n_samples,
            bound_doc="at most the number of samples",
        ),
        Key("com_csv", "boolean", default=FROM_CLASS),
        Key(
            "comtest_start_s",
            default=FROM_CLASS,
            lo=0.0,
            hi=lambda ctx, got: ctx.duration_s,
            unit="s",
            bound_doc="at most duration_s",
        ),
        Key("comtest_input", "string", default=FROM_CLASS, choices=("none", "tilt", "translation")),
    ),
    OutputSpec,
    "Which result files to write (`summary.json` always)",
    _build_outputs,
)


# ---- events -----------------------------------------------------------------------------------------
def _cop_hi(ctx: Context, got: dict) -> float:
    p = ctx.values["parameters"]
    return min(p.Df, p.Db)


def _cop_unit(ctx: Context, got: dict) -> str:
    p = ctx.values["parameters"]
    return f"m; less than Df = {p.Df:g} and Db = {p.Db:g}"


def _fall_angle(name: str, doc: str) -> Key:
    """``<name>_deg``, an angle above 0 and at most 90 deg that counts as a fall (``<name>_rad`` of the
    rules)."""
    return Key(
        f"{name}_deg",
        arg=f"{name}_rad",
        default=FROM_CLASS,
        lo=0.0,
        lo_open=True,
        hi=90 * _DEG,
        unit="deg",
        scale=_DEG,
        doc=doc,
    )


_EVENTS = Table(
    (
        Key("stop_on_fall", "boolean", default=FROM_CLASS),
        Key("stop_margin_s", default=FROM_CLASS, lo=0.0, hi=MAX_TIME_S, unit="s"),
        _fall_angle(
            "fall_com_angle",
            "centre-of-mass angle from the vertical (at the ankle) that counts as a fall; the default "
            "is well beyond the edge of the support",
        ),
        _fall_angle("fall_foot_pitch", "foot pitch on the platform that counts as a fall (contact foot)"),
        Key("slip_m", default=FROM_CLASS, lo=0.0, lo_open=True, hi=10.0, unit="m"),
        Key("slip_speed_m_s", default=FROM_CLASS, lo=0.0, lo_open=True, hi=100.0, unit="m/s"),
        Key("slip_window_s", default=FROM_CLASS, lo=0.0, lo_open=True, hi=10.0, unit="s"),
        Key(
            "cop_margin_m",
            default=FROM_CLASS,
            lo=0.0,
            hi=_cop_hi,
            unit="m",
            unit_note=_cop_unit,
            bound_doc="at most Df and Db",
        ),
        Key("min_duration_s", default=FROM_CLASS, lo=0.0, hi=10.0, unit="s"),
    ),
    events.EventRules,
    "Lift-off, slip, centre of pressure at the edge and fall detection (see posturob_mj.experiments.events)",
)


# ---- initial posture --------------------------------------------------------------------------------
_INITIAL = Table(
    (
        Key("theta2", units=_ANGLE, default=0.0, hi=60 * _DEG, absolute=True, doc="ankle angle"),
        Key("theta3", units=_ANGLE, default=0.0, hi=60 * _DEG, absolute=True, doc="hip angle"),
        Key("theta2_dot", units=_RATE, default=0.0, hi=500 * _DEG, absolute=True, doc="ankle rate"),
        Key("theta3_dot", units=_RATE, default=0.0, hi=500 * _DEG, absolute=True, doc="hip rate"),
    ),
    None,
    "The initial posture (all 0: upright, at rest)",
    lambda v, t, ctx: (v["theta2"], v["theta3"], v["theta2_dot"], v["theta3_dot"]),
)


# ---- parameters -------------------------------------------------------------------------------------
#: Smallest values of some parameters a file may set, and why: lengths that shape the model's bodies. A
#: leg of 1e-9 m is a typo in units, and MuJoCo cannot even build its geom (its ends coincide).
PARAMETER_MINIMA: Mapping[str, tuple[float, str]] = MappingProxyType(
    {
        "L1": (1e-3, "the ankle's height above the sole: the foot's geoms; a foot under 1 mm is no foot"),
        "L2": (1e-3, "the leg's length, ankle to hip: the leg's geom; a leg under 1 mm is no leg"),
    }
)


def _read_parameters(data: Any, ctx: Context) -> Parameters:
    where = ctx.where
    p = {} if data is None else data
    if not isinstance(p, dict):
        raise ValueError(f"{where}: parameters: expected a table of Parameters fields, got {_show(p)}")
    names = [f.name for f in dataclasses.fields(Parameters)]
    for key in p:
        if key not in names:
            raise ValueError(
                f"{where}: parameters.{key_name(key)}: unknown parameter; expected one of "
                f"{', '.join(sorted(names))}"
            )
    for key, v in p.items():  # the models' arithmetic overflows on absurd magnitudes
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if number and not (_finite(v) and abs(v) <= MAX_PARAMETER):
            raise ValueError(
                f"{where}: parameters.{key_name(key)}: expected a finite number within "
                f"+-{MAX_PARAMETER:g} (SI), got {_show(v)}"
            )
    params = Parameters.from_dict(p, where=f"{where}: parameters.")
    for key, (least, why) in PARAMETER_MINIMA.items():
        if key in p and getattr(params, key) < least:
            raise ValueError(
                f"{where}: parameters.{key}: expected at least {least:g} [{FIELD_UNITS[key]}] ({why}), "
                f"got {_show(p[key])}"
            )
    return params


def _parameters_json() -> dict:
    docs = param_docs(Parameters)
    props = {}
    for f in dataclasses.fields(Parameters):
        props[f.name] = {
            "type": "number",
            "minimum": PARAMETER_MINIMA[f.name][0] if f.name in PARAMETER_MINIMA else -MAX_PARAMETER,
            "maximum": MAX_PARAMETER,
            "default": f.default,
            "description": f"{docs.get(f.name, f.name)} [{FIELD_UNITS[f.name]}]".replace(
                f"[{FIELD_UNITS[f.name]}] [", "["
            ),
        }
    return {
        "type": "object",
        "description": "Fields of posturob_mj.physics.parameters.Parameters (SI) [the document's values]",
        "properties": props,
        "additionalProperties": False,
    }


def _parameters_rows() -> list[str]:
    docs = param_docs(Parameters)
    rows = []
    for f in dataclasses.fields(Parameters):
        least = f" >= {PARAMETER_MINIMA[f.name][0]:g}" if f.name in PARAMETER_MINIMA else ""
        kind = f"number{least} [{FIELD_UNITS[f.name]}]"
        rows.append(f"| `{f.name}` | {kind} | `{f.default:g}` | {docs.get(f.name, '')} |")
    return rows


# ---- the robot ----------------------------------------------------------------------------------------
def _read_robot(data: Any, ctx: Context) -> robot_model.Robot:
    return robot_model.robot_from_dict({} if data is None else data, f"{ctx.where}: robot")


_ROBOT_PARTS = {
    "muscles": robot_model.Muscles,
    "friction": robot_model.Friction,
    "stops": robot_model.Stops,
}


def _json_of(value: Any) -> dict:
    if isinstance(value, tuple):
        return {"type": "array", "items": {"type": "number"}, "minItems": len(value), "maxItems": len(value)}
    return {"type": "number"}


def _robot_json() -> dict:
    props: dict[str, Any] = {
        "preset": {
            "enum": sorted(robot_model.PRESETS),
            "default": "ideal",
            "description": "ideal: the document's robot; posturob2: the robot as built",
        }
    }
    for part, cls in _ROBOT_PARTS.items():
        fields = {f.name: _json_of(getattr(cls(), f.name)) for f in dataclasses.fields(cls)}
        props[part] = {
            "anyOf": [
                {"type": "object", "properties": fields, "additionalProperties": False},
                {"const": False},
            ],
            "description": f"numbers of the preset's {part} to replace, or false to turn them off",
        }
    channel = {
        "type": "object",
        "properties": {
            f.name: {"type": "number", "minimum": 0} for f in dataclasses.fields(robot_model.SensorChannel)
        },
        "additionalProperties": False,
    }
    channel["properties"]["bias"] = {"type": "number"}
    props["sensors"] = {
        "type": "object",
        "properties": {
            "seed": {"type": "integer", "minimum": 0},
            "enabled": {"type": "boolean"},
            **{name: channel for name in robot_model.SENSOR_CHANNELS},
        },
        "additionalProperties": False,
        "description": "the noise seed, enabled = false, and per channel its model",
    }
    return {
        "type": "object",
        "properties": props,
        "additionalProperties": False,
        "description": "The robot: the document's ideal one, or the robot as built (docs/robot.md)",
    }


def _robot_rows() -> list[str]:
    parts = "; ".join(
        f"`{part}` ({', '.join(f'`{f.name}`' for f in dataclasses.fields(cls))})"
        for part, cls in _ROBOT_PARTS.items()
    )
    channel = ", ".join(f"`{f.name}`" for f in dataclasses.fields(robot_model.SensorChannel))
    channels = ", ".join(f"`{c}`" for c in robot_model.SENSOR_CHANNELS)
    text = (
        '`preset = "ideal"` (default: ideal torques, no friction, stops or sensor models; every earlier '
        'result) or `"posturob2"` (the robot as built: pneumatic muscle pairs, joint friction, joint '
        "stops and body contacts, sensor models; posturob_mj.physics.robot). Sub-tables replace numbers "
        f"of the preset, or turn a part off with `false`: {parts}. `[robot.sensors]`: `seed`, "
        f"`enabled = false`, and per channel ({channels}) a table of {channel}. Every assumed number of "
        "the preset, with its source: docs/robot.md."
    )
    return [text]


# ---- the top level ----------------------------------------------------------------------------------
TOP_DEFAULT_VARIANT = "physics"
TOP_DEFAULT_INTEGRATOR = "RK4"


def _steps_ok(v: dict, t: _Table) -> None:
    dt, duration = v["dt_s"], v["duration_s"]
    n = round(duration / dt)
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise t.error("duration_s", f"a whole number of steps of dt_s = {dt:g} s", t.data["duration_s"])
    if n > MAX_STEPS:
        raise t.error("duration_s", f"at most {MAX_STEPS} steps of dt_s = {dt:g} s", t.data["duration_s"])


#: The keys of the top level (the file's own: no class gives their defaults).
TOP = Table(
    (
        Key(
            "name",
            "string",
            default=None,
            pattern=NAME_PATTERN,
            expected="a name of letters, digits, '_', '-', '.' (a folder name)",
            doc="results go to results/<name>/ [the file's name]",
        ),
        Key(
            "description",
            "string",
            default="",
            pattern=re.compile(r"[^\n\r]{0,300}"),
            expected="one line of text (at most 300 characters)",
            doc="one line, shown by `posturob-mj list`",
        ),
        Key("dt_s", default=1e-3, lo=DT_RANGE_S[0], hi=DT_RANGE_S[1], unit="s", doc="time step"),
        Key(
            "duration_s",
            lo=0.0,
            lo_open=True,
            hi=MAX_DURATION_S,
            unit="s",
            doc="length of the run",
            bound_doc=f"a whole number of steps, at most {MAX_STEPS}",
        ),
        Key(
            "engine",
            "string",
            default="mujoco",
            choices=ENGINES,
            doc="MuJoCo, the analytic model, or both (MuJoCo cross-checked by the model)",
        ),
        Key(
            "foot",
            "string",
            default=None,
            choices=FOOT_MODES,
            doc="MuJoCo's foot: standing on the platform (can lift and slip) or welded to it "
            "[contact; rigid for the analytic engine, its only mode]",
        ),
        Key(
            "integrator",
            "string",
            default=None,
            choices=INTEGRATORS,
            doc="MuJoCo's integrator (engines mujoco and both; the analytic model takes RK4 steps) "
            "[RK4 for the rigid foot, Euler for the contact foot]",
        ),
        Key(
            "variant",
            "string",
            default=TOP_DEFAULT_VARIANT,
            choices=analytic.VARIANTS,
            doc="the analytic model's equations: ours, or the document's S-function literally "
            "(engines analytic and both)",
        ),
    ),
    None,
    "The run",
)


def _read_top(data: dict, ctx: Context, name: str | None) -> dict:
    t = _Table(data, "", ctx.where)
    v: dict = {}
    for key in TOP.keys:  # dt_s before duration_s, whose "whole number of steps" needs it
        v[key.name] = key.read(t, ctx, v, key.default)
        if key.name == "duration_s":
            _steps_ok(v, t)
    if v["name"] is None:
        v["name"] = name or "scenario"
        if not NAME_PATTERN.fullmatch(v["name"]):
            raise ValueError(
                f"{ctx.where}: name: expected a name of letters, digits, '_', '-', '.' (it names "
                f"the results folder), got {_show(v['name'])}; add a name key"
            )
    if v["engine"] == "mujoco" and v["variant"] != TOP_DEFAULT_VARIANT:
        raise ValueError(
            f"{ctx.where}: variant: chooses the analytic model's equations, which engine 'mujoco' does not "
            f"use; remove it, or use engine 'analytic' or 'both', got {v['variant']!r}"
        )
    if v["engine"] == "analytic" and v["integrator"] not in (None, TOP_DEFAULT_INTEGRATOR):
        raise ValueError(
            f"{ctx.where}: integrator: chooses MuJoCo's integrator, which engine 'analytic' does not use (it "
            f"takes RK4 steps); remove it, or use engine 'mujoco' or 'both', got {v['integrator']!r}"
        )
    if v["engine"] == "analytic":
        if v["foot"] not in (None, "rigid"):
            raise ValueError(
                f"{ctx.where}: foot: the analytic engine's foot is rigid; expected 'rigid' "
                f"(or no foot key), got {v['foot']!r}"
            )
        v["foot"] = "rigid"
    elif v["foot"] is None:
        v["foot"] = "contact"
    if v["integrator"] is None:
        v["integrator"] = mujoco_engine.DEFAULT_INTEGRATOR[v["foot"]]
    return v


# ---- sections ---------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Section:
    """A top-level table of the file: how it is read and how it is documented.

    Parameters
    ----------
    read : callable
        ``read(data, ctx) -> value``; ``data`` is the table as parsed, or None if the file has none.
        The value goes to ``ctx.values[<section name>]`` for the sections after it.
    json : callable
        ``json() -> dict``: the table's JSON Schema.
    rows : callable
        ``rows() -> list of str``: markdown rows (key, type, default, meaning), or a whole text.
    doc : str
        One line.
    """

    read: Callable[[Any, Context], Any]
    json: Callable[[], dict]
    rows: Callable[[], list[str]]
    doc: str


def _table_section(table: Table, path: str) -> Section:
    def read(data, ctx):
        t = _Table({} if data is None else data, path, ctx.where)
        t.allow(table.names())
        return table.make(table.read_values(t, ctx), t, ctx)

    def js():
        s = table.json()
        s["description"] = table.doc
        return s

    return Section(read, js, table.rows, table.doc)


def _stimulus_rows() -> list[str]:
    return ["(see [Stimuli](#stimuli))"]


def _controller_rows() -> list[str]:
    return ["(see [Controllers](#controllers))"]


#: The file's sections, read in this order (a later one may use an earlier one's value: events read
#: the parameters). One entry adds a section; the reader of a file that leaves one out is given a
#: mapping without it.
SECTIONS: Mapping[str, Section] = MappingProxyType(
    {
        "parameters": Section(
            _read_parameters,
            _parameters_json,
            _parameters_rows,
            "Fields of posturob_mj.physics.parameters.Parameters (SI) [the document's values]",
        ),
        "robot": Section(_read_robot, _robot_json, _robot_rows, "The robot [the document's ideal robot]"),
        "initial": _table_section(_INITIAL, "initial"),
        "stimulus": Section(
            _read_stimulus,
            _stimulus_json,
            _stimulus_rows,
            "Platform tilt, platform translation and the push on the torso",
        ),
        "controller": Section(
            _read_controller,
            _controller_json,
            _controller_rows,
            'The controller [type = "joint_pd" with its defaults]',
        ),
        "events": _table_section(_EVENTS, "events"),
        "outputs": _table_section(_OUTPUTS, "outputs"),
    }
)


def read_sections(
    data: dict,
    *,
    where: str,
    name: str | None = None,
    base_dir: str | Path = ".",
    sections: Mapping[str, Section] = SECTIONS,
) -> dict:
    """Read a parsed file: ``{"": the top-level keys' values, <section>: its value, ...}``.

    Every key is checked (unknown keys and sections included); ``sections`` is the mapping of the
    sections the file may have (a section not in it is an unknown key).
    """
    ctx = Context(where, Path(base_dir))
    t = _Table(data, "", where)
    t.allow(TOP.names() + list(sections))
    ctx.values[""] = _read_top(data, ctx, name)
    for key, section in sections.items():
        ctx.values[key] = section.read(data.get(key), ctx)
    return ctx.values


# ---- generated documents ----------------------------------------------------------------------------
def json_schema(sections: Mapping[str, Section] = SECTIONS) -> dict:
    """A JSON Schema (draft 07) of the experiment file, for editors."""
    s = TOP.json()
    s["properties"].update({k: sec.json() for k, sec in sections.items()})
    mujoco = {"anyOf": [{"not": {"required": ["engine"]}}, {"properties": {"engine": {"const": "mujoco"}}}]}
    s["allOf"] = [  # the checks of _read_top that tie two keys
        {"if": mujoco, "then": {"properties": {"variant": {"const": TOP_DEFAULT_VARIANT}}}},
        {
            "if": {"properties": {"engine": {"const": "analytic"}}, "required": ["engine"]},
            "then": {
                "properties": {"foot": {"const": "rigid"}, "integrator": {"const": TOP_DEFAULT_INTEGRATOR}}
            },
        },
    ]
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": "posturob-mj experiment file",
        "description": "One scripted platform-perturbation run of PostuRob II (TOML). Generated from "
        "posturob_mj/experiments/schema.py by `posturob-mj schema`; do not edit.",
        **s,
    }


def json_text() -> str:
    """:func:`json_schema` as the committed file holds it."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


_INTRO = """\
# Experiment files: every key

<!-- Generated from posturob_mj/experiments/schema.py by `posturob-mj schema --markdown`; do not edit. -->

An experiment file (TOML) describes one scripted platform-perturbation run. Units are in the key names
and converted to SI on reading: `_deg`/`_rad` (angles), `_s`, `_hz`, `_m`/`_mm`, `_N`, `_deg_s`/`_rad_s`
(rates). Where a quantity may be given in two units (`amplitude_deg | amplitude_rad`), give exactly one.
Defaults are shown in the key's first unit. Every problem (unknown key, wrong type, NaN, out of range,
missing required key, invalid TOML) is one line naming the file and the key path, saying what was
expected:

    scenarios/x.toml: stimulus.tilt[1].amplitude_deg: expected a finite number from -45 to 45 [deg], got 'abc'

Editors that read JSON Schema (for TOML: taplo / Even Better TOML) check and complete these files with
[`experiment-file.schema.json`](experiment-file.schema.json): put `#:schema ./experiment-file.schema.json`
(its path) on the first line of a file, or associate `*.toml` under `scenarios/` with it in the editor's
settings. `posturob-mj schema` prints it.

Checks that tie keys together (the tables below give each key's own range):

* `duration_s` is a whole number of steps of `dt_s`; `com.csv` needs `dt_s` to divide 0.01 s;
* `foot` and `integrator` are MuJoCo's: with engine `analytic` the foot is rigid and the integrator RK4
  (any other value is refused); `variant` is the analytic model's: with engine `mujoco` only `"physics"`
  (the default) is accepted;
* each stimulus channel's command, its waveforms added, stays within the channel's limit at every step;
* delays set in `[controller]` are shorter than the run; gains are >= 0;
* a profile's value column is not its time column.
"""


def markdown(sections: Mapping[str, Section] = SECTIONS) -> str:
    """The reference of every key (``docs/experiment-files.md``)."""
    out = [_INTRO, "## The run (top level)", "", *_ROW_HEAD, *TOP.rows(), ""]
    for key, sec in sections.items():
        rows = sec.rows()
        out += [f"## `[{key}]`", "", sec.doc, ""]
        if rows and rows[0].startswith("|"):
            out += [*_ROW_HEAD, *rows, ""]
        else:
            out += [*rows, ""]
    out += [
        "## Stimuli",
        "",
        "`[stimulus.tilt]`, `[stimulus.translation]`, `[stimulus.push]`: one waveform table, or an array "
        "of tables (`[[stimulus.push]]`, at most 100) whose waveforms add. The channel's amount keys are "
        + ", ".join(f"{ch}: " + " \\| ".join(f"`amplitude_{u}`" for u in CHANNELS[ch][0]) for ch in CHANNELS)
        + ". Each channel's command, its waveforms added, is bounded at every step of the run (tilt "
        "45 deg, translation 2 m, push 5000 N) to keep a typo from running. Times are in s from the "
        "start of the run.",
        "",
    ]
    for kind, w in WAVEFORMS.items():
        chans = "all channels" if len(w.channels) == len(CHANNELS) else ", ".join(w.channels) + " only"
        out += [f'### `type = "{kind}"` ({chans})', "", w.summary(), ""]
        units = CHANNELS[w.channels[0]][0] if len(w.channels) == 1 else None
        rows = Table(w.keys, w.cls, w.doc, w.build).rows(units)
        out += [*_ROW_HEAD, *rows, ""]
    out += [
        "## Controllers",
        "",
        "`[controller] type = \"...\"`; the table's other keys are the class's constructor arguments, "
        "with its defaults. Delays set in the file (`sensory_delay_s` + `motor_delay_s`) must be shorter "
        "than the run.",
        "",
    ]
    for kind, entry in CONTROLLERS.items():
        first = (inspect.getdoc(entry.cls) or "").split("\n")[0]
        out += [f'### `type = "{kind}"` ({entry.cls.__module__}.{entry.cls.__name__})', "", first, ""]
        if entry.note:
            out += [entry.note, ""]
        rows = entry.table().rows()
        out += [*_ROW_HEAD, *rows, ""] if rows else ["No other keys.", ""]
    return "\n".join(out).rstrip() + "\n"

r"""Experiment files: one TOML file describes one scripted platform-perturbation run.

A scenario says how long to run, on which engine, with which robot, controller and stimuli, what counts
as a fall and which files to write. :meth:`Scenario.from_toml` reads one, :meth:`Scenario.run` runs it and
returns a :class:`RunResult` (the trajectory record, and for a cross-checked run both records and their
differences); :mod:`posturob_mj.experiments.results` turns that into files.

The schema (every key; defaults in brackets)
--------------------------------------------
Units are in the key names and converted to SI on reading: ``_deg``/``_rad`` (angles), ``_s``, ``_hz``,
``_m``/``_mm``, ``_N``, ``_deg_s``/``_rad_s`` (rates). Where a quantity may be given in two units, give
exactly one of the two keys.

.. code-block:: toml

    name = "tilt_prts"             # [file name] results go to results/<name>/
    description = "one line"       # [""] shown by `posturob-mj list`
    duration_s = 64.0              # required, 0 < duration_s <= 3600, a whole number of steps
    dt_s = 0.001                   # [0.001] 1e-5 .. 0.01
    engine = "mujoco"              # ["mujoco"] | "analytic" | "both" (MuJoCo cross-checked by the model)
    foot = "contact"               # ["contact" for mujoco and both; "rigid" for analytic, its only mode]
    integrator = "RK4"             # ["RK4"] MuJoCo's integrator (RK4 | implicitfast | Euler | implicit)
    variant = "physics"            # ["physics"] | "seed" (the analytic model's equations)

    [parameters]                   # fields of posturob_mj.Parameters [the document's values]
    m3 = 40.0

    [initial]                      # initial posture [all 0]
    theta2_deg = 0.0               # or theta2_rad; |angle| <= 60 deg
    theta3_deg = 0.0
    theta2_dot_deg_s = 0.0         # or theta2_dot_rad_s; |rate| <= 500 deg/s
    theta3_dot_deg_s = 0.0

    [stimulus.tilt]                # channels tilt (deg | rad), translation (m | mm), push (N)
    type = "prts"                  # a waveform of posturob_mj.stimuli.waveforms, see below
    preset = "comtest"
    amplitude_deg = 1.0
    cycles = 3
    t0_s = 1.985

    [controller]                   # [type = "joint_pd" with its defaults]
    type = "joint_pd"              # a key of CONTROLLERS; the other keys are the class's arguments
    kp = [800.0, 400.0]            # N m/rad (ankle, hip)
    kd = [200.0, 60.0]             # N m s/rad

    [events]                       # see posturob_mj.experiments.events
    stop_on_fall = true            # [true] truncate stop_margin_s after a fall
    stop_margin_s = 0.5            # [0.5]
    fall_com_angle_deg = 15.0      # [15]
    fall_foot_pitch_deg = 15.0     # [15]
    slip_m = 0.005                 # [0.005]
    slip_speed_m_s = 0.05          # [0.05]
    slip_window_s = 0.02           # [0.02]
    cop_margin_m = 0.005           # [0.005] at most Df and Db
    min_duration_s = 0.005         # [0.005]

    [outputs]
    trajectory = true              # [true] trajectory.npz (and trajectory_analytic.npz for "both")
    decimation = 1                 # [1] keep every n-th sample in the .npz files
    com_csv = true                 # [true] com.csv for COMTEST, at its 100 Hz (dt_s must divide 0.01 s)
    comtest_start_s = 0.0          # [0] simulation time of com.csv's first row
    comtest_input = "none"         # ["none"] | "tilt" (deg) | "translation" (m): an input column, as
                                   # COMTEST's sine analysis needs

Waveforms (``A`` is the channel's amount key: ``amplitude_deg``/``amplitude_rad`` for tilt,
``amplitude_m``/``amplitude_mm`` for translation, ``amplitude_N`` for push; times in s, >= 0):

================  ========================================================================================
type              keys [defaults]
================  ========================================================================================
step              A, t0_s [0], rise_s [0.1]
ramp              A, duration_s, t0_s [0], edge_s [0.1]
sine              A (zero to peak), freq_hz (<= 0.1 / dt_s), phase_deg | phase_rad [0], t0_s [0],
                  fade_s [0]
sum_of_sines      amplitudes_* (a list), freqs_hz, phases_deg | phases_rad [0], t0_s [0], fade_s [0]
raised_cosine     A (final displacement), duration_s, t0_s [0]
prts              A (peak to peak, non-zero; negative flips the sequence), cycles [1], t0_s [0],
                  edge_s [0.05], preset ("comtest" | "peterka"; or none and then:) n_stages [4],
                  state_s [0.25], start_s [0], feedback, seed
profile           file (CSV, relative to the scenario file), unit (the channel's units), column,
                  time_column [0]
push_pulse        push only: amplitude_N, duration_s, t0_s [0]
pulse_train       push only: amplitude_N, period_s, duration_s, count [1], t0_s [0]
================  ========================================================================================

A channel may also be an array of tables (``[[stimulus.push]]``): the waveforms add. Each channel's
amplitude is bounded (tilt 45 deg, translation 2 m, push 5000 N) to keep a typo from running.

Errors
------
Every problem (unknown key, wrong type, NaN, out of range, missing required key, invalid TOML) raises
``ValueError`` with one line naming the file and the key path and saying what was expected::

    scenarios/x.toml: stimulus.tilt.amplitude_deg: expected a finite number, got 'abc'

Running
-------
:meth:`Scenario.run` builds the disturbance, a fresh controller, and runs the engine(s):

* ``mujoco``: :class:`posturob_mj.simulation.mujoco_engine.Engine` (a joint PD without delays runs inside
  MuJoCo).
  Any MuJoCo warning fails the run as a divergence: MuJoCo resets a NaN or huge state and carries on
  (a silent restart), and warns of a near-singular inertia or a full contact buffer the same way.
  The warnings are collected, not printed, so the error stays one line.
* ``analytic``: :func:`posturob_mj.simulation.analytic_engine.simulate` (rigid foot).
* ``both``: MuJoCo, then the analytic model driven by the platform motion MuJoCo realized
  (:func:`posturob_mj.simulation.analytic_engine.platform_from_samples`);
  :func:`posturob_mj.simulation.crosscheck.compare`
  gives the maximum and RMS difference of every output over the samples both records have.

Events are detected after the run and the record truncated after a fall
(:mod:`posturob_mj.experiments.events`).
A state that diverges raises :class:`~posturob_mj.simulation.trajectory.DivergenceError` with its time,
except when
``stop_on_fall`` is set and the run fell first: then the run is repeated up to the step before the
divergence, and its record, truncated after the fall, is the result (``meta["diverged_at_s"]`` says so).
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import re
import time
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from posturob_mj.control.controllers import Controller, IndependentChannel, JointPD, ZeroTorque
from posturob_mj.experiments import events
from posturob_mj.physics import analytic
from posturob_mj.physics.parameters import Parameters
from posturob_mj.simulation import analytic_engine as analytic_sim
from posturob_mj.simulation import crosscheck
from posturob_mj.simulation import mujoco_engine as mujoco_sim
from posturob_mj.simulation.trajectory import DivergenceError, Trajectory
from posturob_mj.stimuli import waveforms as stimuli
from posturob_mj.stimuli.disturbance import Disturbance

__all__ = [
    "Scenario",
    "ControllerSpec",
    "OutputSpec",
    "RunResult",
    "CONTROLLERS",
    "ENGINES",
    "FOOT_MODES",
    "CHANNELS",
    "WAVEFORMS",
    "SCENARIO_DIR",
    "shipped",
    "resolve",
]

#: The shipped experiment files (``posturob-mj list``), at the top of the source tree.
SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"

#: Controllers a scenario can name, ``[controller] type = "..."``. The table's other keys are the
#: class's constructor arguments, checked against their defaults' types. One line adds a controller.
CONTROLLERS: Mapping[str, Callable[..., Controller]] = MappingProxyType(
    {
        "joint_pd": JointPD,
        "independent_channel": IndependentChannel,
        "zero_torque": ZeroTorque,
    }
)

ENGINES = ("mujoco", "analytic", "both")
FOOT_MODES = mujoco_sim.FOOT_MODES
INTEGRATORS = ("RK4", "implicitfast", "Euler", "implicit")

_DEG = math.pi / 180.0
#: Stimulus channels: the units their amounts may be given in (suffix -> factor to SI), and the largest
#: amplitude accepted [SI].
CHANNELS: Mapping[str, tuple[Mapping[str, float], float]] = MappingProxyType(
    {
        "tilt": ({"deg": _DEG, "rad": 1.0}, 45.0 * _DEG),
        "translation": ({"m": 1.0, "mm": 1e-3}, 2.0),
        "push": ({"N": 1.0}, 5000.0),
    }
)

_MAX_DURATION_S = 3600.0
_MAX_PARAMETER = 1e6  # |a parameter| in SI: beyond it the models' arithmetic overflows
_MAX_STEPS = 4_000_000
_DT_RANGE = (1e-5, 0.01)
_MAX_TIME_S = 3600.0
_COMTEST_DT_S = 0.01  # COMTEST reads every file as 100 Hz
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
_REQUIRED = object()


# ---- reading one table ------------------------------------------------------------------------------
def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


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
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str, expected: str, value: Any = _REQUIRED) -> ValueError:
        got = "but it is missing" if value is _REQUIRED else f"got {_show(value)}"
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

    def raw(self, key: str, default: Any = _REQUIRED, expected: str = "a value") -> Any:
        if key not in self.data:
            if default is _REQUIRED:
                raise self.error(key, expected)
            return default
        return self.data[key]

    def absent(self, key: str, default: Any, expected: str) -> bool:
        """True if ``key`` is not given and has a default; raise if it is required."""
        if key in self.data:
            return False
        if default is _REQUIRED:
            raise self.error(key, expected)
        return True

    def number(
        self,
        key: str,
        default: Any = _REQUIRED,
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

    def integer(self, key: str, default: Any = _REQUIRED, *, lo: int, hi: int) -> int:
        expected = f"an integer from {lo} to {hi}"
        if self.absent(key, default, expected):
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise self.error(key, expected, v)
        return v

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        if self.absent(key, default, "true or false"):
            return default
        v = self.data[key]
        if not isinstance(v, bool):
            raise self.error(key, "true or false", v)
        return v

    def string(
        self, key: str, default: Any = _REQUIRED, *, choices=None, pattern=None, expected: str = "a string"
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
        default: Any = _REQUIRED,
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
        v = self.raw(key, _REQUIRED, expected)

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

    def integers(self, key: str, default: Any = _REQUIRED, *, allowed, length: int) -> tuple[int, ...]:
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
        self, base: str, units: Mapping[str, float], default: Any = _REQUIRED, *, many: bool = False, **bounds
    ) -> Any:
        keys = [k for k in self.unit_keys(base, units) if k in self.data]
        if len(keys) > 1:
            raise ValueError(f"{self.where}: {self.key(keys[1])}: give one of {', '.join(keys)}, not both")
        if not keys:
            if default is not _REQUIRED:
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


# ---- stimuli --------------------------------------------------------------------------------------
_MIN_SPAN_S = 1e-6  # shortest rise, fade, edge or pulse (a shorter one is a typo, and its
# derivatives overflow)


def _times(t: _Table, key: str, default: Any = _REQUIRED, *, positive: bool) -> float:
    """A time [s]: a start (``positive=False``: >= 0) or a span (> 0, or 0 where it may be off)."""
    if positive:
        return t.number(key, default, lo=_MIN_SPAN_S, hi=_MAX_TIME_S, unit="s")
    v = t.number(key, default, lo=0.0, hi=_MAX_TIME_S, unit="s")
    if key != "t0_s" and 0.0 < v < _MIN_SPAN_S:
        raise t.error(key, f"0 or at least {_MIN_SPAN_S:g} [s]", t.data[key])
    return v


def _w_step(t, units, limit, ctx):
    return stimuli.Step(
        t.amount("amplitude", units, hi=limit, absolute=True),
        _times(t, "t0_s", 0.0, positive=False),
        _times(t, "rise_s", 0.1, positive=True),
    )


def _w_ramp(t, units, limit, ctx):
    return stimuli.Ramp(
        t.amount("amplitude", units, hi=limit, absolute=True),
        _times(t, "t0_s", 0.0, positive=False),
        _times(t, "duration_s", positive=True),
        _times(t, "edge_s", 0.1, positive=True),
    )


def _freq(t, key, ctx, many=False):
    hi = 0.1 / ctx["dt_s"]  # ten samples per period at least
    if many:
        return t.numbers(key, lo=0.0, lo_open=True, hi=hi, unit="Hz")
    return t.number(
        key, lo=0.0, lo_open=True, hi=hi, unit=f"Hz; 10 samples a period at dt_s = {ctx['dt_s']:g}"
    )


_PHASE = {"deg": _DEG, "rad": 1.0}


def _w_sine(t, units, limit, ctx):
    return stimuli.Sine(
        t.amount("amplitude", units, hi=limit, absolute=True),
        _freq(t, "freq_hz", ctx),
        t.amount("phase", _PHASE, 0.0, hi=1e3, absolute=True),
        _times(t, "t0_s", 0.0, positive=False),
        _times(t, "fade_s", 0.0, positive=False),
    )


def _w_sum_of_sines(t, units, limit, ctx):
    amps = t.amount("amplitudes", units, many=True, hi=limit, absolute=True)
    freqs = _freq(t, "freqs_hz", ctx, many=True)
    phases = t.amount("phases", _PHASE, None, many=True, hi=1e3, absolute=True)
    for key, values in (("freqs_hz", freqs), ("phases", phases)):
        if values is not None and len(values) != len(amps):
            name = key if key == "freqs_hz" else next(k for k in t.unit_keys(key, _PHASE) if t.has(k))
            raise t.error(name, f"a list as long as the amplitudes ({len(amps)})", t.data[name])
    return stimuli.SumOfSines(
        amps, freqs, phases, _times(t, "t0_s", 0.0, positive=False), _times(t, "fade_s", 0.0, positive=False)
    )


def _w_raised_cosine(t, units, limit, ctx):
    return stimuli.RaisedCosine(
        t.amount("amplitude", units, hi=limit, absolute=True),
        _times(t, "duration_s", positive=True),
        _times(t, "t0_s", 0.0, positive=False),
    )


_PRESETS = ("comtest", "peterka")
_PRTS_REGISTER_KEYS = ("n_stages", "state_s", "start_s", "feedback", "seed")


def _w_prts(t, units, limit, ctx):
    amp = t.amount("amplitude", units, hi=limit, lo=0.0, lo_open=True, absolute=True)
    cycles = t.integer("cycles", 1, lo=1, hi=1000)
    t0 = _times(t, "t0_s", 0.0, positive=False)
    edge = _times(t, "edge_s", 0.05, positive=False)  # PRTS checks it against the states
    preset = t.string("preset", None, choices=_PRESETS) if t.has("preset") else None
    if preset is not None:
        for key in _PRTS_REGISTER_KEYS:
            if t.has(key):
                raise ValueError(
                    f"{t.where}: {t.key(key)}: fixed by preset = {preset!r}; remove it or remove the preset"
                )
        make = stimuli.PRTS.comtest if preset == "comtest" else stimuli.PRTS.peterka
        s = make(abs(amp), cycles=cycles, t0=t0, edge_s=edge)
    else:
        n = t.integer("n_stages", 4, lo=2, hi=12)
        if cycles * (3**n - 1) > 1_000_000:
            raise t.error(
                "cycles",
                f"at most {1_000_000 // (3**n - 1)} cycles of {3**n - 1} states (n_stages = {n})",
                cycles,
            )
        state = t.number("state_s", 0.25, lo=1e-3, hi=100.0, unit="s")
        start = t.number("start_s", 0.0, lo=0.0, hi=_MAX_TIME_S, unit="s")
        fb = t.integers("feedback", None, allowed=(-1, 0, 1, 2), length=n)
        seed = t.integers("seed", None, allowed=(0, 1, 2), length=n)
        if (fb is None) != (seed is None):
            missing = "seed" if seed is None else "feedback"
            raise t.error(missing, f"feedback and seed together ({n} digits each)")
        s = stimuli.PRTS(
            abs(amp),
            n_stages=n,
            cycles=cycles,
            t0=t0,
            edge_s=edge,
            state_s=state,
            start_s=start,
            feedback=fb,
            seed=seed,
        )
    return -s if amp < 0 else s


def _w_profile(t, units, limit, ctx):
    unit = t.string("unit", choices=tuple(units))
    file = t.string("file", expected="a CSV file name")
    col = t.raw("column", None)
    tcol = t.raw("time_column", 0)
    for key, v in (("column", col), ("time_column", tcol)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (str, int))):
            raise t.error(key, "a column name or a 0-based index", v)
    path = Path(file) if Path(file).is_absolute() else ctx["base_dir"] / file
    try:
        s = stimuli.Profile.from_csv(path, col, time_column=tcol, scale=units[unit])
    except ValueError as err:
        raise ValueError(f"{t.where}: {t.key('file')}: {err}") from None
    if np.max(np.abs(s.value)) > limit:
        raise t.error("file", f"samples within +-{limit / units[unit]:g} {unit}", file)
    return s


def _w_push_pulse(t, units, limit, ctx):
    return stimuli.PushPulse(
        t.amount("amplitude", units, hi=limit, absolute=True),
        _times(t, "t0_s", 0.0, positive=False),
        _times(t, "duration_s", positive=True),
    )


def _w_pulse_train(t, units, limit, ctx):
    amp = t.amount("amplitude", units, hi=limit, absolute=True)
    t0 = _times(t, "t0_s", 0.0, positive=False)
    dur = _times(t, "duration_s", positive=True)
    period = t.number("period_s", lo=dur, hi=_MAX_TIME_S, unit=f"s; at least duration_s = {dur:g}")
    return stimuli.PulseTrain(amp, t0, period, dur, t.integer("count", 1, lo=1, hi=100_000))


#: Waveform types: (reader, keys, channels). ``*`` in a key is the channel's unit suffix, ``@`` an
#: angle's (deg | rad).
WAVEFORMS: Mapping[str, tuple[Callable, tuple[str, ...], tuple[str, ...]]] = MappingProxyType(
    {
        "step": (_w_step, ("amplitude_*", "t0_s", "rise_s"), tuple(CHANNELS)),
        "ramp": (_w_ramp, ("amplitude_*", "t0_s", "duration_s", "edge_s"), tuple(CHANNELS)),
        "sine": (_w_sine, ("amplitude_*", "freq_hz", "phase_@", "t0_s", "fade_s"), tuple(CHANNELS)),
        "sum_of_sines": (
            _w_sum_of_sines,
            ("amplitudes_*", "freqs_hz", "phases_@", "t0_s", "fade_s"),
            tuple(CHANNELS),
        ),
        "raised_cosine": (_w_raised_cosine, ("amplitude_*", "duration_s", "t0_s"), tuple(CHANNELS)),
        "prts": (
            _w_prts,
            ("amplitude_*", "cycles", "t0_s", "edge_s", "preset") + _PRTS_REGISTER_KEYS,
            tuple(CHANNELS),
        ),
        "profile": (_w_profile, ("file", "unit", "column", "time_column"), tuple(CHANNELS)),
        "push_pulse": (_w_push_pulse, ("amplitude_*", "t0_s", "duration_s"), ("push",)),
        "pulse_train": (
            _w_pulse_train,
            ("amplitude_*", "t0_s", "period_s", "duration_s", "count"),
            ("push",),
        ),
    }
)


def _expand(keys, units) -> list[str]:
    out = []
    for k in keys:
        if k.endswith("_*"):
            out += [f"{k[:-2]}_{u}" for u in units]
        elif k.endswith("_@"):
            out += [f"{k[:-2]}_{u}" for u in _PHASE]
        else:
            out.append(k)
    return out


def _stimulus(data, path: str, channel: str, ctx) -> stimuli.Stimulus:
    t = _Table(data, path, ctx["where"])
    units, limit = CHANNELS[channel]
    kinds = [k for k, (_, _, chans) in WAVEFORMS.items() if channel in chans]
    kind = t.string("type", choices=kinds)
    reader, keys, _ = WAVEFORMS[kind]
    allowed = set(_expand(keys, units)) | {"type"}

    def hint(key: str) -> str | None:
        for k in keys:
            if k.endswith(("_*", "_@")) and key.startswith(k[:-1]):
                return f"wrong unit: {path} takes {' or '.join(_expand([k], units))}"
        return f"a {kind} takes {', '.join(sorted(allowed))}"

    t.allow(allowed, hint)
    try:
        return reader(t, units, limit, ctx)
    except ValueError as err:
        msg = str(err)
        if msg.startswith(ctx["where"] + ": "):
            raise
        raise ValueError(f"{ctx['where']}: {path}: {msg}") from None


def _channel(data, path: str, channel: str, ctx) -> stimuli.Stimulus:
    if isinstance(data, list):
        if not 1 <= len(data) <= 100:
            raise ValueError(f"{ctx['where']}: {path}: expected 1 to 100 waveforms, got {len(data)}")
        return stimuli.Sum(tuple(_stimulus(d, f"{path}.{i}", channel, ctx) for i, d in enumerate(data)))
    return _stimulus(data, path, channel, ctx)


# ---- controller -----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ControllerSpec:
    """A controller type (a key of :data:`CONTROLLERS`) and its constructor arguments (SI)."""

    type: str = "joint_pd"
    kwargs: Mapping[str, Any] = dataclasses.field(default_factory=lambda: MappingProxyType({}))

    def build(self) -> Controller:
        """A fresh controller (controllers keep state during a run, so every run builds its own)."""
        return CONTROLLERS[self.type](**self.kwargs)


def _controller(data, where: str, dt: float) -> ControllerSpec:
    if data is None:
        data = {"type": "joint_pd"}
    t = _Table(data, "controller", where)
    kind = t.string("type", choices=tuple(CONTROLLERS))
    cls = CONTROLLERS[kind]
    sig = {
        name: p
        for name, p in inspect.signature(cls).parameters.items()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and not name.startswith("_")
    }
    t.allow(set(sig) | {"type"}, lambda key: f"a {kind} takes {', '.join(sorted(set(sig) | {'type'}))}")
    kwargs = {}
    for name, p in sig.items():
        if name not in t.data:
            if p.default is inspect.Parameter.empty:
                raise t.error(name, "a value (required by this controller)")
            continue
        d = p.default
        if isinstance(d, bool):
            kwargs[name] = t.boolean(name)
        elif isinstance(d, int):
            kwargs[name] = t.integer(name, lo=-(10**9), hi=10**9)
        elif isinstance(d, float):
            kwargs[name] = t.number(name, lo=-1e9, hi=1e9, unit=_unit_of(name))
        elif isinstance(d, (tuple, list)):
            kwargs[name] = t.array(name)  # the class checks the shape
        elif isinstance(d, str):
            kwargs[name] = t.string(name)
        else:  # no usable default: a number, a list of numbers, a string or a bool
            v = t.data[name]
            if isinstance(v, list):
                kwargs[name] = t.array(name)
            elif isinstance(v, (str, bool)):
                kwargs[name] = v
            else:
                kwargs[name] = t.number(name)
    spec = ControllerSpec(kind, MappingProxyType(kwargs))
    try:
        c = spec.build()
        c.delay_samples(dt)
    except (ValueError, TypeError) as err:
        msg = str(err)
        head = msg.split(":", 1)[0]
        path = f"controller.{msg}" if head in sig else f"controller: {msg}"
        raise ValueError(f"{where}: {path}") from None
    return spec


def _unit_of(name: str) -> str:
    for suffix, unit in (
        ("_s", "s"),
        ("_deg", "deg"),
        ("_rad", "rad"),
        ("_hz", "Hz"),
        ("_m", "m"),
        ("_N", "N"),
    ):
        if name.endswith(suffix):
            return unit
    return ""


# ---- outputs --------------------------------------------------------------------------------------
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
        ``com.csv``, COMTEST's input, at 100 Hz.
    comtest_start_s : float
        Simulation time of ``com.csv``'s first row [s].
    comtest_input : {"none", "tilt", "translation"}
        Add an ``input`` column (the realized tilt [deg] or translation [m]), as COMTEST's sine
        analysis reads ``time,input,COM_x``.
    """

    trajectory: bool = True
    decimation: int = 1
    com_csv: bool = True
    comtest_start_s: float = 0.0
    comtest_input: str = "none"


def _outputs(data, where: str, duration: float, dt: float, n: int) -> OutputSpec:
    t = _Table({} if data is None else data, "outputs", where)
    t.allow(f.name for f in dataclasses.fields(OutputSpec))
    out = OutputSpec(
        trajectory=t.boolean("trajectory", True),
        decimation=t.integer("decimation", 1, lo=1, hi=n),
        com_csv=t.boolean("com_csv", True),
        comtest_start_s=t.number("comtest_start_s", 0.0, lo=0.0, hi=duration, unit="s"),
        comtest_input=t.string("comtest_input", "none", choices=("none", "tilt", "translation")),
    )
    if out.com_csv:
        ratio = _COMTEST_DT_S / dt
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ValueError(
                f"{where}: outputs.com_csv: COMTEST's 100 Hz needs dt_s to divide 0.01 s, "
                f"got dt_s = {dt:g}; set com_csv = false or change dt_s"
            )
        if t.has("comtest_start_s"):
            k = out.comtest_start_s / _COMTEST_DT_S
            if abs(k - round(k)) > 1e-6:
                raise t.error("comtest_start_s", "a multiple of 0.01 s", t.data["comtest_start_s"])
    return out


# ---- events ---------------------------------------------------------------------------------------
def _events(data, where: str, params: Parameters) -> events.EventRules:
    t = _Table({} if data is None else data, "events", where)
    t.allow(
        [
            "stop_on_fall",
            "stop_margin_s",
            "fall_com_angle_deg",
            "fall_foot_pitch_deg",
            "slip_m",
            "slip_speed_m_s",
            "slip_window_s",
            "cop_margin_m",
            "min_duration_s",
        ]
    )
    d = events.EventRules()
    rules = events.EventRules(
        stop_on_fall=t.boolean("stop_on_fall", d.stop_on_fall),
        stop_margin_s=t.number("stop_margin_s", d.stop_margin_s, lo=0.0, hi=_MAX_TIME_S, unit="s"),
        fall_com_angle_rad=t.number(
            "fall_com_angle_deg",
            d.fall_com_angle_rad,
            lo=0.0,
            lo_open=True,
            hi=90 * _DEG,
            unit="deg",
            scale=_DEG,
        ),
        fall_foot_pitch_rad=t.number(
            "fall_foot_pitch_deg",
            d.fall_foot_pitch_rad,
            lo=0.0,
            lo_open=True,
            hi=90 * _DEG,
            unit="deg",
            scale=_DEG,
        ),
        slip_m=t.number("slip_m", d.slip_m, lo=0.0, lo_open=True, hi=10.0, unit="m"),
        slip_speed_m_s=t.number(
            "slip_speed_m_s", d.slip_speed_m_s, lo=0.0, lo_open=True, hi=100.0, unit="m/s"
        ),
        slip_window_s=t.number("slip_window_s", d.slip_window_s, lo=0.0, lo_open=True, hi=10.0, unit="s"),
        cop_margin_m=t.number(
            "cop_margin_m",
            d.cop_margin_m,
            lo=0.0,
            hi=min(params.Df, params.Db),
            unit=f"m; less than Df = {params.Df:g} and Db = {params.Db:g}",
        ),
        min_duration_s=t.number("min_duration_s", d.min_duration_s, lo=0.0, hi=10.0, unit="s"),
    )
    return rules


# ---- the scenario ---------------------------------------------------------------------------------
_TOP_KEYS = (
    "name",
    "description",
    "duration_s",
    "dt_s",
    "engine",
    "foot",
    "integrator",
    "variant",
    "parameters",
    "initial",
    "stimulus",
    "controller",
    "events",
    "outputs",
)


def _freeze(d: Any) -> Any:
    """Deep, read-only copy of parsed TOML data."""
    if isinstance(d, dict):
        return MappingProxyType({k: _freeze(v) for k, v in d.items()})
    if isinstance(d, list):
        return tuple(_freeze(v) for v in d)
    return d


def _thaw(d: Any) -> Any:
    if isinstance(d, Mapping):
        return {k: _thaw(v) for k, v in d.items()}
    if isinstance(d, tuple):
        return [_thaw(v) for v in d]
    return copy.copy(d)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One experiment, as read from its file (SI units throughout).

    Parameters
    ----------
    name : str
        Results go to ``results/<name>/``.
    description : str
        One line.
    duration_s, dt_s : float
        Length of the run and step [s].
    engine : {"mujoco", "analytic", "both"}
    foot : {"contact", "rigid"}
        MuJoCo's foot mode (the analytic model's is always rigid).
    integrator : str
        MuJoCo's integrator.
    variant : {"physics", "seed"}
        The analytic model's equations.
    params : Parameters
    x0 : tuple of 4 float
        Initial ``[theta2, theta3, theta2_dot, theta3_dot]`` [rad, rad/s].
    disturbance : Disturbance
        Tilt [rad], translation [m], push [N].
    controller : ControllerSpec
    events : posturob_mj.experiments.events.EventRules
    outputs : OutputSpec
    source : str
        Where the scenario came from (a file name), for messages.
    data : Mapping
        The file's data as read (read-only), for :meth:`with_overrides` and the summary.
    base_dir : Path
        Directory that relative file names (a ``profile``'s CSV) are relative to.
    """

    name: str
    description: str
    duration_s: float
    dt_s: float
    engine: str
    foot: str
    integrator: str
    variant: str
    params: Parameters
    x0: tuple[float, float, float, float]
    disturbance: Disturbance
    controller: ControllerSpec
    events: events.EventRules
    outputs: OutputSpec
    source: str = "scenario"
    data: Mapping = dataclasses.field(default_factory=lambda: MappingProxyType({}), compare=False, repr=False)
    base_dir: Path = dataclasses.field(default=Path("."), compare=False, repr=False)

    # ---- reading ---------------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read an experiment file; any problem is one ``ValueError`` line naming the key."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such scenario file")
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"{path}: not valid TOML ({str(err).splitlines()[0]})") from None
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not valid TOML (not UTF-8 text)") from None
        return cls.from_dict(data, where=str(path), name=path.stem, base_dir=path.parent)

    @classmethod
    def from_dict(
        cls, d: Mapping, *, where: str = "scenario", name: str | None = None, base_dir: str | Path = "."
    ) -> Scenario:
        """Build from parsed TOML data (a mapping of the file's keys); ``where`` prefixes errors.

        ``name`` is used when the data has no ``name`` key (``from_toml`` passes the file's stem).
        """
        data = _thaw(d)
        t = _Table(data, "", where)
        t.allow(_TOP_KEYS)
        scen_name = t.string(
            "name",
            name or "scenario",
            pattern=_NAME,
            expected="a name of letters, digits, '_', '-', '.' (a folder name)",
        )
        if not _NAME.fullmatch(scen_name):
            raise ValueError(
                f"{where}: name: expected a name of letters, digits, '_', '-', '.' (it names "
                f"the results folder), got {_show(scen_name)}; add a name key"
            )
        description = t.string(
            "description",
            "",
            pattern=re.compile(r"[^\n\r]{0,300}"),
            expected="one line of text (at most 300 characters)",
        )
        dt = t.number("dt_s", 1e-3, lo=_DT_RANGE[0], hi=_DT_RANGE[1], unit="s")
        duration = t.number("duration_s", lo=0.0, lo_open=True, hi=_MAX_DURATION_S, unit="s")
        n = round(duration / dt)
        if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
            raise t.error("duration_s", f"a whole number of steps of dt_s = {dt:g} s", data["duration_s"])
        if n > _MAX_STEPS:
            raise t.error("duration_s", f"at most {_MAX_STEPS} steps of dt_s = {dt:g} s", data["duration_s"])
        engine = t.string("engine", "mujoco", choices=ENGINES)
        if engine == "analytic":
            foot = t.string("foot", "rigid", choices=FOOT_MODES)
            if foot != "rigid":
                raise ValueError(
                    f"{where}: foot: the analytic engine's foot is rigid; expected 'rigid' "
                    f"(or no foot key), got {foot!r}"
                )
        else:
            foot = t.string("foot", "contact", choices=FOOT_MODES)
        integrator = t.string("integrator", "RK4", choices=INTEGRATORS)
        variant = t.string("variant", "physics", choices=analytic.VARIANTS)

        p = data.get("parameters", {})
        if not isinstance(p, dict):
            raise t.error("parameters", "a table of Parameters fields", p)
        for key, v in p.items():  # the models' arithmetic overflows on absurd magnitudes
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            if number and not (_finite(v) and abs(v) <= _MAX_PARAMETER):
                raise ValueError(
                    f"{where}: parameters.{key}: expected a finite number within "
                    f"+-{_MAX_PARAMETER:g} (SI), got {_show(v)}"
                )
        params = Parameters.from_dict(p, where=f"{where}: parameters.")

        ti = _Table(data.get("initial", {}), "initial", where)
        angle, rate = {"deg": _DEG, "rad": 1.0}, {"deg_s": _DEG, "rad_s": 1.0}
        ti.allow(
            ti.unit_keys("theta2", angle)
            + ti.unit_keys("theta3", angle)
            + ti.unit_keys("theta2_dot", rate)
            + ti.unit_keys("theta3_dot", rate)
        )
        x0 = (
            ti.amount("theta2", angle, 0.0, hi=60 * _DEG, absolute=True),
            ti.amount("theta3", angle, 0.0, hi=60 * _DEG, absolute=True),
            ti.amount("theta2_dot", rate, 0.0, hi=500 * _DEG, absolute=True),
            ti.amount("theta3_dot", rate, 0.0, hi=500 * _DEG, absolute=True),
        )

        ctx = {"where": where, "dt_s": dt, "base_dir": Path(base_dir)}
        ts = _Table(data.get("stimulus", {}), "stimulus", where)
        ts.allow(CHANNELS)
        chans = {ch: _channel(ts.data[ch], f"stimulus.{ch}", ch, ctx) for ch in CHANNELS if ts.has(ch)}
        disturbance = Disturbance(**chans)

        controller = _controller(data.get("controller"), where, dt)
        rules = _events(data.get("events"), where, params)
        outputs = _outputs(data.get("outputs"), where, duration, dt, n + 1)
        return cls(
            name=scen_name,
            description=description,
            duration_s=duration,
            dt_s=dt,
            engine=engine,
            foot=foot,
            integrator=integrator,
            variant=variant,
            params=params,
            x0=x0,
            disturbance=disturbance,
            controller=controller,
            events=rules,
            outputs=outputs,
            source=where,
            data=_freeze(data),
            base_dir=Path(base_dir),
        )

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A copy with some keys set, by dotted key path into the file's tables.

        ``{"controller.kp": [900, 450], "stimulus.tilt.amplitude_deg": 2.0}``; a path through an
        array of tables takes an index (``"stimulus.push.1.amplitude_N"``); ``None`` removes a key.
        A key in another unit replaces the file's (``amplitude_rad`` replaces ``amplitude_deg``).
        Values are checked as in a file; errors name ``<source> (overrides)``.
        """
        data = _thaw(self.data)
        where = self.source if self.source.endswith("(overrides)") else f"{self.source} (overrides)"
        for dotted, value in overrides.items():
            parts = str(dotted).split(".")
            node: Any = data
            for i, part in enumerate(parts[:-1]):
                here = ".".join(parts[: i + 1])
                if isinstance(node, list):
                    if not (part.isdigit() and int(part) < len(node)):
                        raise ValueError(f"{where}: {dotted}: {here}: expected an index below {len(node)}")
                    node = node[int(part)]
                elif isinstance(node, dict):
                    if value is None and part not in node:
                        node = None
                        break
                    node = node.setdefault(part, {})
                else:
                    raise ValueError(f"{where}: {dotted}: {'.'.join(parts[:i])} is a value, not a table")
            if node is None:
                continue
            last = parts[-1]
            if isinstance(node, list):
                raise ValueError(
                    f"{where}: {dotted}: expected a key of one waveform, e.g. {'.'.join(parts[:-1])}.0.{last}"
                )
            if not isinstance(node, dict):
                raise ValueError(f"{where}: {dotted}: {'.'.join(parts[:-1])} is a value, not a table")
            if value is None:
                node.pop(last, None)
            else:
                for other in _same_quantity(last):  # amplitude_rad replaces amplitude_deg
                    node.pop(other, None)
                node[last] = _thaw(value)
        return Scenario.from_dict(data, where=where, name=self.name, base_dir=self.base_dir)

    # ---- running ---------------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        """Steps of the run (the record has one more sample)."""
        return round(self.duration_s / self.dt_s)

    def run(self, progress: Callable[[float], None] | None = None) -> RunResult:
        """Run the experiment.

        Parameters
        ----------
        progress : callable, optional
            Called with the fraction done, 0 to 1, about a hundred times (MuJoCo runs only).

        Returns
        -------
        RunResult

        Raises
        ------
        DivergenceError
            The state became NaN, infinite or absurd (with its time), and no fall came first.
        """
        start = time.perf_counter()
        if self.engine == "analytic":
            traj = self._stopping(lambda d: self._analytic(d, progress=progress))
            result = RunResult(self, traj)
        else:
            share = 1.0 if self.engine == "mujoco" else 0.8
            report = None if progress is None else (lambda f: progress(share * f))
            tm = self._stopping(lambda d: self._mujoco(d, report))
            if self.engine == "mujoco":
                result = RunResult(self, tm)
            else:
                plat = analytic_sim.platform_from_samples(tm.time, tm.platform, self.disturbance.platform)
                rest = None if progress is None else (lambda f: progress(share + (1 - share) * f))
                ta = self._stopping(
                    lambda d: self._analytic(min(d, float(tm.time[-1])), platform=plat, progress=rest)
                )
                end = float(min(tm.time[-1], ta.time[-1]))
                errors = crosscheck.compare(events.truncate(tm, end), events.truncate(ta, end))
                result = RunResult(self, tm, ta, errors)
        if progress is not None:
            progress(1.0)
        return dataclasses.replace(result, wall_time_s=time.perf_counter() - start)

    def _meta(self) -> dict:
        return {"scenario": self.name, "source": self.source, "controller": self.controller.type}

    def _analytic(
        self,
        duration_s: float,
        platform: Callable | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> Trajectory:
        return analytic_sim.simulate(
            self.params,
            self.disturbance,
            self.controller.build(),
            duration_s=duration_s,
            dt=self.dt_s,
            x0=self.x0,
            variant=self.variant,
            platform=platform,
            meta=self._meta(),
            progress=progress,
        )

    def _mujoco(self, duration_s: float, progress: Callable[[float], None] | None) -> Trajectory:
        controller = self.controller.build()
        inside = isinstance(controller, JointPD) and controller.continuous
        engine = mujoco_sim.Engine(
            self.params,
            foot=self.foot,
            inside=controller if inside else None,
            integrator=self.integrator,
            dt=self.dt_s,
        )
        # MuJoCo's warnings (a bad state it resets) fail the run inside the engine: DivergenceError.
        return engine.run(
            self.disturbance,
            None if inside else controller,
            duration_s=duration_s,
            x0=self.x0,
            meta=self._meta(),
            progress=progress,
        )

    def _stopping(self, simulate: Callable[[float], Trajectory]) -> Trajectory:
        """Run, detect events, truncate after a fall; keep a fall that a divergence followed."""
        try:
            traj = simulate(self.duration_s)
        except DivergenceError as err:
            steps = math.floor(err.time / self.dt_s + 1e-9) - 1
            if not self.events.stop_on_fall or steps < 1:
                raise
            try:
                traj = simulate(steps * self.dt_s)
            except DivergenceError:
                raise err from None
            traj = events.apply(traj, self.events)
            if not any(e.kind == "fall" for e in traj.events):
                raise err from None
            return dataclasses.replace(
                traj,
                meta={
                    **traj.meta,
                    "diverged_at_s": err.time,
                    "stopped_on_fall": True,
                    "stopped_at_s": float(traj.time[-1]),
                },
            )
        return events.apply(traj, self.events)


_UNIT_GROUPS = (("deg_s", "rad_s"), ("deg", "rad"), ("mm", "m"))


def _same_quantity(key: str) -> list[str]:
    """The other spellings of a quantity with a unit suffix: ``amplitude_deg`` -> ``[amplitude_rad]``."""
    for group in _UNIT_GROUPS:
        for u in group:
            if key.endswith("_" + u):
                stem = key[: -len(u) - 1]
                return [f"{stem}_{v}" for v in group if v != u]
    return []


# ---- results of a run ------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RunResult:
    """What a run produced.

    Attributes
    ----------
    scenario : Scenario
    trajectory : Trajectory
        The record (MuJoCo's for engine ``both``), events included.
    analytic : Trajectory or None
        The analytic model's record of engine ``both``.
    crosscheck : dict of str to posturob_mj.simulation.crosscheck.ChannelError, or None
        Engine ``both``: the analytic model against MuJoCo, per output, over the samples both have.
    wall_time_s : float
        Wall-clock time of the run [s].
    """

    scenario: Scenario
    trajectory: Trajectory
    analytic: Trajectory | None = None
    crosscheck: Mapping[str, crosscheck.ChannelError] | None = None
    wall_time_s: float = 0.0

    @property
    def trajectories(self) -> tuple[Trajectory, ...]:
        """Every record of the run (one, or MuJoCo's and the analytic model's)."""
        return (self.trajectory,) if self.analytic is None else (self.trajectory, self.analytic)

    @property
    def simulated_s(self) -> float:
        """Simulated time of the (possibly truncated) record [s]."""
        return float(self.trajectory.time[-1] - self.trajectory.time[0])

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time (> 1: faster than real time)."""
        return self.simulated_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


# ---- shipped scenarios --------------------------------------------------------------------------------
def shipped() -> dict[str, Path]:
    """The shipped experiment files, name -> path, sorted by name."""
    if not SCENARIO_DIR.is_dir():
        return {}
    return {p.stem: p for p in sorted(SCENARIO_DIR.glob("*.toml"))}


def resolve(name_or_path: str | Path) -> Path:
    """A scenario file: an existing path, or the name of a shipped scenario (``tilt_prts``)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    known = shipped()
    stem = p.name[:-5] if p.name.endswith(".toml") else p.name
    if p.parent == Path(".") and stem in known:
        return known[stem]
    if p.exists():
        raise ValueError(f"{p}: not a scenario file")
    raise ValueError(
        f"{p}: no such scenario file or shipped scenario (shipped: "
        f"{', '.join(known) or 'none'}; `posturob-mj list` describes them)"
    )

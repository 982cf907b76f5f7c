"""The parameters a fit to a person keeps fixed, and where their values come from, for reports.

The values are :func:`posturob_mj.analysis.human_fit.fixed`'s (the module docstring of
:mod:`posturob_mj.analysis.human_fit` gives their sources); :func:`fixed_report` pairs each with its
source, or ``"--set"`` where a caller's value differs from the cited one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType

from posturob_mj.analysis.human_fit import FREE, fixed

__all__ = ["FIXED_SOURCES", "fixed_report"]

_LUMPED_DELAY = "lumped delay 0.1 s: 0.097 s in PMC5664365 Table 1, 0.104 s in Pasma et al. 2018 Table 3"
_INTRINSIC = (
    "the start value of COMTEST's ANALYSIS/MATLAB/Model_SingelPendelCOMrot.m, inside system identification's "
    "{} (PMC5664365 Table 1) and {} (Pasma et al. 2018, J NeuroEng Rehabil 15:4, Table 3); hip: the ankle's "
    "times the gravity stiffness above the hip"
)
#: Where each fixed value comes from (module docstring), for reports.
FIXED_SOURCES = MappingProxyType(
    {
        "passive_stiffness": _INTRINSIC.format("40.5 N m/rad", "94.4 N m/rad"),
        "passive_damping": _INTRINSIC.format("68.8 N m s/rad", "10.9 N m s/rad"),
        "motor_delay_s": f"the controllers' default 50 ms; {_LUMPED_DELAY}",
        "sensory_delay_s": f"the rest of the {_LUMPED_DELAY}",
        "gravity_compensation": (
            "the DEC's hip module's (element 1) whole, as in Mergner 2010 (below 1 the torso leans away from "
            "the upright posture the linear form assumes); the ankle's (element 0) is free"
        ),
        "tilt_gain": "whole: Mergner 2010's DEC compensates its tilt estimate",
        "ki": (
            "0, no integral: Peterka 2002's independent-channel model and the parameter sets system "
            "identification fits (PMC5664365 Table 1, Pasma et al. 2018 Table 3) have none; free, the "
            "population means' profiles did not identify it"
        ),
    }
)
#: Where a value differs by controller, its source for that controller.
_KIND_SOURCES = MappingProxyType(
    {
        "independent_channel": {
            "gravity_compensation": (
                "0: Peterka 2002's independent-channel model and the lab's (COMTEST's "
                "ANALYSIS/MATLAB/Model_SingelPendelCOMrot.m) have none; the population's FRFs do not "
                "identify it"
            ),
        },
    }
)


def fixed_report(kind: str, base: Mapping | None = None, free: Sequence[str] | None = None) -> dict:
    """The parameters a fit of ``kind`` keeps fixed and where their values come from:
    ``{name: {"value": ..., "source": ...}}``, a pair whose elements ``free`` frees in part by its fixed
    elements (``gravity_compensation.1``, the DEC's hip); the source ``"--set"`` where ``base`` (default
    the cited values, :func:`fixed`) differs from the cited value. ``free`` defaults to :data:`FREE`."""
    cited = fixed(kind)
    base = cited if base is None else base
    free = list(FREE[kind]) if free is None else list(free)
    fields = {n.partition(".")[0] for n in free}
    out = {}
    for name, value in cited.items():
        if name in fields:
            out.update(_fixed_elements(name, base[name], value, free))
            continue
        same = _plain(base[name]) == _plain(value)
        source = _KIND_SOURCES.get(kind, {}).get(name, FIXED_SOURCES[name])
        out[name] = {"value": _plain(base[name]), "source": source if same else "--set"}
    return out


def _fixed_elements(name: str, value, cited, free: Sequence[str]) -> dict:
    """The elements of pair ``name`` that a fit freeing some of them keeps fixed (``name.i``), each with
    its source; none where the field is freed whole or is not a pair of numbers."""
    value, cited = _plain(value), _plain(cited)
    if name in free or not isinstance(value, list) or not all(isinstance(v, float | int) for v in value):
        return {}
    return {
        f"{name}.{i}": {"value": v, "source": FIXED_SOURCES[name] if v == cited[i] else "--set"}
        for i, v in enumerate(value)
        if f"{name}.{i}" not in free
    }


def _plain(v):
    """``v`` with tuples as lists and numpy floats as floats (as JSON writes it)."""
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return float(v) if isinstance(v, float) else v

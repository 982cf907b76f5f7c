"""A controller's configuration as plain data, and back: what a trajectory records of its controller.

A run's trajectory carries its controller's description (``Trajectory.meta["controller"]``, written by
the engines), so that an analysis can rebuild the controller (for the linearized closed loop's
prediction) from the record alone. The description is the controller's class name and its constructor
arguments: ``{"type": "JointPD", "kp": [800.0, 400.0], ...}`` (JSON-ready: tuples become lists, and back).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from posturob_mj.control.controllers import Controller, IndependentChannel, JointPD, ZeroTorque
from posturob_mj.control.dec import DEC

__all__ = ["CONTROLLER_CLASSES", "describe", "from_description"]

#: The controller classes a description may name, by class name.
CONTROLLER_CLASSES: Mapping[str, type[Controller]] = {
    cls.__name__: cls for cls in (ZeroTorque, JointPD, IndependentChannel, DEC)
}


def _plain(value):
    if hasattr(value, "tolist"):  # a numpy scalar or array
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    raise TypeError(f"not a plain configuration value: {type(value).__name__}")


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value


def describe(controller: Controller) -> dict[str, Any]:
    """The configuration of ``controller``: its class name and constructor arguments (JSON-ready).

    Raises
    ------
    TypeError
        If ``controller`` is not one of :data:`CONTROLLER_CLASSES`.
    """
    cls = type(controller)
    if CONTROLLER_CLASSES.get(cls.__name__) is not cls:
        raise TypeError(f"controller: expected one of {', '.join(CONTROLLER_CLASSES)}, got {cls.__name__}")
    fields = dataclasses.fields(controller) if dataclasses.is_dataclass(controller) else ()
    return {"type": cls.__name__, **{f.name: _plain(getattr(controller, f.name)) for f in fields if f.init}}


def from_description(data: Mapping[str, Any]) -> Controller:
    """A fresh controller from :func:`describe`'s output.

    Raises
    ------
    ValueError
        Unknown ``type``, or arguments the controller rejects.
    """
    if not isinstance(data, Mapping) or data.get("type") not in CONTROLLER_CLASSES:
        got = data.get("type") if isinstance(data, Mapping) else data
        raise ValueError(f"controller: expected a type of {', '.join(CONTROLLER_CLASSES)}, got {got!r}")
    kwargs = {k: _tuples(v) for k, v in data.items() if k != "type"}
    try:
        return CONTROLLER_CLASSES[data["type"]](**kwargs)
    except TypeError as err:
        raise ValueError(f"controller {data['type']}: {err}") from None

"""Cross-check of two trajectory records: per-output errors of one run against another.

The typical pair is a MuJoCo run and the analytic model driven by the platform motion that MuJoCo
realized (:func:`analytic_run_of`). Errors are reported per output channel of ``analytic.OUTPUT_NAMES``:
the largest absolute error, the RMS error, and the RMS error relative to the RMS of the reference signal.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from posturob_mj.control.controllers import Controller
from posturob_mj.physics import analytic
from posturob_mj.simulation.analytic_engine import platform_from_samples, simulate
from posturob_mj.simulation.trajectory import Trajectory
from posturob_mj.stimuli.disturbance import Disturbance

__all__ = ["ChannelError", "compare", "analytic_run_of"]


@dataclasses.dataclass(frozen=True)
class ChannelError:
    """Error of one output channel [the channel's unit]; ``rms_rel`` is RMS(error) / RMS(reference)."""

    name: str
    unit: str
    max_abs: float
    rms: float
    rms_rel: float


def compare(reference: Trajectory, other: Trajectory, *, mask=None) -> dict[str, ChannelError]:
    """Errors of ``other`` against ``reference``, per output channel.

    Parameters
    ----------
    reference, other : Trajectory
        Sampled at the same times.
    mask : ndarray of bool, shape (n,), optional
        Samples to include (e.g. those where the foot is flat).

    Returns
    -------
    dict
        Output name -> :class:`ChannelError`.
    """
    if reference.time.shape != other.time.shape or not np.allclose(reference.time, other.time):
        raise ValueError("other: expected the same sample times as the reference")
    ref, oth = reference.outputs, other.outputs
    if mask is not None:
        ref, oth = ref[mask], oth[mask]
    err = oth - ref
    out = {}
    for i, (name, unit) in enumerate(zip(analytic.OUTPUT_NAMES, analytic.OUTPUT_UNITS)):
        e = err[:, i]
        rms = float(np.sqrt(np.mean(e**2))) if len(e) else 0.0
        scale = float(np.sqrt(np.mean(ref[:, i] ** 2))) if len(e) else 0.0
        out[name] = ChannelError(
            name,
            unit,
            float(np.max(np.abs(e))) if len(e) else 0.0,
            rms,
            rms / scale if scale > 0 else float("inf") if rms > 0 else 0.0,
        )
    return out


def analytic_run_of(
    run: Trajectory,
    disturbance: Disturbance,
    controller: Controller | None = None,
    *,
    torques=None,
    variant: str = "physics",
    x0=None,
    robot=None,
) -> Trajectory:
    """The analytic model driven exactly as a MuJoCo ``run`` was: same step, initial state, controller
    and inputs, and the platform motion that MuJoCo realized."""
    return simulate(
        run.params,
        disturbance,
        controller,
        duration_s=run.time[-1],
        dt=run.dt,
        x0=run.state[0] if x0 is None else x0,
        torques=torques,
        variant=variant,
        platform=platform_from_samples(run.time, run.platform, disturbance.platform),
        robot=robot,
    )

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
    """Errors of ``other`` against ``reference``, per output channel, read piece by piece
    (:meth:`Trajectory.chunks`).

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
    if reference.time.shape != other.time.shape:
        raise ValueError("other: expected the same sample times as the reference")
    # read piece by piece, so that two long records on disk stay there; sums per column, as in one piece
    count, peak, square, scale = 0, [0.0] * 10, [0.0] * 10, [0.0] * 10
    start = 0
    for ref_piece, oth_piece in zip(reference.chunks(), other.chunks()):
        if not np.allclose(ref_piece.time, oth_piece.time):
            raise ValueError("other: expected the same sample times as the reference")
        ref, oth = np.asarray(ref_piece.outputs), np.asarray(oth_piece.outputs)
        if mask is not None:
            keep = np.asarray(mask)[start : start + len(ref)]
            ref, oth = ref[keep], oth[keep]
        start += len(ref_piece)
        err = oth - ref
        count += len(err)
        for i in range(10) if len(err) else ():
            peak[i] = float(np.maximum(peak[i], np.max(np.abs(err[:, i]))))  # NaN stays NaN
            square[i] += np.sum(err[:, i] ** 2)
            scale[i] += np.sum(ref[:, i] ** 2)
    out = {}
    for i, (name, unit) in enumerate(zip(analytic.OUTPUT_NAMES, analytic.OUTPUT_UNITS)):
        rms = float(np.sqrt(square[i] / count)) if count else 0.0
        ref_rms = float(np.sqrt(scale[i] / count)) if count else 0.0
        out[name] = ChannelError(
            name,
            unit,
            peak[i],
            rms,
            rms / ref_rms if ref_rms > 0 else float("inf") if rms > 0 else 0.0,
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

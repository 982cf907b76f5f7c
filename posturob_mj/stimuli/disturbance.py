"""The disturbances of an experiment: platform tilt, platform translation and the push on the torso.

A :class:`Disturbance` bundles three stimuli (see :mod:`posturob_mj.stimuli.waveforms`): each is called
with times ``t`` [s] and returns an object with ``pos``, ``vel`` and ``acc``. Tilt is in rad (positive =
toes down), translation in m (positive forward), the push in N (horizontal, positive forward; only
``pos`` is used).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from posturob_mj.stimuli.description import CHANNELS, StimulusInfo, stimulus_info
from posturob_mj.stimuli.waveforms import Stimulus, Zero

__all__ = ["Disturbance"]


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """Platform tilt theta1(t) [rad], platform translation x(t) [m] and push Fe(t) [N]."""

    tilt: Callable = dataclasses.field(default_factory=Zero)
    translation: Callable = dataclasses.field(default_factory=Zero)
    push: Callable = dataclasses.field(default_factory=Zero)

    def platform(self, t) -> np.ndarray:
        """Commanded platform motion ``[x, x_dot, x_ddot, theta1, theta1_dot, theta1_ddot]``.

        Parameters
        ----------
        t : float or ndarray, shape (n,)

        Returns
        -------
        ndarray, shape (6,) or (n, 6)
        """
        tr = self.translation(t)
        ti = self.tilt(t)
        cols = [tr.pos, tr.vel, tr.acc, ti.pos, ti.vel, ti.acc]
        return np.stack([np.broadcast_to(np.asarray(c, dtype=float), np.shape(t)) for c in cols], -1)

    def force(self, t) -> np.ndarray:
        """Push Fe [N], shape of ``t``."""
        return np.broadcast_to(np.asarray(self.push(t).pos, dtype=float), np.shape(t))

    def force_held(self, t, dt: float) -> np.ndarray:
        """The push held over each step ``[t, t + dt)`` [N], shape of ``t``: its mean over the step
        (``Stimulus.step_mean``), so that each step carries the push's impulse exactly, also a push
        shorter than a step, which a sample at one instant would miss. Both engines apply this.
        A push that is a plain callable (no ``step_mean``) is sampled at mid-step."""
        mean = getattr(self.push, "step_mean", None)
        values = mean(t, dt) if mean is not None else self.push(np.asarray(t) + 0.5 * dt).pos
        return np.broadcast_to(np.asarray(values, dtype=float), np.shape(t))

    def describe(self) -> dict[str, StimulusInfo]:
        """:class:`~posturob_mj.stimuli.description.StimulusInfo` of each channel that is driven (not
        :class:`~posturob_mj.stimuli.waveforms.Zero`); a channel driven by a function that is not a
        :class:`~posturob_mj.stimuli.waveforms.Stimulus` is of kind ``"other"``."""
        out = {}
        for channel in CHANNELS:
            s = getattr(self, channel)
            if isinstance(s, Zero):
                continue
            out[channel] = (
                stimulus_info(s, channel) if isinstance(s, Stimulus) else StimulusInfo(channel, "other")
            )
        return out

r"""The robot's sensors during a run: what the controller sees instead of the true outputs.

Both engines feed every sample of the true 10 outputs through one :class:`SensorRun` and hand its reading
to the controller, so that, for the same seed, the noise is the same in both engines, sample by sample.
Each channel of :data:`posturob_mj.physics.robot.SENSOR_CHANNELS` with a
:class:`~posturob_mj.physics.robot.SensorChannel` goes through, in this order:

1. a first-order low-pass of cut-off :math:`f_c` (the sensor's bandwidth), discretized exactly for an
   input held over a step: :math:`z_k = z_{k-1} + (1 - e^{-2\pi f_c\,dt}) (y_k - z_{k-1})`, started at the
   reading before the run;
2. sampling at ``rate_hz`` (every ``round(1 / (rate_hz dt))`` steps) and holding between samples;
3. the bias and white Gaussian noise of standard deviation ``noise_std``, drawn once per step from
   ``numpy.random.default_rng(seed)`` (the draw of a step that takes no sample is unused);
4. quantization to a multiple of ``quantization``.

The other outputs (``Fs``) are passed through exactly.
"""

from __future__ import annotations

import math

import numpy as np

from posturob_mj.physics.analytic import OUTPUT_NAMES
from posturob_mj.physics.robot import Sensors

__all__ = ["SensorRun"]


class SensorRun:
    """The sensor model of one run of ``n_steps`` samples at step ``dt`` [s].

    Parameters
    ----------
    sensors : Sensors
    n_steps : int
    dt : float
    y_init : array_like, shape (10,)
        The true outputs before the run (the filters start there, without noise).

    Raises
    ------
    ValueError
        If a sample rate is not a whole number of steps or faster than the step.
    """

    def __init__(self, sensors: Sensors, n_steps: int, dt: float, y_init):
        self.dt = dt
        std = np.zeros(10)
        bias = np.zeros(10)
        quant = np.zeros(10)
        alpha = np.ones(10)
        every = np.ones(10, dtype=int)
        for name, ch in sensors.channels.items():
            i = OUTPUT_NAMES.index(name)
            std[i], bias[i], quant[i] = ch.noise_std, ch.bias, ch.quantization
            if ch.bandwidth_hz > 0 and math.isfinite(ch.bandwidth_hz):
                alpha[i] = 1.0 - math.exp(-2.0 * math.pi * ch.bandwidth_hz * dt)
            if ch.rate_hz > 0:
                m = 1.0 / (ch.rate_hz * dt)
                if m < 1.0 - 1e-9 or abs(m - round(m)) > 1e-6:
                    raise ValueError(
                        f"sensors.{name}.rate_hz: expected a whole number of {dt} s steps per sample, "
                        f"got {ch.rate_hz} Hz"
                    )
                every[i] = round(m)
        self.bias, self.alpha, self.every = bias, alpha, every
        self.quant = quant
        self.noise = np.random.default_rng(sensors.seed).standard_normal((n_steps, 10)) * std
        self.z = [float(v) for v in y_init]
        self.held = self._finish(list(self.z))
        self.measured = np.empty((n_steps, 10))
        # the modelled channels, as plain floats: the per-step work of an engine's loop
        self._channels = [
            (i, float(alpha[i]), float(bias[i]), float(quant[i]), int(every[i]))
            for i in range(10)
            if std[i] or bias[i] or quant[i] or alpha[i] < 1.0 or every[i] > 1
        ]
        self._noise_rows = self.noise.tolist()

    def _finish(self, v: list) -> list:
        for i in range(10):
            v[i] += self.bias[i]
            q = self.quant[i]
            if q > 0:
                v[i] = round(v[i] / q) * q
        return v

    @property
    def initial(self) -> np.ndarray:
        """The reading before the run (filters at rest, bias and quantization, no noise), shape (10,)."""
        return np.array(self.held)

    def measure(self, k: int, y) -> list[float]:
        """The reading of sample ``k`` from the true outputs ``y`` (10,); call once per sample, in order."""
        reading = list(y)
        noise = self._noise_rows[k]
        z, held = self.z, self.held
        for i, alpha, bias, q, every in self._channels:
            z[i] += alpha * (reading[i] - z[i])
            if k % every:
                reading[i] = held[i]
                continue
            v = z[i] + bias + noise[i]
            reading[i] = round(v / q) * q if q > 0 else v
        self.held = reading
        self.measured[k] = reading
        return reading

"""Platform and push stimuli: pure, sample-exact functions of time.

Every stimulus is a frozen dataclass whose ``__call__(t)`` returns a :class:`Motion`
holding position, velocity and acceleration evaluated in closed form at the times ``t``
(a float or an array of shape ``(n,)``, seconds).  Nothing is integrated or stored between
calls, so a stimulus gives the same value at a sample time however it is sampled, and
``pos``, ``vel`` and ``acc`` are analytic derivatives of one another.

Which physical channel a stimulus drives is decided by the caller (the scenario code);
units follow the channel:

============  ==========  ===========  =============
channel       ``pos``     ``vel``      ``acc``
============  ==========  ===========  =============
tilt          rad         rad/s        rad/s^2
translation   m           m/s          m/s^2
push          N           N/s          N/s^2
============  ==========  ===========  =============

Waveforms and their smoothness (C\\ :sup:`k` = ``pos`` has k continuous derivatives):

* :class:`Step` -- quintic (minimum-jerk) rise, C2.
* :class:`Ramp` -- constant velocity with quintic velocity edges, C3.
* :class:`Sine`, :class:`SumOfSines` -- optional quintic fade-in, C2 with ``fade_s > 0``.
* :class:`RaisedCosine` -- COMTEST's 0 -> amplitude displacement, C1 (finite jumps of
  ``acc`` at both ends).
* :class:`PRTS` -- pseudorandom ternary velocity sequence, integrated; velocity steps
  smoothed over ``edge_s`` (C3), or ideal corners with ``edge_s=0`` (C0).
* :class:`Profile` -- samples (e.g. a COMTEST 100 Hz platform file) through a cubic spline.
* :class:`PushPulse`, :class:`PulseTrain` -- raised-cosine force pulses, C1.
* :class:`Zero`, :class:`Sum`, :class:`Scaled` -- ``a + b``, ``a - b``, ``-a``, ``2 * a``.

Nothing happens before ``t0``: every waveform that has a ``t0`` is exactly zero for
``t < t0`` (a :class:`Profile` holds its first sample before its first time).

Notes
-----
Sign conventions of the robot (not enforced here, stated once): platform tilt
``theta1 > 0`` is toes down (platform front lower), translation ``x > 0`` is forward, and
the push ``Fe > 0`` pushes the torso forward.
"""

from __future__ import annotations

import abc
import csv
import functools
import math
import numbers
import types
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = [
    "Motion",
    "Stimulus",
    "Zero",
    "Sum",
    "Scaled",
    "Step",
    "Ramp",
    "Sine",
    "SumOfSines",
    "RaisedCosine",
    "PRTS",
    "Profile",
    "PushPulse",
    "PulseTrain",
    "prts_sequence",
    "comtest_prts_samples",
    "sample",
    "PRTS_REGISTERS",
    "COMTEST_FEEDBACK",
    "COMTEST_SAMPLE_RATE_HZ",
    "COMTEST_SEED",
    "COMTEST_START_S",
    "PETERKA_FEEDBACK",
    "PETERKA_SEED",
]


# --------------------------------------------------------------------------------------
# Result type
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, slots=True)
class Motion:
    """Position, velocity and acceleration of a stimulus at the requested times.

    Attributes
    ----------
    pos, vel, acc : ndarray
        Same shape as the ``t`` the stimulus was called with: ``()`` for a float,
        ``(n,)`` for an array.  Units depend on the channel (see the module docstring):
        rad, rad/s, rad/s^2 for tilt; m, m/s, m/s^2 for translation; N, N/s, N/s^2 for a
        push.  ``vel`` and ``acc`` are the exact first and second time derivatives of
        ``pos``.
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray

    def __iter__(self) -> Iterator[np.ndarray]:
        """Unpack as ``pos, vel, acc = stimulus(t)``."""
        return iter((self.pos, self.vel, self.acc))


# --------------------------------------------------------------------------------------
# Validation helpers (messages: "<Class>: <arg> must be <expected>, got <value>")
# --------------------------------------------------------------------------------------


def _real(
    owner: str,
    name: str,
    value,
    *,
    lo: float | None = None,
    lo_open=False,
    hi: float | None = None,
    hi_open=False,
    unit: str = "",
) -> float:
    """Return ``value`` as a finite float in the given range, else raise ValueError."""
    bounds = []
    if lo is not None:
        bounds.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        bounds.append(f"{'<' if hi_open else '<='} {hi:g}")
    expected = "a finite number" + (" " + " and ".join(bounds) if bounds else "")
    expected += f" ({unit})" if unit else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{owner}: {name} must be {expected}, got {value!r}")
    x = float(value)
    if (
        not math.isfinite(x)
        or (lo is not None and (x <= lo if lo_open else x < lo))
        or (hi is not None and (x >= hi if hi_open else x > hi))
    ):
        raise ValueError(f"{owner}: {name} must be {expected}, got {value!r}")
    return x


def _integer(owner: str, name: str, value, *, lo: int, hi: int | None = None) -> int:
    """Return ``value`` as an int in ``[lo, hi]`` (integer-valued floats allowed)."""
    rng = f">= {lo}" + (f" and <= {hi}" if hi is not None else "")
    ok = not isinstance(value, bool) and (
        isinstance(value, numbers.Integral)
        or (isinstance(value, float) and math.isfinite(value) and value.is_integer())
    )
    if not ok or int(value) < lo or (hi is not None and int(value) > hi):
        raise ValueError(f"{owner}: {name} must be an integer {rng}, got {value!r}")
    return int(value)


def _vector(owner: str, name: str, value, *, unit: str) -> tuple[float, ...]:
    """Return a non-empty 1-D sequence of finite numbers as a tuple of floats."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{owner}: {name} must be a 1-D sequence of finite numbers ({unit}), got {value!r}"
        ) from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{owner}: {name} must be a non-empty 1-D sequence of finite numbers ({unit}), got {value!r}"
        )
    return tuple(float(v) for v in arr)


def _set(obj, name: str, value) -> None:
    """Assign to a frozen dataclass field from ``__post_init__``."""
    object.__setattr__(obj, name, value)


def _times(t) -> np.ndarray:
    """Validate the time argument: a finite float or a finite array of shape ``(n,)``."""
    arr = np.asarray(t, dtype=float)
    if arr.ndim > 1:
        raise ValueError(f"t must be a float or an array of shape (n,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(np.atleast_1d(arr)))[0]
        raise ValueError(f"t must be finite seconds, got {float(np.atleast_1d(arr)[bad])!r} at index {bad}")
    return arr


# --------------------------------------------------------------------------------------
# Smooth edge: the quintic smoothstep (minimum-jerk profile)
# --------------------------------------------------------------------------------------

#: :math:`\int_0^{1/2} H(u)\,du` for the quintic smoothstep ``H`` (= 5/64).
_G_HALF = 5.0 / 64.0


def _smoothstep(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Quintic smoothstep and its integral and derivatives, clipped to ``[0, 1]``.

    .. math::

        H(u) = 10u^3 - 15u^4 + 6u^5, \quad H'(u) = 30u^2(1-u)^2, \quad
        H''(u) = 60u(1-u)(1-2u), \quad G(u) = \int_0^u H = \tfrac52 u^4 - 3u^5 + u^6

    ``H(0)=0, H(1)=1`` and ``H', H''`` vanish at both ends.  Returns ``(G, H, H', H'')``
    evaluated at ``clip(u, 0, 1)``; ``G`` is the integral from 0 (``G(1) = 1/2``).
    """
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    h = u2 * u * (10.0 + u * (-15.0 + 6.0 * u))
    h1 = 30.0 * u2 * (1.0 - u) ** 2
    h2 = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    g = u2 * u2 * (2.5 + u * (-3.0 + u))
    return g, h, h1, h2


class _VelocitySteps:
    r"""Integral of a piecewise-constant velocity whose steps are smoothed.

    The ideal velocity is ``vels[j]`` on ``[breaks[j], breaks[j+1])`` and 0 outside
    ``[breaks[0], breaks[-1])``; its integral starts at 0.  Each step of size ``d_j`` at
    ``tau_j`` is replaced by ``d_j H((t - tau_j)/e + 1/2)``, an edge of width ``e``
    centred on ``tau_j``.  This equals convolving the ideal velocity with the symmetric
    kernel :math:`H'(\tau/e + 1/2)/e` (a Beta(3,3) density of width ``e``, unit area), so
    outside the edges the smoothed position equals the ideal one exactly, and in the
    frequency domain the smoothing is a real (zero-phase) low-pass gain.

    Breaks where the velocity does not change are dropped; the remaining steps must be at
    least ``e`` apart so that edges do not overlap (checked by the callers).
    """

    def __init__(self, breaks: np.ndarray, vels: np.ndarray, edge_s: float):
        breaks = np.asarray(breaks, dtype=float)
        vels = np.asarray(vels, dtype=float)
        ext = np.concatenate([[0.0], vels, [0.0]])
        steps = np.diff(ext)  # (M+1,) step at each break
        ideal_pos = np.concatenate([[0.0], np.cumsum(vels * np.diff(breaks))])
        keep = steps != 0.0
        self.tau = breaks[keep]
        self.pos_at = ideal_pos[keep]
        self.step = steps[keep]
        self.vel_after = ext[1:][keep]
        self.edge_s = float(edge_s)

    def min_spacing(self) -> float:
        """Shortest interval between two velocity steps [s] (inf if fewer than two)."""
        return float(np.min(np.diff(self.tau))) if self.tau.size > 1 else math.inf

    def peak_to_peak(self) -> float:
        """Peak-to-peak of the smoothed position, for step values in {-2..2}·c, |a|=|b|.

        Extremes occur where the smoothed velocity is zero: on zero-velocity plateaus
        (value = ideal position there) or in the middle of an edge that reverses the
        velocity (ideal corner value plus ``d e G(1/2)``, requiring equal magnitudes
        before and after, as in a ternary sequence).
        """
        before = self.vel_after - self.step
        flip = before * self.vel_after < 0.0
        if np.any(flip & ~np.isclose(np.abs(before), np.abs(self.vel_after))):
            raise AssertionError("peak_to_peak needs |v| equal across velocity reversals")
        cand = self.pos_at + np.where(flip, self.step * self.edge_s * _G_HALF, 0.0)
        cand = np.concatenate([[0.0], cand])
        return float(cand.max() - cand.min())

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return unit-scale ``(pos, vel, acc)`` at ``t`` of shape ``(n,)``."""
        if self.tau.size == 0:
            z = np.zeros_like(t)
            return z, z.copy(), z.copy()
        k = np.searchsorted(self.tau, t, side="right") - 1  # last step at or before t
        kc = np.clip(k, 0, None)
        started = k >= 0
        vel = np.where(started, self.vel_after[kc], 0.0)
        pos = np.where(started, self.pos_at[kc] + vel * (t - self.tau[kc]), 0.0)
        acc = np.zeros_like(t)
        e = self.edge_s
        if e > 0.0:
            kn = np.clip(k + 1, 0, self.tau.size - 1)
            j = np.where(np.abs(t - self.tau[kc]) <= np.abs(t - self.tau[kn]), kc, kn)
            x = t - self.tau[j]
            inside = np.abs(x) < 0.5 * e
            u = x / e + 0.5
            g, h, h1, _ = _smoothstep(u)
            d = np.where(inside, self.step[j], 0.0)
            ideal_step = (x >= 0.0).astype(float)
            vel = vel + d * (h - ideal_step)
            pos = pos + d * e * (g - np.maximum(u - 0.5, 0.0))
            acc = d * h1 / e
        return pos, vel, acc


# --------------------------------------------------------------------------------------
# Base class and combinators
# --------------------------------------------------------------------------------------


class Stimulus(abc.ABC):
    """Base class: a pure function of time returning a :class:`Motion`.

    Subclasses implement ``_eval(t)`` for ``t`` of shape ``(n,)`` returning
    ``(pos, vel, acc)`` arrays of shape ``(n,)``.  ``a + b``, ``a - b``, ``-a``,
    ``g * a`` build :class:`Sum` and :class:`Scaled`; ``sum([a, b])`` works too.
    """

    __slots__ = ()

    def __call__(self, t) -> Motion:
        """Evaluate at ``t`` [s] (a float or shape ``(n,)``); arrays keep ``t``'s shape."""
        arr = _times(t)
        flat = np.atleast_1d(arr)
        pos, vel, acc = self._eval(flat)
        return Motion(pos.reshape(arr.shape), vel.reshape(arr.shape), acc.reshape(arr.shape))

    @abc.abstractmethod
    def _eval(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pos, vel, acc)``, each of shape ``(n,)``, at times ``t`` of shape ``(n,)``."""

    def step_mean(self, t, dt: float) -> np.ndarray:
        r"""Mean of ``pos`` over each step ``[t, t + dt)``: what a value held over the step must be
        for the step to carry the stimulus' integral (a push's impulse), however short its features.

        .. math:: \bar p_k = \frac{1}{\Delta t} \int_{t_k}^{t_k + \Delta t} p(t)\, dt

        Exact for the pushes (:class:`PushPulse`, :class:`PulseTrain`), :class:`Profile` and their
        sums; other waveforms, smooth on the scale of a step, by 3-point Gauss-Legendre quadrature
        (exact for polynomials up to degree 5).

        Parameters
        ----------
        t : float or ndarray, shape (n,)
            Start of each step [s].
        dt : float
            Step [s], > 0.

        Returns
        -------
        ndarray, shape of ``t``
        """
        arr = _times(t)
        flat = np.atleast_1d(arr)
        return self._step_mean(flat, float(dt)).reshape(arr.shape)

    def _step_mean(self, t: np.ndarray, dt: float) -> np.ndarray:
        nodes, weights = np.polynomial.legendre.leggauss(3)
        total = np.zeros_like(t)
        for x, w in zip(nodes, weights):
            total += 0.5 * w * self._eval(t + 0.5 * dt * (1.0 + x))[0]
        return total

    def __add__(self, other):
        if not isinstance(other, Stimulus):
            return NotImplemented
        left = self.terms if isinstance(self, Sum) else (self,)
        right = other.terms if isinstance(other, Sum) else (other,)
        return Sum(left + right)

    def __radd__(self, other):
        if isinstance(other, numbers.Real) and not isinstance(other, bool) and other == 0:
            return self  # makes sum([a, b]) work
        return NotImplemented

    def __neg__(self):
        return Scaled(self, -1.0)

    def __sub__(self, other):
        if not isinstance(other, Stimulus):
            return NotImplemented
        return self + (-other)

    def __mul__(self, gain):
        if isinstance(gain, bool) or not isinstance(gain, numbers.Real):
            return NotImplemented
        return Scaled(self, gain)

    __rmul__ = __mul__


@dataclass(frozen=True)
class Zero(Stimulus):
    """No stimulus: ``pos = vel = acc = 0`` at all times."""

    def _eval(self, t):
        z = np.zeros_like(t)
        return z, z.copy(), z.copy()

    def _step_mean(self, t, dt):
        return np.zeros_like(t)


@dataclass(frozen=True)
class Sum(Stimulus):
    """Sum of stimuli on the same channel (units must agree; not checked).

    Parameters
    ----------
    terms : sequence of Stimulus
        Added term by term; ``pos``, ``vel`` and ``acc`` add.
    """

    terms: tuple[Stimulus, ...]

    def __post_init__(self):
        terms = tuple(self.terms) if not isinstance(self.terms, Stimulus) else (self.terms,)
        for i, s in enumerate(terms):
            if not isinstance(s, Stimulus):
                raise ValueError(f"Sum: terms[{i}] must be a Stimulus, got {s!r}")
        _set(self, "terms", terms)

    def _eval(self, t):
        pos, vel, acc = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        for s in self.terms:
            p, v, a = s._eval(t)
            pos, vel, acc = pos + p, vel + v, acc + a
        return pos, vel, acc

    def _step_mean(self, t, dt):
        total = np.zeros_like(t)
        for s in self.terms:
            total = total + s._step_mean(t, dt)
        return total


@dataclass(frozen=True)
class Scaled(Stimulus):
    """A stimulus multiplied by a constant ``gain`` (dimensionless, may be negative)."""

    stimulus: Stimulus
    gain: float

    def __post_init__(self):
        if not isinstance(self.stimulus, Stimulus):
            raise ValueError(f"Scaled: stimulus must be a Stimulus, got {self.stimulus!r}")
        _set(self, "gain", _real("Scaled", "gain", self.gain))

    def _eval(self, t):
        p, v, a = self.stimulus._eval(t)
        return self.gain * p, self.gain * v, self.gain * a

    def _step_mean(self, t, dt):
        return self.gain * self.stimulus._step_mean(t, dt)


# --------------------------------------------------------------------------------------
# Deterministic waveforms
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Step(Stimulus):
    r"""Step from 0 to ``amplitude`` with a quintic (minimum-jerk) rise.

    .. math::

        p(t) = A\,H\!\left(\frac{t - t_0}{T_r}\right), \qquad
        H(u) = 10u^3 - 15u^4 + 6u^5 \ \text{on}\ [0, 1]

    The rise occupies ``[t0, t0 + rise_s]``; velocity and acceleration are zero at both
    ends of it, so the step is C2 (acceleration continuous, jerk jumps at the ends).
    Peak velocity :math:`1.875 A/T_r`, peak acceleration :math:`5.77 A/T_r^2`.

    Parameters
    ----------
    amplitude : float
        Final displacement [rad for tilt, m for translation; N for a push]; any sign.
    t0 : float
        Start of the rise [s].
    rise_s : float
        Duration of the rise [s], > 0.
    """

    amplitude: float
    t0: float = 0.0
    rise_s: float = 0.1

    def __post_init__(self):
        _set(self, "amplitude", _real("Step", "amplitude", self.amplitude))
        _set(self, "t0", _real("Step", "t0", self.t0, unit="s"))
        _set(self, "rise_s", _real("Step", "rise_s", self.rise_s, lo=0, lo_open=True, unit="s"))

    def _eval(self, t):
        _, h, h1, h2 = _smoothstep((t - self.t0) / self.rise_s)
        a, r = self.amplitude, self.rise_s
        return a * h, a * h1 / r, a * h2 / r**2


@dataclass(frozen=True)
class Ramp(Stimulus):
    r"""Constant-velocity ramp from 0 to ``amplitude`` with smoothed velocity edges.

    The velocity rises from 0 to ``rate`` and falls back to 0 through quintic edges
    :math:`H` of width ``edge_s``, centred at ``t0 + edge_s/2`` and
    ``t0 + duration_s - edge_s/2``, so the motion occupies exactly
    ``[t0, t0 + duration_s]`` and

    .. math::

        \text{rate} = \frac{A}{T - T_e}, \qquad p(t_0 + T) = A

    (``T = duration_s``, ``T_e = edge_s``).  Acceleration and jerk are continuous (C3).
    ``edge_s = duration_s/2`` gives a bell-shaped velocity with no constant part.

    Parameters
    ----------
    amplitude : float
        Final displacement [rad or m]; any sign.  See :meth:`from_rate`.
    t0 : float
        Start of the motion [s].
    duration_s : float
        Duration of the motion [s], > 0.
    edge_s : float
        Width of each velocity edge [s], ``0 < edge_s <= duration_s / 2``.
    """

    amplitude: float
    t0: float
    duration_s: float
    edge_s: float = 0.1
    _steps: _VelocitySteps = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        _set(self, "amplitude", _real("Ramp", "amplitude", self.amplitude))
        _set(self, "t0", _real("Ramp", "t0", self.t0, unit="s"))
        d = _real("Ramp", "duration_s", self.duration_s, lo=0, lo_open=True, unit="s")
        _set(self, "duration_s", d)
        _set(
            self,
            "edge_s",
            _real(
                "Ramp",
                "edge_s",
                self.edge_s,
                lo=0,
                lo_open=True,
                hi=d / 2,
                unit=f"s; duration_s/2 = {d / 2:g}",
            ),
        )
        e = self.edge_s
        _set(
            self,
            "_steps",
            _VelocitySteps(np.array([self.t0 + e / 2, self.t0 + d - e / 2]), np.array([self.rate]), e),
        )

    @property
    def rate(self) -> float:
        """Velocity on the constant part [rad/s or m/s]: ``amplitude / (duration_s - edge_s)``."""
        return self.amplitude / (self.duration_s - self.edge_s)

    @classmethod
    def from_rate(cls, rate: float, t0: float, duration_s: float, edge_s: float | None = None) -> Ramp:
        """Ramp given its constant-part velocity ``rate`` [rad/s or m/s] instead of amplitude
        (``edge_s`` None: the class's default)."""
        rate = _real("Ramp", "rate", rate)
        edge_s = cls.edge_s if edge_s is None else edge_s
        d = _real("Ramp", "duration_s", duration_s, lo=0, lo_open=True, unit="s")
        e = _real("Ramp", "edge_s", edge_s, lo=0, lo_open=True, hi=d / 2, unit=f"s; duration_s/2 = {d / 2:g}")
        return cls(rate * (d - e), t0, d, e)

    def _eval(self, t):
        return self._steps(t)


def _fade(tau: np.ndarray, fade_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fade-in window ``w, w', w''`` at local time ``tau`` (0 before, 1 after fade_s)."""
    if fade_s == 0.0:
        w = (tau >= 0.0).astype(float)
        return w, np.zeros_like(tau), np.zeros_like(tau)
    _, h, h1, h2 = _smoothstep(tau / fade_s)
    return h, h1 / fade_s, h2 / fade_s**2


@dataclass(frozen=True)
class Sine(Stimulus):
    r"""Sinusoid starting at ``t0``, with an optional quintic fade-in.

    .. math::

        p(t) = A\,w(t - t_0)\,\sin\!\big(2\pi f (t - t_0) + \varphi\big), \qquad
        w(\tau) = H(\tau / T_f)\ \ (0 \text{ for } \tau < 0)

    With ``fade_s > 0`` the window :math:`w` and its first two derivatives are zero at
    ``t0``, so position, velocity and acceleration all start at zero and are continuous
    (C2).  With ``fade_s = 0`` the sine is switched on at ``t0``: position jumps by
    :math:`A\sin\varphi` and velocity by :math:`2\pi f A\cos\varphi` there.

    Parameters
    ----------
    amplitude : float
        Zero-to-peak amplitude [rad or m]; any sign.
    freq_hz : float
        Frequency [Hz], > 0.
    phase_rad : float
        Phase at ``t0`` [rad].
    t0 : float
        Start time [s]; zero before it.
    fade_s : float
        Duration of the fade-in [s], >= 0.
    """

    amplitude: float
    freq_hz: float
    phase_rad: float = 0.0
    t0: float = 0.0
    fade_s: float = 0.0

    def __post_init__(self):
        _set(self, "amplitude", _real("Sine", "amplitude", self.amplitude))
        _set(self, "freq_hz", _real("Sine", "freq_hz", self.freq_hz, lo=0, lo_open=True, unit="Hz"))
        _set(self, "phase_rad", _real("Sine", "phase_rad", self.phase_rad, unit="rad"))
        _set(self, "t0", _real("Sine", "t0", self.t0, unit="s"))
        _set(self, "fade_s", _real("Sine", "fade_s", self.fade_s, lo=0, unit="s"))

    def _eval(self, t):
        return _sines(
            t,
            np.array([self.amplitude]),
            np.array([self.freq_hz]),
            np.array([self.phase_rad]),
            self.t0,
            self.fade_s,
        )


def _sines(t, amps, freqs, phases, t0, fade_s):
    """Faded sum of sines; ``amps, freqs, phases`` of length k, ``t`` of shape ``(n,)``.

    Terms are accumulated one by one (not by a matrix product) so that the value at a time
    is bit-identical however many times are evaluated together.
    """
    tau = t - t0
    w, w1, w2 = _fade(tau, fade_s)
    s, c, s2 = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
    for a, f, ph in zip(amps, freqs, phases):
        om = 2.0 * np.pi * f
        sin, cos = np.sin(om * tau + ph), np.cos(om * tau + ph)
        s += a * sin
        c += a * om * cos  # d/dt of s
        s2 -= a * om**2 * sin  # d2/dt2 of s
    return w * s, w1 * s + w * c, w2 * s + 2.0 * w1 * c + w * s2


@dataclass(frozen=True)
class SumOfSines(Stimulus):
    r"""Sum of sinusoids sharing one start time and fade-in (see :class:`Sine`).

    .. math::

        p(t) = w(t - t_0) \sum_k A_k \sin\!\big(2\pi f_k (t - t_0) + \varphi_k\big)

    Parameters
    ----------
    amplitudes : sequence of float, shape (k,)
        Zero-to-peak amplitudes [rad or m].
    freqs_hz : sequence of float, shape (k,)
        Frequencies [Hz], each > 0.
    phases_rad : sequence of float, shape (k,), optional
        Phases at ``t0`` [rad]; zeros if omitted.
    t0 : float
        Start time [s].
    fade_s : float
        Duration of the common fade-in [s], >= 0.
    """

    amplitudes: tuple[float, ...]
    freqs_hz: tuple[float, ...]
    phases_rad: tuple[float, ...] | None = None
    t0: float = 0.0
    fade_s: float = 0.0

    def __post_init__(self):
        a = _vector("SumOfSines", "amplitudes", self.amplitudes, unit="rad or m")
        f = _vector("SumOfSines", "freqs_hz", self.freqs_hz, unit="Hz")
        if self.phases_rad is None:
            p = (0.0,) * len(a)
        else:
            p = _vector("SumOfSines", "phases_rad", self.phases_rad, unit="rad")
        if not len(a) == len(f) == len(p):
            raise ValueError(
                f"SumOfSines: amplitudes, freqs_hz and phases_rad must have the "
                f"same length, got {len(a)}, {len(f)} and {len(p)}"
            )
        if min(f) <= 0.0:
            raise ValueError(f"SumOfSines: freqs_hz must all be > 0 Hz, got {f}")
        _set(self, "amplitudes", a)
        _set(self, "freqs_hz", f)
        _set(self, "phases_rad", p)
        _set(self, "t0", _real("SumOfSines", "t0", self.t0, unit="s"))
        _set(self, "fade_s", _real("SumOfSines", "fade_s", self.fade_s, lo=0, unit="s"))

    def _eval(self, t):
        return _sines(
            t,
            np.array(self.amplitudes),
            np.array(self.freqs_hz),
            np.array(self.phases_rad),
            self.t0,
            self.fade_s,
        )


@dataclass(frozen=True)
class RaisedCosine(Stimulus):
    r"""COMTEST's raised-cosine displacement: from 0 to ``amplitude`` and held there.

    .. math::

        p(t) = \frac{A}{2}\left(1 - \cos\frac{\pi (t - t_0)}{T}\right),
        \quad t_0 \le t \le t_0 + T; \qquad p = 0 \text{ before}, \ A \text{ after}

    This is a one-way displacement (not an out-and-back pulse): the COMTEST
    raised-cosine translation stimulus moves the platform from rest to a new position,
    and its analysis (``RCinfo.m``) measures rise time, settling time and overshoot of the
    response relative to its final value.  The velocity
    :math:`\frac{\pi A}{2T}\sin\frac{\pi\tau}{T}` is a half-sine bell, continuous, but the
    acceleration :math:`\frac{\pi^2 A}{2T^2}\cos\frac{\pi\tau}{T}` jumps from 0 to
    :math:`+\pi^2A/(2T^2)` at ``t0`` and from :math:`-\pi^2A/(2T^2)` to 0 at ``t0 + T``:
    the profile is C1, as COMTEST defines it (use :class:`Step` for a C2 step).

    Parameters
    ----------
    amplitude : float
        Final displacement [m for translation, rad for tilt]; any sign.
    duration_s : float
        Duration ``T`` of the movement [s], > 0.
    t0 : float
        Start time [s].
    """

    amplitude: float
    duration_s: float
    t0: float = 0.0

    def __post_init__(self):
        _set(self, "amplitude", _real("RaisedCosine", "amplitude", self.amplitude))
        _set(
            self,
            "duration_s",
            _real("RaisedCosine", "duration_s", self.duration_s, lo=0, lo_open=True, unit="s"),
        )
        _set(self, "t0", _real("RaisedCosine", "t0", self.t0, unit="s"))

    def _eval(self, t):
        a, T = self.amplitude, self.duration_s
        tau = t - self.t0
        moving = (tau >= 0.0) & (tau < T)
        x = np.pi * np.clip(tau, 0.0, T) / T
        pos = np.where(tau >= T, a, np.where(moving, 0.5 * a * (1.0 - np.cos(x)), 0.0))
        vel = np.where(moving, 0.5 * a * np.pi / T * np.sin(x), 0.0)
        acc = np.where(moving, 0.5 * a * (np.pi / T) ** 2 * np.cos(x), 0.0)
        return pos, vel, acc


# --------------------------------------------------------------------------------------
# Pseudorandom ternary sequences
# --------------------------------------------------------------------------------------

#: The rate of COMTEST's files [Hz]: its platform files, its stimulus and every file its analysis reads
#: (``PRTSinfo.m``: "this version does not generalize over t").
COMTEST_SAMPLE_RATE_HZ: float = 100.0
#: COMTEST 4-stage register taps (``GenStim.m``, ``PRTS2012.m``): x_j = x_{j-4} - x_{j-3}.
COMTEST_FEEDBACK: tuple[int, ...] = (0, 0, -1, 1)
#: COMTEST register seed ``[x_{-1}, x_{-2}, x_{-3}, x_{-4}]``.
COMTEST_SEED: tuple[int, ...] = (0, 0, 0, 1)
#: Where COMTEST starts its cycle: sample 913 (1-based) of 2000 at 100 Hz = 9.12 s,
#: i.e. 12 samples (0.12 s) into state 37 of 80 (``ln=913`` in ``GenStim.m``).
COMTEST_START_S: float = 9.12
#: 5-stage taps used with Peterka's ``pseudogen3`` for the 242-state PRTS:
#: x_j = x_{j-3} - x_{j-4} - x_{j-5}.
PETERKA_FEEDBACK: tuple[int, ...] = (0, 0, 1, -1, -1)
#: A seed used with it in public code; any non-zero seed gives a cyclic shift.
PETERKA_SEED: tuple[int, ...] = (2, 0, 1, 0, 2)

#: Default ``(feedback, seed)`` per number of register stages.  Each feedback polynomial
#: is primitive over GF(3), so the sequence is maximal (period ``3**n - 1``).  n = 2 and 3
#: are the small registers found next to ``pseudogen3`` in public code.
PRTS_REGISTERS = types.MappingProxyType(
    {
        2: ((1, 1), (0, 2)),
        3: ((1, 0, -1), (1, 0, 2)),
        4: (COMTEST_FEEDBACK, COMTEST_SEED),
        5: (PETERKA_FEEDBACK, PETERKA_SEED),
    }
)

_MAX_STAGES = 12


@functools.lru_cache(maxsize=32)
def _register_run(feedback: tuple[int, ...], seed: tuple[int, ...]) -> tuple[tuple[int, ...], bool]:
    """Run the register for ``3**n - 1`` steps; return digits in {0,1,2} and maximality."""
    n = len(feedback)
    reg = list(seed)  # [x_{j-1}, ..., x_{j-n}]
    out = []
    seen = set()
    maximal = True
    for _ in range(3**n - 1):
        state = tuple(reg)
        if state in seen:
            maximal = False
        seen.add(state)
        x = sum(c * r for c, r in zip(feedback, reg)) % 3  # Python % is already >= 0
        out.append(x)
        reg = [x] + reg[:-1]
    maximal = maximal and tuple(reg) == tuple(seed)
    return tuple(out), maximal


def prts_sequence(n_stages: int, *, feedback=None, seed=None) -> np.ndarray:
    r"""Maximal-length pseudorandom ternary sequence from an ``n_stages`` shift register.

    The register holds the last ``n`` outputs :math:`[x_{j-1}, \dots, x_{j-n}]` (initially
    ``seed``) and produces

    .. math::

        x_j = \Big(\sum_{i=1}^{n} c_i\, x_{j-i}\Big) \bmod 3 \in \{0, 1, 2\},

    then shifts :math:`x_j` in.  The digit 2 is then mapped to -1.  This is Peterka's
    ``pseudogen3.m`` as used by COMTEST (``[x, xi] = pseudogen3(n, fb, seed, ppdt)`` with
    ``fb = c``; ``rem`` followed by ``+3`` for negatives is the same as ``mod 3``).

    Defaults (:data:`PRTS_REGISTERS`): n = 4 is COMTEST's register,
    :math:`x_j = x_{j-4} - x_{j-3}` with seed ``(0, 0, 0, 1)`` (80 states); n = 5 is
    :math:`x_j = x_{j-3} - x_{j-4} - x_{j-5}` with seed ``(2, 0, 1, 0, 2)`` (242 states, as
    in Peterka 2002).  Because the feedback polynomial is primitive, over one period the
    register passes through every non-zero state once, so +1 and -1 each occur
    :math:`3^{n-1}` times and 0 occurs :math:`3^{n-1} - 1` times: the sum is zero, and
    :math:`x_{j + N/2} = -x_j` (half-period antisymmetry, which is why a PRTS has no power
    at even harmonics).

    Parameters
    ----------
    n_stages : int
        Number of register stages, 2..12.
    feedback : sequence of int, shape (n_stages,), optional
        Taps :math:`c_i` in {-1, 0, 1, 2}; default from :data:`PRTS_REGISTERS`.
    seed : sequence of int, shape (n_stages,), optional
        Initial register :math:`[x_{-1}, \dots, x_{-n}]`, digits in {0, 1, 2}, not all 0.
        Another seed gives a cyclic shift of the same sequence.

    Returns
    -------
    ndarray of int, shape (3**n_stages - 1,)
        Values in {-1, 0, +1}.

    Raises
    ------
    ValueError
        On bad arguments, or if ``feedback`` does not give a maximal-length sequence.
    """
    n = _integer("prts_sequence", "n_stages", n_stages, lo=2, hi=_MAX_STAGES)
    if feedback is None or seed is None:
        if n not in PRTS_REGISTERS:
            raise ValueError(
                f"prts_sequence: no default register for n_stages={n} "
                f"(defaults: {sorted(PRTS_REGISTERS)}); pass feedback= and seed="
            )
        fb_default, seed_default = PRTS_REGISTERS[n]
        feedback = fb_default if feedback is None else feedback
        seed = seed_default if seed is None else seed
    fb = _digits("feedback", feedback, n, allowed=(-1, 0, 1, 2))
    sd = _digits("seed", seed, n, allowed=(0, 1, 2))
    if not any(sd):
        raise ValueError(f"prts_sequence: seed must not be all zeros, got {seed!r}")
    digits, maximal = _register_run(fb, sd)
    if not maximal:
        raise ValueError(
            f"prts_sequence: feedback {fb} is not maximal-length for "
            f"{n} stages (its polynomial is not primitive over GF(3))"
        )
    x = np.array(digits, dtype=int)
    x[x == 2] = -1
    return x


def _digits(name: str, value, n: int, *, allowed: tuple[int, ...]) -> tuple[int, ...]:
    try:
        vals = tuple(value)
    except TypeError:
        vals = None
    if (
        vals is None
        or len(vals) != n
        or any(isinstance(v, bool) or not isinstance(v, numbers.Integral) or v not in allowed for v in vals)
    ):
        raise ValueError(f"prts_sequence: {name} must be {n} integers in {set(allowed)}, got {value!r}")
    return tuple(int(v) for v in vals)


def comtest_prts_samples() -> np.ndarray:
    """COMTEST's theoretical PRTS cycle exactly as ``GenStim.m`` computes it.

    ``pseudogen3(4, [0 0 -1 1], [0 0 0 1], 25)`` integrates the 80-state sequence at 25
    points per state (sample k holds the sum of the first k velocity samples, k = 0..1999);
    the result is scaled to 100 peak-to-peak, rotated to start at sample 913 (1-based),
    offset so that it starts at 0, and divided by its maximum::

        prts = xi*100/(max(xi)-min(xi)); ln = 913;
        prts = [prts(ln:end) prts(1:ln-1)] - prts(ln);  prts1 = prts/max(prts);

    Dividing by the maximum makes the maximum exactly 1 but the minimum
    -1.00893 (= -113/112), so the peak-to-peak is 2.00893, not 2.  COMTEST's platform
    files (``prtsShort_<deg>.csv``) hold ``deg/2 * prts1`` after 1.97 s of zeros, so their
    peak-to-peak is 0.45 % above the nominal ``deg``.  ``PRTS2012.m`` instead uses
    ``-prts/std(abs(prts))*std(abs(stim))``, sign-flipped and scaled to measured data.

    Returns
    -------
    ndarray of float, shape (2000,)
        One 20 s cycle at 100 Hz (dimensionless, maximum 1).
    """
    x = prts_sequence(4, feedback=COMTEST_FEEDBACK, seed=COMTEST_SEED)
    per_state = round(0.25 * COMTEST_SAMPLE_RATE_HZ)  # ppdt = 25
    xi = np.concatenate([[0.0], np.cumsum(np.repeat(x, per_state).astype(float))])[: x.size * per_state]
    prts = xi * 100.0 / (xi.max() - xi.min())
    ln = round(COMTEST_START_S * COMTEST_SAMPLE_RATE_HZ) + 1  # 913, 1-based
    prts = np.concatenate([prts[ln - 1 :], prts[: ln - 1]]) - prts[ln - 1]
    return prts / prts.max()


@dataclass(frozen=True)
class PRTS(Stimulus):
    r"""Pseudorandom ternary sequence stimulus: ternary velocity, integrated to position.

    The ternary sequence :math:`s_k \in \{-1, 0, 1\}` (:func:`prts_sequence`) is the
    platform *velocity*, each state held for ``state_s``; the position is its integral,
    starting at 0:

    .. math::

        \dot p(t) = r\, s_{k(t)}, \qquad
        k(t) = \left\lfloor \frac{(t - t_s + t_\text{start}) \bmod T}{\Delta} \right\rfloor,
        \qquad T = (3^n - 1)\,\Delta

    with :math:`\Delta` = ``state_s``, :math:`t_\text{start}` = ``start_s`` (where in the
    cycle to begin) and :math:`t_s` = ``t0 + edge_s/2`` (:attr:`ideal_start_s`).  The
    sequence sums to zero over a cycle, so the position returns to 0 after every cycle and
    is periodic with period :math:`T`.  After ``cycles`` cycles the velocity returns to 0.

    The rate :math:`r` is chosen so that the peak-to-peak of the produced position is
    exactly ``amplitude`` (COMTEST and Peterka 2002 specify PRTS amplitude as
    peak-to-peak tilt: 0.5, 1, 2, 4, 8 deg).

    Smoothing: each velocity step is replaced by a quintic edge of width ``edge_s``
    centred on the step, equivalent to convolving the ideal velocity with a symmetric
    Beta(3,3) kernel of width ``edge_s``.  Outside the edges the position equals the
    ideal piecewise-linear PRTS delayed by ``edge_s/2``; acceleration is finite
    (:math:`\le 1.875\,|\Delta v|/\text{edge\_s}`) and continuous, and the spectrum is
    multiplied by a real (zero-phase) gain close to 1 below :math:`1/\text{edge\_s}`.
    The delay keeps the motion inside ``[t0, t0 + cycles*T + edge_s]``: nothing moves
    before ``t0``.  ``edge_s = 0`` gives the ideal PRTS with corners (its acceleration,
    a train of impulses, is reported as 0).

    Parameters
    ----------
    amplitude : float
        Peak-to-peak of the position [rad for tilt, m for translation], > 0.  For the
        opposite sign use ``-PRTS(...)``.
    n_stages : int
        Register stages: 4 gives COMTEST's 80-state (20 s) sequence, 5 the 242-state
        (60.5 s) sequence of Peterka 2002 (with the default 0.25 s states).
    cycles : int
        Number of full cycles, >= 1.
    t0 : float
        Start of the motion [s].
    edge_s : float
        Width of the velocity-step smoothing [s], >= 0, at most the shortest interval
        between velocity steps (``state_s``, or less with a mid-state ``start_s``).
    state_s : float
        Duration of one sequence state [s], > 0.
    start_s : float
        Cycle time at which to start [s], ``0 <= start_s < T``; the position is still 0 at
        the start.  :data:`COMTEST_START_S` reproduces COMTEST's shift.
    feedback, seed : sequence of int, optional
        Register taps and seed (see :func:`prts_sequence`).

    See Also
    --------
    PRTS.comtest, PRTS.peterka : the two standard sequences.
    comtest_prts_samples : COMTEST's own samples, for comparison.
    """

    amplitude: float
    n_stages: int = 4
    cycles: int = 1
    t0: float = 0.0
    edge_s: float = 0.05
    state_s: float = 0.25
    start_s: float = 0.0
    feedback: tuple[int, ...] | None = None
    seed: tuple[int, ...] | None = None
    _steps: _VelocitySteps = field(init=False, repr=False, compare=False)
    _scale: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        _set(
            self,
            "amplitude",
            _real("PRTS", "amplitude", self.amplitude, lo=0, lo_open=True, unit="peak-to-peak, rad or m"),
        )
        _set(self, "n_stages", _integer("PRTS", "n_stages", self.n_stages, lo=2, hi=_MAX_STAGES))
        _set(self, "cycles", _integer("PRTS", "cycles", self.cycles, lo=1))
        _set(self, "t0", _real("PRTS", "t0", self.t0, unit="s"))
        dt = _real("PRTS", "state_s", self.state_s, lo=0, lo_open=True, unit="s")
        _set(self, "state_s", dt)
        seq = prts_sequence(self.n_stages, feedback=self.feedback, seed=self.seed)
        if self.feedback is not None:
            _set(self, "feedback", tuple(int(c) for c in self.feedback))
        if self.seed is not None:
            _set(self, "seed", tuple(int(c) for c in self.seed))
        n_states = seq.size
        period = n_states * dt
        _set(
            self,
            "start_s",
            _real(
                "PRTS",
                "start_s",
                self.start_s,
                lo=0,
                hi=period,
                hi_open=True,
                unit=f"s; cycle = {period:g} s",
            ),
        )
        edge = _real("PRTS", "edge_s", self.edge_s, lo=0, unit="s")
        _set(self, "edge_s", edge)

        # Ideal step times relative to ideal_start_s and the state held after each.
        q = self.start_s / dt
        m = round(q)
        total = self.cycles * n_states
        if abs(q - m) < 1e-9:  # start on a state boundary
            tau = np.arange(total + 1) * dt
            states = seq[(m + np.arange(total)) % n_states]
        else:  # start inside state floor(q)
            m0 = math.floor(q)
            first = (1.0 - (q - m0)) * dt
            tau = np.concatenate([[0.0], first + np.arange(total) * dt, [total * dt]])
            states = seq[(m0 + np.arange(total + 1)) % n_states]
        steps = _VelocitySteps(self.ideal_start_s + tau, states.astype(float), edge)
        if edge > 0.0 and steps.min_spacing() < edge - 1e-12:
            raise ValueError(
                f"PRTS: edge_s must be <= the shortest interval between velocity "
                f"steps ({steps.min_spacing():g} s with state_s={dt:g}, "
                f"start_s={self.start_s:g}), got {edge!r}"
            )
        _set(self, "_steps", steps)
        _set(self, "_scale", self.amplitude / steps.peak_to_peak())

    @classmethod
    def comtest(cls, amplitude: float, cycles: int = 1, t0: float = 0.0, edge_s: float | None = None) -> PRTS:
        """COMTEST's 80-state, 20 s PRTS, starting where COMTEST starts it (9.12 s in).

        ``amplitude`` is the peak-to-peak [rad or m], exactly (COMTEST's own files are
        0.45 % larger, see :func:`comtest_prts_samples`). ``edge_s`` None: the class's default.
        """
        return cls(
            amplitude,
            n_stages=4,
            cycles=cycles,
            t0=t0,
            edge_s=cls.edge_s if edge_s is None else edge_s,
            state_s=0.25,
            start_s=COMTEST_START_S,
            feedback=COMTEST_FEEDBACK,
            seed=COMTEST_SEED,
        )

    @classmethod
    def peterka(cls, amplitude: float, cycles: int = 1, t0: float = 0.0, edge_s: float | None = None) -> PRTS:
        """The 242-state, 60.5 s PRTS of Peterka 2002 (J Neurophysiol 88:1097), from state 0.

        ``edge_s`` None: the class's default.
        """
        return cls(
            amplitude,
            n_stages=5,
            cycles=cycles,
            t0=t0,
            edge_s=cls.edge_s if edge_s is None else edge_s,
            state_s=0.25,
            start_s=0.0,
            feedback=PETERKA_FEEDBACK,
            seed=PETERKA_SEED,
        )

    @property
    def period_s(self) -> float:
        """Cycle duration ``(3**n_stages - 1) * state_s`` [s]."""
        return (3**self.n_stages - 1) * self.state_s

    @property
    def rate(self) -> float:
        """Velocity of a non-zero state [rad/s or m/s]."""
        return self._scale

    @property
    def ideal_start_s(self) -> float:
        """Time of the first ideal (unsmoothed) velocity step, ``t0 + edge_s/2`` [s]."""
        return self.t0 + 0.5 * self.edge_s

    def _eval(self, t):
        p, v, a = self._steps(t)
        return self._scale * p, self._scale * v, self._scale * a


# --------------------------------------------------------------------------------------
# Sampled profiles
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Profile(Stimulus):
    r"""A sampled profile interpolated by a cubic spline.

    Between the first and last sample time the value is the not-a-knot cubic spline
    through the samples (``scipy.interpolate.CubicSpline``), so it passes through every
    sample exactly, and ``vel``/``acc`` are the spline's first and second derivatives
    (acceleration continuous and piecewise linear).  Before the first sample the first
    value is held, after the last the last value, with ``vel = acc = 0`` there; if the
    spline's end derivatives are not zero, ``vel`` and ``acc`` jump at the ends
    (COMTEST profiles start and end at rest, where this does not arise).

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Sample times [s], finite and strictly increasing, n >= 2.
    value : array_like, shape (n,)
        Samples [rad, m or N], finite.
    """

    time_s: np.ndarray
    value: np.ndarray
    _spline: CubicSpline = field(init=False, repr=False)

    def __post_init__(self):
        t = np.array(self.time_s, dtype=float)
        y = np.array(self.value, dtype=float)
        if t.ndim != 1 or y.shape != t.shape or t.size < 2:
            raise ValueError(
                f"Profile: time_s and value must be 1-D of equal length >= 2, "
                f"got shapes {t.shape} and {y.shape}"
            )
        for name, arr in (("time_s", t), ("value", y)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(
                    f"Profile: {name} must be finite, got {float(arr[bad[0]])!r} at index {bad[0]}"
                )
        dec = np.flatnonzero(np.diff(t) <= 0.0)
        if dec.size:
            i = dec[0] + 1
            raise ValueError(
                f"Profile: time_s must be strictly increasing, got {float(t[i])!r} at index {i} after "
                f"{float(t[i - 1])!r}"
            )
        t.setflags(write=False)
        y.setflags(write=False)
        _set(self, "time_s", t)
        _set(self, "value", y)
        _set(self, "_spline", CubicSpline(t, y))

    @classmethod
    def from_csv(
        cls, path, column: str | int | None = None, *, time_column: str | int = 0, scale: float = 1.0
    ) -> Profile:
        """Read a ``time,value`` CSV file (with or without a header row).

        Parameters
        ----------
        path : str or Path
            CSV file.  Cells may be padded with spaces (as in COMTEST's
            ``prtsShort_*.csv``, which have no header); blank lines and lines starting
            with ``#`` are skipped.  A first row that does not parse as numbers is the
            header.
        column : str or int, optional
            Value column: a header name or a 0-based index.  Default: the only column
            other than the time column (an error if there are more).
        time_column : str or int
            Time column [s]: a header name or a 0-based index (default 0, the first).
        scale : float
            Factor applied to the values, e.g. ``np.pi/180`` for a profile in degrees.

        Raises
        ------
        ValueError
            One line naming the problem: missing file, missing column, a cell that is not
            a number, NaN or infinite, or time not strictly increasing.
        """
        scale = _real("Profile.from_csv", "scale", scale)
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"{p}: no such CSV file")
        try:
            with p.open(newline="") as fh:
                rows = [(reader_line, [c.strip() for c in row]) for reader_line, row in _csv_rows(fh)]
        except (UnicodeDecodeError, csv.Error) as err:
            raise ValueError(f"{p}: not a text CSV file ({str(err).splitlines()[0]})") from None
        if not rows:
            raise ValueError(f"{p}: no data rows")
        header = None
        if not all(_is_number(c) for c in rows[0][1]):
            header = rows[0][1]
            rows = rows[1:]
            if not rows:
                raise ValueError(f"{p}: header row but no data rows")
        ncol = len(header) if header is not None else len(rows[0][1])
        names = header if header is not None else [f"#{i}" for i in range(ncol)]
        ti = _column_index(p, "time_column", time_column, header, ncol)
        if column is None:
            others = [i for i in range(ncol) if i != ti]
            if len(others) != 1:
                raise ValueError(f"{p}: {ncol} columns {names}; say which is the value with column=")
            vi = others[0]
        else:
            vi = _column_index(p, "column", column, header, ncol)
            if vi == ti:
                raise ValueError(
                    f"{p}: column={column!r} is the time column (time_column={time_column!r}); "
                    "name the value column"
                )
        t = np.empty(len(rows))
        y = np.empty(len(rows))
        for k, (line, cells) in enumerate(rows):
            if len(cells) != ncol:
                raise ValueError(f"{p}: line {line} has {len(cells)} cells, expected {ncol}")
            for dest, ci in ((t, ti), (y, vi)):
                try:
                    val = float(cells[ci])
                except ValueError:
                    raise ValueError(
                        f"{p}: line {line} column {names[ci]!r}: {cells[ci]!r} is not a number"
                    ) from None
                if not math.isfinite(val):
                    raise ValueError(
                        f"{p}: line {line} column {names[ci]!r} is {cells[ci]!r}; values must be finite"
                    )
                dest[k] = val
        dec = np.flatnonzero(np.diff(t) <= 0.0)
        if dec.size:
            i = dec[0] + 1
            raise ValueError(
                f"{p}: time must be strictly increasing, line {rows[i][0]} has {float(t[i])!r} after "
                f"{float(t[i - 1])!r}"
            )
        return cls(t, y * scale)

    def _eval(self, t):
        t_lo, t_hi = self.time_s[0], self.time_s[-1]
        inside = (t >= t_lo) & (t <= t_hi)
        tc = np.clip(t, t_lo, t_hi)
        pos = self._spline(tc)
        vel = np.where(inside, self._spline(tc, 1), 0.0)
        acc = np.where(inside, self._spline(tc, 2), 0.0)
        return pos, vel, acc

    def _integral(self, t):
        """``int_{time_s[0]}^t pos``, the holds before and after the samples included."""
        t_lo, t_hi = self.time_s[0], self.time_s[-1]
        tc = np.clip(t, t_lo, t_hi)
        anti = self._spline.antiderivative()
        return (
            anti(tc)
            - anti(t_lo)
            + self.value[0] * np.minimum(t - t_lo, 0.0)
            + self.value[-1] * np.maximum(t - t_hi, 0.0)
        )

    def _step_mean(self, t, dt):
        return (self._integral(t + dt) - self._integral(t)) / dt


def _csv_rows(fh):
    """Yield ``(line_number, cells)`` for non-blank, non-comment CSV rows."""
    reader = csv.reader(fh)
    for row in reader:
        cells = list(row)
        while cells and not cells[-1].strip():  # trailing separator
            cells.pop()
        if not cells or cells[0].lstrip().startswith("#"):
            continue
        yield reader.line_num, cells


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _column_index(path: Path, arg: str, col, header, ncol: int) -> int:
    if isinstance(col, str):
        if header is None:
            raise ValueError(f"{path}: no header row, so {arg}={col!r} cannot be found; give a 0-based index")
        if col not in header:
            raise ValueError(f"{path}: no column {col!r} ({arg}); columns are {header}")
        return header.index(col)
    if isinstance(col, bool) or not isinstance(col, numbers.Integral) or not 0 <= col < ncol:
        raise ValueError(f"{path}: {arg} must be a column name or an index in 0..{ncol - 1}, got {col!r}")
    return int(col)


# --------------------------------------------------------------------------------------
# Pushes
# --------------------------------------------------------------------------------------


def _pulse(tau: np.ndarray, amp: float, dur: float):
    """Raised-cosine pulse ``amp*sin^2(pi*tau/dur)`` on ``[0, dur)``, and derivatives."""
    on = (tau >= 0.0) & (tau < dur)
    x = 2.0 * np.pi * np.clip(tau, 0.0, dur) / dur
    f = np.where(on, 0.5 * amp * (1.0 - np.cos(x)), 0.0)
    df = np.where(on, amp * np.pi / dur * np.sin(x), 0.0)
    d2f = np.where(on, 2.0 * amp * (np.pi / dur) ** 2 * np.cos(x), 0.0)
    return f, df, d2f


def _pulse_integral(tau: np.ndarray, amp: float, dur: float) -> np.ndarray:
    """``int_0^tau`` of :func:`_pulse` [N s]: 0 before the pulse, its impulse ``amp*dur/2`` after."""
    x = np.clip(tau, 0.0, dur)
    return 0.5 * amp * (x - dur / (2.0 * np.pi) * np.sin(2.0 * np.pi * x / dur))


@dataclass(frozen=True)
class PushPulse(Stimulus):
    r"""A raised-cosine force pulse on the torso.

    .. math::

        F(t) = F_0 \sin^2\!\frac{\pi (t - t_0)}{T}
             = \frac{F_0}{2}\left(1 - \cos\frac{2\pi(t - t_0)}{T}\right),
        \quad t_0 \le t < t_0 + T

    and 0 otherwise.  ``pos`` is the force [N]; ``vel`` and ``acc`` are its first and
    second time derivatives [N/s, N/s^2].  The force and its rate are continuous (C1);
    the second derivative jumps by :math:`2\pi^2F_0/T^2` at both ends.  Impulse
    :math:`F_0 T / 2` [N s].

    Parameters
    ----------
    amplitude_N : float
        Peak force [N], reached at ``t0 + duration_s/2``; positive pushes forward.
    t0 : float
        Start of the pulse [s].
    duration_s : float
        Duration [s], > 0.
    """

    amplitude_N: float
    t0: float
    duration_s: float

    def __post_init__(self):
        _set(self, "amplitude_N", _real("PushPulse", "amplitude_N", self.amplitude_N, unit="N"))
        _set(self, "t0", _real("PushPulse", "t0", self.t0, unit="s"))
        _set(
            self,
            "duration_s",
            _real("PushPulse", "duration_s", self.duration_s, lo=0, lo_open=True, unit="s"),
        )

    def _eval(self, t):
        return _pulse(t - self.t0, self.amplitude_N, self.duration_s)

    def _step_mean(self, t, dt):
        a, d = self.amplitude_N, self.duration_s
        return (_pulse_integral(t + dt - self.t0, a, d) - _pulse_integral(t - self.t0, a, d)) / dt


@dataclass(frozen=True)
class PulseTrain(Stimulus):
    """``count`` raised-cosine force pulses (see :class:`PushPulse`), one per period.

    Pulse k (k = 0 .. count-1) starts at ``t0 + k * period_s`` and lasts ``duration_s``.

    Parameters
    ----------
    amplitude_N : float
        Peak force of each pulse [N].
    t0 : float
        Start of the first pulse [s].
    period_s : float
        Interval between pulse starts [s], >= ``duration_s``.
    duration_s : float
        Duration of each pulse [s], > 0.
    count : int
        Number of pulses, >= 1.
    """

    amplitude_N: float
    t0: float
    period_s: float
    duration_s: float
    count: int

    def __post_init__(self):
        _set(self, "amplitude_N", _real("PulseTrain", "amplitude_N", self.amplitude_N, unit="N"))
        _set(self, "t0", _real("PulseTrain", "t0", self.t0, unit="s"))
        d = _real("PulseTrain", "duration_s", self.duration_s, lo=0, lo_open=True, unit="s")
        _set(self, "duration_s", d)
        _set(
            self,
            "period_s",
            _real("PulseTrain", "period_s", self.period_s, lo=d, unit=f"s; duration_s = {d:g}"),
        )
        _set(self, "count", _integer("PulseTrain", "count", self.count, lo=1))

    def _eval(self, t):
        rel = t - self.t0
        k = np.clip(np.floor(rel / self.period_s), 0, self.count - 1)
        return _pulse(rel - k * self.period_s, self.amplitude_N, self.duration_s)

    def _integral(self, t):
        """``int_{-inf}^t`` of the train [N s]: the whole pulses before ``t`` and the current one's part."""
        rel = t - self.t0
        k = np.clip(np.floor(rel / self.period_s), 0, self.count - 1)
        whole = 0.5 * self.amplitude_N * self.duration_s * k
        return whole + _pulse_integral(rel - k * self.period_s, self.amplitude_N, self.duration_s)

    def _step_mean(self, t, dt):
        return (self._integral(t + dt) - self._integral(t)) / dt


# --------------------------------------------------------------------------------------
# Convenience
# --------------------------------------------------------------------------------------


def sample(stimulus: Stimulus, t) -> np.ndarray:
    """Evaluate ``stimulus`` at ``t`` and stack the result.

    Parameters
    ----------
    stimulus : Stimulus
    t : float or array_like, shape (n,)
        Times [s]; a float counts as n = 1.

    Returns
    -------
    ndarray, shape (n, 3)
        Columns ``[pos, vel, acc]``.
    """
    if not isinstance(stimulus, Stimulus):
        raise ValueError(f"sample: stimulus must be a Stimulus, got {stimulus!r}")
    m = stimulus(np.atleast_1d(_times(t)))
    return np.column_stack([m.pos, m.vel, m.acc])

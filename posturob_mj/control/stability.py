r"""Stability of the linearized closed loop with its delays: poles and margins at the actuators.

The plant is the upright linearization :func:`posturob_mj.physics.linear.corrected`, from the torques
``T = [Tl, Tt]`` to the 10 outputs ``y`` (:math:`P(s) = C(sI-A)^{-1}B + D`); the controller is its
:class:`~posturob_mj.control.controllers.LinearForm`: a delayed part :math:`K(s)` and an undelayed (passive)
part :math:`D_p`. Broken at the actuators, the loop's return ratio is

.. math::

    L(s) = L_n(s) + L_p(s), \qquad
    L_n(s) = -K(s)\,P(s)\,e^{-s(\tau + \tau_0)}, \qquad L_p(s) = -D_p\,P(s)\,e^{-s\tau_0},

with :math:`\tau = \tau_s + \tau_m` the controller's delay and :math:`\tau_0 = \tfrac32\Delta t` that of
the sampled loop (:class:`~posturob_mj.control.controllers.SampledLoop` adds one sample of transport delay
and a
zero-order hold, which is half a sample of delay to first order; ``dt=0`` treats the controller as
continuous). The closed loop's characteristic equation is :math:`\det(I + L(s)) = 0`;
:func:`sampled_closed_loop_poles` is its exact discrete-time counterpart.

What is computed
----------------
* :func:`closed_loop_poles` -- the characteristic roots, the delays replaced by cascades of Padé
  sections (default [3/3] per 10 ms: phase error < 1e-6 rad below 50 rad/s, 1e-4 rad at 100 rad/s).
* :func:`sampled_closed_loop_poles` -- the eigenvalues (z-plane) of the exact sampled loop: the plant
  discretized with a zero-order hold, the delays as shift registers, the controller's states by forward
  Euler, as the controllers integrate them.
* :func:`delay_margin` -- the smallest extra delay :math:`\Delta` of the delayed (neural) path for which
  a root reaches the imaginary axis. Exact, from the eigenvalue loci of
  :math:`M(j\omega) = (I + L_p)^{-1} L_n`: :math:`\det(I + L_p + e^{-j\omega\Delta} L_n) = 0` iff an
  eigenvalue :math:`\mu` of :math:`M` has :math:`\mu e^{-j\omega\Delta} = -1`, so at a frequency where
  :math:`|\mu| = 1` the extra delay :math:`((\arg\mu - \pi) \bmod 2\pi)/\omega` puts a root on the axis.
  Without a passive path :math:`M = L`.
* :func:`margins` -- that, the **phase margin** of :math:`L` (a common phase shift of both torques) and
  the **gain margins** (the range of a common gain on both torques that keeps the loop stable; the
  plant is unstable, so there is a lower limit too), found on the Padé closed loop.

Notes
-----
All margins presume a stable nominal loop and mean "distance to the first loss of stability"; the
:class:`Margins` record says whether the nominal loop is stable. A root at :math:`s = 0` does not move
with the delay: the delay margin cannot see it, the gain margins do. Frequencies in rad/s, delays in s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from posturob_mj.control.controllers import Controller, LinearForm
from posturob_mj.physics import linear
from posturob_mj.physics.parameters import Parameters

__all__ = [
    "Plant",
    "Margins",
    "plant",
    "loop_delay_s",
    "pade",
    "return_ratio",
    "closed_loop_matrix",
    "closed_loop_poles",
    "sampled_closed_loop_poles",
    "delay_margin",
    "phase_margin",
    "gain_margins",
    "margins",
    "analyze",
]


@dataclasses.dataclass(frozen=True, eq=False)
class Plant:
    """Linear plant from ``[Tl, Tt]`` to the 10 outputs: ``x' = A x + B T``, ``y = C x + D T``.

    Shapes ``A`` (4, 4), ``B`` (4, 2), ``C`` (10, 4), ``D`` (10, 2); deviations from upright.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def transfer(self, s) -> np.ndarray:
        """:math:`P(s)`, shape (..., 10, 2)."""
        s = np.asarray(s, dtype=complex)
        X = np.linalg.solve(
            s[..., None, None] * np.eye(4) - self.A, np.broadcast_to(self.B, s.shape + self.B.shape)
        )
        return self.C @ X + self.D


def plant(params: Parameters = Parameters()) -> Plant:
    """The upright linearization :func:`posturob_mj.physics.linear.corrected` of ``params`` as a
    :class:`Plant`."""
    ss = linear.corrected(params).state_space("T")
    return Plant(np.array(ss.A), np.array(ss.B), np.array(ss.C), np.array(ss.D))


@dataclasses.dataclass(frozen=True)
class Margins:
    """Stability margins of the loop broken at the actuators (see the module docstring).

    Parameters
    ----------
    stable : bool
        The nominal closed loop (Padé) has all its poles in the open left half-plane.
    spectral_abscissa : float
        Largest real part of the nominal closed-loop poles [1/s].
    loop_delay_s : float
        The nominal delay of the delayed path, :math:`\\tau + \\tfrac32\\Delta t` [s].
    delay_margin_s : float
        Extra delay of the delayed path before a root reaches the imaginary axis [s] (``inf`` if no
        crossover).
    delay_margin_frequency : float
        Frequency of that crossover [rad/s].
    phase_margin_deg : float
        Smallest phase shift of both torques, lag or lead, that puts a root on the axis [deg].
    gain_margin_lower, gain_margin_upper : float
        The loop stays stable for common torque gains in ``(gain_margin_lower, gain_margin_upper)``
        (``0`` and ``inf`` if not found within the search range, 1e-2 to 1e2).
    """

    stable: bool
    spectral_abscissa: float
    loop_delay_s: float
    delay_margin_s: float
    delay_margin_frequency: float
    phase_margin_deg: float
    gain_margin_lower: float
    gain_margin_upper: float

    @property
    def gain_margin_upper_db(self) -> float:
        """:attr:`gain_margin_upper` in dB."""
        return 20.0 * math.log10(self.gain_margin_upper)

    @property
    def gain_margin_lower_db(self) -> float:
        """:attr:`gain_margin_lower` in dB (negative)."""
        return 20.0 * math.log10(self.gain_margin_lower) if self.gain_margin_lower > 0 else -math.inf


def _check_dt(dt: float) -> float:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt >= 0.0):
        raise ValueError(f"dt: expected a sample time >= 0 s, got {dt!r}")
    return float(dt)


def loop_delay_s(form: LinearForm, dt: float) -> float:
    """Delay of the delayed path, :math:`\\tau_s + \\tau_m + 1.5\\,dt` [s] (``dt = 0``: continuous)."""
    return form.delay_s + 1.5 * _check_dt(dt)


def pade(delay_s: float, *, section_s: float = 0.01, order: int = 3):
    r"""State-space approximation of :math:`e^{-s\tau}` by a cascade of [order/order] Padé sections.

    Each section approximates ``delay_s / n`` with ``n = ceil(delay_s / section_s)``; the cascade is far
    better conditioned than one high-order Padé approximant.

    Returns
    -------
    (A, B, C, D) : ndarrays, shapes (n*order, n*order), (n*order, 1), (1, n*order), (1, 1)
        SISO; an empty system (``D = 1``) for ``delay_s = 0``.
    """
    if not (isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s: expected >= 0 s, got {delay_s!r}")
    if not (isinstance(order, int) and 1 <= order <= 8):
        raise ValueError(f"order: expected an integer from 1 to 8, got {order!r}")
    if not (isinstance(section_s, (int, float)) and section_s > 0.0):
        raise ValueError(f"section_s: expected > 0 s, got {section_s!r}")
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    if delay_s == 0.0:
        return A, B, C, D
    n = math.ceil(delay_s / section_s - 1e-9)
    h = delay_s / n
    m = order
    coef = [
        math.factorial(2 * m - k)
        * math.factorial(m)
        / (math.factorial(2 * m) * math.factorial(k) * math.factorial(m - k))
        for k in range(m + 1)
    ]
    num = [coef[k] * (-h) ** k for k in range(m, -1, -1)]  # highest power first
    den = [coef[k] * h**k for k in range(m, -1, -1)]
    a, b, c, d = scipy.signal.tf2ss(num, den)
    for _ in range(n):  # series connection: (A, B, C, D) then (a, b, c, d)
        A = np.block([[A, np.zeros((A.shape[0], a.shape[0]))], [b @ C, a]])
        B = np.vstack([B, b @ D])
        C = np.hstack([d @ C, c])
        D = d @ D
    return A, B, C, D


def _ratios(form: LinearForm, plant_: Plant, omega, dt: float, extra_delay_s: float):
    """``(L_n, L_p)`` at ``j omega``, shapes (n, 2, 2)."""
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    s = 1j * w
    P = plant_.transfer(s)
    t0 = 1.5 * _check_dt(dt)
    Ln = -(form.transfer(s) @ P) * np.exp(-s * (form.delay_s + t0 + extra_delay_s))[:, None, None]
    Lp = -(form.D_passive @ P) * np.exp(-s * t0)[:, None, None]
    return Ln, Lp


def return_ratio(
    form: LinearForm, plant_: Plant, omega, *, dt: float = 1e-3, extra_delay_s: float = 0.0
) -> np.ndarray:
    r"""Return ratio at the actuators :math:`L(j\omega) = L_n + L_p`, shape (n, 2, 2), ``omega`` (n,) [rad/s].

    ``extra_delay_s`` is added to the delayed path.
    """
    Ln, Lp = _ratios(form, plant_, omega, dt, extra_delay_s)
    return Ln + Lp


def closed_loop_matrix(
    form: LinearForm,
    plant_: Plant,
    *,
    dt: float = 1e-3,
    extra_delay_s: float = 0.0,
    gain: float = 1.0,
    section_s: float = 0.01,
    order: int = 3,
) -> np.ndarray:
    r"""State matrix of the closed loop, each delay replaced by a Padé cascade (:func:`pade`).

    State ``[x (4), xi (nc), delayed-path states, passive-path states]``; the torques applied are
    ``gain * (delay(K y) + delay_0(D_p y))``, and ``y = C x + D T`` with the applied ``T``.
    """
    t0 = 1.5 * _check_dt(dt)
    two = np.eye(2)
    blocks = []
    for tau in (form.delay_s + t0 + extra_delay_s, t0):
        blocks.append([np.kron(two, m) for m in pade(tau, section_s=section_s, order=order)])
    (A1, B1, C1, E1), (A0, B0, C0, E0) = blocks
    if not form.has_passive:
        A0, B0, C0, E0 = np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.zeros((2, 2))
    Ap, Bp, Cp, Dp = plant_.A, plant_.B, plant_.C, plant_.D
    nc, n1, n0 = form.n_states, A1.shape[0], A0.shape[0]
    n = 4 + nc + n1 + n0
    eye = np.eye(n)
    X, XI = eye[:4], eye[4 : 4 + nc]
    Z1, Z0 = eye[4 + nc : 4 + nc + n1], eye[4 + nc + n1 :]
    # T = g (C1 z1 + E1 (Ck xi + Dk y) + C0 z0 + E0 Dp_ y), y = Cp x + Dp T: solved for T.
    F = E1 @ form.D + E0 @ form.D_passive
    T = gain * np.linalg.solve(np.eye(2) - gain * F @ Dp, C1 @ Z1 + E1 @ form.C @ XI + C0 @ Z0 + F @ Cp @ X)
    Y = Cp @ X + Dp @ T
    return np.vstack(
        [
            Ap @ X + Bp @ T,
            form.A @ XI + form.B @ Y,
            A1 @ Z1 + B1 @ (form.C @ XI + form.D @ Y),
            A0 @ Z0 + B0 @ (form.D_passive @ Y),
        ]
    )


def closed_loop_poles(form: LinearForm, plant_: Plant, **kwargs) -> np.ndarray:
    """Characteristic roots of the closed loop (Padé), sorted by decreasing real part [1/s].

    Keywords as :func:`closed_loop_matrix`.
    """
    ev = np.linalg.eigvals(closed_loop_matrix(form, plant_, **kwargs))
    return ev[np.argsort(-ev.real)]


def sampled_closed_loop_poles(
    form: LinearForm, plant_: Plant, dt: float, *, extra_samples: int = 0, gain: float = 1.0
) -> np.ndarray:
    r"""Eigenvalues of the exact sampled loop of :class:`~posturob_mj.control.controllers.SampledLoop`
    (z-plane).

    Plant :math:`x_{k+1} = \Phi x_k + \Gamma T_k` (zero-order hold over the step), :math:`y_k = C x_k + D
    T_k`; the command computed at step ``k`` from :math:`y_{k-1-n_s}` is applied at step ``k + n_m``,
    plus the passive path's :math:`D_p y_{k-1}`. The controller is linear, so its delays are lumped on
    its output: :math:`T_k = g\,(c_{k-N} + D_p y_{k-1})`, :math:`N = 1 + n_s + n_m` (+ ``extra_samples``),
    :math:`c_k = C_K\xi_k + D_K y_k`, :math:`\xi_{k+1} = \xi_k + \Delta t(A_K\xi_k + B_K y_k)`. Stable iff
    all :math:`|z| < 1`.

    Returns
    -------
    ndarray, shape (4 + nc + 2N + 2,)
        Sorted by decreasing modulus.
    """
    if not (isinstance(extra_samples, (int, np.integer)) and extra_samples >= 0):
        raise ValueError(f"extra_samples: expected an integer >= 0, got {extra_samples!r}")
    if not dt > 0.0:
        raise ValueError(f"dt: expected a sample time > 0 s, got {dt!r}")
    N = 1 + round(form.sensory_delay_s / dt) + round(form.motor_delay_s / dt) + int(extra_samples)
    M = scipy.linalg.expm(np.block([[plant_.A, plant_.B], [np.zeros((2, 6))]]) * dt)
    Phi, Gam = M[:4, :4], M[:4, 4:]
    nc = form.n_states
    # State [x (4), xi (nc), c_{k-1} ... c_{k-N} (2N), p_k = D_p y_{k-1} (2)].
    n = 4 + nc + 2 * N + 2
    eye = np.eye(n)
    X, XI, OLDEST, PAS = eye[:4], eye[4 : 4 + nc], eye[n - 4 : n - 2], eye[n - 2 :]
    T = gain * (OLDEST + PAS)
    Y = plant_.C @ X + plant_.D @ T
    F = np.vstack(
        [
            Phi @ X + Gam @ T,
            XI + dt * (form.A @ XI + form.B @ Y),
            form.C @ XI + form.D @ Y,  # becomes c_{k-1}
            eye[4 + nc : n - 4],  # the register shifts by one
            form.D_passive @ Y,
        ]
    )
    ev = np.linalg.eigvals(F)
    return ev[np.argsort(-np.abs(ev))]


def _crossings(f, w):
    """Refined roots of the continuous f on the grid w (sign changes)."""
    v = f(w)
    out = []
    for i in np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]:
        out.append(scipy.optimize.brentq(f, w[i], w[i + 1], xtol=1e-12, rtol=1e-12))
    return out


def _eig2(L):
    """Eigenvalues of a stack of 2x2 matrices, shape (n, 2)."""
    tr = L[:, 0, 0] + L[:, 1, 1]
    det = L[:, 0, 0] * L[:, 1, 1] - L[:, 0, 1] * L[:, 1, 0]
    r = np.sqrt(tr**2 / 4 - det + 0j)
    return np.stack([tr / 2 + r, tr / 2 - r], -1)


def _unit_crossings(ratio, w_min, w_max, n_grid):
    """``(omega, lag)`` where an eigenvalue of ``ratio(omega)`` (n, 2, 2) crosses the unit circle; ``lag``
    is the extra phase lag [rad, 0 to 2 pi] that takes it to -1."""
    w = np.geomspace(w_min, w_max, n_grid)

    def excess(branch):
        """|lambda| - 1 of the smaller (branch 0) or larger (1) eigenvalue: continuous in w."""

        def f(w_):
            v = np.sort(np.abs(_eig2(ratio(w_))), axis=-1)[:, branch] - 1.0
            return v if np.ndim(w_) else float(v[0])

        return f

    out = []
    for branch in (0, 1):
        for wc in _crossings(excess(branch), w):
            lam = _eig2(ratio(wc))[0]
            lam = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
            out.append((wc, float((np.angle(lam) - math.pi) % (2 * math.pi))))
    return out


def delay_margin(
    form: LinearForm,
    plant_: Plant,
    *,
    dt: float = 1e-3,
    w_min: float = 1e-2,
    w_max: float = 1e3,
    n_grid: int = 20000,
) -> tuple[float, float]:
    r"""Extra delay of the delayed path that first puts a root on the imaginary axis (module docstring).

    Parameters
    ----------
    form : LinearForm
    plant_ : Plant
    dt : float
        Sample time of the loop [s] (adds 1.5 dt of delay; 0 for a continuous controller).
    w_min, w_max : float
        Frequency range searched for crossovers [rad/s]. The loops here cross over between 1 and 60
        rad/s.
    n_grid : int
        Log-spaced grid points; each crossover is refined by Brent's method on the sorted eigenvalue
        magnitudes, which are continuous in frequency.

    Returns
    -------
    (delay_margin_s, frequency_rad_s) : floats
        ``(inf, nan)`` if no eigenvalue crosses the unit circle.
    """

    def ratio(w):
        Ln, Lp = _ratios(form, plant_, w, dt, 0.0)
        return np.linalg.solve(np.eye(2) + Lp, Ln) if form.has_passive else Ln

    best = (math.inf, math.nan)
    for wc, lag in _unit_crossings(ratio, w_min, w_max, n_grid):
        if lag / wc < best[0]:
            best = (lag / wc, wc)
    return float(best[0]), float(best[1])


def phase_margin(
    form: LinearForm,
    plant_: Plant,
    *,
    dt: float = 1e-3,
    w_min: float = 1e-2,
    w_max: float = 1e3,
    n_grid: int = 20000,
) -> float:
    """Smallest common phase shift of both torques (lag or lead) that puts a root on the axis [deg].

    From the unit-circle crossings of the eigenvalues of the return ratio :math:`L(j\\omega)`; ``inf``
    if there are none. Arguments as :func:`delay_margin`.
    """
    pm = math.inf
    for _, lag in _unit_crossings(lambda w: return_ratio(form, plant_, w, dt=dt), w_min, w_max, n_grid):
        pm = min(pm, math.degrees(min(lag, 2 * math.pi - lag)))
    return pm


def gain_margins(
    form: LinearForm, plant_: Plant, *, dt: float = 1e-3, k_far: float = 100.0
) -> tuple[float, float]:
    """The range ``(lower, upper)`` of a common gain on both torques that keeps the loop stable.

    Found on the Padé closed loop, stepping the gain from 1 outwards by factors of 1.02 and bisecting
    the first change to instability; ``(0, inf)`` where none is found up to ``k_far`` (down to
    ``1 / k_far``), ``(nan, nan)`` if the nominal loop is unstable.
    """
    return (
        _gain_limit(form, plant_, dt, up=False, k_far=k_far),
        _gain_limit(form, plant_, dt, up=True, k_far=k_far),
    )


def _gain_limit(form, plant_, dt, *, up: bool, k_far: float) -> float:
    """First gain, going from 1 outwards (geometric steps of 2 %, then bisection), that destabilizes."""

    def unstable(k):
        return closed_loop_poles(form, plant_, dt=dt, gain=k, section_s=0.02)[0].real >= 0.0

    if unstable(1.0):
        return math.nan
    ratio = 1.02 if up else 1 / 1.02
    k_prev, k = 1.0, ratio
    while (k < k_far) if up else (k > 1 / k_far):
        if unstable(k):
            lo, hi = k_prev, k
            for _ in range(30):
                mid = math.sqrt(lo * hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return hi
        k_prev, k = k, k * ratio
    return math.inf if up else 0.0


def margins(form: LinearForm, plant_: Plant, *, dt: float = 1e-3) -> Margins:
    """Stability, delay, phase and gain margins of the loop broken at the actuators (module docstring).

    Parameters
    ----------
    form : LinearForm
    plant_ : Plant
    dt : float
        Sample time of the loop [s] (adds 1.5 dt of delay; 0 for a continuous controller).

    Returns
    -------
    Margins
    """
    abscissa = float(closed_loop_poles(form, plant_, dt=dt)[0].real)
    dm, dm_w = delay_margin(form, plant_, dt=dt)
    lo, hi = gain_margins(form, plant_, dt=dt)
    return Margins(
        stable=abscissa < 0.0,
        spectral_abscissa=abscissa,
        loop_delay_s=loop_delay_s(form, dt),
        delay_margin_s=dm,
        delay_margin_frequency=dm_w,
        phase_margin_deg=phase_margin(form, plant_, dt=dt),
        gain_margin_lower=lo,
        gain_margin_upper=hi,
    )


def analyze(controller: Controller, params: Parameters = Parameters(), *, dt: float = 1e-3) -> Margins:
    """:func:`margins` of ``controller.linear_form(params)`` on :func:`plant` ``(params)``."""
    return margins(controller.linear_form(params), plant(params), dt=dt)

r"""Model-based prediction of a perturbation experiment's frequency-response function (FRF).

The closed loop of the robot and its controller is linearized about the upright posture and solved in
the frequency domain, delays included exactly (:math:`e^{-s\tau}`, no Padé approximation); the result
is the FRF from a stimulus (platform tilt, translation, or the push) to any response that
:mod:`posturob_mj.analysis.report` estimates from a simulated record: the centre-of-mass angle, the leg and
the trunk in space, any of the 10 outputs, the torques. At small stimulus amplitudes the simulated and
the predicted FRF agree (``tests/test_prediction.py``); where they part, the run left the linear
range (lift-off, saturation, large angles).

Pipeline, top to bottom:

1. :func:`linearize_controller` -- the controller as an LTI map from the 10 outputs and the platform's
   tilt encoder to the torques, :class:`ControllerLinearization`: by central differences of
   :meth:`~posturob_mj.control.controllers.Controller.torques` for a memoryless controller, or from the
   controller's own :meth:`~posturob_mj.control.controllers.Controller.linear_form` for one with internal
   state.
2. :func:`closed_loop` -- the plant :func:`posturob_mj.physics.linear.linearize` about
   :func:`~posturob_mj.physics.linear.upright_equilibrium` (holding torques) closed with it,
   :class:`ClosedLoop`.
3. :meth:`ClosedLoop.frequency_response` -- the FRF of named responses at given frequencies.
4. :func:`predict_frf` -- the same, averaged over the harmonics of each frequency bin exactly as the
   estimate of :func:`posturob_mj.analysis.report.trajectory_frf` averages them, so that the two can be
   compared bin by bin (:func:`compare`).

Notes
-----
Equations, in deviations from the upright operating point (:math:`x_0 = 0`, holding torques
:math:`T_0`). The plant (``Fd = [x_ddot, theta1, theta1_dot, theta1_ddot, Fe]``):

.. math::

    s X = A X + B T + N F_d, \qquad Y = C X + D T + N_{out} F_d .

A stimulus of complex amplitude 1 at :math:`s = 2\pi i f` enters through
:math:`F_d = e(s)`: tilt :math:`e = [0, 1, s, s^2, 0]` (the platform's tilt, its rate and its
acceleration), translation :math:`e = [s^2, 0, 0, 0, 0]` (``x`` [m] enters as its acceleration),
push :math:`e = [0, 0, 0, 0, 1]`. The controller sees the outputs and the tilt encoder
:math:`\theta_1` (1 for a tilt stimulus, else 0), both delayed:

.. math::

    T = \underbrace{\big(E(s)\,K(\sigma) + E_p(s)\,D_p\big)}_{\mathcal K(s)}\,[Y;\ \theta_1], \qquad
    E(s) = e^{-s(\tau_s + \tau_m)}\,E_p(s), \qquad
    E_p(s) = \underbrace{e^{-s\Delta t}\,\frac{1 - e^{-s\Delta t}}{s\Delta t}}_{\text{sampled loop only}}

with :math:`K(\sigma) = C_K (\sigma I - A_K)^{-1} B_K + D_K`, where :math:`\sigma = s` for a continuous
controller and :math:`\sigma = (e^{s\Delta t} - 1)/\Delta t` for a sampled one, whose states are
integrated by forward Euler (:class:`~posturob_mj.control.controllers.LinearForm`), and :math:`D_p` the
passive
path (:meth:`~posturob_mj.control.controllers.Controller.passive_torques`), which bypasses the controller's
delays. The sampled loop of :class:`~posturob_mj.control.controllers.SampledLoop` adds one sample of transport
delay and a zero-order hold over the step (:math:`E_p`). Solving, with :math:`P = C(sI-A)^{-1}B + D`,
:math:`Q = C(sI-A)^{-1}N e + N_{out} e` and :math:`\mathcal K = [\mathcal K_y, \mathcal K_\theta]`:

.. math::

    (I - \mathcal K_y P)\,T = \mathcal K_y Q + \mathcal K_\theta\,\theta_1, \qquad
    X = (sI - A)^{-1}(B T + N e).

Responses: the centre-of-mass angle (:attr:`posturob_mj.simulation.trajectory.Trajectory.com_angle`),
linearized
by central differences of :func:`posturob_mj.physics.analytic.centre_of_mass`; ``leg_in_space`` =
:math:`\theta_1 + \theta_2`; ``trunk_in_space`` = :math:`\theta_1 + \theta_2 + \theta_3`; the 10
outputs :math:`Y`; the torques ``Tl``, ``Tt`` (deviations from the holding torque, as a record samples
them: the held value at the start of each step, i.e. :math:`T / \text{hold}`); the platform's
own ``theta1`` and ``x``. Units: rad, m, N m per unit of stimulus (rad for tilt, m for translation, N
for the push); phases in radians, negative = the response lags.

Limitations: the sampled loop is treated as a continuous-time system with the transfer of its hold;
this is exact for the hold and the delays, and neglects aliasing (the stimuli's power above the Nyquist
frequency of a 1 kHz loop is nil). A controller with internal state is linearized only through its
:meth:`~posturob_mj.control.controllers.Controller.linear_form`; its ``theta1`` input is then taken by central
differences of the first call after a reset (the feedthrough), which is exact for controllers that
read the encoder without filtering it (and for :class:`~posturob_mj.control.controllers.IndependentChannel`,
which ignores it), and would miss a state driven by the encoder.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from posturob_mj.analysis.frf import Bins
from posturob_mj.control.controllers import Controller
from posturob_mj.physics import analytic, linear
from posturob_mj.physics.parameters import Parameters

__all__ = [
    "CHANNELS",
    "RESPONSES",
    "ControllerLinearization",
    "ClosedLoop",
    "Agreement",
    "linearize_controller",
    "closed_loop",
    "predict_frf",
    "compare",
]

#: Stimulus channels and the columns of ``Fd`` they drive (see the module Notes).
CHANNELS = ("tilt", "translation", "push")

#: Responses :meth:`ClosedLoop.frequency_response` can predict (besides the 10 outputs).
RESPONSES = ("com_angle", "leg_in_space", "trunk_in_space", "theta1", "x", "Tl", "Tt") + tuple(
    analytic.OUTPUT_NAMES
)

_N_OUT = len(analytic.OUTPUT_NAMES)
_N_IN = _N_OUT + 1  # the 10 outputs and the tilt encoder


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerLinearization:
    r"""A controller linearized about upright: an LTI map from ``[y (10), theta1]`` to ``[Tl, Tt]``.

    .. math::

        \dot\xi = A\,\xi + B\,u_d, \qquad T = C\,\xi + D\,u_d + D_p\,u, \qquad
        u = [\tilde y;\ \tilde\theta_1], \quad u_d = u\ \text{delayed by}\ \tau_s + \tau_m

    Parameters
    ----------
    A : ndarray, shape (nc, nc)
    B : ndarray, shape (nc, 11)
    C : ndarray, shape (2, nc)
    D : ndarray, shape (2, 11)
        Columns: the outputs of :data:`posturob_mj.physics.analytic.OUTPUT_NAMES`, then ``theta1``
        [N m per output unit, N m/rad].
    sensory_delay_s, motor_delay_s : float
        The controller's delays [s].
    sampled : bool
        Runs as a sampled controller (:class:`~posturob_mj.control.controllers.SampledLoop`): one sample of
        transport delay, a zero-order hold, states by forward Euler. False for a ``continuous`` law.
    dt : float
        Sample time of the loop [s].
    method : {"finite_differences", "linear_form"}
        How it was obtained (:func:`linearize_controller`).
    D_passive : ndarray, shape (2, 11)
        The passive path (:meth:`~posturob_mj.control.controllers.Controller.passive_torques`), which bypasses
        the controller's delays (the sampled loop's one sample and hold still apply); zeros for most
        controllers. Its ``theta1`` column is zero.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sensory_delay_s: float
    motor_delay_s: float
    sampled: bool
    dt: float
    method: str
    D_passive: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.D_passive is None:
            object.__setattr__(self, "D_passive", np.zeros((2, _N_IN)))
        nc = np.shape(self.A)[0] if np.size(self.A) else 0
        for name, shape in {
            "A": (nc, nc),
            "B": (nc, _N_IN),
            "C": (2, nc),
            "D": (2, _N_IN),
            "D_passive": (2, _N_IN),
        }.items():
            a = np.array(getattr(self, name), dtype=float).reshape(shape)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: expected finite entries, got {a!r}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_states(self) -> int:
        """Number of controller states ``nc``."""
        return self.A.shape[0]

    def transfer(self, s) -> np.ndarray:
        r""":math:`K(\sigma)`, shape (..., 2, 11), delays excluded (``sigma`` of the module Notes)."""
        s = np.asarray(s, dtype=complex)
        K = np.broadcast_to(self.D.astype(complex), s.shape + self.D.shape).copy()
        if self.n_states:
            sigma = (np.exp(s * self.dt) - 1.0) / self.dt if self.sampled else s
            X = np.linalg.solve(
                sigma[..., None, None] * np.eye(self.n_states) - self.A,
                np.broadcast_to(self.B, s.shape + self.B.shape),
            )
            K += self.C @ X
        return K

    def hold(self, s) -> np.ndarray:
        r"""Zero-order hold over one step, :math:`(1 - e^{-s\Delta t})/(s\Delta t)` (1 if continuous)."""
        s = np.asarray(s, dtype=complex)
        if not self.sampled:
            return np.ones(s.shape, dtype=complex)
        h = s * self.dt
        safe = np.where(h == 0, 1.0, h)
        return np.where(h == 0, 1.0, (1.0 - np.exp(-safe)) / safe)

    def sample_delay(self, s) -> np.ndarray:
        """The sampled loop's own delay: one sample of transport and the hold (1 if continuous)."""
        s = np.asarray(s, dtype=complex)
        return np.exp(-s * self.dt) * self.hold(s) if self.sampled else np.ones(s.shape, dtype=complex)

    def delay(self, s) -> np.ndarray:
        r""":math:`E(s)`, shape of ``s``: the controller's delays and :meth:`sample_delay`."""
        s = np.asarray(s, dtype=complex)
        return np.exp(-s * (self.sensory_delay_s + self.motor_delay_s)) * self.sample_delay(s)

    def loop_transfer(self, s) -> np.ndarray:
        r"""The whole law, :math:`E(s) K(\sigma) + E_p(s) D_p`, shape (..., 2, 11): torques applied
        per unit of ``[y, theta1]``, with :math:`E_p` = :meth:`sample_delay`."""
        s = np.asarray(s, dtype=complex)
        return (
            self.delay(s)[..., None, None] * self.transfer(s)
            + self.sample_delay(s)[..., None, None] * self.D_passive
        )


def _operating_point(params: Parameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x0, u0 = linear.upright_equilibrium(params)
    y0 = analytic.outputs(params, x0, u0)
    return x0, u0, y0


def _is_memoryless(ctrl: Controller, params: Parameters, dt: float, y0: np.ndarray) -> bool:
    """True if repeated calls with one perturbed input give one torque (no state between calls)."""
    probe = np.array(y0, dtype=float)
    probe[:4] += (0.01, -0.01, 0.02, 0.03)
    probe[4] += 0.05
    ctrl.reset(params, dt)
    first = np.asarray(ctrl.torques(0.0, probe, 0.01), dtype=float)
    for k in range(1, 4):
        later = np.asarray(ctrl.torques(k * dt, probe, 0.01), dtype=float)
        if not np.allclose(later, first, rtol=1e-12, atol=1e-12):
            return False
    return True


def _central_differences(
    ctrl: Controller, params: Parameters, dt: float, y0: np.ndarray, columns: Sequence[int], eps: float
) -> np.ndarray:
    """d torques / d [y, theta1] at (y0, 0) for the given columns (0..10), each after a reset."""
    base = np.concatenate([y0, [0.0]])
    J = np.zeros((2, _N_IN))
    for j in columns:
        h = eps * max(1.0, abs(base[j]))
        values = []
        for sign in (1.0, -1.0):
            u = base.copy()
            u[j] += sign * h
            ctrl.reset(params, dt)
            values.append(np.asarray(ctrl.torques(0.0, u[:_N_OUT], u[_N_OUT]), dtype=float))
        J[:, j] = (values[0] - values[1]) / (2.0 * h)
    return J


def _passive_differences(
    ctrl: Controller, params: Parameters, dt: float, y0: np.ndarray, eps: float
) -> np.ndarray:
    """d passive_torques / d y at y0, shape (2, 11) (theta1 column 0); zeros if there is none."""
    J = np.zeros((2, _N_IN))
    ctrl.reset(params, dt)
    if ctrl.passive_torques(0.0, np.array(y0, dtype=float)) is None:
        return J
    for j in range(_N_OUT):
        h = eps * max(1.0, abs(y0[j]))
        values = []
        for sign in (1.0, -1.0):
            y = np.array(y0, dtype=float)
            y[j] += sign * h
            ctrl.reset(params, dt)
            values.append(np.asarray(ctrl.passive_torques(0.0, y), dtype=float))
        J[:, j] = (values[0] - values[1]) / (2.0 * h)
    return J


def linearize_controller(
    controller: Controller,
    params: Parameters = Parameters(),
    *,
    dt: float = 1e-3,
    method: str = "auto",
    eps: float = 1e-6,
) -> ControllerLinearization:
    r"""The controller's law linearized about upright, with its delays and timing.

    Parameters
    ----------
    controller : Controller
        Not modified (a deep copy is reset and probed).
    params : Parameters
    dt : float
        The engine's step [s] (the sampled loop's period).
    method : {"auto", "finite_differences", "linear_form"}
        ``"finite_differences"``: central differences of ``torques(t, y, theta1)`` with respect to the
        10 outputs and ``theta1`` at the upright operating point (outputs of
        :func:`~posturob_mj.physics.linear.upright_equilibrium`, ``theta1 = 0``); for memoryless controllers.
        ``"linear_form"``: the controller's :meth:`~posturob_mj.control.controllers.Controller.linear_form`
        for the outputs, central differences of a first call after a reset for ``theta1`` (module
        Notes). ``"auto"``: finite differences if the controller is memoryless, else its linear form.
    eps : float
        Relative step of the central differences (the laws are smooth; 1e-6 leaves truncation and
        rounding errors both below 1e-9 of the gains).

    Returns
    -------
    ControllerLinearization

    Raises
    ------
    ValueError
        If ``method`` is unknown, or the controller has state and no linear form.
    """
    if method not in ("auto", "finite_differences", "linear_form"):
        raise ValueError(f"method: expected 'auto', 'finite_differences' or 'linear_form', got {method!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive time step [s], got {dt!r}")
    ctrl = copy.deepcopy(controller)
    _, _, y0 = _operating_point(params)
    ctrl.reset(params, dt)
    sampled = not bool(getattr(ctrl, "continuous", False))
    tau_s, tau_m = float(ctrl.sensory_delay_s), float(ctrl.motor_delay_s)
    memoryless = _is_memoryless(ctrl, params, dt, y0)
    if method == "auto":
        method = "finite_differences" if memoryless else "linear_form"
    passive = _passive_differences(ctrl, params, dt, y0, eps) if sampled else np.zeros((2, _N_IN))
    if method == "finite_differences":
        if not memoryless:
            raise ValueError(
                f"{type(controller).__name__} keeps state between calls: finite differences "
                f"of torques() do not linearize it; use method='linear_form'"
            )
        D = _central_differences(ctrl, params, dt, y0, range(_N_IN), eps)
        return ControllerLinearization(
            np.zeros((0, 0)),
            np.zeros((0, _N_IN)),
            np.zeros((2, 0)),
            D,
            tau_s,
            tau_m,
            sampled,
            dt,
            "finite_differences",
            passive,
        )
    try:
        form = ctrl.linear_form(params)
    except TypeError:
        raise ValueError(
            f"{type(controller).__name__} keeps state between calls and has no linear_form(): "
            f"its closed loop cannot be predicted"
        ) from None
    theta_col = _central_differences(ctrl, params, dt, y0, [_N_OUT], eps)[:, _N_OUT]
    B = np.hstack([form.B, np.zeros((form.n_states, 1))])
    D = np.hstack([form.D, theta_col[:, None]])
    return ControllerLinearization(
        form.A, B, form.C, D, form.sensory_delay_s, form.motor_delay_s, sampled, dt, "linear_form", passive
    )


def _stimulus_vector(channel: str, s: np.ndarray) -> np.ndarray:
    """``Fd`` per unit of stimulus, shape (n, 5), and the tilt encoder's value, shape (n,)."""
    e = np.zeros(s.shape + (5,), dtype=complex)
    if channel == "tilt":
        e[:, 1], e[:, 2], e[:, 3] = 1.0, s, s * s
    elif channel == "translation":
        e[:, 0] = s * s
    elif channel == "push":
        e[:, 4] = 1.0
    else:
        raise ValueError(f"channel: expected one of {CHANNELS}, got {channel!r}")
    return e


def _com_angle_gradient(params: Parameters, eps: float = 1e-6) -> tuple[np.ndarray, float, float]:
    """d com_angle / d (theta2, theta3), d / d theta1, d / d x at upright, by central differences."""

    def angle(v):
        com = analytic.centre_of_mass(params, v[:2], v[2], v[3])
        return math.atan2(float(com[0] - v[3]), float(com[1]))

    grad = np.zeros(4)
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        grad[j] = (angle(d) - angle(-d)) / (2.0 * eps)
    return grad[:2], float(grad[2]), float(grad[3])


@dataclasses.dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The linearized robot closed by a linearized controller (module Notes).

    Attributes
    ----------
    plant : posturob_mj.physics.linear.LinearModel
        :func:`~posturob_mj.physics.linear.linearize` about
        :func:`~posturob_mj.physics.linear.upright_equilibrium`.
    controller : ControllerLinearization
    params : Parameters
    """

    plant: linear.LinearModel
    controller: ControllerLinearization
    params: Parameters

    def frequency_response(
        self, freq_hz, responses: str | Sequence[str] = "com_angle", *, stimulus: str = "tilt"
    ) -> dict[str, np.ndarray]:
        """The FRF of each response per unit of stimulus at ``freq_hz``.

        Parameters
        ----------
        freq_hz : array_like, shape (n,)
            Frequencies [Hz], > 0.
        responses : str or sequence of str
            Names from :data:`RESPONSES`.
        stimulus : {"tilt", "translation", "push"}

        Returns
        -------
        dict of str to ndarray of complex, shape (n,)
            Response per unit of stimulus (see the module Notes for units and signs).
        """
        f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
        if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ValueError(f"freq_hz: expected positive finite frequencies of shape (n,), got {freq_hz!r}")
        names = (responses,) if isinstance(responses, str) else tuple(responses)
        unknown = [r for r in names if r not in RESPONSES]
        if unknown or not names:
            raise ValueError(f"responses: expected names from {RESPONSES}, got {list(names)!r}")
        s = 2j * np.pi * f
        p, k = self.plant, self.controller
        e = _stimulus_vector(stimulus, s)
        theta = np.full(f.shape, 1.0 if stimulus == "tilt" else 0.0, dtype=complex)
        R = np.linalg.inv(s[:, None, None] * np.eye(4) - p.A)  # (n, 4, 4)
        P = p.C @ R @ p.B + p.D  # (n, 10, 2)
        NE = np.einsum("ij,nj->ni", p.N, e)  # (n, 4)
        Q = np.einsum("ij,njk,nk->ni", p.C, R, NE) + np.einsum("ij,nj->ni", p.Nout, e)  # (n, 10)
        K = k.loop_transfer(s)  # (n, 2, 11)
        Ky, Kt = K[:, :, :_N_OUT], K[:, :, _N_OUT]
        lhs = np.eye(2) - Ky @ P
        rhs = np.einsum("nij,nj->ni", Ky, Q) + Kt * theta[:, None]
        T = np.linalg.solve(lhs, rhs[..., None])[..., 0]  # (n, 2)
        X = np.einsum("nij,nj->ni", R, np.einsum("ij,nj->ni", p.B, T) + NE)  # (n, 4)
        Y = (
            np.einsum("ij,nj->ni", p.C, X)
            + np.einsum("ij,nj->ni", p.D, T)
            + np.einsum("ij,nj->ni", p.Nout, e)
        )  # (n, 10)
        x_plat = np.full(f.shape, 1.0 if stimulus == "translation" else 0.0, dtype=complex)
        out: dict[str, np.ndarray] = {}
        gq, gth, gx = _com_angle_gradient(self.params)
        for name in names:
            if name == "com_angle":
                out[name] = X[:, :2] @ gq + gth * theta + gx * x_plat
            elif name == "leg_in_space":
                out[name] = theta + X[:, 0]
            elif name == "trunk_in_space":
                out[name] = theta + X[:, 0] + X[:, 1]
            elif name == "theta1":
                out[name] = theta.copy()
            elif name == "x":
                out[name] = x_plat
            elif name in ("Tl", "Tt"):
                # A record holds the held torque at the start of each step: the samples before the hold.
                out[name] = T[:, 0 if name == "Tl" else 1] / k.hold(s)
            else:
                out[name] = Y[:, analytic.OUTPUT_NAMES.index(name)]
        return out


def closed_loop(
    controller: Controller, params: Parameters = Parameters(), *, dt: float = 1e-3, method: str = "auto"
) -> ClosedLoop:
    """The upright closed loop of ``controller`` on the robot ``params`` (:class:`ClosedLoop`).

    ``dt`` is the engine's step [s]; ``method`` as :func:`linearize_controller`.
    """
    x0, u0, _ = _operating_point(params)
    plant = linear.linearize(params, x0, u0)
    return ClosedLoop(plant, linearize_controller(controller, params, dt=dt, method=method), params)


def predict_frf(
    loop: ClosedLoop,
    harmonics_hz,
    stimulus_power,
    *,
    bins: Bins | None = None,
    response: str = "com_angle",
    stimulus: str = "tilt",
) -> np.ndarray:
    r"""The predicted FRF averaged over each bin as the H1 estimate averages it.

    A bin's estimate is :math:`\sum_k G_{xy,k} / \sum_k G_{xx,k}` over its harmonics; for a linear
    system without noise :math:`G_{xy,k} = H(f_k)\,G_{xx,k}`, so the bin's prediction is the
    stimulus-power-weighted mean :math:`\sum_k G_{xx,k} H(f_k) / \sum_k G_{xx,k}`.

    Parameters
    ----------
    loop : ClosedLoop
    harmonics_hz : array_like, shape (nf,)
        Frequencies of the analysed harmonics [Hz].
    stimulus_power : array_like, shape (nf,)
        Cycle-averaged stimulus power at each (any common scale).
    bins : tuple of tuple of int, optional
        Indices into ``harmonics_hz`` per bin (as :func:`posturob_mj.analysis.frf.frf_from_spectra`); default
        one
        bin per harmonic.
    response, stimulus : str
        As :meth:`ClosedLoop.frequency_response`.

    Returns
    -------
    ndarray of complex, shape (nbin,)
    """
    f = np.asarray(harmonics_hz, dtype=float)
    w = np.asarray(stimulus_power, dtype=float)
    if f.ndim != 1 or w.shape != f.shape:
        raise ValueError(
            f"harmonics_hz and stimulus_power: expected one shape (nf,), got {f.shape}, {w.shape}"
        )
    h = loop.frequency_response(f, response, stimulus=stimulus)[response]
    groups = tuple((i,) for i in range(f.size)) if bins is None else bins
    return np.array([np.sum(w[list(g)] * h[list(g)]) / np.sum(w[list(g)]) for g in groups])


@dataclasses.dataclass(frozen=True)
class Agreement:
    """Estimated FRF against a prediction, per bin.

    Attributes
    ----------
    freq_hz : ndarray, shape (nbin,)
    gain_ratio : ndarray, shape (nbin,)
        ``|H_est| / |H_pred|``.
    phase_diff_deg : ndarray, shape (nbin,)
        ``angle(H_est / H_pred)`` [deg], in (-180, 180].
    coherence : ndarray, shape (nbin,)
        Of the estimate.
    """

    freq_hz: np.ndarray
    gain_ratio: np.ndarray
    phase_diff_deg: np.ndarray
    coherence: np.ndarray

    def worst(self, min_coherence: float = 0.0) -> tuple[float, float]:
        """Largest ``|gain_ratio - 1|`` and ``|phase_diff_deg|`` over bins with coherence >= the bound."""
        ok = self.coherence >= min_coherence
        if not np.any(ok):
            return math.nan, math.nan
        return (
            float(np.max(np.abs(self.gain_ratio[ok] - 1.0))),
            float(np.max(np.abs(self.phase_diff_deg[ok]))),
        )


def compare(estimate, predicted) -> Agreement:
    """:class:`Agreement` of an estimate (:class:`posturob_mj.analysis.frf.FRF`) with a predicted ``h``
    (nbin,)."""
    h_pred = np.asarray(predicted, dtype=complex)
    if h_pred.shape != estimate.h.shape:
        raise ValueError(f"predicted: expected shape {estimate.h.shape}, got {h_pred.shape}")
    ratio = estimate.h / h_pred
    return Agreement(
        np.asarray(estimate.freq_hz),
        np.abs(ratio),
        np.degrees(np.angle(ratio)),
        np.asarray(estimate.coherence),
    )

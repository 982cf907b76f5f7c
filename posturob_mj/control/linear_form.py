r"""A controller linearized about the upright posture: one LTI form, used by stability and prediction.

A controller measures the 10 outputs ``y`` and the platform's tilt encoder ``theta1``
(:data:`MEASUREMENT_NAMES`, the arguments of a law's ``torques(t, y, theta1)``) and returns the torques
``[Tl, Tt]``. About upright, in deviations from the operating point, every controller of
:mod:`posturob_mj.control.controllers` is the LTI system of :class:`LinearForm`; how that system sits in the
sampled loop (delays, hold, Euler-integrated states) is :mod:`posturob_mj.control.loop`.

:func:`transfer` is the one evaluation of :math:`C(sI - A)^{-1}B + D` (controllers and the plant alike);
:func:`differentiate` linearizes a law that declares itself stateless by central differences.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from posturob_mj.physics import analytic, linear
from posturob_mj.physics.linear import freeze_arrays
from posturob_mj.physics.parameters import Parameters

__all__ = ["MEASUREMENT_NAMES", "N_OUTPUTS", "LinearForm", "transfer", "differentiate"]

#: What a controller measures, the columns of a :class:`LinearForm`'s ``B``, ``D`` and ``D_passive``: the
#: 10 outputs of :data:`posturob_mj.physics.analytic.OUTPUT_NAMES`, then the platform's tilt encoder.
MEASUREMENT_NAMES = tuple(analytic.OUTPUT_NAMES) + ("theta1",)
#: Number of outputs ``y`` (the first columns of :data:`MEASUREMENT_NAMES`).
N_OUTPUTS = len(analytic.OUTPUT_NAMES)
_N_IN = len(MEASUREMENT_NAMES)


def transfer(s, A, B, C, D) -> np.ndarray:
    r"""The transfer matrix :math:`C(sI - A)^{-1}B + D` at the complex frequencies ``s``.

    Parameters
    ----------
    s : array_like of complex, shape (...)
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
        ``n`` may be 0 (a static gain ``D``).

    Returns
    -------
    ndarray of complex, shape (..., p, m)
    """
    s = np.asarray(s, dtype=complex)
    H = np.broadcast_to(np.asarray(D, dtype=complex), s.shape + np.shape(D)).copy()
    n = np.shape(A)[0]
    if n:
        X = np.linalg.solve(s[..., None, None] * np.eye(n) - A, np.broadcast_to(B, s.shape + np.shape(B)))
        H += C @ X
    return H


@dataclasses.dataclass(frozen=True, eq=False)
class LinearForm:
    r"""A controller linearized about upright: an LTI system from the measurements to ``[Tl, Tt]``.

    With :math:`u = [\tilde y;\ \tilde\theta_1]` the deviations of the measurements from the upright
    operating point (:func:`posturob_mj.physics.linear.upright_equilibrium`, whose holding torque the
    controller is assumed to supply),

    .. math::

        \dot\xi(t) = A\,\xi(t) + B\,u(t - \tau_s), \qquad
        T(t) = C\,\xi(t - \tau_m) + D\,u(t - \tau_s - \tau_m) + D_p\,u(t)

    ``nc`` may be 0 (a static law). :math:`D_p` is the passive path (a law's ``passive_torques``), which
    bypasses the delays and sees no encoder. In transfer-function form
    :math:`T = (K(s)\,e^{-s(\tau_s + \tau_m)} + D_p)\,u`, with :math:`K(s) = C(sI - A)^{-1}B + D`.

    Parameters
    ----------
    A : ndarray, shape (nc, nc)
    B : ndarray, shape (nc, 11)
    C : ndarray, shape (2, nc)
    D : ndarray, shape (2, 11)
        Columns in the order of :data:`MEASUREMENT_NAMES`; rows ``Tl``, ``Tt``; N m per measurement unit.
    sensory_delay_s, motor_delay_s : float
        The controller's own delays [s] (without the sampled loop's).
    D_passive : ndarray, shape (2, 11), optional
        The undelayed path :math:`D_p`; zeros if omitted. Its ``theta1`` column must be 0.

    Raises
    ------
    ValueError
        If a matrix has another shape (a transposed ``D`` is refused, not reshaped), an entry is not
        finite, a delay is negative, or ``D_passive`` reads the encoder.

    Notes
    -----
    A sampled controller integrates its states by forward Euler at the sample rate,
    :math:`\xi_{k+1} = \xi_k + \Delta t\,(A\xi_k + B u_k)`, :math:`T_k = C\xi_k + D u_k`: its transfer is
    :math:`K(\sigma)` with :math:`\sigma = (e^{s\Delta t} - 1)/\Delta t` (:meth:`transfer` with ``dt``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sensory_delay_s: float = 0.0
    motor_delay_s: float = 0.0
    D_passive: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.D_passive is None:
            object.__setattr__(self, "D_passive", np.zeros((2, _N_IN)))
        nc = np.shape(self.A)[0] if np.ndim(self.A) == 2 else -1
        shapes = {"A": (nc, nc), "B": (nc, _N_IN), "C": (2, nc), "D": (2, _N_IN), "D_passive": (2, _N_IN)}
        freeze_arrays(self, shapes)
        if np.any(self.D_passive[:, N_OUTPUTS:] != 0.0):
            raise ValueError("D_passive: the passive path sees no encoder, expected its theta1 column 0")
        for name in ("sensory_delay_s", "motor_delay_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: expected >= 0 s, got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def static(
        cls, D, sensory_delay_s: float = 0.0, motor_delay_s: float = 0.0, D_passive=None
    ) -> LinearForm:
        """A law without states, ``T = D u`` delayed (plus ``D_passive u``); ``D`` of shape (2, 11)."""
        return cls(
            np.zeros((0, 0)),
            np.zeros((0, _N_IN)),
            np.zeros((2, 0)),
            D,
            sensory_delay_s,
            motor_delay_s,
            D_passive,
        )

    @property
    def n_states(self) -> int:
        """Number of controller states ``nc``."""
        return self.A.shape[0]

    @property
    def delay_s(self) -> float:
        """The controller's lumped delay, sensory plus motor [s]."""
        return self.sensory_delay_s + self.motor_delay_s

    @property
    def has_passive(self) -> bool:
        """True if the undelayed path :attr:`D_passive` is not zero."""
        return bool(np.any(self.D_passive != 0.0))

    def transfer(self, s, *, dt: float = 0.0) -> np.ndarray:
        r""":math:`K(\sigma)`, shape (..., 2, 11): the delayed part, delays and passive path excluded.

        ``dt = 0``: states in continuous time, :math:`\sigma = s`; ``dt > 0``: states integrated by
        forward Euler at that step [s], :math:`\sigma = (e^{s\Delta t} - 1)/\Delta t`.
        """
        s = np.asarray(s, dtype=complex)
        sigma = s if dt == 0.0 else (np.exp(s * dt) - 1.0) / dt
        return transfer(sigma, self.A, self.B, self.C, self.D)


def differentiate(controller, params: Parameters, *, dt: float = 1e-3, eps: float = 1e-6) -> LinearForm:
    r"""The :class:`LinearForm` of a stateless law, by central differences at upright.

    Each measurement in turn is moved by :math:`\pm\epsilon\max(1, |u_0|)` about the upright operating
    point (outputs of :func:`posturob_mj.physics.linear.upright_equilibrium`, ``theta1 = 0``), and the
    law's torques and passive torques are differenced. A law with state between calls cannot be
    linearized so: it must give its own linear form.

    Parameters
    ----------
    controller : posturob_mj.control.controllers.Controller
        With ``stateful = False``.
    params : Parameters
    dt : float
        Step [s] the law is made for.
    eps : float
        Relative step (the laws are smooth; 1e-6 leaves truncation and rounding errors both below 1e-9
        of the gains).

    Raises
    ------
    ValueError
        If the controller declares state.
    """
    if controller.stateful:
        raise ValueError(
            f"{type(controller).__name__} keeps state between calls: central differences of its torques "
            f"do not linearize it; it must give its own linear_form()"
        )
    x0, u0 = linear.upright_equilibrium(params)
    base = np.concatenate([analytic.outputs(params, x0, u0), [0.0]])
    law = controller.law(params, dt)
    passive = controller.has_passive
    D, Dp = np.zeros((2, _N_IN)), np.zeros((2, _N_IN))
    for j in range(_N_IN):
        h = eps * max(1.0, abs(base[j]))
        up, down = base.copy(), base.copy()
        up[j] += h
        down[j] -= h
        T_up = np.asarray(law.torques(0.0, up[:N_OUTPUTS], up[N_OUTPUTS]), dtype=float)
        T_down = np.asarray(law.torques(0.0, down[:N_OUTPUTS], down[N_OUTPUTS]), dtype=float)
        D[:, j] = (T_up - T_down) / (2.0 * h)
        if passive and j < N_OUTPUTS:
            P_up = np.asarray(law.passive_torques(0.0, up[:N_OUTPUTS]), dtype=float)
            P_down = np.asarray(law.passive_torques(0.0, down[:N_OUTPUTS]), dtype=float)
            Dp[:, j] = (P_up - P_down) / (2.0 * h)
    return LinearForm.static(D, controller.sensory_delay_s, controller.motor_delay_s, Dp)

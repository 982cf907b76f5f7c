r"""Analytic Lagrangian model of PostuRob II, with the S-function's conventions.

The robot is a foot, a leg and a torso in the sagittal plane. The foot moves with the platform, which
translates by ``x`` and tilts by ``theta1`` about the ankle axis; the leg turns relative to the foot by
``theta2`` (ankle), the torso relative to the leg by ``theta3`` (hip).

Frames, signs and units (fixed here, once, for the whole package)
------------------------------------------------------------------
* World: X forward, Z up (the document's ``y`` is our Z), the hinge axes along +Y. SI units, radians.
* A positive angle is a rotation about +Y, which tips a segment's top forward (towards +X). Absolute
  angles from the vertical are :math:`\theta_{1a} = \theta_1`, :math:`\alpha = \theta_1 + \theta_2`
  (leg) and :math:`\beta = \theta_1 + \theta_2 + \theta_3` (torso). A positive platform tilt lowers the
  toes.
* ``x`` is the horizontal position of the ankle axis (the platform's tilt axis), positive forward.
* ``Tl`` is the ankle torque that the foot exerts on the leg (the leg exerts ``-Tl`` on the foot), ``Tt``
  the hip torque that the leg exerts on the torso, both positive in the direction of positive angles
  [N m]. They are the generalized forces of ``theta2`` and ``theta3``.
* ``Fe`` is a horizontal force (along world X, positive forward) applied to the torso at ``Le`` above the
  hip on the torso axis [N].

State and input follow the S-function: ``x = [theta2, theta3, theta2_dot, theta3_dot]`` and
``u = [Tl, Tt, x_ddot, theta1, theta1_dot, theta1_ddot, Fe]``.

The 10 outputs ``[theta2, theta3, theta2_dot, theta3_dot, omega, ax, ay, Fs, Ff, Fb]``:

* ``theta2, theta3`` [rad], ``theta2_dot, theta3_dot`` [rad/s]: the joint angles and rates.
* ``omega`` [rad/s]: the gyro, the torso's angular velocity in space about +Y,
  :math:`\dot\beta = \dot\theta_1 + \dot\theta_2 + \dot\theta_3`.
* ``ax, ay`` [m/s^2]: what a real accelerometer at the ``imu`` point (``Lv`` above the hip on the torso
  axis) reads, i.e. the specific force :math:`a_P - \vec g`, in the torso frame: ``ax`` perpendicular to
  the torso, forward; ``ay`` along the torso, up. Standing still and upright, ``ax = 0`` and
  ``ay = +g`` (the document's Eqs. 44-49 add gravity with the opposite sign and give ``ay = -g``).
* ``Fs`` [N]: the shear force that the foot exerts on the platform, along the platform surface,
  positive forward (towards the toes); the platform's friction on the foot is ``-Fs``. On a platform
  tilted toes-down (``theta1 > 0``) a still robot has ``Fs = m g sin(theta1) > 0``.
* ``Ff, Fb`` [N]: the normal forces that the platform exerts on the sole at ``Df`` in front of and ``Db``
  behind the ankle, positive in compression. The shear acts in the sole's plane, ``L1`` below the ankle.

Equations of motion
-------------------
With :math:`q = (\theta_2, \theta_3)`,

.. math::

    M(q)\,\ddot q + c(q, \dot q, \dot\theta_1) + G(q, \theta_1)
        + P(q, \theta_1)\,[\ddot x, \ddot\theta_1]^T = [T_l, T_t]^T + Q_e(q, \theta_1) F_e

where :math:`h = m_3 L_2 l_3 \sin(\theta_3+\phi_3)` and

.. math::

    M &= \begin{bmatrix} I_2 + I_3 + m_2 l_2^2 + m_3 (L_2^2 + l_3^2 + 2 L_2 l_3 \cos(\theta_3+\phi_3))
         & I_3 + m_3 l_3^2 + m_3 L_2 l_3 \cos(\theta_3+\phi_3) \\
         I_3 + m_3 l_3^2 + m_3 L_2 l_3 \cos(\theta_3+\phi_3) & I_3 + m_3 l_3^2 \end{bmatrix} \\
    c &= [-h(\dot\theta_3^2 + 2\dot\alpha\dot\theta_3),\; h\,\dot\alpha^2] \\
    G &= -[M_2 l_2 \sin(\alpha+\phi_2) + M_3 (L_2 \sin\alpha + l_3\sin(\beta+\phi_3)),\;
           M_3 l_3 \sin(\beta+\phi_3)] \\
    P &= \begin{bmatrix} m_2 l_2\cos(\alpha+\phi_2) + m_3 L_2\cos\alpha + m_3 l_3\cos(\beta+\phi_3)
         & M_{11} \\ m_3 l_3 \cos(\beta+\phi_3) & M_{21} \end{bmatrix} \\
    Q_e &= [L_2\cos\alpha + L_e\cos\beta,\; L_e \cos\beta]

The foot-platform forces follow from the whole-body momentum balance along and normal to the platform
and the foot's moment balance about the ankle (document Eq. 29). ``tests/test_analytic_symbolic.py``
derives all of this independently with sympy.

``variant="seed"`` evaluates the document's S-function (Section 2.3.2) literally, its mistakes and its
m-file ``l1`` included; ``docs/ERRATA.md`` lists the differences.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from posturob_mj.physics import seed
from posturob_mj.physics.parameters import Parameters
from posturob_mj.physics.vectors import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    OUTPUT_UNITS,
    STATE_NAMES,
    broadcast_xu,
    split_xu,
)

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "broadcast_xu",
    "OUTPUT_NAMES",
    "OUTPUT_UNITS",
    "VARIANTS",
    "Coefficients",
    "coefficients",
    "joint_accelerations",
    "mass_matrix",
    "velocity_terms",
    "gravity_terms",
    "platform_terms",
    "push_terms",
    "mass_entries",
    "velocity_entries",
    "gravity_entries",
    "platform_entries",
    "push_entries",
    "measurement_entries",
    "outputs_scalar",
    "accelerations",
    "derivatives",
    "outputs",
    "foot_forces",
    "accelerometer",
    "centre_of_mass",
    "centre_of_pressure",
    "energy",
    "segment_points",
]

VARIANTS = ("physics", "seed")


def _check_variant(variant):
    if variant not in VARIANTS:
        raise ValueError(f"variant: expected one of {VARIANTS}, got {variant!r}")


# ---- the pieces of the equations of motion --------------------------------------------------------
# Each piece is written once, elementwise, with the trigonometric functions passed in: ``np.sin`` for
# arrays (the public functions below) and ``math.sin`` for the scalar fast path of the simulator.
class Coefficients(NamedTuple):
    """Constant coefficients of the equations of motion, computed once per parameter set."""

    m11_0: float  # I2 + I3 + m2 l2^2 + m3 (L2^2 + l3^2) [kg m^2]
    m22: float  # I3 + m3 l3^2 [kg m^2]
    k: float  # m3 L2 l3 [kg m^2]
    phi2: float
    phi3: float
    g2: float  # M2 l2 [N m]
    g2L: float  # M3 L2 [N m]
    g3: float  # M3 l3 [N m]
    c2: float  # m2 l2 [kg m]
    c2L: float  # m3 L2 [kg m]
    c3: float  # m3 l3 [kg m]
    L2: float
    Le: float


@functools.lru_cache(maxsize=64)
def coefficients(p: Parameters) -> Coefficients:
    """The :class:`Coefficients` of ``p`` (cached: ``Parameters`` is frozen and hashable)."""
    return Coefficients(
        m11_0=p.I2 + p.I3 + p.m2 * p.l2**2 + p.m3 * (p.L2**2 + p.l3**2),
        m22=p.I3 + p.m3 * p.l3**2,
        k=p.m3 * p.L2 * p.l3,
        phi2=p.phi2,
        phi3=p.phi3,
        g2=p.M2 * p.l2,
        g2L=p.M3 * p.L2,
        g3=p.M3 * p.l3,
        c2=p.m2 * p.l2,
        c2L=p.m3 * p.L2,
        c3=p.m3 * p.l3,
        L2=p.L2,
        Le=p.Le,
    )


def mass_entries(c: Coefficients, theta3, cos=np.cos):
    """Entries (M11, M12 = M21, M22) of the mass matrix [kg m^2]."""
    kc = c.k * cos(theta3 + c.phi3)
    return c.m11_0 + 2.0 * kc, c.m22 + kc, c.m22


def velocity_entries(c: Coefficients, theta3, alpha_dot, theta3_dot, sin=np.sin):
    """Coriolis and centrifugal terms (c1, c2) on the left-hand side [N m]."""
    h = c.k * sin(theta3 + c.phi3)
    return -h * (theta3_dot * theta3_dot + 2.0 * alpha_dot * theta3_dot), h * alpha_dot * alpha_dot


def gravity_entries(c: Coefficients, alpha, beta, sin=np.sin):
    """Gravity terms (G1, G2) = dU/dq on the left-hand side [N m]."""
    g3 = c.g3 * sin(beta + c.phi3)
    return -(c.g2 * sin(alpha + c.phi2) + c.g2L * sin(alpha) + g3), -g3


def platform_entries(c: Coefficients, alpha, beta, theta3, x_ddot, theta1_ddot, cos=np.cos):
    """Inertial terms (P1, P2) of the platform's acceleration on the left-hand side [N m]."""
    m11, m12, _ = mass_entries(c, theta3, cos)
    cx3 = c.c3 * cos(beta + c.phi3)
    cx2 = c.c2 * cos(alpha + c.phi2) + c.c2L * cos(alpha) + cx3
    return cx2 * x_ddot + m11 * theta1_ddot, cx3 * x_ddot + m12 * theta1_ddot


def push_entries(c: Coefficients, alpha, beta, Fe, cos=np.cos):
    """Generalized forces (Q1, Q2) of the push Fe on the right-hand side [N m]."""
    e3 = c.Le * cos(beta) * Fe
    return c.L2 * cos(alpha) * Fe + e3, e3


def joint_accelerations(
    c: Coefficients, th2, th3, th2d, th3d, Tl, Tt, xdd, th1, th1d, th1dd, Fe, sin=np.sin, cos=np.cos
):
    """Elementwise joint accelerations (theta2_ddot, theta3_ddot) [rad/s^2]: M q'' = rhs, solved 2x2."""
    alpha, beta = th1 + th2, th1 + th2 + th3
    m11, m12, m22 = mass_entries(c, th3, cos)
    v1, v2 = velocity_entries(c, th3, th1d + th2d, th3d, sin)
    g1, g2 = gravity_entries(c, alpha, beta, sin)
    p1, p2 = platform_entries(c, alpha, beta, th3, xdd, th1dd, cos)
    e1, e2 = push_entries(c, alpha, beta, Fe, cos)
    r1 = Tl + e1 - v1 - g1 - p1
    r2 = Tt + e2 - v2 - g2 - p2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def _pair(a, b):
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return np.stack([a, b], -1)


def mass_matrix(p: Parameters, theta3) -> np.ndarray:
    """Joint-space mass matrix M(q) of the ankle and hip [kg m^2].

    Parameters
    ----------
    p : Parameters
    theta3 : array_like, shape (...)
        Hip angle [rad] (M depends on no other coordinate).

    Returns
    -------
    ndarray, shape (..., 2, 2)
    """
    m11, m12, m22 = mass_entries(coefficients(p), np.asarray(theta3, dtype=float))
    return np.stack([_pair(m11, m12), _pair(m12, m22)], -2)


def velocity_terms(p: Parameters, theta3, alpha_dot, theta3_dot) -> np.ndarray:
    """Coriolis and centrifugal terms c on the left-hand side [N m], shape (..., 2).

    ``alpha_dot`` is the leg's angular velocity in space, theta1_dot + theta2_dot [rad/s].
    """
    return _pair(
        *velocity_entries(
            coefficients(p),
            np.asarray(theta3, dtype=float),
            np.asarray(alpha_dot, dtype=float),
            np.asarray(theta3_dot, dtype=float),
        )
    )


def gravity_terms(p: Parameters, alpha, beta) -> np.ndarray:
    """Gravity terms G = dU/dq on the left-hand side [N m], shape (..., 2).

    ``alpha`` and ``beta`` are the leg's and torso's angles from the vertical [rad].
    """
    return _pair(
        *gravity_entries(coefficients(p), np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    )


def platform_terms(p: Parameters, alpha, beta, theta3, x_ddot, theta1_ddot) -> np.ndarray:
    """Inertial terms of the platform's acceleration on the left-hand side [N m], shape (..., 2)."""
    return _pair(
        *platform_entries(
            coefficients(p), *(np.asarray(v, dtype=float) for v in (alpha, beta, theta3, x_ddot, theta1_ddot))
        )
    )


def push_terms(p: Parameters, alpha, beta, Fe) -> np.ndarray:
    """Generalized forces of the push Fe on the right-hand side [N m], shape (..., 2)."""
    return _pair(*push_entries(coefficients(p), *(np.asarray(v, dtype=float) for v in (alpha, beta, Fe))))


def accelerations(p: Parameters, x, u) -> np.ndarray:
    """Joint accelerations [theta2_ddot, theta3_ddot] [rad/s^2], shape (..., 2), of the correct model."""
    xs, us = split_xu(x, u)
    return _pair(*joint_accelerations(coefficients(p), *xs, *us))


def derivatives(p: Parameters, x, u, *, variant: str = "physics") -> np.ndarray:
    """State derivative dx/dt = [theta2_dot, theta3_dot, theta2_ddot, theta3_ddot], shape (..., 4).

    Parameters
    ----------
    p : Parameters
    x : array_like, shape (..., 4)
        ``[theta2, theta3, theta2_dot, theta3_dot]`` [rad, rad/s].
    u : array_like, shape (..., 7)
        ``[Tl, Tt, x_ddot, theta1, theta1_dot, theta1_ddot, Fe]`` [N m, N m, m/s^2, rad, rad/s,
        rad/s^2, N].
    variant : {"physics", "seed"}
        ``"seed"`` evaluates the document's S-function literally.
    """
    _check_variant(variant)
    if variant == "seed":
        return seed.derivatives(p, x, u)
    xa, ua = broadcast_xu(x, u)
    qdd = accelerations(p, xa, ua)
    return np.concatenate([xa[..., 2:4], qdd], -1)


# ---- outputs --------------------------------------------------------------------------------------
def _e(a, sin=np.sin, cos=np.cos):
    """Unit vector at angle a from vertical, (X, Z) components: (sin a, cos a)."""
    return sin(a), cos(a)


def _t(a, sin=np.sin, cos=np.cos):
    """d e / d a = (cos a, -sin a): perpendicular to e(a), forward."""
    return cos(a), -sin(a)


def measurement_entries(
    p: Parameters,
    th2,
    th3,
    th2d,
    th3d,
    Tl,
    Tt,
    xdd,
    th1,
    th1d,
    th1dd,
    Fe,
    th2dd,
    th3dd,
    sin=np.sin,
    cos=np.cos,
):
    """Elementwise accelerometer and foot forces ``(ax, ay, Fs, Ff, Fb)`` given the joint accelerations.

    Written once for arrays (``np.sin``) and for the simulator's scalar path (``math.sin``).
    """
    alpha, beta = th1 + th2, th1 + th2 + th3
    alpha_d, beta_d = th1d + th2d, th1d + th2d + th3d
    alpha_dd, beta_dd = th1dd + th2dd, th1dd + th2dd + th3dd
    eA, tA = _e(alpha, sin, cos), _t(alpha, sin, cos)
    eB, tB = _e(beta, sin, cos), _t(beta, sin, cos)
    # Hip relative to the ankle, and its acceleration: L2 (alpha'' t(alpha) - alpha'^2 e(alpha)).
    hX = p.L2 * (alpha_dd * tA[0] - alpha_d * alpha_d * eA[0])
    hZ = p.L2 * (alpha_dd * tA[1] - alpha_d * alpha_d * eA[1])
    # Accelerometer: specific force a - g_vec at the imu, g_vec = (0, -g), in the torso frame.
    fX = xdd + hX + p.Lv * (beta_dd * tB[0] - beta_d * beta_d * eB[0])
    fZ = hZ + p.Lv * (beta_dd * tB[1] - beta_d * beta_d * eB[1]) + p.g
    ax = fX * tB[0] + fZ * tB[1]
    ay = fX * eB[0] + fZ * eB[1]
    # Centres of mass: foot at ankle - l1 e(theta1 - phi1) (document Eqs. 7-8), leg at
    # ankle + l2 e(alpha + phi2), torso at hip + l3 e(beta + phi3).
    e1, t1 = _e(th1 - p.phi1, sin, cos), _t(th1 - p.phi1, sin, cos)
    e2, t2 = _e(alpha + p.phi2, sin, cos), _t(alpha + p.phi2, sin, cos)
    e3, t3 = _e(beta + p.phi3, sin, cos), _t(beta + p.phi3, sin, cos)
    a1X = xdd - p.l1 * (th1dd * t1[0] - th1d * th1d * e1[0])
    a1Z = -p.l1 * (th1dd * t1[1] - th1d * th1d * e1[1])
    a2X = xdd + p.l2 * (alpha_dd * t2[0] - alpha_d * alpha_d * e2[0])
    a2Z = p.l2 * (alpha_dd * t2[1] - alpha_d * alpha_d * e2[1])
    a3X = xdd + hX + p.l3 * (beta_dd * t3[0] - beta_d * beta_d * e3[0])
    a3Z = hZ + p.l3 * (beta_dd * t3[1] - beta_d * beta_d * e3[1])
    # Force of the platform on the robot: sum m a - sum m g_vec - Fe e_X.
    FX = p.m1 * a1X + p.m2 * a2X + p.m3 * a3X - Fe
    FZ = p.m1 * a1Z + p.m2 * a2Z + p.m3 * a3Z + p.mass_total * p.g
    tP, nP = _t(th1, sin, cos), _e(th1, sin, cos)  # along the platform (forward), its normal (up)
    Fs = -(FX * tP[0] + FZ * tP[1])
    N = FX * nP[0] + FZ * nP[1]
    # Moment balance of the foot about the ankle (document Eq. 29): Fb Db - Ff Df.
    moment = (
        (p.I1 + p.m1 * p.l1**2) * th1dd
        - p.m1 * p.l1 * cos(p.phi1 - th1) * xdd
        - p.M1 * p.l1 * sin(p.phi1 - th1)
        + Tl
        - Fs * p.L1
    )
    Fb = (moment + p.Df * N) / (p.Df + p.Db)
    return ax, ay, Fs, N - Fb, Fb


def _measurements(p: Parameters, x, u, qdd):
    xs, us = split_xu(x, u)
    if qdd is None:
        qdd = accelerations(p, x, u)
    return measurement_entries(p, *xs, *us, qdd[..., 0], qdd[..., 1])


def foot_forces(p: Parameters, x, u, qdd=None) -> np.ndarray:
    """Foot-platform forces ``[Fs, Ff, Fb]`` [N], shape (..., 3), of the correct model.

    ``qdd`` (shape (..., 2)) may be passed to reuse joint accelerations already computed.
    """
    return np.stack(np.broadcast_arrays(*_measurements(p, x, u, qdd)[2:]), -1)


def accelerometer(p: Parameters, x, u, qdd=None) -> np.ndarray:
    """Accelerometer reading ``[ax, ay]`` [m/s^2] at the imu in the torso frame, shape (..., 2)."""
    return np.stack(np.broadcast_arrays(*_measurements(p, x, u, qdd)[:2]), -1)


def outputs(p: Parameters, x, u, *, variant: str = "physics") -> np.ndarray:
    """The 10 measurements ``[theta2, theta3, theta2_dot, theta3_dot, omega, ax, ay, Fs, Ff, Fb]``.

    Parameters
    ----------
    p : Parameters
    x : array_like, shape (..., 4)
    u : array_like, shape (..., 7)
    variant : {"physics", "seed"}

    Returns
    -------
    ndarray, shape (..., 10)
        Units ``OUTPUT_UNITS``; frames and signs in the module docstring.
    """
    _check_variant(variant)
    if variant == "seed":
        return seed.outputs(p, x, u)
    xa, ua = broadcast_xu(x, u)
    qdd = accelerations(p, xa, ua)
    omega = ua[..., 4] + xa[..., 2] + xa[..., 3]
    meas = np.stack(np.broadcast_arrays(*_measurements(p, xa, ua, qdd)), -1)
    return np.concatenate([xa, omega[..., None], meas], -1)


def outputs_scalar(p: Parameters, x, u) -> list[float]:
    """:func:`outputs` for one sample given as sequences of floats, on ``math`` (the simulator's path)."""
    c = coefficients(p)
    qdd = joint_accelerations(c, *x, *u, sin=math.sin, cos=math.cos)
    meas = measurement_entries(p, *x, *u, *qdd, sin=math.sin, cos=math.cos)
    return [x[0], x[1], x[2], x[3], u[4] + x[2] + x[3], *meas]


# ---- kinematics and energy ------------------------------------------------------------------------
def segment_points(p: Parameters, q, theta1, x_platform=0.0) -> dict[str, np.ndarray]:
    """World (X, Z) positions of the ankle, hip, imu, push point and the three centres of mass [m].

    ``q`` has shape (..., 2) ``[theta2, theta3]``; each value of the result has shape (..., 2). The
    ankle axis is at height 0.
    """
    q = np.asarray(q, dtype=float)
    th1 = np.asarray(theta1, dtype=float)
    alpha = th1 + q[..., 0]
    beta = alpha + q[..., 1]
    xp = np.asarray(x_platform, dtype=float)
    zero = np.zeros(np.broadcast_shapes(alpha.shape, xp.shape))
    ankle = np.stack([xp + zero, zero], -1)
    e = lambda a: np.stack(_e(a), -1)  # noqa: E731 - local shorthand
    hip = ankle + p.L2 * e(alpha)
    return {
        "ankle": ankle,
        "hip": hip,
        "imu": hip + p.Lv * e(beta),
        "push": hip + p.Le * e(beta),
        "com_foot": ankle - p.l1 * e(th1 - p.phi1),
        "com_leg": ankle + p.l2 * e(alpha + p.phi2),
        "com_torso": hip + p.l3 * e(beta + p.phi3),
    }


def centre_of_mass(p: Parameters, q, theta1, x_platform=0.0) -> np.ndarray:
    """World (X, Z) position of the whole robot's centre of mass [m], shape (..., 2)."""
    pts = segment_points(p, q, theta1, x_platform)
    return (p.m1 * pts["com_foot"] + p.m2 * pts["com_leg"] + p.m3 * pts["com_torso"]) / p.mass_total


def centre_of_pressure(p: Parameters, Ff, Fb) -> np.ndarray:
    """Centre of pressure along the sole, forward of the ankle [m]: (Df Ff - Db Fb) / (Ff + Fb)."""
    Ff = np.asarray(Ff, dtype=float)
    Fb = np.asarray(Fb, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (p.Df * Ff - p.Db * Fb) / (Ff + Fb)


def energy(p: Parameters, x, theta1=0.0) -> np.ndarray:
    """Kinetic plus potential energy [J] on a still platform, shape (...): kinetic of leg and torso,
    potential of all three bodies (the foot's is a constant)."""
    xa = np.asarray(x, dtype=float)
    q, qd = xa[..., :2], xa[..., 2:]
    M = mass_matrix(p, q[..., 1])
    kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qd, M, qd)
    pts = segment_points(p, q, theta1)
    potential = p.g * (
        p.m1 * pts["com_foot"][..., 1] + p.m2 * pts["com_leg"][..., 1] + p.m3 * pts["com_torso"][..., 1]
    )
    return kinetic + potential

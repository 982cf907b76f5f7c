"""The document's S-function (Section 2.3.2), evaluated literally, mistakes included.

This is the ``variant="seed"`` of :func:`posturob_mj.physics.analytic.derivatives` and
:func:`posturob_mj.physics.analytic.outputs`. It exists so that a user can see, in numbers, how far the
document's
own model is from physics; nothing else in the package uses it. Each line below follows a line of
``mdlDerivatives`` / ``mdlOutputs``; the derived parameters are those of the m-file (Section 2.1.2),
including its ``l1 = sqrt(w1^2 + h1^2)`` (see ``docs/ERRATA.md``, entry E1). The comments name the
errata entries where a line differs from physics.
"""

from __future__ import annotations

import math

import numpy as np

from posturob_mj.physics.parameters import Parameters
from posturob_mj.physics.vectors import broadcast_xu

__all__ = ["mfile_derived", "derivatives", "outputs"]


def mfile_derived(p: Parameters) -> dict[str, float]:
    """Derived quantities exactly as ``PostuRob_II_Parameters.m`` computes them."""
    return {
        "l1": math.sqrt(p.w1**2 + p.h1**2),  # E1: inconsistent with phi1 and Figure 1
        "phi1": math.atan(p.w1 / (p.L1 - p.h1)),
        "l2": math.sqrt(p.w2**2 + p.h2**2),
        "phi2": math.atan(p.w2 / p.h2),
        "l3": math.sqrt(p.w3**2 + p.h3**2),
        "phi3": math.atan(p.w3 / p.h3),
        "M1": p.m1 * p.g,
        "M2": p.m2 * p.g,
        "M3": p.m3 * p.g,
    }


def _unpack(p, x, u):
    x, u = broadcast_xu(x, u)
    d = mfile_derived(p)
    Th2, Th3, Th2d, Th3d = np.moveaxis(x, -1, 0)
    Tl, Tt, Xdd, Th1, Th1d, Th1dd, Fe = np.moveaxis(u, -1, 0)
    return x, d, (Th2, Th3, Th2d, Th3d), (Tl, Tt, Xdd, Th1, Th1d, Th1dd, Fe)


def _accelerations(p, d, s, i):
    """The S-function's ``a``, ``b`` and ``c = inv(a)*b``."""
    m2, m3, I2, I3, L2, Le = p.m2, p.m3, p.I2, p.I3, p.L2, p.Le
    l2, l3, phi2, phi3, M2, M3 = d["l2"], d["l3"], d["phi2"], d["phi3"], d["M2"], d["M3"]
    Th2, Th3, Th2d, Th3d = s
    Tl, Tt, Xdd, Th1, Th1d, Th1dd, Fe = i
    cos, sin = np.cos, np.sin
    a11 = I2 + I3 + m2 * l2**2 + m3 * (L2**2 + l3**2 + 2 * L2 * l3 * cos(Th3 + phi3))
    a12 = I3 + m3 * l3**2 + m3 * L2 * l3 * cos(Th3 + phi3)
    a22 = I3 + m3 * l3**2 + 0 * Th3
    b1 = (
        m3 * L2 * l3 * sin(Th3 + phi3) * (Th3d**2 + 2 * Th1d * Th3d + 2 * Th2d * Th3d)
        + M2 * l2 * sin(Th1 + Th2 + phi2)
        + M3 * (L2 * sin(Th1 + Th2) + l3 * sin(Th1 + Th2 + Th3 + phi3))
        + Tl
        - (m2 * l2 * cos(Th1 + Th2 + phi2) + m3 * L2 * cos(Th1 + Th2) + m3 * l3 * cos(Th1 + Th2 + Th3 + phi3))
        * Xdd
        - (I2 + I3 + m2 * l2**2 + m3 * (L2**2 + l3**2 + 2 * L2 * l3 * cos(Th3 + phi3))) * Th1dd
        + (L2 * cos(Th1 + Th2) + Le * cos(Th1 + Th2 + Th3)) * Fe
    )
    # E2: the centrifugal term of the hip row has the wrong sign (physics: -h (Th1d+Th2d)^2).
    b2 = (
        m3 * L2 * l3 * sin(Th3 + phi3) * (Th1d + Th2d) ** 2
        + M3 * l3 * sin(Th1 + Th2 + Th3 + phi3)
        + Tt
        - m3 * l3 * cos(Th1 + Th2 + Th3 + phi3) * Xdd
        - (m3 * L2 * l3 * cos(Th3 + phi3) + I3 + m3 * l3**2) * Th1dd
        + Le * cos(Th1 + Th2 + Th3) * Fe
    )
    det = a11 * a22 - a12 * a12
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det


def derivatives(p: Parameters, x, u) -> np.ndarray:
    """``mdlDerivatives``: [Th2d, Th3d, c(1), c(2)], shape (..., 4)."""
    x, d, s, i = _unpack(p, x, u)
    Th2dd, Th3dd = _accelerations(p, d, s, i)
    return np.stack([s[2], s[3], Th2dd, Th3dd], -1)


def outputs(p: Parameters, x, u) -> np.ndarray:
    """``mdlOutputs``: [x; Omega_g; ax; ay; Fs; Ff; Fb], shape (..., 10)."""
    x, d, s, i = _unpack(p, x, u)
    Th2dd, Th3dd = _accelerations(p, d, s, i)
    m1, m2, m3, I1, L1, L2, Lv, Df, Db, g = p.m1, p.m2, p.m3, p.I1, p.L1, p.L2, p.Lv, p.Df, p.Db, p.g
    l1, l2, l3 = d["l1"], d["l2"], d["l3"]
    phi1, phi2, phi3 = d["phi1"], d["phi2"], d["phi3"]
    M1, M2, M3 = d["M1"], d["M2"], d["M3"]
    Th2, Th3, Th2d, Th3d = s
    Tl, Tt, Xdd, Th1, Th1d, Th1dd, Fe = i
    cos, sin = np.cos, np.sin
    Omega_g = Th1d + Th2d + Th3d
    # E5: gravity enters with the sign of "acceleration plus gravity", not of an accelerometer.
    ax = (
        Xdd * cos(Th1 + Th2 + Th3)
        + (L2 * cos(Th3) + Lv) * (Th1dd + Th2dd)
        + Lv * Th3dd
        + L2 * sin(Th3) * (Th1d + Th2d) ** 2
        + g * sin(Th1 + Th2 + Th3)
    )
    # E6: (L2*sin(Th3)+Lv) should read (L2*cos(Th3)+Lv), as in Eq. 49.
    ay = (
        Xdd * sin(Th1 + Th2 + Th3)
        + L2 * sin(Th3) * (Th1dd + Th2dd)
        - (L2 * sin(Th3) + Lv) * (Th1d + Th2d) ** 2
        - Lv * Th3d**2
        - 2 * Lv * (Th1d * Th3d + Th2d * Th3d)
        - g * cos(Th1 + Th2 + Th3)
    )
    # E7: the last term should have sin(Th2+Th3+phi3), as in Eq. 53.
    Fs = (
        Fe * cos(Th1)
        + (M1 + M2 + M3) * sin(Th1)
        - (m1 + m2 + m3) * cos(Th1) * Xdd
        + m1 * l1 * cos(phi1) * Th1dd
        - (m2 * l2 * cos(Th2 + phi2) + m3 * L2 * cos(Th2)) * (Th1dd + Th2dd)
        - m3 * l3 * cos(Th2 + Th3 + phi3) * (Th1dd + Th2dd + Th3dd)
        + m1 * l1 * sin(phi1) * Th1d**2
        + (m2 * l2 * sin(Th2 + phi2) + m3 * L2 * sin(Th2)) * (Th1d + Th2d) ** 2
        + m3 * l3 * cos(Th2 + Th3 + phi3) * (Th1d + Th2d + Th3d) ** 2
    )
    # E8: the centrifugal terms of leg and torso have the wrong sign (as in Eqs. 51 and 54).
    N = (
        -Fe * sin(Th1)
        + (M1 + M2 + M3) * cos(Th1)
        + (m1 + m2 + m3) * sin(Th1) * Xdd
        - m1 * l1 * sin(phi1) * Th1dd
        - (m2 * l2 * sin(Th2 + phi2) + m3 * L2 * sin(Th2)) * (Th1dd + Th2dd)
        - m3 * l3 * sin(Th2 + Th3 + phi3) * (Th1dd + Th2dd + Th3dd)
        + m1 * l1 * cos(phi1) * Th1d**2
        + (m2 * l2 * cos(Th2 + phi2) + m3 * L2 * cos(Th2)) * (Th1d + Th2d) ** 2
        + m3 * l3 * cos(Th2 + Th3 + phi3) * (Th1d + Th2d + Th3d) ** 2
    )
    moment = (
        -m1 * l1 * cos(phi1 - Th1) * Xdd
        + (I1 + m1 * l1**2) * Th1dd
        - M1 * l1 * sin(phi1 - Th1)
        + Tl
        - Fs * L1
    )
    # Mf3 = inv([1 1; -Df Db]) * [N; moment]
    Ff = (Db * N - moment) / (Df + Db)
    Fb = (Df * N + moment) / (Df + Db)
    return np.concatenate([x, np.stack([Omega_g, ax, ay, Fs, Ff, Fb], -1)], -1)

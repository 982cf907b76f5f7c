"""The model's vectors, named once: state ``x`` (4,), input ``u`` (7,) and the 10 outputs.

Units and signs are those of :mod:`posturob_mj.physics.analytic` (its module docstring).
"""

from __future__ import annotations

import numpy as np

__all__ = ["STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES", "OUTPUT_UNITS", "split_xu", "broadcast_xu"]

STATE_NAMES = ("theta2", "theta3", "theta2_dot", "theta3_dot")
INPUT_NAMES = ("Tl", "Tt", "x_ddot", "theta1", "theta1_dot", "theta1_ddot", "Fe")
OUTPUT_NAMES = ("theta2", "theta3", "theta2_dot", "theta3_dot", "omega", "ax", "ay", "Fs", "Ff", "Fb")
OUTPUT_UNITS = ("rad", "rad", "rad/s", "rad/s", "rad/s", "m/s^2", "m/s^2", "N", "N", "N")


def split_xu(x, u):
    """Check ``x`` (..., 4) and ``u`` (..., 7); return them with the vector axis first."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if x.shape[-1:] != (4,):
        raise ValueError(
            f"x: expected shape (..., 4) [theta2, theta3, theta2_dot, theta3_dot], got {x.shape}"
        )
    if u.shape[-1:] != (7,):
        raise ValueError(
            f"u: expected shape (..., 7) [Tl, Tt, x_ddot, theta1, theta1_dot, theta1_ddot, Fe], got {u.shape}"
        )
    return np.moveaxis(x, -1, 0), np.moveaxis(u, -1, 0)


def broadcast_xu(x, u) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast the leading (batch) dimensions of ``x`` (..., 4) and ``u`` (..., 7) together."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    split_xu(x, u)
    lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    return np.broadcast_to(x, lead + (4,)), np.broadcast_to(u, lead + (7,))

"""Simulation of the analytic model: fixed-step fourth-order Runge–Kutta, one trajectory record out.

The integrator takes the same steps as MuJoCo's ``RK4`` integrator with the same ``dt``, and applies
inputs with the same timing, so that the two engines can be compared sample by sample:

* the platform motion is evaluated exactly at every Runge–Kutta stage (it is a known function of time);
* open-loop torques are sampled at the middle of each step and held over it (midpoint zero-order
  hold, second-order accurate), as the MuJoCo engine writes ``ctrl``; the push is held at its mean over
  the step (:meth:`~posturob_mj.stimuli.disturbance.Disturbance.force_held`), so that each step
  carries its impulse, also a push shorter than a step, as the MuJoCo engine writes ``xfrc_applied``;
* a controller follows :mod:`posturob_mj.control.controllers`: sampled (one-sample transport delay plus its
  own
  sensory and motor delays), or evaluated at every stage if it is ``continuous``.

Sample ``k`` of the record holds the state at ``t_k = k dt``, the inputs applied over ``[t_k, t_k+dt)``
and the outputs computed from both.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from posturob_mj.control.controllers import Controller, SampledLoop
from posturob_mj.physics import analytic
from posturob_mj.physics.parameters import Parameters
from posturob_mj.simulation.trajectory import DIVERGED_RAD, DivergenceError, Trajectory
from posturob_mj.stimuli.disturbance import Disturbance

__all__ = ["simulate", "rk4_batch", "platform_from_samples"]


def _check_run(duration_s: float, dt: float) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive time step [s], got {dt!r}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s: expected a positive duration [s], got {duration_s!r}")
    n = round(duration_s / dt)
    if n < 1:
        raise ValueError(f"duration_s: expected at least one step of {dt} s, got {duration_s!r}")
    return n


def simulate(
    params: Parameters = Parameters(),
    disturbance: Disturbance = Disturbance(),
    controller: Controller | None = None,
    *,
    duration_s: float,
    dt: float = 1e-3,
    x0=(0.0, 0.0, 0.0, 0.0),
    torques: Callable | None = None,
    variant: str = "physics",
    platform: Callable | None = None,
    meta: dict | None = None,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Run the analytic model and return its :class:`~posturob_mj.simulation.trajectory.Trajectory`.

    Parameters
    ----------
    params : Parameters
    disturbance : Disturbance
        Platform tilt and translation, and the push Fe.
    controller : Controller, optional
        Closed-loop torques; mutually exclusive with ``torques``. Default: no torque.
    duration_s : float
        Length of the run [s]; the record has ``round(duration_s / dt) + 1`` samples.
    dt : float
        Step [s].
    x0 : array_like, shape (4,)
        Initial ``[theta2, theta3, theta2_dot, theta3_dot]``.
    torques : callable, optional
        Open-loop torques ``t -> [Tl, Tt]`` [N m], sampled at mid-step and held; with a controller,
        they are added to its torques (a feedforward pattern on a stabilized robot).
    variant : {"physics", "seed"}
        Which equations to integrate (``"seed"``: the document's S-function).
    platform : callable, optional
        ``t -> [x, x_dot, x_ddot, theta1, theta1_dot, theta1_ddot]`` overriding the disturbance's
        platform (used to replay the platform motion that MuJoCo realized).
    meta : dict, optional
        Extra metadata for the record.
    progress : callable, optional
        Told the fraction done (0 to 1) every 1 % of the run.

    Returns
    -------
    Trajectory
    """
    n = _check_run(duration_s, dt)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ValueError(
            f"x0: expected 4 finite numbers [theta2, theta3, theta2_dot, theta3_dot], got {x0.tolist()}"
        )
    analytic._check_variant(variant)
    continuous = False
    platform_fn = platform if platform is not None else disturbance.platform

    # Everything that is a known function of time is evaluated once, vectorized: the platform at the
    # stage times t_k, t_k + dt/2 (the two middle stages share it), the ZOH torques at t_k + dt/2 and
    # the push's mean over each step.
    # The last stage of step k is evaluated just before t_{k+1} (its left limit), so that a stimulus
    # whose acceleration jumps on a sample (a raised cosine's edges) is integrated exactly.
    t = np.arange(n + 1) * dt
    t_mid = t + 0.5 * dt
    plat = np.asarray(platform_fn(t), dtype=float)
    plat_mid = np.asarray(platform_fn(t_mid), dtype=float)
    plat_end = np.asarray(platform_fn(t + dt * (1.0 - 1e-9)), dtype=float).tolist()
    command = np.asarray(disturbance.platform(t), dtype=float)
    Fe = np.asarray(disturbance.force_held(t, dt), dtype=float)
    ff = (
        np.zeros((n + 1, 2)) if torques is None else np.asarray(torques(t_mid), dtype=float).reshape(n + 1, 2)
    ).tolist()

    c = analytic.coefficients(params)
    seed = variant == "seed"
    plat_list, plat_mid_list, Fe_list = plat.tolist(), plat_mid.tolist(), Fe.tolist()

    def qdd(x, tau, pl, fe):
        u7 = (tau[0], tau[1], pl[2], pl[3], pl[4], pl[5], fe)
        if seed:
            return analytic.derivatives(params, x, u7, variant="seed")[2:]
        return analytic.joint_accelerations(c, x[0], x[1], x[2], x[3], *u7, sin=math.sin, cos=math.cos)

    X = np.empty((n + 1, 4))
    TAU = np.empty((n + 1, 2))
    X[0] = x0
    loop = None
    if controller is not None:
        controller.reset(params, dt)
        continuous = controller.continuous
        if not continuous:
            # held still before the run: the holding torques, G(q, theta1)
            hold = analytic.gravity_terms(params, plat[0, 3] + x0[0], plat[0, 3] + x0[0] + x0[1])
            y_init = analytic.outputs(params, x0, _u(hold, plat[0], 0.0), variant=variant)
            loop = SampledLoop(controller, n + 1, dt, y_init, plat[0, 3])
    xk = tuple(x0.tolist())
    report = max(1, n // 100)
    for k in range(n + 1):
        if progress is not None and k % report == 0:
            progress(k / n)
        x = X[k]
        pl0, plm, pl1 = plat_list[k], plat_mid_list[k], plat_end[k]
        # -- torques for this step: the controller's plus the open-loop pattern
        law = controller.continuous_torques if continuous else None
        if law is not None:
            t_law = law(xk, pl0[3])
            tau = (t_law[0] + ff[k][0], t_law[1] + ff[k][1])
        elif loop is not None:
            t_loop = loop.torque(k)
            tau = (t_loop[0] + ff[k][0], t_loop[1] + ff[k][1])
        else:
            tau = tuple(ff[k])
        TAU[k] = tau
        if k == n:
            break
        # -- one RK4 step, on Python floats (the hot loop: no small-array allocations)
        xn = _rk4_step(qdd, law, xk, tau, ff[k], pl0, plm, pl1, Fe_list[k], dt)
        if not (all(map(math.isfinite, xn)) and abs(xn[0]) < DIVERGED_RAD and abs(xn[1]) < DIVERGED_RAD):
            raise DivergenceError((k + 1) * dt, f"state {xn}")
        X[k + 1] = xn
        xk_prev, xk = xk, tuple(xn)
        if loop is not None:
            u7 = (tau[0], tau[1], pl0[2], pl0[3], pl0[4], pl0[5], Fe_list[k])
            y = (
                analytic.outputs(params, x, u7, variant="seed")
                if seed
                else analytic.outputs_scalar(params, xk_prev, u7)
            )
            loop.observe(k, y, pl0[3])
    U = np.concatenate([TAU, plat[:, 2:6], Fe[:, None]], 1)
    Y = analytic.outputs(params, X, U, variant=variant)
    return _record(params, t, X, U, Y, plat, command, dt, variant, meta)


def _rk4_step(qdd, law, x, tau, ff, pl0, plm, pl1, fe, h):
    """One classical Runge-Kutta step of the state (theta2, theta3, theta2_dot, theta3_dot).

    With a continuous ``law`` the torque is re-evaluated at every stage and ``ff`` added; otherwise
    ``tau`` is held.
    """

    def stage(xs, pl):
        if law is None:
            t = tau
        else:
            t_law = law(xs, pl[3])
            t = (t_law[0] + ff[0], t_law[1] + ff[1])
        a = qdd(xs, t, pl, fe)
        return xs[2], xs[3], float(a[0]), float(a[1])

    k1 = stage(x, pl0)
    k2 = stage(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1)), plm)
    k3 = stage(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2)), plm)
    k4 = stage(tuple(xi + h * ki for xi, ki in zip(x, k3)), pl1)
    return [xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def _u(tau, pl, fe):
    return np.array([tau[0], tau[1], pl[2], pl[3], pl[4], pl[5], fe])


def _record(params, t, X, U, Y, plat, command, dt, variant, meta) -> Trajectory:
    com = analytic.centre_of_mass(params, X[:, :2], plat[:, 3], plat[:, 0])
    return Trajectory(
        time=t,
        state=X,
        inputs=U,
        outputs=Y,
        platform=plat,
        platform_command=command,
        com=com,
        cop=analytic.centre_of_pressure(params, Y[:, 8], Y[:, 9]),
        contact=np.ones((len(t), 2), dtype=bool),
        foot=np.zeros((len(t), 3)),
        params=params,
        meta={"engine": "analytic", "foot_mode": "rigid", "dt": dt, "variant": variant, **(meta or {})},
    )


def rk4_batch(
    params: Parameters,
    platform: Callable,
    law: Callable,
    x0,
    *,
    dt: float,
    n: int,
    push: Callable | None = None,
) -> np.ndarray:
    """Integrate a batch of trials at once with a continuous state-feedback law.

    Parameters
    ----------
    params : Parameters
    platform : callable
        ``t -> (B, 6)`` platform motion of each trial at time ``t`` (a float).
    law : callable
        ``(x (B, 4), theta1 (B,)) -> (B, 2)`` torques.
    x0 : array_like, shape (B, 4)
    dt : float
    n : int
        Number of steps.
    push : callable, optional
        ``t -> (B,)`` push Fe [N], held over each step at its midpoint value.

    Returns
    -------
    ndarray, shape (n + 1, B, 4)
    """
    c = analytic.coefficients(params)
    x = np.array(x0, dtype=float)
    out = np.empty((n + 1,) + x.shape)
    out[0] = x

    def f(x, pl, fe):
        tau = law(x, pl[:, 3])
        a0, a1 = analytic.joint_accelerations(
            c,
            x[:, 0],
            x[:, 1],
            x[:, 2],
            x[:, 3],
            tau[:, 0],
            tau[:, 1],
            pl[:, 2],
            pl[:, 3],
            pl[:, 4],
            pl[:, 5],
            fe,
        )
        return np.stack([x[:, 2], x[:, 3], a0, a1], 1)

    for k in range(n):
        t0 = k * dt
        p0, pm, p1 = platform(t0), platform(t0 + 0.5 * dt), platform(t0 + dt)
        fe = 0.0 if push is None else push(t0 + 0.5 * dt)
        k1 = f(x, p0, fe)
        k2 = f(x + 0.5 * dt * k1, pm, fe)
        k3 = f(x + 0.5 * dt * k2, pm, fe)
        k4 = f(x + dt * k3, p1, fe)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


def platform_from_samples(time, platform, command: Callable) -> Callable:
    """A continuous platform motion through recorded samples, for replaying a MuJoCo run.

    The realized motion is the commanded one plus the drive's tracking error. The command is a known
    smooth function; the error is taken with constant acceleration within each step, equal to its mean
    acceleration over the step (from the recorded velocities), so that the reconstruction passes exactly
    through every recorded position and velocity, and carries the step's mean acceleration, which is what
    the robot integrates. (Interpolating the recorded velocities smoothly instead would turn the drive's
    per-step ripple into large spurious accelerations.)

    Parameters
    ----------
    time : ndarray, shape (n,)
        Uniform sample times [s].
    platform : ndarray, shape (n, 6)
        Recorded ``[x, x_dot, x_ddot, theta1, theta1_dot, theta1_ddot]``.
    command : callable
        ``t -> (..., 6)``, the commanded motion (``Disturbance.platform``).
    """
    time = np.asarray(time, dtype=float)
    E = np.asarray(platform, dtype=float) - np.asarray(command(time), dtype=float)
    dt = time[1] - time[0]
    acc = np.zeros((len(time), 2))
    acc[:-1] = np.diff(E[:, [1, 4]], axis=0) / dt

    def fn(t):
        t = np.asarray(t, dtype=float)
        k = np.clip(np.floor((t - time[0]) / dt + 1e-9).astype(int), 0, len(time) - 1)
        tau = t - time[k]
        out = np.array(command(t), dtype=float)
        for j, ip in enumerate((0, 3)):
            a = acc[k, j]
            out[..., ip] += E[k, ip] + E[k, ip + 1] * tau + 0.5 * a * tau**2
            out[..., ip + 1] += E[k, ip + 1] + a * tau
            out[..., ip + 2] += a
        return out

    return fn
